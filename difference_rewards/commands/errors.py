"""How every command ends on an error: one line on stderr, exit 2 for bad input and 1
for a failure; ``DR_DEBUG=1`` shows the traceback instead."""
from __future__ import annotations

import functools
import os
import sys


def bad_input_errors() -> tuple[type, ...]:
    """The errors that mean the user gave something unusable (exit 2)."""
    from hydra.errors import ConfigCompositionException, OverrideParseException

    from ..config import ConfigError
    from ..runtime.checkpoints import CheckpointError
    from ..tracking.preflight import TrackingStoreError

    found = [ConfigError, CheckpointError, TrackingStoreError, ConfigCompositionException, OverrideParseException]
    try:
        from dr_deploy.registry import DeployError
        from dr_robot.bundle import BundleError

        found += [DeployError, BundleError]
    except ImportError:
        pass
    return tuple(found)


def _mlflow_bad_input(e: BaseException) -> bool:
    """An MLflow error caused by what was asked (a bad filter, an unknown id)."""
    code = getattr(e, "error_code", "")
    return code in ("INVALID_PARAMETER_VALUE", "RESOURCE_DOES_NOT_EXIST", "BAD_REQUEST")


def first_line(e: BaseException) -> str:
    """The line of an error's message that says what happened (SQLAlchemy puts a
    remark about autoflush before the database's own error)."""
    lines = [s for s in str(e).strip().splitlines() if s.strip() and not s.startswith("(raised as a result of")]
    return lines[0] if lines else ""


def one_line(e: BaseException) -> str:
    first = first_line(e) or type(e).__name__
    return first if first.startswith(("invalid config", "tracking store", "checkpoint", "run ")) or \
        isinstance(e, bad_input_errors()) else f"{type(e).__name__}: {first}"


def command(prog: str):
    """Decorate a command's ``main(argv) -> int | None`` with the one-line error ending."""

    def wrap(main):
        @functools.wraps(main)
        def run(*args, **kwargs):
            try:
                return main(*args, **kwargs) or 0
            except KeyboardInterrupt:
                print(f"{prog}: interrupted", file=sys.stderr)
                return 130
            except SystemExit:
                raise
            except Exception as e:
                if os.environ.get("DR_DEBUG") == "1":
                    raise
                bad = isinstance(e, bad_input_errors()) or _mlflow_bad_input(e)
                hint = "" if bad else " (DR_DEBUG=1 shows the traceback)"
                print(f"error: {one_line(e)}{hint}", file=sys.stderr)
                return 2 if bad else 1

        return run

    return wrap
