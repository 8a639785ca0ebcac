"""The error a bad config value raises: it names the field and the problem."""
from ..base.errors import BadInput



class ConfigError(BadInput, ValueError):
    """A config value is invalid; the message names the field and the allowed range."""

    def __init__(self, field: str, problem: str):
        self.field, self.problem = field, problem
        super().__init__(f"invalid config: {field}: {problem}", field, problem)
