"""Scaling out: a real PostgreSQL + mlflow server, and Hydra's submitit launchers."""
import json
import os
import secrets
import signal
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from conftest import compose, dr_train
from slurm_harness import free_port


def _ensure_postgres() -> None:
    """PostgreSQL's server binaries, installed from Debian if missing (CI machines)."""
    from difference_rewards.tracking.server import ServerError, _pg_bin

    try:
        _pg_bin("initdb")
        return
    except ServerError:
        pass
    if os.geteuid() != 0 or not shutil.which("apt-get"):
        pytest.fail("PostgreSQL is not installed and cannot be installed here (needs root and apt-get)")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    for cmd in (["apt-get", "update", "-qq"], ["apt-get", "install", "-y", "-qq", "postgresql"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
        assert proc.returncode == 0, proc.stderr[-2000:]


def _server_cli(args, env):
    return subprocess.run([sys.executable, "-m", "difference_rewards.tracking.server", *args], capture_output=True,
                          text=True, env=env, timeout=300)


@pytest.fixture
def tracking_server():
    _ensure_postgres()
    import tempfile

    # not under pytest's tmp_path: that is private to root, and PostgreSQL runs as `postgres`
    base = Path(tempfile.mkdtemp(prefix="dr-tracking-"))
    base.chmod(0o755)
    folder = base / "server"
    port, pg_port = free_port(), free_port()
    env = {**os.environ, "DR_TRACKING_DB_PASSWORD": secrets.token_urlsafe(12), "DR_TRACKING_DB_USER": "dr_test"}
    proc = _server_cli(["start", "--dir", str(folder), "--port", str(port), "--pg-port", str(pg_port)], env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    import json

    pids = json.loads((folder / "pids.json").read_text())
    yield {"uri": f"http://127.0.0.1:{port}", "folder": folder, "pids": pids, "env": env, "pg_port": pg_port}
    if (folder / "pids.json").exists():
        _server_cli(["stop", "--dir", str(folder)], env)
    shutil.rmtree(base, ignore_errors=True)


def _alive(pid):
    try:
        os.kill(pid, 0)
        return True
    except ProcessLookupError:
        return False


@pytest.mark.slow
@pytest.mark.integration
def test_sweep_on_postgres_backed_mlflow_server(tracking_server, tmp_path):
    uri = tracking_server["uri"]
    sock = tracking_server["folder"] / "pgsocket"
    assert sock.stat().st_mode & 0o777 == 0o700
    assert all(s.stat().st_mode & 0o777 == 0o700 for s in sock.glob(".s.PGSQL.*") if not s.name.endswith(".lock"))
    if os.geteuid() == 0:  # another local user cannot reach the admin socket
        from difference_rewards.tracking.server import _pg_bin

        other = subprocess.run(["runuser", "-u", "nobody", "--", _pg_bin("psql"), "-h", str(sock), "-p",
                                str(tracking_server["pg_port"]), "-U", "postgres", "-tAc", "SELECT 1"],
                               capture_output=True, text=True, timeout=30)
        assert other.returncode != 0 and "Permission denied" in other.stderr, other.stdout + other.stderr
    proc = dr_train(["-m", "tracking=server", f"tracking.uri={uri}", "tracking.experiment=shared",
                     "scale=smoke", "reward=global,difference,approx_difference", "seed=0",
                     f"hydra.sweep.dir={tmp_path / 'sweep'}"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Joblib.Parallel(n_jobs=2" in proc.stdout + proc.stderr
    c = MlflowClient(uri)
    runs = c.search_runs([c.get_experiment_by_name("shared").experiment_id])
    jobs = [r for r in runs if r.data.tags.get("kind") != "sweep"]
    assert len(jobs) == 3 and all(r.info.status == "FINISHED" for r in runs)
    assert {(r.data.tags["reward"], r.data.tags["seed"]) for r in jobs} == {
        (w, "0") for w in ("global", "difference", "approx_difference")}
    _check_points_against_postgres(c, jobs, tracking_server, tmp_path)
    # (a rerun against the server skips every finished job: the SLURM test below)
    _server_killed_and_restarted_mid_sweep(tracking_server, tmp_path)
    stop = _server_cli(["stop", "--dir", str(tracking_server["folder"])], tracking_server["env"])
    assert stop.returncode == 0, stop.stderr
    time.sleep(0.5)
    assert not _alive(tracking_server["pids"]["mlflow"]) and not _alive(tracking_server["pids"]["postgres"])


def _sweep_until_reported(args, cwd, sweep, n):
    """A dr-train sweep in its own process group (its stderr in ``<sweep>.err``), once
    ``n`` of its jobs have reported."""
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "CI": "true"}
    err = open(f"{sweep}.err", "w")
    proc = subprocess.Popen([sys.executable, "-m", "difference_rewards", *args, f"hydra.sweep.dir={sweep}"], cwd=cwd,
                            env=env, text=True, stdout=subprocess.PIPE, stderr=err, start_new_session=True)
    _wait(f"{n} jobs of {sweep.name} to report", lambda: len(list((sweep / "jobs").glob("*.json"))) >= n)
    return proc


def _kill_server(tracking_server):
    pid = json.loads((tracking_server["folder"] / "pids.json").read_text())["mlflow"]
    os.killpg(os.getpgid(pid), signal.SIGKILL)


def _server_killed_and_restarted_mid_sweep(tracking_server, tmp_path):
    """The server SIGKILLed mid-sweep (the sweep retried for minutes and ignored
    SIGTERM): the jobs it fails are named, the sweep's end waits for the server's
    restart to close its run, and exits 1; the same command then runs just those jobs.
    Killed again, a SIGTERM ends the sweep at once, saying its run is left open; a
    store reached by its PostgreSQL URI keeps and prints no password."""
    uri, folder, env = tracking_server["uri"], tracking_server["folder"], tracking_server["env"]
    args = ["-m", "tracking=server", f"tracking.uri={uri}", "tracking.experiment=killed", "scale=smoke",
            "domain=rover", "seed=range(0,6)"]
    killed = tmp_path / "killed"
    proc = _sweep_until_reported(args, tmp_path, killed, 2)
    _kill_server(tracking_server)
    _wait("the sweep to wait for its server", lambda: "does not answer; waiting" in Path(f"{killed}.err").read_text(),
          timeout=120)  # (a hang guard: each store call gives up after 3 retries)
    assert _server_cli(["stop", "--dir", str(folder)], env).returncode == 0
    restart = _server_cli(["start", "--dir", str(folder), "--port", uri.rsplit(":", 1)[1],
                           "--pg-port", str(tracking_server["pg_port"])], env)
    assert restart.returncode == 0, restart.stdout + restart.stderr
    out, _ = proc.communicate(timeout=60)
    err = Path(f"{killed}.err").read_text()
    failed = [ln for ln in err.splitlines() if ln.startswith("  #")]
    assert proc.returncode == 1 and "Traceback" not in err and failed, err[-3000:]
    assert "could not close" not in err, err[-3000:]
    c = MlflowClient(uri)
    runs = c.search_runs([c.get_experiment_by_name("killed").experiment_id])
    assert [r.info.status for r in runs if r.data.tags.get("kind") == "sweep"] == ["FAILED"]
    again = dr_train(args + [f"hydra.sweep.dir={killed}"], tmp_path)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("SKIPPED") >= 6 - len(failed), again.stdout[-3000:]  # only the failed ones ran again
    runs = [r for r in c.search_runs([c.get_experiment_by_name("killed").experiment_id])
            if r.data.tags.get("kind") != "sweep" and r.info.status == "FINISHED"]
    assert sorted(int(r.data.tags["seed"]) for r in runs) == list(range(6))

    termed = tmp_path / "termed"
    proc = _sweep_until_reported([*args[:-1], "seed=range(6,12)"], tmp_path, termed, 2)
    _kill_server(tracking_server)
    time.sleep(0.5)
    os.kill(proc.pid, signal.SIGTERM)  # the parent alone, as `timeout` or a service manager sends it
    proc.communicate(timeout=30)  # (a hang guard: an interrupt does not wait for a store call's retries)
    err = Path(f"{termed}.err").read_text()
    assert proc.returncode == 130 and "Traceback" not in err, err[-3000:]
    assert "the store could not be reached to close its runs" in err, err[-3000:]

    password = env["DR_TRACKING_DB_PASSWORD"]
    pg = f"postgresql+psycopg2://{env['DR_TRACKING_DB_USER']}:{password}@127.0.0.1:{tracking_server['pg_port']}/mlflow"
    direct = dr_train(["-m", f"tracking.uri={pg}", "tracking.experiment=direct", "scale=smoke", "seed=0,1",
                       f"hydra.sweep.dir={tmp_path / 'direct'}"], tmp_path)
    assert direct.returncode == 0, direct.stderr[-3000:]
    assert password not in direct.stdout + direct.stderr and ":***@" in direct.stdout
    c = MlflowClient(pg)
    for r in c.search_runs([c.get_experiment_by_name("direct").experiment_id]):
        assert password not in json.dumps([r.data.params, r.data.tags]), r.info.run_name


def _check_points_against_postgres(c, jobs, tracking_server, tmp_path) -> None:
    """Every metric point each job wrote (its curve.csv, served through the server) is in
    MLflow once, with its value, and PostgreSQL holds exactly these points."""
    import csv
    import io

    points = 0
    for r in jobs:
        assert r.data.params["reward.name"] == r.data.tags["reward"] and r.data.params["seed"] == r.data.tags["seed"]
        assert len(r.data.params) == len(jobs[0].data.params) > 20
        rows = list(csv.DictReader(io.StringIO(Path(c.download_artifacts(r.info.run_id, "curve.csv",
                                                                          str(tmp_path))).read_text())))
        for name in {row["metric"] for row in rows}:
            history = c.get_metric_history(r.info.run_id, name)
            expected = sorted((int(x["step"]), float(x["value"])) for x in rows if x["metric"] == name)
            got = sorted((m.step, m.value) for m in history)
            assert [s for s, _ in got] == [s for s, _ in expected], (r.info.run_name, name)
            assert [v for _, v in got] == pytest.approx([v for _, v in expected], rel=1e-12)
            points += len(history)
    from difference_rewards.tracking.server import _as_postgres, _pg_bin

    q = _as_postgres([_pg_bin("psql"), "-h", str(tracking_server["folder"] / "pgsocket"), "-p",
                      str(tracking_server["pg_port"]), "-U", "postgres", "-d", "mlflow", "-tAc",
                      "SELECT count(*) FROM metrics"])
    assert q.returncode == 0, q.stderr
    assert int(q.stdout.strip()) == points


@pytest.fixture
def slurm_cluster():
    """Real SLURM daemons on loopback (tests/slurm_harness.py), stopped by pid."""
    import tempfile

    from slurm_harness import SlurmCluster, alive, ensure_slurm

    ensure_slurm()
    base = Path(tempfile.mkdtemp(prefix="dr-slurm-"))
    base.chmod(0o755)  # munged refuses a socket below a folder others cannot enter
    cluster = SlurmCluster(base / "cluster").start()
    yield cluster
    cluster.stop()
    assert not any(alive(pid) for pid in cluster.pids.values()), cluster.pids
    shutil.rmtree(base, ignore_errors=True)


def _slurm_state(cluster, job_id: str) -> str:
    return cluster.run(["squeue", "--noheader", "--states=all", "--format=%T", f"--jobs={job_id}"],
                       check=False).stdout.strip()


def _wait(what, predicate, timeout=180):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.3)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.mark.slow
@pytest.mark.integration
def test_slurm_sweep_on_the_tracking_server_survives_scancel_and_requeue(slurm_cluster, tracking_server, tmp_path):
    """A lab's setting: dr-train -m on SLURM (sbatch through submitit), every job logging to
    the PostgreSQL-backed server, checkpoints in a shared state_dir. One job is cancelled
    with scancel and one requeued with scontrol requeue, each after its first checkpoints:
    the requeued one continues in the same sweep, the cancelled one when the command is run
    again, each into its own run with no point logged twice; a third run skips both."""
    uri = tracking_server["uri"]
    sweep = ["-m", "hydra/launcher=slurm", "hydra.launcher.partition=cpu", "hydra.launcher.mem_gb=1",
             "tracking=server", f"tracking.uri={uri}",
             "tracking.experiment=cluster", "scale=smoke", "learner.steps=12000", "log_every=1000",
             "learner.checkpoint_every=2000", "learner.engine=eager", "reward=global,difference", "seed=0",
             f"state_dir={tmp_path / 'shared' / 'state'}", f"hydra.sweep.dir={tmp_path / 'shared' / 'sweep'}"]
    env = {**os.environ, **slurm_cluster.env, "CI": "true", "MLFLOW_DISABLE_TELEMETRY": "true"}
    first = subprocess.Popen([sys.executable, "-m", "difference_rewards", *sweep], cwd=tmp_path, text=True, env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    c = MlflowClient(uri)

    def runs():
        exp = c.get_experiment_by_name("cluster")
        found = c.search_runs([exp.experiment_id]) if exp else []
        return {r.data.tags["reward"]: r for r in found if r.data.tags.get("kind") != "sweep"}

    def checkpointed():  # both jobs running, each past its first checkpoint
        found = runs()
        return found if len(found) == 2 and all(len(c.get_metric_history(r.info.run_id, "G")) >= 2
                                                for r in found.values()) else None

    before = _wait("two running jobs with checkpoints", checkpointed)
    array = slurm_cluster.run(["squeue", "--noheader", "--format=%i"]).stdout.split()[0].split("_")[0]
    ids = {"global": f"{array}_0", "difference": f"{array}_1"}  # the sweep's job order
    slurm_cluster.run(["scancel", ids["global"]])
    slurm_cluster.run(["scontrol", "requeue", ids["difference"]])
    _wait("the requeued job to be pending", lambda: _slurm_state(slurm_cluster, ids["difference"]) == "PENDING", 60)
    # SLURM holds a requeued job for about two minutes (its BeginTime); an admin may lift that
    slurm_cluster.run(["scontrol", "update", f"JobId={ids['difference']}", "StartTime=now"])
    out, err = first.communicate(timeout=300)
    assert first.returncode == 1, err[-3000:]
    assert f"CANCELLED: slurm ended job {ids['global']} (CANCELLED) before it returned" in err, err[-3000:]
    assert "sacct" not in out + err and "may be inaccurate" not in out + err  # squeue polling, quiet
    after = runs()
    assert after["global"].info.status == "KILLED" and after["difference"].info.status == "FINISHED"
    assert {k: r.info.run_id for k, r in after.items()} == {k: r.info.run_id for k, r in before.items()}
    assert "resuming run" in Path(tmp_path / "shared" / "sweep" / ".submitit" / ids["difference"]
                                  / f"{ids['difference']}_0_log.out").read_text()
    assert _slurm_state(slurm_cluster, ids["global"]) == "CANCELLED"

    again = subprocess.run([sys.executable, "-m", "difference_rewards", *sweep], cwd=tmp_path, text=True, env=env,
                           capture_output=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    healed = runs()
    assert all(r.info.status == "FINISHED" for r in healed.values()) and set(healed) == {"global", "difference"}
    assert {k: r.info.run_id for k, r in healed.items()} == {k: r.info.run_id for k, r in before.items()}
    for r in healed.values():
        steps = [m.step for m in c.get_metric_history(r.info.run_id, "G")]
        assert sorted(steps) == list(range(1000, 12001, 1000)), "a point is missing or logged twice"
    _check_points_against_postgres(c, list(healed.values()), tracking_server, tmp_path)
    third = subprocess.run([sys.executable, "-m", "difference_rewards", *sweep], cwd=tmp_path, text=True, env=env,
                           capture_output=True, timeout=300)
    assert third.returncode == 0, third.stderr[-3000:]
    logs = [p.read_text() for p in (tmp_path / "shared" / "sweep" / ".submitit").glob("*/*_log.out")]
    assert sum("skipping: this job already finished" in text for text in logs) == 3  # one in the 2nd, two in the 3rd
    assert len(runs()) == 2


def test_stop_with_a_stale_pid_record_leaves_the_process_that_reused_the_pid(tmp_path):
    import json

    from difference_rewards.tracking.server import stop

    bystander = subprocess.Popen(["sleep", "60"])
    try:  # the record names the bystander's pid, with the start time of the process it once was
        (tmp_path / "pids.json").write_text(json.dumps({"mlflow": bystander.pid, "start": {"mlflow": "1"}}))
        stop(tmp_path, timeout=2)
        assert bystander.poll() is None and not (tmp_path / "pids.json").exists()
    finally:
        bystander.kill()


def test_server_start_needs_the_password_from_the_environment(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "DR_TRACKING_DB_PASSWORD"}
    proc = _server_cli(["start", "--dir", str(tmp_path / "s")], env)
    assert proc.returncode == 2 and "DR_TRACKING_DB_PASSWORD" in proc.stderr


def test_tracking_server_option_refuses_a_non_http_uri_and_an_absent_server(tmp_path):
    proc = dr_train(["tracking=server", "tracking.uri=sqlite:///x.db"], tmp_path)
    assert proc.returncode == 2 and "tracking=server needs an http(s) server URI" in proc.stderr
    proc = dr_train(["tracking=server", f"tracking.uri=http://127.0.0.1:{free_port()}"], tmp_path)
    assert proc.returncode == 2 and "no answer from" in proc.stderr
    assert not (tmp_path / "mlflow.db").exists()


def test_slurm_launcher_options_compose():
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from difference_rewards.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    conf = Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = hydra_compose("config", ["hydra/launcher=slurm", "hydra.launcher.partition=gpu",
                                       "hydra.launcher.gpus_per_node=1", "hydra.launcher.timeout_min=600"],
                            return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert launcher._target_ == "hydra_plugins.dr_launchers.launchers.SlurmLauncher"
    assert (launcher.partition, launcher.gpus_per_node, launcher.timeout_min, launcher.cpus_per_task) == ("gpu", 1, 600, 1)
    assert compose([]).tracking.name == "sqlite"  # the default stays the embedded store


def test_a_gpu_job_asks_sbatch_for_its_gpu_and_composes_on_a_login_node_without_one(tmp_path):
    """device=cuda with gpus_per_node=1: the batch script submitit writes asks for the GPU,
    the partition, the time and one CPU; the job's config composes where there is no GPU
    (the sweep's parent runs on a login node; the device is checked on the GPU node)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from difference_rewards.cluster.launch import _executor
    from difference_rewards.config import register_configs

    register_configs()
    GlobalHydra.instance().clear()
    conf = Path(__file__).resolve().parents[1] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = hydra_compose("config", ["hydra/launcher=slurm", "hydra.launcher.partition=gpu", "device=cuda",
                                       "domain=rover", "hydra.launcher.gpus_per_node=1", "hydra.launcher.timeout_min=90",
                                       f"hydra.launcher.submitit_folder={tmp_path}/%j",
                                       "+hydra.launcher.additional_parameters.account=mylab"], return_hydra_config=True)
    assert cfg.device == "cuda"
    params = OmegaConf.to_container(cfg.hydra.launcher, resolve=True)
    params = {k: v for k, v in params.items() if k != "_target_"}
    script = _executor("slurm", params)._executor._make_submission_file_text("python -m job", "uid")
    directives = {line.split()[1] for line in script.splitlines() if line.startswith("#SBATCH")}
    assert {"--gpus-per-node=1", "--partition=gpu", "--time=90", "--cpus-per-task=1", "--account=mylab",
            "--signal=USR2@120"} <= directives, directives  # the requeue signal, 2 min before the limit


@pytest.mark.slow
def test_submitit_local_executor_runs_a_sweep_in_separate_processes(tmp_path, store):
    args = ["-m", "hydra/launcher=slurm_local", f"tracking.uri={store}", "tracking.experiment=local",
            "scale=smoke", "reward=global,difference", f"hydra.sweep.dir={tmp_path / 'sweep'}"]
    proc = dr_train(args, tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "local: submitted 2 job(s)" in proc.stdout + proc.stderr  # through difference_rewards.cluster
    c = MlflowClient(store)
    exp = c.get_experiment_by_name("local").experiment_id
    jobs = [r for r in c.search_runs([exp]) if r.data.tags.get("kind") != "sweep"]
    assert len(jobs) == 2 and all(r.info.status == "FINISHED" for r in jobs)
    assert len({r.data.tags["pid"] for r in jobs}) == 2  # separate processes, as on a cluster
    assert all(len(c.get_metric_history(r.info.run_id, "G")) == 6 for r in jobs)
    # a rerun through submitit skipping finished jobs: the SLURM test's third run
