"""How every command ends on an error: one line on stderr, exit 2 for bad input and 1
for a failure; ``DR_DEBUG=1`` shows the traceback instead."""
from __future__ import annotations

import functools
import os
import sys

from hydra.errors import ConfigCompositionException, OverrideParseException

from ..base.errors import BadInput, first_line, interrupted_within
from ..config.compose import composition_error as hydra_one_line  # noqa: F401 (dr-train and the sweep use it)

# what the user gave and Hydra could not compose or parse is bad input too
HYDRA_BAD_INPUT = (ConfigCompositionException, OverrideParseException)
# the messages whose own words already say what kind of error they are
SELF_NAMED = ("invalid config", "tracking store", "checkpoint", "run ")


def is_bad_input(e: BaseException, extra: tuple[type, ...] = ()) -> bool:
    """Whether ``e`` means the user gave something unusable (exit 2): one of ours
    (:class:`BadInput`), Hydra's composition errors, ``extra`` (a command's own, e.g.
    dr-deploy's bundle errors), or an MLflow error caused by what was asked (a bad
    filter, an unknown id)."""
    if isinstance(e, (BadInput, *HYDRA_BAD_INPUT, *extra)):
        return True
    return getattr(e, "error_code", "") in ("INVALID_PARAMETER_VALUE", "RESOURCE_DOES_NOT_EXIST", "BAD_REQUEST")


def one_line(e: BaseException, extra: tuple[type, ...] = ()) -> str:
    """The error as a user reads it: its first line, after its type unless it is bad
    input or says what it is."""
    first = first_line(e) or type(e).__name__
    named = first.startswith(SELF_NAMED) or isinstance(e, (BadInput, *HYDRA_BAD_INPUT, *extra))
    return first if named else f"{type(e).__name__}: {first}"


def command(prog: str, bad_input: tuple[type, ...] = ()):
    """Decorate a command's ``main(argv) -> int | None`` with the one-line error ending;
    ``bad_input``: the command's own error classes that mean bad input (exit 2)."""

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
                if interrupted_within(e):  # Ctrl-C hidden behind a library's failing cleanup
                    print(f"{prog}: interrupted", file=sys.stderr)
                    return 130
                if os.environ.get("DR_DEBUG") == "1":
                    raise
                bad = is_bad_input(e, bad_input)
                hint = "" if bad else " (DR_DEBUG=1 shows the traceback)"
                print(f"error: {one_line(e, bad_input)}{hint}", file=sys.stderr)
                return 2 if bad else 1

        return run

    return wrap
