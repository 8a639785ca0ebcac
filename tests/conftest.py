import os
from pathlib import Path

import pytest

os.environ["MLFLOW_DISABLE_TELEMETRY"] = "true"
os.environ.setdefault("CI", "true")  # keep progress bars quiet in tests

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


@pytest.fixture(scope="session")
def trained_bundle(tmp_path_factory):
    """An exported bundle of a tiny trained 3-rover run (for the DDS push tests)."""
    root = tmp_path_factory.mktemp("bundle")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    proc = dr_train(["domain=rover", "reward=global", "scale=smoke", "domain.n_rovers=3", "domain.n_pois=4",
                     f"tracking.uri={uri}", "tracking.experiment=b"], root)
    assert proc.returncode == 0, proc.stderr[-2000:]
    from dr_deploy.export import export
    from dr_deploy.registry import promote
    from dr_deploy.signing import PRIVATE, keygen

    keygen(root / "keys")  # the robots trust its public key: trusted_key(bundle)
    promote(uri, experiment="b", reason="push test")
    export(uri, root / "bundle", root / "keys" / PRIVATE)
    return root / "bundle"


def trusted_key(bundle) -> str:
    """The public key (hex) that signed a bundle made by a fixture here."""
    from dr_deploy.signing import PUBLIC

    return (Path(bundle).parent / "keys" / PUBLIC).read_text().strip()
