"""The README's runnable blocks run as written, in order, in one fresh folder (a file of
its own: the longest page, run beside the other docs pages on the other worker); then
the figure notebook on the rover sweep its first task ran."""
from pathlib import Path

import pytest

from conftest import check_figure_outputs
from difference_rewards.commands.figures import run_notebook
from test_docs_pages import run_blocks


@pytest.mark.slow
def test_the_readme_runs_as_written(tmp_path, capfd):
    run_blocks(Path("README.md"), tmp_path)
    store = f"sqlite:///{tmp_path / 'work' / 'mlflow.db'}"
    capfd.readouterr()
    nb = run_notebook("figure3", "smoke", store, str(tmp_path / "out"))  # figure2's: tests/test_wheel.py
    check_figure_outputs(nb, "figure3-smoke")
    # the kernel, a child process, writes to this process's stderr: over TCP, ipykernel
    # >= 7.3 warned on every start that its ports were unencrypted
    assert "WARNING" not in capfd.readouterr().err
