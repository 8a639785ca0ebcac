"""A job killed mid-run continues from its last checkpoint to the same result."""
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from mlflow.tracking import MlflowClient

from conftest import dr_train
from difference_rewards import Config, Experiment
from difference_rewards.approximators.configs import MLPApproximatorConfig
from difference_rewards.experiment.checkpoints import CheckpointError
from difference_rewards.domains.configs import BarConfig, RoverConfig
from difference_rewards.learners.configs import CCEAConfig, ValueTableConfig
from difference_rewards.rewards.configs import DppRewardConfig


def bar_cfg():
    return Config(
        domain=BarConfig(n_agents=120, n_nights=6, capacity=4.0),
        learner=ValueTableConfig(steps=400, checkpoint_every=100),
        trials=2, log_every=50, progress="off",
    )


def rover_cfg():
    return Config(
        domain=RoverConfig(n_rovers=4, n_pois=5, world_size=10.0, steps=5),
        learner=CCEAConfig(generations=8, population_size=3, checkpoint_every=2),
        approximator=MLPApproximatorConfig(), trials=2, log_every=1, progress="off",
    )


def coupled_dpp_cfg():  # the eager engine and an episode-level reward
    cfg = rover_cfg()
    cfg.domain.coupling, cfg.domain.radius, cfg.reward = 2, 4.0, DppRewardConfig()
    return cfg


@pytest.mark.parametrize("make", [bar_cfg, rover_cfg, coupled_dpp_cfg], ids=["bar", "rover", "coupled-dpp"])
def test_interrupted_then_resumed_equals_uninterrupted(make, tmp_path, monkeypatch):
    whole = Experiment(make()).run()
    path = tmp_path / "state.npz"
    last = whole.steps[-1]
    monkeypatch.setenv("DR_INJECT_FAULT", f"raise@{whole.steps[len(whole.steps) // 2 + 1]}")
    with pytest.raises(RuntimeError, match="fault injected"):
        Experiment(make(), state_path=path).run()
    assert path.exists()
    monkeypatch.delenv("DR_INJECT_FAULT")
    resumed = Experiment(make(), state_path=path).run()
    assert 0 < resumed.resumed_from < last
    assert resumed.steps[-1] == last and resumed.steps[0] > resumed.resumed_from
    n = len(resumed.steps)
    for k in whole.curve:
        np.testing.assert_array_equal(resumed.as_arrays()[k], whole.as_arrays()[k][-n:])
    for k in whole.state:
        np.testing.assert_array_equal(resumed.state[k], whole.state[k])


@pytest.mark.parametrize("content,needle", [(b"not a zip", "corrupt or truncated"), (None, "truncated")])
def test_corrupt_or_truncated_checkpoints_are_refused(tmp_path, monkeypatch, content, needle):
    path = tmp_path / "state.npz"
    monkeypatch.setenv("DR_INJECT_FAULT", "raise@300")
    with pytest.raises(RuntimeError):
        Experiment(bar_cfg(), state_path=path).run()
    monkeypatch.delenv("DR_INJECT_FAULT")
    data = path.read_bytes()
    path.write_bytes(content if content is not None else data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=needle):
        Experiment(bar_cfg(), state_path=path).run()


def test_foreign_checkpoints_are_refused(tmp_path, monkeypatch):
    path = tmp_path / "state.npz"
    np.savez(path, weights=np.zeros(3))  # someone else's npz
    with pytest.raises(CheckpointError, match="not a difference-rewards checkpoint"):
        Experiment(bar_cfg(), state_path=path).run()
    monkeypatch.setenv("DR_INJECT_FAULT", "raise@300")
    with pytest.raises(RuntimeError):
        Experiment(bar_cfg(), state_path=path.with_name("b.npz")).run()
    monkeypatch.delenv("DR_INJECT_FAULT")
    other = bar_cfg()
    other.seed = 9  # another job's checkpoint
    with pytest.raises(CheckpointError, match="made for config"):
        Experiment(other, state_path=path.with_name("b.npz")).run()


@pytest.mark.slow
@pytest.mark.parametrize("domain_args", [["scale=smoke", "learner.checkpoint_every=100"],
                                         ["domain=rover", "scale=smoke", "learner.generations=6", "learner.checkpoint_every=2"]],
                         ids=["bar", "rover"])
