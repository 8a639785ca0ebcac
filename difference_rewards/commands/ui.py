"""``dr-ui``: the MLflow UI on the store the other commands use, opened on your runs.

It finds the store as dr-train does (--tracking-uri, else $MLFLOW_TRACKING_URI, else
mlflow.db in this folder or the nearest one above it), starts ``mlflow ui`` on
127.0.0.1 with the interpreter this command runs in (no PATH set-up), waits until it
answers, and prints the link that opens an experiment on its runs: the one named, else
the one with the latest run. Ctrl-C stops it. A tracking server's URI is not started
again: the link to it is printed.

    dr-ui                                       # the store of this folder, its latest experiment
    dr-ui --experiment figure2-smoke            # that experiment's runs
    dr-ui --run 3f9a...                         # one run's page (its charts, params, artifacts)
    dr-ui --port 5001 --tracking-uri sqlite:////data/lab/mlflow.db
"""
from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from urllib.parse import urlparse

from ..config import ConfigError
from ..config.tracking import add_uri_option
from ..runtime.summary import UI_PORT, UI_VIEW
from ..tracking.preflight import require_store
from .errors import command
from .parsers import parser

HOST = "127.0.0.1"
PR_SET_PDEATHSIG = 1  # linux/prctl.h
SWEEP_FIGURE = "learning_curves.png"  # the figure a sweep's run carries (runtime/sweep_figure.py)
START_TIMEOUT = 60.0  # seconds for mlflow ui to answer (its first start migrates the store)


# ports Chromium and Chrome refuse to open (ERR_UNSAFE_PORT): never offered as the UI's
BROWSER_BLOCKED = {5060, 5061, 6000, 6566, 6665, 6666, 6667, 6668, 6669, 6697, 10080}


def free_port(first: int, tries: int = 20) -> int:
    """``first``, or the next port after it that nothing on this machine listens on
    (and a browser opens)."""
    for port in range(first, first + tries):
        if port in BROWSER_BLOCKED:
            continue
        with socket.socket() as s:
            if s.connect_ex((HOST, port)) != 0:
                return port
    raise ConfigError("--port", f"ports {first}-{first + tries - 1} are all in use; give another with --port")


def page(uri_base: str, experiment_id: str | None, run_id: str | None, view: str | None = None) -> str:
    """The link that opens an experiment's runs in the chart view of the shared
    ``view`` (or one run's page)."""
    if experiment_id is None:
        return f"{uri_base}/{UI_VIEW}"
    if run_id:  # a sweep's run opens on its learning curves (the figure among its artifacts)
        tail = "/artifacts/learning_curves.png" if view == SWEEP_FIGURE else ""
        return f"{uri_base}/#/experiments/{experiment_id}/runs/{run_id}{tail}{UI_VIEW}"
    shared = f"viewStateShareKey={view}&compareRunsMode=CHART&" if view else ""
    return f"{uri_base}/#/experiments/{experiment_id}/runs?{shared}{UI_VIEW.lstrip('?')}"


def pick(uri: str, experiment: str | None, run: str | None) -> tuple[str | None, str | None, str | None]:
    """(experiment id, run id, shared view key) to open; ConfigError naming what the store lacks."""
    exp_id, run_id = _which(uri, experiment, run)
    if exp_id is None:
        return None, None, None
    from ..tracking.mlflow_store import client, share_runs_view  # mlflow, as in _which

    c = client(uri)
    view = share_runs_view(c, exp_id)  # the view as the runs are now
    if run_id and c.get_run(run_id).data.tags.get("kind") == "sweep" and \
            SWEEP_FIGURE in {a.path for a in c.list_artifacts(run_id)}:
        view = SWEEP_FIGURE
    return exp_id, run_id, view


