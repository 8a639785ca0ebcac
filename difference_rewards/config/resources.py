"""Where the shipped configs, sweep specs and analysis notebooks are.

In a checkout (and an editable install) they are the top-level ``conf/``, ``sweeps/``
and ``analysis/`` folders that users edit. A wheel carries copies of them inside the
package, under ``difference_rewards/_shipped/`` (``setup.py`` puts them there at build
time), so an installed ``dr-train`` composes the same configs with no checkout.
A user's own config folder joins Hydra's search path (``dr-train --config-dir
my_conf ...`` or ``hydra.searchpath=[file://my_conf]``): its new options and
experiments compose with the shipped ones. Hydra reads the shipped folder first, so a
user file with a shipped file's name is never read; :func:`shadowed` names such files
so dr-train can say so.
"""
from __future__ import annotations

from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]
SHIPPED = PACKAGE / "_shipped"
# the folders that ship, and the files in each a wheel carries
SHIPPED_FOLDERS = {"conf": "**/*.yaml", "sweeps": "*.yaml", "analysis": "*.py"}


def _folder(name: str) -> Path:
    shipped = SHIPPED / name
    if shipped.is_dir():
        return shipped
    checkout = PACKAGE.parent / name
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(f"difference-rewards' {name}/ folder is missing: neither {shipped} (an installed wheel) "
                            f"nor {checkout} (a checkout) exists; reinstall the package")


def conf_dir() -> Path:
    """The primary config folder (``conf/``)."""
    return _folder("conf")


def sweeps_dir() -> Path:
    """The sweep specs (``sweeps/<name>.yaml``)."""
    return _folder("sweeps")


def notebooks_dir() -> Path:
    """The analysis notebooks (jupytext ``analysis/*.py``)."""
    return _folder("analysis")


def shadowed(user_dir) -> list[str]:
    """The yaml files of ``user_dir`` that have a shipped config's name (and so are ignored)."""
    user, shipped = Path(user_dir), conf_dir()
    if not user.is_dir():
        return []
    return sorted(str(p.relative_to(user)) for p in user.rglob("*.yaml") if (shipped / p.relative_to(user)).exists())
