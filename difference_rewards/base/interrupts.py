"""Interrupts wait for a tracking-store call to end.

A KeyboardInterrupt raised inside an MLflow store call can leave its sqlite transaction
open: the process then holds the file's write lock, closing its run KILLED fails with
"database is locked", and so does every other process's write to that store (seen: a
sweep whose parent was SIGKILLed under load left both workers' runs RUNNING; an
interrupt at a random moment of a log_batch loop then failed set_terminated 2 times in
40). The job's signal handlers call ``interrupt``; inside ``atomic()`` the exception is
held and raised when the block ends. A second interrupt while one is held is raised at
once, except in a ``strict`` block (the schema's creation: a half-made one breaks the
file for good). Not even a second one ends a statement waiting on another process's
lock sooner: sqlite waits in C, up to MLflow's busy timeout of 20 s.
"""
from __future__ import annotations

import signal
from contextlib import contextmanager

_depth = 0
_strict = 0
_held: BaseException | None = None


@contextmanager
def atomic(strict: bool = False):
    """A block that an interrupt does not break into; a held one is raised at its end.
    ``strict``: a second interrupt is held too."""
    global _depth, _strict, _held
    _depth += 1
    _strict += strict
    try:
        yield
    finally:
        _depth -= 1
        _strict -= strict
        if _depth == 0 and _held is not None:
            held, _held = _held, None
            raise held


def interrupt(exc: BaseException) -> None:
    """Raise ``exc`` now, or at the end of the ``atomic()`` block running (from a signal handler)."""
    global _held
    if _depth == 0 or (_held is not None and not _strict):
        _held = None
        raise exc
    _held = exc


def hold_ctrl_c() -> None:
    """Ctrl-C raises KeyboardInterrupt through ``interrupt`` (where Python's own handler is set)."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, lambda signum, frame: interrupt(KeyboardInterrupt()))
