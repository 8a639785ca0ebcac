import os
import signal
from pathlib import Path

import pytest

os.environ["MLFLOW_DISABLE_TELEMETRY"] = "true"
os.environ.setdefault("CI", "true")  # keep progress bars quiet in tests
# Ctrl-C as a terminal gives it, for the processes the tests start and interrupt: a shell
# starts a background command (`make test &`) with SIGINT ignored, every child inherits
# that across exec, and Python then installs no handler (seen: a policy node that
# outlived its SIGINT, a store call never interrupted)
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def compose(overrides=()):
    """Compose conf/config.yaml as dr-train would, without running anything."""
    from difference_rewards.config import compose as compose_config

    return compose_config(overrides)


@pytest.fixture(scope="session")
def _store_schema(tmp_path_factory):
    """A sqlite MLflow store whose schema MLflow itself created, made once per session."""
    from mlflow.tracking import MlflowClient

    path = tmp_path_factory.mktemp("schema") / "mlflow.db"
    MlflowClient(f"sqlite:///{path}").search_experiments()  # runs MLflow's migrations
    return path


@pytest.fixture
def store(tmp_path, _store_schema):
    """A sqlite MLflow store URI, as after a user's first run: MLflow's schema and its
    Default experiment, nothing else (a copy; it spares each test the ~3 s of MLflow's
    migrations). Tests of a store's first creation take ``fresh_store``."""
    import shutil

    shutil.copyfile(_store_schema, tmp_path / "mlflow.db")
    return f"sqlite:///{tmp_path / 'mlflow.db'}"


@pytest.fixture
def fresh_store(tmp_path):
    """The URI of a sqlite MLflow store that does not exist yet."""
    return f"sqlite:///{tmp_path / 'mlflow.db'}"


def dr_train(args, cwd, **env):
    """Run ``python -m difference_rewards ARGS`` in ``cwd``, as a user would."""
    import subprocess
    import sys

    full = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "CI": "true", **env}
    return subprocess.run(
        [sys.executable, "-m", "difference_rewards", *args],
        cwd=cwd, capture_output=True, text=True, env=full, timeout=600,
    )


def check_figure_outputs(nb, name):
    """What a smoke sweep's executed figure notebook ``nb`` must have written beside it."""
    import nbformat
    import pandas as pd

    out = nb.parent
    assert (out / f"{name}.png").stat().st_size > 1000 and (out / f"{name}.pdf").exists()
    per = pd.read_csv(out / f"{name}-converged.csv")
    assert list(per["reward"]) == ["G", "D", "D_hat"] and list(per["trials"]) == [2, 2, 2]
    ratios = pd.read_csv(out / f"{name}-ratios.csv")
    assert list(ratios["ratio"]) == ["D_hat/D", "D/G", "D_hat/G"] and ratios["value"].notna().all()
    # 2 trials a reward: no interval is shown, the table says why
    assert ratios["ci_low"].isna().all() and (ratios["95% interval"] == "n too small (n = 2)").all()
    assert "n too small (n = 2)" in (out / f"{name}-table.md").read_text()
    png = (out / f"{name}.png").read_bytes()
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert width >= 1500 and height >= 1000, (width, height)  # 300 dpi, a 5 x 3.4 in figure
    executed = nbformat.read(nb, as_version=4)
    text = "".join(o.get("text", "") for c in executed.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "{'approx_difference': 2, 'difference': 2, 'global': 2} trials per reward" in text


@pytest.fixture(scope="session")
def trained_bundle(tmp_path_factory):
    """An exported bundle (version 1) of a tiny trained 3-rover run of 2 trials (for the DDS push tests), made
    once per test session: pytest-xdist's workers share it through a lock file."""
    import fcntl

    shared = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        shared = shared.parent  # the folder above every worker's own
    root = shared / "trained_bundle"
    with open(shared / "trained_bundle.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (root / "bundle").is_dir():
            _make_trained_bundle(root)
    return root / "bundle"


def _make_trained_bundle(root: Path):
    import shutil

    shutil.rmtree(root, ignore_errors=True)  # a worker that died half-way
    root.mkdir()
    uri = f"sqlite:///{root / 'mlflow.db'}"
    proc = dr_train(["domain=rover", "reward=global", "scale=smoke", "domain.n_rovers=3", "domain.n_pois=4", "trials=2",
                     f"tracking.uri={uri}", "tracking.experiment=b"], root)
    assert proc.returncode == 0, proc.stderr[-2000:]
    from dr_deploy.export import export
    from dr_deploy.registry import promote
    from dr_deploy.signing import PRIVATE, keygen

    keygen(root / "keys")  # the robots trust its public key: trusted_key(bundle)
    promote(uri, experiment="b", reason="push test")
    export(uri, root / "bundle", root / "keys" / PRIVATE)


def trusted_key(bundle) -> str:
    """The public key (hex) that signed a bundle made by a fixture here."""
    from dr_deploy.signing import PUBLIC

    return (Path(bundle).parent / "keys" / PUBLIC).read_text().strip()


# The longest files first (CI's --durations): with `-n 2 --dist loadfile` each file runs
# whole on one worker, and a long file handed out last runs alone at the end.
LONGEST_FIRST = ("test_sweep_faults.py", "test_analysis.py", "test_scaling.py", "test_ros2.py", "test_faults.py",
                 "test_sweep_truth.py", "test_docs_readme.py", "test_resume.py", "test_wheel.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep their order
