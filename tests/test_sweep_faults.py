"""Sweeps against bad input, concurrency and kills: real multiruns, real signals.

Each sweep here is a real ``dr-train -m`` with Hydra's joblib launcher (2 workers)
on a real sqlite MLflow store; kills are real signals to the real parent process.
"""
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from conftest import dr_train
from difference_rewards.tracking.mlflow_store import _half_made, client

pytestmark = pytest.mark.slow


def _runs(store, experiment, kind=None):
    c = MlflowClient(store)
    exp = c.get_experiment_by_name(experiment)
    runs = c.search_runs([exp.experiment_id]) if exp else []
    return [r for r in runs if (r.data.tags.get("kind") == "sweep") == (kind == "sweep")]


def _one_line(stderr: str) -> str:
    lines = [line for line in stderr.strip().splitlines() if line.strip()]
    assert "Traceback" not in stderr and len(lines) == 1, stderr
    return lines[0]


def test_an_invalid_job_fails_alone_and_every_valid_job_runs(tmp_path, store):
    proc = dr_train(["-m", "scale=smoke", "seed=0,1", "learner.epsilon=0.05,2", f"tracking.uri={store}",
                     "tracking.experiment=bad-value", f"hydra.sweep.dir={tmp_path / 'sweep'}"], tmp_path)
    assert proc.returncode == 1
    assert "Traceback" not in proc.stderr, proc.stderr
    bad = [line for line in proc.stderr.splitlines() if line.startswith("job #")]
    assert len(bad) == 2 and all("learner.epsilon=2" in b and "must be in [0, 1], got 2" in b for b in bad), bad
    assert "2 of 4 jobs failed or did not finish" in proc.stderr
    runs = _runs(store, "bad-value")  # the invalid jobs recorded nothing
    assert sorted((r.data.tags["seed"], r.data.params["learner.epsilon"], r.info.status) for r in runs) == [
        ("0", "0.05", "FINISHED"), ("1", "0.05", "FINISHED")]
    assert [r.info.status for r in _runs(store, "bad-value", "sweep")] == ["FAILED"]
    assert sum(len(MlflowClient(store).get_metric_history(r.info.run_id, "G")) for r in runs) == 12


def test_a_bad_launcher_value_or_store_stops_the_sweep_in_one_line_before_anything(tmp_path):
    sweep = ["-m", "scale=smoke", "seed=0,1", f"hydra.sweep.dir={tmp_path / 'sweep'}"]
    proc = dr_train([*sweep, "hydra.launcher.n_jobs=0"], tmp_path)
    assert proc.returncode == 2 and "hydra.launcher.n_jobs" in _one_line(proc.stderr)
    assert not (tmp_path / "mlflow.db").exists()
    good = tmp_path / "good.db"
    assert dr_train(["scale=smoke", f"tracking.uri=sqlite:///{good}"], tmp_path).returncode == 0
    truncated = tmp_path / "truncated.db"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])  # the right header, half the pages
    before = truncated.read_bytes()
    proc = dr_train([*sweep, f"tracking.uri=sqlite:///{truncated}"], tmp_path)
    assert proc.returncode == 2 and "damaged sqlite database" in _one_line(proc.stderr)
    assert truncated.read_bytes() == before  # refused, not repaired or overwritten


def _start(args, cwd, **env):
    """dr-train in a session of its own (so a Ctrl-C can go to its whole group); its
    Ctrl-C handler is Python's own even under a background test run (conftest.py)."""
    return subprocess.Popen([sys.executable, "-m", "difference_rewards", *args], cwd=cwd, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                            env={**os.environ, "CI": "true", "MLFLOW_DISABLE_TELEMETRY": "true", **env})


def test_two_sweeps_started_together_on_a_fresh_store_both_finish(tmp_path, fresh_store):
    sweeps = [_start(["-m", "scale=smoke", f"seed={a}", f"tracking.uri={fresh_store}", "tracking.experiment=twin",
                      f"hydra.sweep.dir={tmp_path / f'sweep{a}'}"], tmp_path) for a in (0, 2)]
    outs = [p.communicate(timeout=300) for p in sweeps]
    for p, (out, err) in zip(sweeps, outs):
        assert p.returncode == 0, err[-3000:]
    later = dr_train(["scale=smoke", "seed=9", f"tracking.uri={fresh_store}", "tracking.experiment=twin"], tmp_path)
    assert later.returncode == 0, later.stderr[-2000:]
    assert sorted(r.data.tags["seed"] for r in _runs(fresh_store, "twin")) == ["0", "2", "9"]
    with sqlite3.connect(fresh_store[len("sqlite:///"):]) as con:  # no half-made migration table left behind
        assert not con.execute("SELECT name FROM sqlite_master WHERE name LIKE '_alembic_tmp%'").fetchall()


