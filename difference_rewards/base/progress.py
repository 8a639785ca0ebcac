"""Progress bars that show in a terminal and stay quiet in CI and in sweep workers."""
from __future__ import annotations

import os
import sys


def progress_bar(total: int, desc: str, mode: str = "auto", in_worker: bool = False, unit: str = "step"):
    from tqdm.auto import tqdm  # tqdm.auto: 0.12 s (asyncio, its notebook check), not needed for --help or a refused config

    if mode == "on":
        disable = False
    elif mode == "off":
        disable = True
    else:
        disable = in_worker or bool(os.environ.get("CI")) or not sys.stderr.isatty()
    return tqdm(total=total, desc=desc, disable=disable, mininterval=1.0, unit=unit)
