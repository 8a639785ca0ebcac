import os
from pathlib import Path

import pytest

os.environ["MLFLOW_DISABLE_TELEMETRY"] = "true"
os.environ.setdefault("CI", "true")  # keep progress bars quiet in tests

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def compose(overrides=()):
    """Compose conf/config.yaml as dr-train would, without running anything."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from difference_rewards.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(overrides))


@pytest.fixture
def store(tmp_path):
    """A fresh sqlite MLflow store URI."""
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
