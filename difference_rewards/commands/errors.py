"""How every command ends on an error: one line on stderr, exit 2 for bad input and 1
for a failure; ``DR_DEBUG=1`` shows the traceback instead."""
from __future__ import annotations

import difflib
import functools
import os
import re
import sys
from dataclasses import fields, is_dataclass

from hydra.errors import ConfigCompositionException, OverrideParseException

from ..base.errors import BadInput, first_line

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
                if os.environ.get("DR_DEBUG") == "1":
                    raise
                bad = is_bad_input(e, bad_input)
                hint = "" if bad else " (DR_DEBUG=1 shows the traceback)"
                print(f"error: {one_line(e, bad_input)}{hint}", file=sys.stderr)
                return 2 if bad else 1

        return run

    return wrap


def hydra_one_line(e: BaseException) -> str:
    """One line for Hydra's composition errors: the override and, for a misspelt
    key, the nearest setting; for an unknown option, the options there are."""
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
        options = [o.strip() for o in re.findall(r"^\t(\S+)$", text, flags=re.M)]
        return f"invalid override: no config {found.group(1)!r}" + (f"; available: {', '.join(options)}" if options else "")
    because = f": {first_line(cause)}" if cause is not None and first_line(cause) else ""
    return f"invalid override: {first_line(e)}{because}"