def test_sigkilled_job_resumes_into_the_same_mlflow_run(tmp_path, domain_args):
    killed_store = f"sqlite:///{tmp_path / 'k.db'}"
    clean_store = f"sqlite:///{tmp_path / 'c.db'}"
    kill_at = "200" if "domain=rover" not in domain_args else "4"
    first = dr_train([*domain_args, f"tracking.uri={killed_store}"], tmp_path, DR_INJECT_FAULT=f"kill@{kill_at}")
    assert first.returncode == -9
    second = dr_train([*domain_args, f"tracking.uri={killed_store}"], tmp_path)
    assert second.returncode == 0, second.stderr[-2000:]
    assert "resuming run" in second.stdout
    assert dr_train([*domain_args, f"tracking.uri={clean_store}"], tmp_path).returncode == 0

    def runs(store):
        c = MlflowClient(store)
        return c, c.search_runs([c.get_experiment_by_name("difference-rewards").experiment_id])

    ck, killed_runs = runs(killed_store)
    cc, clean_runs = runs(clean_store)
    assert len(killed_runs) == 1 and killed_runs[0].info.status == "FINISHED"
    for name in clean_runs[0].data.metrics:
        a = [(m.step, m.value) for m in ck.get_metric_history(killed_runs[0].info.run_id, name)]
        b = [(m.step, m.value) for m in cc.get_metric_history(clean_runs[0].info.run_id, name)]
        assert sorted(a) == sorted(b), name  # same points, none twice
    assert not list((tmp_path / ".dr-state").glob("*.npz"))  # removed once finished


@pytest.mark.slow
def test_cli_refuses_a_corrupt_checkpoint_and_records_nothing(tmp_path, store):
    args = ["scale=smoke", "learner.checkpoint_every=100", f"tracking.uri={store}"]
    assert dr_train(args, tmp_path, DR_INJECT_FAULT="kill@200").returncode == -9
    (state,) = (tmp_path / ".dr-state").glob("*.npz")
    state.write_bytes(b"\x00" * 100)
    proc = dr_train(args, tmp_path)
    assert proc.returncode == 2 and "refused: corrupt" in proc.stderr
    c = MlflowClient(store)
    (run,) = c.search_runs([c.get_experiment_by_name("difference-rewards").experiment_id])
    assert run.info.status == "RUNNING"  # untouched: still the killed run, nothing new
    assert state.read_bytes() == b"\x00" * 100


@pytest.mark.slow
def test_a_checkpoint_left_by_a_kill_after_its_run_finished_is_removed_on_rerun(tmp_path, store):
    import shutil

    args = ["scale=smoke", "learner.checkpoint_every=100", f"tracking.uri={store}"]
    assert dr_train(args, tmp_path, DR_INJECT_FAULT="kill@200").returncode == -9
    (state,) = (tmp_path / ".dr-state").glob("*.npz")
    shutil.copy(state, tmp_path / "kept.npz")
    assert dr_train(args, tmp_path).returncode == 0 and not state.exists()
    shutil.copy(tmp_path / "kept.npz", state)  # as if killed between closing the run and removing the file
    again = dr_train(args, tmp_path)
    assert again.returncode == 0 and "skipping" in again.stdout
    assert not state.exists()
    c = MlflowClient(store)
    (run,) = c.search_runs([c.get_experiment_by_name("difference-rewards").experiment_id])
    assert run.info.status == "FINISHED"


def test_a_store_left_with_a_hot_journal_by_a_kill_is_used_not_refused(tmp_path):
    """A process killed inside a sqlite write leaves a hot journal; the rerun's store
    check must let sqlite roll it back (keeping every committed run), not call the
    store damaged and refuse the rerun."""
    import signal
    import subprocess
    import sys

    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = MlflowClient(store)  # a real MLflow store with one finished run in it
    run = client.create_run(client.create_experiment("figure2-bar"))
    client.log_metric(run.info.run_id, "G", 2.5, step=1)
    client.set_terminated(run.info.run_id)
    kill_mid_write = (
        "import os, signal, sqlite3\n"
        f"con = sqlite3.connect({str(tmp_path / 'mlflow.db')!r}, isolation_level=None)\n"
        "con.execute('PRAGMA cache_size=1')\n"  # spill: the journal is written, the file changed
        "con.execute('BEGIN IMMEDIATE')\n"
        "con.execute(\"UPDATE metrics SET value = value + 1\")\n"
        "con.execute(\"INSERT INTO tags (key, value, run_uuid) SELECT 'x' || n, randomblob(2000), run_uuid FROM "
        "metrics, (WITH RECURSIVE c(n) AS (SELECT 1 UNION ALL SELECT n + 1 FROM c WHERE n < 200) SELECT n FROM c)\")\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n")
    assert subprocess.run([sys.executable, "-c", kill_mid_write]).returncode == -signal.SIGKILL
    assert (tmp_path / "mlflow.db-journal").stat().st_size > 0  # a hot journal
    again = dr_train(["experiment=bar_paper", "scale=smoke", "progress=off", f"tracking.uri={store}"], tmp_path)
    assert again.returncode == 0, again.stderr
    runs = client.search_runs([client.get_experiment_by_name("figure2-bar").experiment_id])
    assert len(runs) == 2 and all(r.info.status == "FINISHED" for r in runs)
    kept = client.get_run(run.info.run_id)
    assert kept.data.metrics == {"G": 2.5} and not any(k.startswith("x") for k in kept.data.tags)  # rolled back


