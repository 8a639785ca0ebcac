"""How every command ends on an error: one line on stderr, exit 2 for bad input and 1
for a failure; ``DR_DEBUG=1`` shows the traceback instead."""
from __future__ import annotations

import functools
import os
import sys


def bad_input_errors() -> tuple[type, ...]:
    """The errors that mean the user gave something unusable (exit 2)."""
    from hydra.errors import ConfigCompositionException, OverrideParseException

    from ..cluster.launch import LaunchError
    from ..config import ConfigError
    from ..runtime.checkpoints import CheckpointError
    from ..tracking.preflight import TrackingStoreError

    found = [ConfigError, CheckpointError, LaunchError, TrackingStoreError, ConfigCompositionException, OverrideParseException]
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


def hydra_one_line(e: BaseException) -> str:
    """One line for Hydra's composition errors: the override and, for a misspelt
    key, the nearest setting; for an unknown option, the options there are."""
    import difflib
    import re
    from dataclasses import fields, is_dataclass

    text = str(e)
    cause = e.__cause__
    key = getattr(cause, "full_key", None)
    kind = getattr(cause, "object_type", None)
    if text.startswith("Could not override") and key:
        parent, _, name = key.rpartition(".")
        names = sorted(f.name for f in fields(kind)) if kind is not None and is_dataclass(kind) else []
        close = difflib.get_close_matches(name, names, 1)
        where = parent or "the config"
        return f"invalid override: {key}: no such setting in {where}" + (f"; did you mean {parent + '.' if parent else ''}{close[0]}?" if close else "")
    found = re.match(r"In '[^']*': Could not find '([^']+)'", text)
    if found:
        options = [o.strip() for o in re.findall(r"^\t(\S+)$", text, flags=re.M) if not o.strip().startswith("schema_")]
        return f"invalid override: no config {found.group(1)!r}" + (f"; available: {', '.join(options)}" if options else "")
    because = f": {first_line(cause)}" if cause is not None and first_line(cause) else ""
    return f"invalid override: {first_line(e)}{because}"


def report_hydra_errors() -> None:
    """Make Hydra end its errors (bad overrides, unknown options) in one line, exit 2;
    ``HYDRA_FULL_ERROR=1`` keeps Hydra's own report."""
    import hydra._internal.utils as hydra_utils
    from hydra.errors import HydraException

    if os.environ.get("HYDRA_FULL_ERROR") == "1" or getattr(hydra_utils.run_and_report, "_dr", False):
        return
    original = hydra_utils.run_and_report

    def run_and_report(func):
        try:
            return func()
        except (HydraException, *bad_input_errors()) as e:
            print(f"error: {hydra_one_line(e) if isinstance(e, HydraException) else one_line(e)}", file=sys.stderr)
            sys.exit(2)
        except Exception as e:  # anything else: Hydra's own report, of this exception
            def reraise():  # not func again: that would run the whole job or sweep a second time
                raise e

            return original(reraise)

    run_and_report._dr = True
    hydra_utils.run_and_report = run_and_report
