"""``dr-figures``: execute an analysis notebook headless for one sweep.

    dr-figures figure2 --scale smoke                  # -> analysis/out/figure2-smoke/*.png, .pdf, tables
    dr-figures figure3 --scale quick --tracking-uri sqlite:////data/lab/mlflow.db

The notebook (``analysis/learning_curves.py``, or the one a sweep spec names as
``notebook``; jupytext percent format) gets its parameters in a cell injected after its ``parameters`` cell, runs in a real Jupyter
kernel through nbclient, and is saved executed beside its outputs.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from ..config import SCALES, ConfigError
from ..config.resources import notebooks_dir
from ..config.tracking import add_uri_option
from ..tracking.mlflow_store import client
from ..tracking.preflight import require_store
from .errors import command
from .parsers import parser
from .sweep import experiment_name, known_sweeps, load_spec, sweep_context

NOTEBOOK = "learning_curves"  # the default notebook; a sweep spec may name another


def run_notebook(sweep: str, scale: str, tracking_uri: str, out_dir: str, timeout: int = 600) -> Path:
    # jupytext, nbformat, nbclient: 0.5 s, not needed for --help or a refused sweep
    import jupytext
    import nbformat
    from nbclient import NotebookClient
    from traitlets.config import Config

    notebook = load_spec(sweep).get("notebook") or NOTEBOOK
    nb = jupytext.read(notebooks_dir() / f"{notebook}.py")
    params = f"sweep = {sweep!r}\nscale = {scale!r}\ntracking_uri = {tracking_uri!r}\nout_dir = {out_dir!r}\n"
    at = next(i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", []))
    nb.cells.insert(at + 1, nbformat.v4.new_code_cell(params, metadata={"tags": ["injected-parameters"]}))
    with tempfile.TemporaryDirectory(prefix="dr-kernel-") as sockets:
        # the kernel on Unix sockets of a private folder: over TCP, ipykernel >= 7.3 warns on
        # every start that its loopback ports are unencrypted (the path is absolute: the
        # kernel and the client resolve a relative one from different folders)
        config = Config()
        config.KernelManager.transport, config.KernelManager.ip = "ipc", os.path.join(sockets, "k")
        NotebookClient(nb, timeout=timeout, kernel_name="python3", config=config,
                       resources={"metadata": {"path": "."}}).execute()
    out = sweep_context(sweep, scale, tracking_uri, out_dir).out
    path = out / f"{out.name}.ipynb"
    nbformat.write(nb, path)
    return path


def check_recorded(sweep: str, scale: str, uri: str) -> None:
    """Refuse, before a kernel starts, a store or experiment with nothing to plot."""
    load_spec(sweep)  # an unknown sweep name ends here
    require_store(uri, thorough=True)  # a damaged file is named here, not by MLflow's error
    name = experiment_name(sweep, scale)
    c = client(uri)
    exp = c.get_experiment_by_name(name)
    if exp is None:
        raise ConfigError("sweep", f"no MLflow experiment {name!r} in {uri}: run `dr-sweep {sweep} --scale {scale}` first")
    if not c.search_runs([exp.experiment_id], "attributes.status = 'FINISHED'", max_results=1):
        raise ConfigError("sweep", f"experiment {name!r} has no FINISHED run yet; nothing to plot")


@command("dr-figures")
def main(argv: list[str] | None = None) -> int:
    ap = parser("dr-figures", __doc__)
    ap.add_argument("sweep", help=f"the sweep whose runs to plot: {', '.join(known_sweeps())}")
    ap.add_argument("--scale", default="quick", choices=SCALES, help="the scale it ran at (default: %(default)s)")
    add_uri_option(ap)
    ap.add_argument("--out", default="analysis/out", help="where the figures go (default: %(default)s)")
    args = ap.parse_args(argv)
    check_recorded(args.sweep, args.scale, args.uri)
    path = run_notebook(args.sweep, args.scale, args.uri, args.out)
    print(f"executed {path}; it wrote:")
    for written in sorted(p for p in path.parent.rglob("*") if p.is_file() and p != path):
        print(f"  {written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