def test_points_sent_before_a_kill_saved_their_checkpoint_are_not_sent_twice(tmp_path):
    """A kill can land after a step's points reached MLflow and before its checkpoint
    was saved (the checkpoint artifact's upload sends them first; so can the final
    flush). The resumed run computes those steps again: each point stays once."""
    from difference_rewards.tracking.mlflow_store import RunTracker

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    first = RunTracker(uri, "resume", "job", checkpointed=True)
    run_id = first.start({}, {})
    seeds = [0, 1]
    for step in (10, 20):  # 20 was sent; the kill came before its checkpoint
        first.log_step(step, {"G": np.array([step, step + 1.0])}, seeds)
        first.flush()
    first.log_step(20, {"late": np.array([1.0, 2.0])}, seeds)  # a metric the checkpoint's rows lack
    first.flush()
    rows_at_checkpoint = [r for r in first.rows if r["step"] <= 10]

    second = RunTracker(uri, "resume", "job", checkpointed=True)
    second.reopen(run_id, rows_at_checkpoint, {})
    for step in (20, 30):  # the resumed run, from the checkpoint at 10
        second.log_step(step, {"G": np.array([step, step + 1.0]), "late": np.array([1.0, 2.0])}, seeds)
    second.flush()
    c = MlflowClient(uri)
    for name in ("G", "G/seed_1", "late", "late/seed_0"):
        steps = sorted(m.step for m in c.get_metric_history(run_id, name))
        assert steps == ([10, 20, 30] if name.startswith("G") else [20, 30]), (name, steps)
    assert [r["step"] for r in second.rows if r["metric"] == "G"] == [10, 10, 20, 20, 30, 30]


@pytest.mark.slow
def test_a_default_dr_train_interrupted_at_a_random_moment_continues_into_the_same_run(tmp_path, store):
    """A long run with every default but a shorter checkpoint_seconds (4, for CI's
    minutes; the path is the default's): Ctrl-C at a random moment after the first
    timed checkpoint, then the same command again."""
    args = ["seed=31", "learner.steps=5000000", "checkpoint_seconds=4", f"tracking.uri={store}"]
    cmd = [sys.executable, "-m", "difference_rewards", *args]
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "CI": "true", "MLFLOW_DISABLE_TELEMETRY": "true"}
    first = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # it trains for 22 s on a quiet AVX-512 core (about 80 s on a slower one); the first timed
    # checkpoint comes 4 s into training: Ctrl-C at a random moment of the 4 s after it
    deadline = time.monotonic() + 300
    while not list((tmp_path / ".dr-state").glob("*.npz")) and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert first.poll() is None, "the run ended before its first timed checkpoint"
    wait = random.uniform(0, 4)
    time.sleep(wait)
    first.send_signal(signal.SIGINT)
    out, err = first.communicate(timeout=60)
    assert first.returncode == 130, err[-2000:]
    assert "continue from its checkpoint at step" in err, (wait, err[-2000:])
    second = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr[-2000:]
    assert "resuming run" in second.stdout
    c = MlflowClient(store)
    (run,) = c.search_runs([c.get_experiment_by_name("difference-rewards").experiment_id])
    assert run.info.status == "FINISHED"
    for name in ("G", "G_greedy"):
        steps = [m.step for m in c.get_metric_history(run.info.run_id, name)]
        assert sorted(steps) == list(range(1000, 5_000_001, 1000)), name  # every logged step, exactly once


@pytest.mark.slow
def test_an_interrupt_before_any_checkpoint_says_the_rerun_starts_over(tmp_path, store):
    cmd = [sys.executable, "-m", "difference_rewards", "learner.steps=6000000", f"tracking.uri={store}"]  # outlasts the 8 s
    first = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env={**os.environ, "CI": "true", "MLFLOW_DISABLE_TELEMETRY": "true"})
    time.sleep(8)  # started (about 3 s of imports), well before checkpoint_seconds
    first.send_signal(signal.SIGINT)
    _, err = first.communicate(timeout=60)
    assert first.returncode == 130
    assert "No checkpoint was written yet" in err and "starts again from the beginning" in err, err[-2000:]


def test_a_run_closed_after_the_clock_was_set_back_does_not_end_before_it_started(tmp_path, monkeypatch):
    """A resumed run, killed after the clock went back 3 days (a clock jump, faketime):
    its end is its start at the earliest, never a negative duration."""
    from difference_rewards.tracking import mlflow_store
    from difference_rewards.tracking.mlflow_store import RunTracker

    uri = f"sqlite:///{tmp_path}/mlflow.db"
    run_id = RunTracker(uri, "clock", "job").start({}, {})
    later = RunTracker(uri, "clock", "job")
    later.reopen(run_id, [], {})
    real = mlflow_store.time.time
    monkeypatch.setattr(mlflow_store.time, "time", lambda: real() - 3 * 86400)
    later.fail("killed", "KILLED")
    info = MlflowClient(uri).get_run(run_id).info
    assert info.status == "KILLED" and info.end_time >= info.start_time