def _which(uri: str, experiment: str | None, run: str | None) -> tuple[str | None, str | None]:
    from ..tracking.mlflow_store import client  # mlflow: 2.5 s, after the port and store checks

    c = client(uri)
    if run:
        try:
            return c.get_run(run).info.experiment_id, run
        except Exception:
            raise ConfigError("--run", f"no run {run!r} in {uri}") from None
    if experiment:
        exp = c.get_experiment_by_name(experiment)
        if exp is None:
            names = [e.name for e in c.search_experiments()]
            raise ConfigError("--experiment", f"no experiment {experiment!r} in {uri}; there: {', '.join(names) or 'none'}")
        return exp.experiment_id, None
    latest = c.search_runs([e.experiment_id for e in c.search_experiments()], max_results=1,
                           order_by=["attributes.start_time DESC"])
    return (latest[0].info.experiment_id if latest else None), None


def wait_until_up(base: str, proc: subprocess.Popen, timeout: float = START_TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"mlflow ui exited with code {proc.returncode} before it answered")
        try:
            with urllib.request.urlopen(f"{base}/health", timeout=2) as r:
                if r.status == 200:
                    return
        except (urllib.error.URLError, OSError):
            pass
        time.sleep(0.3)
    raise RuntimeError(f"mlflow ui did not answer on {base} within {timeout:g} s")


@command("dr-ui")
def main(argv: list[str] | None = None) -> int:
    ap = parser("dr-ui", __doc__)
    add_uri_option(ap)
    which = ap.add_mutually_exclusive_group()
    which.add_argument("--experiment", help="open this MLflow experiment's runs (default: the latest run's)")
    which.add_argument("--run", help="open this run's page")
    ap.add_argument("--port", type=int, default=UI_PORT, help="port on 127.0.0.1 (default: %(default)s, else the next free one)")
    args = ap.parse_args(argv)
    if not 0 < args.port < 65536:
        raise ConfigError("--port", f"must be a TCP port (1-65535), got {args.port}")
    # a server that does not answer, a missing or damaged sqlite file: one line, at once
    require_store(args.uri, thorough=True)
    if urlparse(args.uri).scheme in ("http", "https"):  # a server: it serves its own UI
        exp_id, run_id, view = pick(args.uri, args.experiment, args.run)
        print(f"open {page(args.uri.rstrip('/'), exp_id, run_id, view)}")
        return 0
    port = free_port(args.port)
    if port != args.port:
        print(f"port {args.port} is in use; the UI takes {port}", file=sys.stderr)
    exp_id, run_id, view = pick(args.uri, args.experiment, args.run)
    base = f"http://{HOST}:{port}"
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": os.environ.get("MLFLOW_DISABLE_TELEMETRY", "true")}
    # one worker serves one user; mlflow's default starts 4, each importing mlflow
    proc = subprocess.Popen([sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", args.uri,
                             "--host", HOST, "--port", str(port), "--workers", "1"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_own_group_ending_with_us)
    # SIGTERM and SIGHUP (a closed terminal, `kill`) stop it as Ctrl-C does: the server goes too
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _stop)
    try:
        try:
            wait_until_up(base, proc)
        except RuntimeError as e:
            _end(proc)
            err = (proc.communicate(timeout=10)[1] or "").strip().splitlines()
            raise RuntimeError(f"{e}{': ' + err[-1] if err else ''}") from None
        print(f"MLflow UI on {args.uri}\nopen {page(base, exp_id, run_id, view)}\n(Ctrl-C stops it)", flush=True)
        proc.wait()
        return proc.returncode or 0
    except KeyboardInterrupt:
        return 0
    finally:
        _end(proc)


def _own_group_ending_with_us() -> None:
    """In the child: its own process group (stopped whole: server and workers), and, on
    Linux, SIGTERM when dr-ui dies, even by SIGKILL (prctl PR_SET_PDEATHSIG)."""
    os.setsid()
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):  # not Linux: Ctrl-C and SIGTERM still stop it
        pass


def _stop(signum, frame):
    raise KeyboardInterrupt


def _end(proc: subprocess.Popen) -> None:
    """Stop mlflow ui and everything it started (its process group)."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    except ProcessLookupError:
        pass


if __name__ == "__main__":
    sys.exit(main())