def test_a_store_whose_creation_was_sigkilled_is_made_again_whole(tmp_path, fresh_store):
    """MLflow makes a fresh store's tables in seconds; a SIGKILL then (no interrupt guard
    holds it) left a half-made schema that every later open refused ("table ... already
    exists"). Each creator here is killed while its tables are being made."""
    db = Path(fresh_store[len("sqlite:///"):])
    make = f"from difference_rewards.tracking.mlflow_store import client; client({fresh_store!r})"
    for delay in (0.2, 0.6, 1.0):
        p = subprocess.Popen([sys.executable, "-c", make], env={**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"})
        while p.poll() is None and not list(tmp_path.glob("mlflow.db*-*")) and not (db.exists() and db.stat().st_size):
            time.sleep(0.01)  # until MLflow has begun writing the schema
        time.sleep(delay)
        p.kill()
        assert p.wait() == -signal.SIGKILL, "the creator finished before it was killed: nothing was tested"
        assert not db.exists()  # nothing half-made in the store's place
    proc = dr_train(["scale=smoke", f"tracking.uri={fresh_store}", "tracking.experiment=after"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert len(_runs(fresh_store, "after")) == 1 and not list(tmp_path.glob("mlflow.db.creating-*"))


def test_a_fresh_store_behind_a_symlink_or_with_a_glob_in_its_name_is_made_in_place(tmp_path):
    odd = tmp_path / "b[1]*.db"
    stale, other = tmp_path / "b[1]*.db.creating-99999", tmp_path / "b1x.db.creating-99999"
    stale.write_bytes(b"left by a killed creator")
    other.write_bytes(b"another store's, being made")
    client(f"sqlite:///{odd}").search_experiments()
    assert odd.stat().st_size > 0 and not stale.exists() and other.exists()  # its own leftovers only
    target, link = tmp_path / "target.db", tmp_path / "link.db"
    target.touch()
    link.symlink_to(target)
    client(f"sqlite:///{link}").search_experiments()
    assert link.is_symlink() and target.stat().st_size > 0  # the store is the link's target


def test_a_half_made_store_is_named_and_deleting_it_is_advised_only_where_it_holds_no_run(tmp_path, fresh_store):
    db = fresh_store[len("sqlite:///"):]
    MlflowClient(fresh_store).search_experiments()
    assert "holds a half-made MLflow schema and no runs" in _half_made(db) and "delete it" in _half_made(db)
    with sqlite3.connect(db) as con:
        con.execute("INSERT INTO runs (run_uuid, experiment_id, lifecycle_stage, status, start_time) "
                    "VALUES ('r1', 0, 'active', 'FINISHED', 0)")
    assert "holds 1 run and a half-migrated" in _half_made(db) and "delete" not in _half_made(db)


def test_two_sweeps_of_the_same_jobs_from_two_folders_on_one_store_run_each_job_once(tmp_path, store):
    """The lease is this user's on this machine, not a working folder's: a job both
    sweeps reach at once runs in one, and the other names it as running elsewhere."""
    folders = [tmp_path / "a", tmp_path / "b"]
    args = ["-m", "scale=smoke", "seed=30,31", "learner.steps=400000", f"tracking.uri={store}",
            "tracking.experiment=same"]  # jobs long enough (seconds) that both sweeps reach one at once
    for f in folders:
        f.mkdir()
    sweeps = [_start(args, f) for f in folders]
    outs = [p.communicate(timeout=300) for p in sweeps]
    for p, (out, err) in zip(sweeps, outs):
        failed = [ln for ln in err.splitlines() if ln.startswith("  #")]
        assert all("is running in another process" in ln for ln in failed), err[-3000:]
        assert p.returncode == (1 if failed else 0), err[-3000:]
    finished = [r.data.tags["seed"] for r in _runs(store, "same") if r.info.status == "FINISHED"]
    assert sorted(finished) == ["30", "31"]  # each job once


def test_a_job_is_held_by_one_process_at_a_time(tmp_path):
    from difference_rewards.runtime.lease import LeaseError, lease

    with lease(tmp_path, "abc"):
        with pytest.raises(LeaseError, match=f"pid {os.getpid()}"):
            with lease(tmp_path, "abc"):
                pass
        with pytest.raises(LeaseError, match="config digest 355dad6552497eb9"):  # the run's tag, not the key
            with lease(tmp_path, "abc", "355dad6552497eb9"):
                pass
        with lease(tmp_path, "other"):  # another job is free
            pass
    with lease(tmp_path, "abc"):  # released on exit
        pass
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from difference_rewards.runtime.lease import "
                               f"lease\nwith lease({str(tmp_path)!r}, 'k'):\n print('held', flush=True); time.sleep(60)"],
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    with pytest.raises(LeaseError):
        with lease(tmp_path, "k"):
            pass
    holder.kill()  # SIGKILL: the kernel drops the lock with the process
    holder.wait()
    with lease(tmp_path, "k"):
        pass


# ~12 s a job on the numpy engine (the fused one would finish before a test can kill it;
# at 24,000 steps a job once finished before the Ctrl-C landed; with 6 busy processes
# beside it the second worker started 5 s after the first, in 12 s jobs of 48,000 steps)
STEPS = 80000
LONG = ["scale=smoke", f"learner.steps={STEPS}", "log_every=1000", "learner.checkpoint_every=2000", "learner.engine=eager"]


def _children(pid):
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"


def _wait_running(store, experiment, n, parent, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and parent.poll() is None:
        try:
            runs = [r for r in _runs(store, experiment) if r.info.status == "RUNNING"
                    and MlflowClient(store).get_metric_history(r.info.run_id, "G")]
            if len(runs) >= n:
                return runs
        except Exception:  # the store is still being created
            pass
        time.sleep(0.5)
    if parent.poll() is None:
        os.killpg(parent.pid, signal.SIGKILL)
    raise AssertionError(f"{n} jobs never got going; the sweep said:\n{parent.communicate()[1][-3000:]}")


@pytest.mark.parametrize("how", ["SIGKILL to the parent", "Ctrl-C (SIGINT to the process group)"])
def test_a_killed_sweep_takes_its_workers_and_the_rerun_logs_every_point_once(tmp_path, store, how):
    args = ["-m", *LONG, "seed=0,1", f"tracking.uri={store}", "tracking.experiment=kill",
            f"hydra.sweep.dir={tmp_path / 'sweep'}"]
    parent = _start(args, tmp_path)
    _wait_running(store, "kill", 2, parent)
    workers = [k for k in _children(parent.pid) if "loky" in Path(f"/proc/{k}/cmdline").read_text()]
    if how.startswith("SIGKILL"):
        parent.kill()
    elif how.startswith("SIGTERM"):
        parent.terminate()
    else:
        os.killpg(parent.pid, signal.SIGINT)
    _, err = parent.communicate(timeout=120)
    deadline = time.monotonic() + 30
    while any(map(_alive, workers)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert workers and not any(map(_alive, workers)), "workers outlived their sweep"
    if not how.startswith("SIGKILL"):
        assert parent.returncode == 130
        assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("dr-train: interrupted"), err[-3000:]
    killed = {r.info.run_id: r.info.status for r in _runs(store, "kill")}
    assert sorted(killed.values()) == ["KILLED", "KILLED"], (killed, err[-3000:])  # closed at once, not left RUNNING
    rerun = dr_train(args, tmp_path)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    assert rerun.stdout.count("resuming run") == 2  # from the checkpoints, into the same runs
    c = MlflowClient(store)
    runs = _runs(store, "kill")
    assert {r.info.run_id for r in runs} == set(killed) and all(r.info.status == "FINISHED" for r in runs)
    for r in runs:
        steps = [m.step for m in c.get_metric_history(r.info.run_id, "G")]
        assert sorted(steps) == list(range(1000, STEPS + 1, 1000)), "a point is missing or logged twice"
    (sweep_run,) = _runs(store, "kill", "sweep")  # the rerun continued the killed sweep's run
    assert sweep_run.info.status == "FINISHED"


def test_every_command_refuses_bad_input_in_one_line_and_creates_nothing(tmp_path, store, capsys):
    from difference_rewards.commands import factoredness, figures, sweep
    from dr_deploy import cli as deploy

    assert dr_train(["scale=smoke", f"tracking.uri={store}", "tracking.experiment=bar"], tmp_path).returncode == 0
    run_id = _runs(store, "bar")[0].info.run_id
    from dr_deploy.signing import PRIVATE, keygen

    missing = f"sqlite:///{tmp_path / 'typo' / 'mlflow.db'}"
    keygen(tmp_path / "keys")
    key = tmp_path / "keys" / PRIVATE
    truncated = tmp_path / "truncated.db"
    truncated.write_bytes(Path(store[len("sqlite:///"):]).read_bytes()[:20_000])
    cases = [
        (sweep.main, ["figure9"], 2, "no sweep 'figure9'"),
        (figures.main, ["coupled", "--scale", "smoke", "--tracking-uri", f"sqlite:///{truncated}"], 2,
         "truncated.db' is a damaged sqlite database"),
        (figures.main, ["figure2", "--scale", "smoke", "--tracking-uri", missing], 2, "does not exist"),
        (figures.main, ["figure2", "--scale", "smoke", "--tracking-uri", f"sqlite:///{tmp_path / 'none.db'}"], 2,
         "no sqlite database"),
        (figures.main, ["figure2", "--scale", "smoke", "--tracking-uri", store], 2, "no MLflow experiment 'figure2-smoke'"),
        (factoredness.main, ["--run", "0" * 32, "--tracking-uri", store], 2, "no such run"),
        (factoredness.main, ["--run", run_id, "--tracking-uri", store, "--samples", "0"], 2, "--samples"),
        (factoredness.main, ["--experiment", "bar", "--tracking-uri", store, "--json", str(tmp_path / "no" / "x.json")],
         2, "does not exist"),
        (factoredness.main, ["--experiment", "bar", "--tracking-uri", store, "--filter", "tags.seed = '99'"], 2,
         "no FINISHED job run"),
        (factoredness.main, ["--experiment", "bar", "--tracking-uri", store, "--filter", "this is not a filter"], 2, ""),
        (factoredness.main, ["domain.n_agnets=3"], 2, ""),
        (deploy.main, ["--tracking-uri", missing, "history"], 2, "does not exist"),
        (deploy.main, ["--tracking-uri", store, "promote", "--experiment", "bar", "--filter", "not a filter"], 2, ""),
        (deploy.main, ["--tracking-uri", store, "export", "--run", "0" * 32, "--out", str(tmp_path / "b"), "--key",
                       str(key)], 2, "no such run"),
        (deploy.main, ["--tracking-uri", store, "export", "--run", run_id, "--out", str(tmp_path / "no" / "b"),
                       "--key", str(key)], 2, "has no policy artifacts"),  # and no/ is not left behind
        (deploy.main, ["--tracking-uri", store, "export", "--run", run_id, "--out", str(tmp_path / "b"), "--key",
                       str(key), "--samples", "0"], 2, "--samples"),
    ]
    for main, argv, code, needle in cases:
        assert main(argv) == code, argv
        line = _one_line(capsys.readouterr().err)
        assert line.startswith("error: ") and needle in line, (argv, line)
    assert not (tmp_path / "typo").exists() and not (tmp_path / "none.db").exists() and not (tmp_path / "b").exists()
    assert not (tmp_path / "no").exists()


@pytest.mark.parametrize("overrides, needle", [
    (["domain.n_agents=1000000000000"], "domain.n_agents: 1000000000000 is over the bound"),
    (["domain.n_agents=100000000"], "memory: this setting needs at least"),
    (["domain.n_nights=1000000000"], "domain.n_nights: learner value_table supports at most 256 actions"),
    (["trials=100000000"], "memory: this setting needs at least"),
    (["domain=rover", "domain.n_rovers=1000000000"], "memory: this setting needs at least"),
    (["domain=rover", "learner.population_size=100000000"], "memory: this setting needs at least"),
    (["domain.capacity=inf"], "domain.capacity: must be a finite number, got inf"),
    (["learner.tie_break=inf"], "learner.tie_break: must be a finite number"),
    (["learner.temperature=nan"], "learner.temperature: must be > 0, got nan"),
    (["approximator.alpha=nan"], "approximator.alpha: must be in (0, 1], got nan"),
    (["domain.capacity=1e400"], "domain.capacity: must be a finite number, got inf"),
    (["domain=rover", "learner.mutation_std=inf"], "learner.mutation_std: must be a finite number"),
    (["domain=rover", "learner.init_std=-inf"], "learner.init_std: must be > 0, got -inf"),
    (["domain=rover", "domain.world_size=inf"], "domain.world_size: must be a finite number"),
    (["domain=rover", "domain.move_limit=inf"], "domain.move_limit: must be a finite number"),
    (["domain=rover", "domain.poi_value_high=inf"], "domain.poi_value_high: must be a finite number"),
    (["+domain.n_agnets=5"], "domain.n_agnets: no such setting; did you mean domain.n_agents?"),
    (["+learner.stepz=5"], "learner.stepz: no such setting; did you mean learner.steps?"),
    (["tracking.experiment="], "tracking.experiment: must name an MLflow experiment"),
    (["tracking.experiment=" + "x" * 70_000], "tracking.experiment: is 70,000 characters"),
    (["learner.steps=1000000000000000000000"], "learner.steps: 1000000000000000000000 is over the bound"),
])
def test_values_that_would_crash_or_run_forever_are_refused_before_compute(overrides, needle):
    from conftest import compose
    from difference_rewards.config import ConfigError, to_config, validate

    with pytest.raises(ConfigError) as e:
        validate(to_config(compose(overrides)))
    assert needle in str(e.value)


def test_paper_scale_settings_pass_the_memory_estimate():
    from conftest import compose
    from difference_rewards.config import to_config, validate

    for overrides in (["scale=paper"], ["domain=rover", "scale=paper"], ["experiment=rover100_paper", "trials=150"]):
        validate(to_config(compose(overrides)))


@pytest.mark.parametrize("uri, needle", [
    ("nonsense", "not a tracking URI MLflow can use"),
    ("file:/tmp/store", "file store is in maintenance mode"),
    ("sqlite://tmp/m.db", "three slashes before a relative path"),
    ("mysql://u@127.0.0.1/db", "needs the Python module 'MySQLdb'"),
    ("sqlite:////no/such/folder/m.db", "does not exist"),
])
def test_unusable_store_uris_are_named(uri, needle, tmp_path):
    from difference_rewards.tracking.preflight import TrackingStoreError, check_store

    with pytest.raises(TrackingStoreError, match=needle):
        check_store(uri)
    (tmp_path / "dir.db").mkdir()
    (tmp_path / "text.db").write_text("not a database")
    for bad, why in (("dir.db", "is a folder"), ("text.db", "is not a sqlite database")):
        with pytest.raises(TrackingStoreError, match=why):
            check_store(f"sqlite:///{tmp_path / bad}")


def test_a_store_deleted_mid_sweep_fails_each_job_in_one_line(tmp_path, store):
    # long enough that neither job can finish before the store goes: under CI's load one
    # worker started so late that the other had finished (20,000 steps), and failed alone
    # checkpoint_seconds=2: each job checks, at each timed checkpoint, that its store is the file it opened
    parent = _start(["-m", "scale=smoke", "seed=0,1", "learner.steps=400000", "learner.engine=eager", "log_every=1000",
                     "tracking.flush_every=3", "checkpoint_seconds=2",
                     f"tracking.uri={store}", "tracking.experiment=gone", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
                    tmp_path)
    _wait_running(store, "gone", 2, parent)
    Path(store[len("sqlite:///"):]).unlink()
    _, err = parent.communicate(timeout=120)
    assert parent.returncode == 1 and "Traceback" not in err, err[-3000:]
    assert len([line for line in err.splitlines() if line.startswith("job #")]) == 2
    assert "2 of 2 jobs failed or did not finish" in err


def test_a_checkpoint_is_not_continued_into_another_experiment(tmp_path, store):
    job = ["scale=smoke", "learner.steps=4000", "log_every=500", "learner.checkpoint_every=1000", f"tracking.uri={store}"]
    killed = dr_train([*job, "tracking.experiment=first"], tmp_path, DR_INJECT_FAULT="kill@2500")
    assert killed.returncode == -9
    moved = dr_train([*job, "tracking.experiment=second"], tmp_path)
    assert moved.returncode == 0, moved.stderr[-2000:]
    assert "in another experiment" in moved.stdout and "resuming run" not in moved.stdout
    (first,), (second,) = _runs(store, "first"), _runs(store, "second")
    assert first.info.status != "FINISHED" and second.info.status == "FINISHED"
    steps = sorted(m.step for m in MlflowClient(store).get_metric_history(second.info.run_id, "G"))
    assert steps == list(range(500, 4001, 500))  # the whole curve, in the experiment asked for


def test_misspelt_overrides_end_in_one_line_with_a_suggestion(tmp_path):
    for args, needle in ((["learner.epsilonn=3"], "learner.epsilonn: no such setting in learner; did you mean learner.epsilon?"),
                         (["-m", "seed=0,1", "domain=nope"], "no config 'domain/nope'; available: bar, rover"),
                         (["seed=abc"], "seed takes a whole number (e.g. 10), got 'abc'"),
                         (["domain=rover", "reward=dpp", "reward.escalation=2"],  # OmegaConf alone reads true
                          "reward.escalation: takes true or false, got '2'"),
                         (["+domain.n_agnets=5"], "did you mean domain.n_agents?")):
        proc = dr_train(args, tmp_path)
        assert proc.returncode == 2 and needle in _one_line(proc.stderr), proc.stderr
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "outputs").exists()  # nothing created


@pytest.fixture
def full_disk(tmp_path):
    """A 2 MiB tmpfs to fill (root only: mount(8))."""
    where = tmp_path / "full"
    where.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(where)],
                                           capture_output=True).returncode != 0:
        pytest.skip("mounting a small tmpfs needs root")
    yield where
    subprocess.run(["umount", "-l", str(where)], capture_output=True)


def test_a_full_disk_fails_each_job_in_one_line_and_closes_every_run(tmp_path, full_disk):
    store = f"sqlite:///{full_disk / 'mlflow.db'}"
    proc = dr_train(["-m", "scale=smoke", "seed=0,1", "learner.steps=30000", "log_every=10", "tracking.flush_every=30",
                     f"tracking.uri={store}", "tracking.experiment=full", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
                    tmp_path)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    jobs = [line for line in proc.stderr.splitlines() if line.startswith("job #")]
    assert len(jobs) == 2 and all("database or disk is full" in line for line in jobs), jobs
    runs = _runs(store, "full") + _runs(store, "full", "sweep")
    assert len(runs) == 3 and all(r.info.status == "FAILED" for r in runs)  # none left RUNNING


def test_an_unexpected_error_is_reported_once_without_running_the_command_again(capsys, monkeypatch, tmp_path):
    """An error outside the jobs ends in one line, exit 1: the failing call is not
    repeated (Hydra's own report once ran a whole sweep a second time)."""
    from difference_rewards.commands import train
    from difference_rewards.config import register_configs

    register_configs()  # as main() does before run_hydra
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    monkeypatch.chdir(tmp_path)  # Hydra's run folder
    monkeypatch.setattr(sys, "argv", ["dr-train", "scale=smoke"])
    calls = []

    def task(cfg):
        calls.append(1)
        raise RuntimeError("boom")

    assert train.run_hydra(task) == 1 and calls == [1]
    err = capsys.readouterr().err  # Hydra logs the failed job's overrides first; then our one line
    assert err.strip().splitlines()[-1] == "error: RuntimeError: boom (HYDRA_FULL_ERROR=1 shows the traceback)", err
    assert "Traceback" not in err and err.count("boom") == 1, err
    assert "HYDRA_FULL_ERROR" not in os.environ  # set for Hydra's call only


def test_a_ctrl_c_hidden_behind_a_failing_cleanup_is_still_an_interrupt(capsys, monkeypatch, tmp_path):
    """Ctrl-C inside OmegaConf can surface as the AttributeError of its ``finally``
    (a 5000-job sweep ended exit 1, 'NoneType ... _invalidate_flags_cache'): it is an
    interrupt (exit 130 in dr-train), not an error line."""
    from difference_rewards.commands import train
    from difference_rewards.config import register_configs

    register_configs()
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["dr-train", "scale=smoke"])

    def task(cfg):
        try:
            raise KeyboardInterrupt
        finally:
            raise AttributeError("'NoneType' object has no attribute '_invalidate_flags_cache'")

    with pytest.raises(KeyboardInterrupt):
        train.run_hydra(task)
    assert "error:" not in capsys.readouterr().err


def test_hydra_full_error_still_shows_the_traceback(monkeypatch, tmp_path):
    from difference_rewards.commands import train
    from difference_rewards.config import register_configs

    register_configs()
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["dr-train", "scale=smoke"])

    def task(cfg):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        train.run_hydra(task)
    assert os.environ["HYDRA_FULL_ERROR"] == "1"