"""The runnable blocks of the README and of each docs page run as written (the blocks
and their markers: tests/test_docs_commands.py). A file of its own, so that the test
runner's two workers share the pages' minutes with the rest of the suite."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from test_docs_commands import ALL, PRELUDE, at_smoke_scale

RUNNABLE: dict[Path, list[tuple[int, str]]] = {}
for _page, _k, _marker, _body in ALL:
    if _marker == "runnable":
        RUNNABLE.setdefault(_page, []).append((_k, _body))


@pytest.mark.slow
@pytest.mark.parametrize("page", sorted(p for p in RUNNABLE if p.name != "README.md"), ids=str)
def test_the_runnable_blocks_of_a_page_run_as_written(page, tmp_path):
    """A page's blocks run in order in one fresh folder, as a reader follows the page."""
    run_blocks(page, tmp_path)


def run_blocks(page: Path, tmp_path: Path) -> None:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
           "HOME": str(tmp_path / "home"), "CI": "true", "MLFLOW_DISABLE_TELEMETRY": "true"}
    env.pop("MLFLOW_TRACKING_URI", None)
    (tmp_path / "home").mkdir()
    (tmp_path / "work").mkdir()
    for k, body in RUNNABLE[page]:
        script = PRELUDE + at_smoke_scale(body)
        proc = subprocess.run(["bash", "-c", script], cwd=tmp_path / "work", env=env, capture_output=True,
                              text=True, timeout=420)
        assert proc.returncode == 0, f"{page} block {k} failed:\n{script}\n--- stdout\n{proc.stdout[-3000:]}\n" \
            f"--- stderr\n{proc.stderr[-3000:]}"
