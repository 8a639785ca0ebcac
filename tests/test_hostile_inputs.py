"""The last hostile inputs, each a real command as a user runs it, each ending in one
line with the right exit code and nothing created (docs/faults.md lists them)."""
import json

import numpy as np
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
    assert proc.returncode == 2 and "postgresql://u:***@127.0.0.1:1/x" in line, line  # named, without its password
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


# --- checkpoints that lie: each refused by name, before anything runs -----------------------------------------------

@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """A real checkpoint, made once: a bar job killed at step 200 (checkpoints every 100)."""
    root = tmp_path_factory.mktemp("killed")
    args = ["scale=smoke", "learner.checkpoint_every=100", "tracking.uri=sqlite:///mlflow.db"]
    assert dr_train(args, root, DR_INJECT_FAULT="kill@200").returncode == -9
    return root, args


def _killed_checkpoint(tmp_path, killed):
    """A copy of the killed job's folder (store and checkpoint) for one test to tamper with."""
    import shutil

    root, args = killed
    shutil.copytree(root, tmp_path, dirs_exist_ok=True)
    (state,) = (tmp_path / ".dr-state").glob("*.npz")
    return args, state


def _rewrite(state, change):
    import json

    import numpy as np

    with np.load(state, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays, json.loads(str(arrays["meta"])))
    with open(state, "wb") as f:
        np.savez(f, **arrays)


def _string_array(arrays, meta):
    import numpy as np

    key = next(k for k in arrays if k != "meta" and arrays[k].dtype.kind == "f")
    arrays[key] = np.full(arrays[key].shape, "x", dtype="<U1")


def _negative_step(arrays, meta):
    import json

    import numpy as np

    arrays["meta"] = np.array(json.dumps({**meta, "step": -15000}))


def _meta(**changes):
    def change(arrays, meta):
        arrays["meta"] = np.array(json.dumps(changes.pop("whole", None) or {**meta, **changes}))
    return change


def _set(key, value):
    def change(arrays, meta):
        arrays[key] = np.full_like(arrays[key], value) if not isinstance(value, str) else np.array(value)
    return change


def _both_steps(step):
    def change(arrays, meta):
        arrays["learner/step"] = np.array(step)
        arrays["meta"] = np.array(json.dumps({**meta, "step": step}))
    return change


@pytest.mark.parametrize("change,needle", [
    (_string_array, "values, expected float"),
    (_negative_step, "its step must be a whole number >= 0, got -15000"),
    (_meta(whole=[1, 2]), "its meta record is a JSON list, not an object"),
    (_meta(rows={"a": 1}), "its learning-curve rows are not a list of"),
    (_meta(step=150), "its meta record says step 150, its learner's state "),
    (_both_steps(10**12), "its step 1,000,000,000,000 is beyond this job's"),
    (_set("learner/V", np.nan), "array 'learner/V' holds NaN or infinite values"),
    (_set("learner/rng_states", "garbage!"), "its state cannot be restored (JSONDecodeError"),
])
def test_a_checkpoint_that_lies_about_its_contents_is_refused_by_name(tmp_path, killed, change, needle):
    args, state = _killed_checkpoint(tmp_path, killed)
    _rewrite(state, change)
    proc = dr_train(args, tmp_path)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and "refused" in line and needle in line, line


def test_a_fifo_in_place_of_a_checkpoint_is_refused_without_hanging(tmp_path, killed):
    import os

    args, state = _killed_checkpoint(tmp_path, killed)
    state.unlink()
    os.mkfifo(state)
    proc = dr_train(args, tmp_path)  # conftest's dr_train times out after 600 s: a hang fails the test
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and "is not a regular file" in line, line


def test_an_array_declaring_more_than_it_holds_is_refused_before_it_is_read(tmp_path, killed):
    import resource
    import zipfile

    import numpy as np

    args, state = _killed_checkpoint(tmp_path, killed)
    with np.load(state, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    key = next(k for k in arrays if k != "meta" and arrays[k].size > 1)
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w") as out:
        for name, a in arrays.items():
            with out.open(f"{name}.npy", "w", force_zip64=True) as f:
                if name == key:  # its header says 5 GB; its body is 1 MB
                    np.lib.format.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False,
                                                              "shape": (625_000_000,)})
                    f.write(b"\0" * 2**20)
                else:
                    np.lib.format.write_array(f, a)
    bomb.replace(state)
    proc = dr_train(args, tmp_path)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and f"array {key!r} declares 5,000,000,000 bytes" in line, line
    assert resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss < 2 * 2**20  # KiB: never inflated (< 2 GiB)


def test_a_checkpoint_write_onto_a_full_disk_leaves_no_partial_file(tmp_path):
    import resource
    import signal

    import numpy as np

    from difference_rewards.experiment.checkpoints import save_state

    limit = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG past the limit, as a full disk gives ENOSPC
    resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, limit[1]))
    try:
        with pytest.raises(OSError):
            save_state(tmp_path / "state.npz", {"q": np.zeros(100_000)}, {"config_digest": "d", "step": 1})
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, limit)
        signal.signal(signal.SIGXFSZ, handler)
    assert list(tmp_path.iterdir()) == []


# --- stores that vanish or fill -------------------------------------------------------------------------------------

