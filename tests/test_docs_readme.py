"""The README's runnable blocks run as written, in order, in one fresh folder (a file of
its own: the longest page, run beside the other docs pages on the other worker)."""
from pathlib import Path

import pytest

from test_docs_pages import run_blocks


@pytest.mark.slow
def test_the_readme_runs_as_written(tmp_path):
    run_blocks(Path("README.md"), tmp_path)
