"""The last hostile inputs, each a real command as a user runs it, each ending in one
line with the right exit code and nothing created (docs/faults.md lists them)."""
import pytest

from conftest import dr_train

pytestmark = pytest.mark.slow


def _one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("[")]
    assert len(lines) == 1 and "Traceback" not in err, err[-3000:]
    return lines[0]


@pytest.mark.parametrize("args,needle", [
    (["scale=smoke", "domain=rover", "learner=value_table"],
     "learner=value_table does not serve domain=rover; use learner=ccea"),
    (["scale=smoke", "domain=bar", "learner=ccea"], "learner=ccea does not serve domain=bar; use learner=value_table"),
    (["-m", "scale=smoke", "domain=rover,bar", "learner=ccea"],
     "learner=ccea does not serve domain=bar; use learner=value_table"),
])
def test_a_learner_that_does_not_serve_the_domain_is_named_with_what_fits(tmp_path, args, needle):
    proc = dr_train(args, tmp_path)
    assert proc.returncode == 2 and needle in _one_line(proc.stderr), proc.stderr[-2000:]
    assert not (tmp_path / "mlflow.db").exists()


def test_a_postgres_store_without_its_driver_is_refused_naming_both(tmp_path):
    proc = dr_train(["scale=smoke", "tracking.uri=postgresql://u:p@127.0.0.1:1/x"], tmp_path)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and "postgresql://u:p@127.0.0.1:1/x" in line, line
    assert "needs the Python module 'psycopg'" in line and "pip install 'psycopg[binary]'" in line, line


def test_a_postgres_server_that_is_down_is_refused_at_once(tmp_path):
    proc = dr_train(["scale=smoke", "tracking.uri=postgresql+psycopg2://u:p@127.0.0.1:1/x"], tmp_path)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and "cannot connect to the database" in line and "Connection refused" in line, line


@pytest.mark.parametrize("value,becomes", [("1e-300", "0"), ("1e-40", "0")])
def test_a_value_that_does_not_survive_float32_is_refused(tmp_path, value, becomes):
    proc = dr_train(["scale=smoke", "domain=rover", f"domain.delta_min={value}"], tmp_path)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and f"domain.delta_min: {float(value):g} does not survive float32" in line, line
    assert f"(it would be {becomes})" in line and not (tmp_path / "mlflow.db").exists()


def test_a_sweep_with_an_empty_experiment_name_is_refused_by_its_parent(tmp_path):
    proc = dr_train(["-m", "scale=smoke", "seed=0,1", "tracking.experiment=''"], tmp_path)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and "tracking.experiment: must name an MLflow experiment" in line, line
    assert "UserWarning" not in proc.stderr and not (tmp_path / "mlflow.db").exists()
    assert not list(tmp_path.glob("multirun/**/.jobs/*"))  # no job started


@pytest.mark.parametrize("mode", [0o644, 0o666, 0o604])
def test_export_refuses_a_signing_key_others_can_read(trained_bundle, tmp_path, mode):
    import shutil
    import subprocess
    import sys

    key = tmp_path / "signing.pem"
    shutil.copy(trained_bundle.parent / "keys" / "bundle-signing.pem", key)
    key.chmod(mode)
    uri = f"sqlite:///{trained_bundle.parent / 'mlflow.db'}"
    proc = subprocess.run([sys.executable, "-m", "dr_deploy.cli", "--tracking-uri", uri, "export", "--out",
                           str(tmp_path / "b"), "--key", str(key)], capture_output=True, text=True, timeout=120)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and f"can be read by others (mode 0{mode:o}): chmod 600 {key}" in line, line
    assert not (tmp_path / "b").exists()