def test_jobs_started_after_their_store_was_deleted_are_not_recorded_in_a_fresh_one(tmp_path, store):
    import subprocess
    import sys
    import time
    from pathlib import Path

    from mlflow.tracking import MlflowClient

    db = Path(store[len("sqlite:///"):])
    sweep = subprocess.Popen([sys.executable, "-m", "difference_rewards", "-m", "scale=smoke", "seed=0,1,2",
                              "hydra.launcher.n_jobs=1", "learner.steps=120000", "learner.engine=eager",
                              "checkpoint_seconds=2",
                              f"tracking.uri={store}", "tracking.experiment=gone",
                              f"hydra.sweep.dir={tmp_path / 'sweep'}"], cwd=tmp_path, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # the first job's run is open
        c = MlflowClient(store)
        exp = c.get_experiment_by_name("gone")
        if exp and [r for r in c.search_runs([exp.experiment_id]) if r.data.tags.get("kind") != "sweep"]:
            break
        time.sleep(0.5)
    db.unlink()
    out, err = sweep.communicate(timeout=300)
    assert sweep.returncode == 1 and "Traceback" not in err, err[-3000:]
    jobs = [line for line in err.splitlines() if line.startswith("job #")]
    assert len(jobs) == 3, err[-3000:]
    assert "error:" in jobs[0], jobs  # the running job fails (the store under it is gone), in one line
    assert all("no longer holds the sweep's run" in j for j in jobs[1:]), jobs
    assert "3 of 3 jobs failed or did not finish" in err
    if db.exists():  # whatever made a file there again holds no run of this sweep
        c = MlflowClient(store)
        exp = c.get_experiment_by_name("gone")
        assert exp is None or not c.search_runs([exp.experiment_id])


def test_an_empty_or_damaged_job_record_is_a_failed_job_not_a_traceback(tmp_path, capsys):
    import json

    from difference_rewards.runtime.sweep import JOBS_DIR, SWEEP_FILE, summarize_sweep

    jobs = tmp_path / JOBS_DIR
    jobs.mkdir()
    (tmp_path / SWEEP_FILE).write_text(json.dumps({"jobs": [["seed=0"], ["seed=1"], ["seed=2"]]}))
    (jobs / "0.json").write_text(json.dumps({"num": 0, "overrides": ["seed=0"], "status": "COMPLETED", "G": 1.0,
                                             "seconds": 1.0}))
    (jobs / "1.json").write_text("")  # what a full disk leaves
    (jobs / "2.json").write_text("{\"num\": 2, ")
    bad = summarize_sweep(str(tmp_path))
    assert [j["num"] for j in bad] == [1, 2] and all("cannot be read" in j["error"] for j in bad)
    err = capsys.readouterr().err
    assert "2 of 3 jobs failed or did not finish" in err and "a full disk?" in err


# --- sizes and paths ------------------------------------------------------------------------------------------------

def test_a_sweep_of_a_trillion_trials_is_refused_as_zero_is(tmp_path):
    import subprocess
    import sys

    for trials in ("1000000000000", "0"):
        proc = subprocess.run([sys.executable, "-m", "difference_rewards.commands.sweep", "figure2", "--scale", "smoke",
                               "--trials", trials, "--dry-run"], cwd=tmp_path, capture_output=True, text=True,
                              timeout=120)
        line = _one_line(proc.stderr)
        assert proc.returncode == 2 and "--trials" in line and "must be from 1 to 100,000" in line, line


def test_workers_are_capped_at_the_jobs_and_more_than_the_cores_is_said(tmp_path):
    import os

    import yaml

    cores = os.cpu_count()
    seeds = ",".join(str(s) for s in range(cores + 1))
    proc = dr_train(["-m", "scale=smoke", f"seed={seeds}", "hydra.launcher.n_jobs=32", "tracking.enabled=false",
                     "learner.steps=200", f"hydra.sweep.dir={tmp_path / 'sweep'}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    launcher = yaml.safe_load((tmp_path / "sweep" / "multirun.yaml").read_text())["hydra"]["launcher"]
    assert launcher["n_jobs"] == cores + 1  # as many workers as jobs, not 32
    assert f"hydra.launcher.n_jobs=32 starts {cores + 1} workers on {cores} cores" in proc.stderr


def test_a_sweep_folder_that_cannot_be_written_is_refused_in_one_line(tmp_path):
    import os
    import subprocess

    ro = tmp_path / "ro"
    ro.mkdir()
    mounted = os.geteuid() == 0 and subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)],
                                                   capture_output=True).returncode == 0
    if not mounted:
        ro.chmod(0o555)
    try:
        proc = dr_train(["-m", "scale=smoke", "seed=0,1", f"hydra.sweep.dir={ro / 'sweep'}"], tmp_path)
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(ro)], capture_output=True)
    line = _one_line(proc.stderr)
    assert proc.returncode == 2 and "hydra.sweep.dir: cannot write the sweep's folder" in line, line
    assert not (tmp_path / "mlflow.db").exists()


def test_stop_refuses_to_signal_a_pid_it_cannot_identify(tmp_path):
    import json
    import subprocess
    import sys

    bystander = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / "pids.json").write_text(json.dumps({"mlflow": bystander.pid}))  # an older or hand-written record
        proc = subprocess.run([sys.executable, "-m", "difference_rewards.tracking.server", "stop", "--dir",
                               str(tmp_path)], capture_output=True, text=True, timeout=60)
        assert proc.returncode != 0 and "without its start time" in proc.stderr, proc.stderr
        assert bystander.poll() is None  # not signalled
    finally:
        bystander.kill()
        bystander.wait()
