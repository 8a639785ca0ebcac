"""The errors a user caused, and the line of an error's message that a user reads.

Each layer defines its own errors (``ConfigError``, ``CheckpointError``,
``TrackingStoreError``, ``LaunchError``, ...); those that mean "what you gave cannot be
used" derive from :class:`BadInput`, so a command ends them with exit 2 without knowing
every layer's classes.
"""
from __future__ import annotations


class BadInput(Exception):
    """An error caused by what the user gave (a config, a checkpoint, a store, a
    bundle): a command ends it in one line with exit 2, not 1.

    ``parts``: the subclass's own constructor arguments (default: the message), from
    which the error is rebuilt when it crosses processes (a joblib worker's error)."""

    def __init__(self, message: str, *parts):
        self.parts = parts or (message,)
        super().__init__(message)

    def __reduce__(self):
        return type(self), self.parts


def first_line(e: BaseException) -> str:
    """The line of an error's message that says what happened (SQLAlchemy puts a
    remark about autoflush before the database's own error)."""
    lines = [s for s in str(e).strip().splitlines() if s.strip() and not s.startswith("(raised as a result of")]
    return lines[0] if lines else ""


def interrupted_within(e: BaseException) -> bool:
    """Whether ``e`` was raised while a Ctrl-C or SIGTERM was being handled: a library's
    ``finally`` that fails on a half-done change (OmegaConf's flag restore does) hides
    the KeyboardInterrupt behind its own error, and the user still pressed Ctrl-C."""
    seen: set[int] = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False
