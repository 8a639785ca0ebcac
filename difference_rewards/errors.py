"""Errors a user sees: each names the problem and where it is."""


class ConfigError(ValueError):
    """A config value is invalid; the message names the field and the allowed range."""

    def __init__(self, field: str, problem: str):
        self.field = field
        super().__init__(f"invalid config: {field}: {problem}")
