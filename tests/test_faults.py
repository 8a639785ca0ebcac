"""Fault injection: a failing or killed job is isolated, recorded, reported and rerun."""
import pytest
from mlflow.tracking import MlflowClient

from conftest import dr_train


def sweep_args(store, tmp_path, experiment):
    return [
        "-m",
        "reward=global,difference",
        "seed=0,1",
        "scale=smoke",
        f"tracking.uri={store}",
        f"tracking.experiment={experiment}",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
    ]


def children(store, experiment):
    client = MlflowClient(store)
    exp = client.get_experiment_by_name(experiment)
    return [r for r in client.search_runs([exp.experiment_id]) if r.data.tags.get("kind") != "sweep"]


@pytest.mark.slow
def test_failed_and_killed_jobs_are_rerun_nothing_is_duplicated_and_force_reruns_all(tmp_path, store):
    # fault 1: the seed=1 jobs raise, are recorded FAILED with their traceback, and the sweep goes on
    failed = dr_train(sweep_args(store, tmp_path, "heal"), tmp_path, DR_INJECT_FAULT="raise@100", DR_FAULT_SEEDS="1")
    assert failed.returncode == 1 and "2 of 4 jobs failed or did not finish" in failed.stderr
    assert failed.stderr.count("seed=1") >= 2
    client = MlflowClient(store)
    runs = children(store, "heal")
    for r in runs:
        if r.info.status == "FAILED":
            assert r.data.tags["seed"] == "1" and "fault injected" in r.data.tags["error"]
            text = open(client.download_artifacts(r.info.run_id, "error.txt", str(tmp_path))).read()
            assert "Traceback" in text and "fault injected" in text
        else:
            assert r.info.status == "FINISHED" and len(client.get_metric_history(r.info.run_id, "G")) == 6
    exp = client.get_experiment_by_name("heal")
    assert [r.info.status for r in client.search_runs([exp.experiment_id]) if r.data.tags.get("kind") == "sweep"] == [
        "FAILED"]
    # fault 2: a lone job SIGKILLs itself
    killed = dr_train(
        ["reward=global", "seed=7", "scale=smoke", f"tracking.uri={store}", "tracking.experiment=heal"],
        tmp_path, DR_INJECT_FAULT="kill@100",
    )
    assert killed.returncode == -9
    runs = children(store, "heal")
    assert sorted(r.info.status for r in runs) == ["FAILED", "FAILED", "FINISHED", "FINISHED", "RUNNING"]
    healed = dr_train(sweep_args(store, tmp_path, "heal"), tmp_path)
    assert healed.returncode == 0
    assert healed.stdout.count("skipping") == 2  # the two that had finished
    again = dr_train(["reward=global", "seed=7", "scale=smoke", f"tracking.uri={store}", "tracking.experiment=heal"], tmp_path)
    assert again.returncode == 0
    runs = children(store, "heal")
    status = sorted(r.info.status for r in runs)
    assert status == ["FAILED", "FAILED", "FINISHED", "FINISHED", "FINISHED", "FINISHED", "FINISHED", "KILLED"]
    finished = [(r.data.tags["reward"], r.data.tags["seed"]) for r in runs if r.info.status == "FINISHED"]
    assert sorted(finished) == sorted({("global", "0"), ("global", "1"), ("difference", "0"), ("difference", "1"), ("global", "7")})
    forced = dr_train(sweep_args(store, tmp_path, "heal") + ["force=true"], tmp_path)  # reruns even the finished
    assert forced.returncode == 0 and "skipping" not in forced.stdout
    assert len(children(store, "heal")) == 12


@pytest.mark.slow
def test_a_killed_worker_loses_nothing_and_the_rerun_completes_the_sweep(tmp_path, store):
    """SIGKILL of a joblib worker mid-sweep: loky aborts the sweep; a rerun heals it."""
    args = sweep_args(store, tmp_path, "killed-worker")
    broken = dr_train(args, tmp_path, DR_INJECT_FAULT="kill@100", DR_FAULT_SEEDS="1")
    assert broken.returncode != 0
    assert "did not finish" in broken.stderr
    before = {r.info.run_id: r for r in children(store, "killed-worker")}
    finished_before = {k for k, r in before.items() if r.info.status == "FINISHED"}
    healed = dr_train(args, tmp_path)
    assert healed.returncode == 0, healed.stderr[-2000:]
    runs = children(store, "killed-worker")
    finished = [r for r in runs if r.info.status == "FINISHED"]
    assert sorted((r.data.tags["reward"], r.data.tags["seed"]) for r in finished) == [
        ("difference", "0"), ("difference", "1"), ("global", "0"), ("global", "1")]
    assert finished_before <= {r.info.run_id for r in finished}  # kept, not redone
    for r in runs:
        assert r.info.status in ("FINISHED", "KILLED")  # the dead ones are marked, none left RUNNING
        if r.info.status == "FINISHED":
            assert len(MlflowClient(store).get_metric_history(r.info.run_id, "G")) == 6


@pytest.mark.slow
def test_two_workers_on_one_sqlite_store_lose_no_metric_points(tmp_path, fresh_store):
    proc = dr_train(
        [
            "-m", "reward=global,difference,approx_difference", "seed=0,1", "scale=smoke",
            "log_every=1", "tracking.flush_every=7", f"tracking.uri={fresh_store}",
            "tracking.experiment=concurrency", f"hydra.sweep.dir={tmp_path / 'sweep'}",
        ],
        tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    client = MlflowClient(fresh_store)
    total = 0
    for r in children(fresh_store, "concurrency"):
        for name in r.data.metrics:
            points = client.get_metric_history(r.info.run_id, name)
            assert sorted(p.step for p in points) == list(range(1, 301)), name
            total += len(points)
    assert total == 300 * (2 * 2 + 2 * 2 + 2 * 3)  # G, G_greedy (+ D_hat_error) per job


def test_an_interrupt_while_the_run_opens_closes_it_killed(tmp_path, store, monkeypatch):
    """A sweep killed just as its runs appear: the interrupt lands while a run's params are
    being written, before training; the run is closed KILLED, not left RUNNING."""
    from types import SimpleNamespace

    from hydra.types import RunMode

    from conftest import compose
    from difference_rewards.runtime.job import run_job

    cfg = compose(["scale=smoke", f"tracking.uri={store}", "tracking.experiment=opening",
                   f"state_dir={tmp_path / 'state'}"])
    hydra_cfg = SimpleNamespace(mode=RunMode.RUN, overrides=SimpleNamespace(task=[]),
                                runtime=SimpleNamespace(choices={"domain": "bar", "reward": "global"}))
    calls = []

    def interrupted(self, *args, **kwargs):
        calls.append(1)
        raise KeyboardInterrupt

    monkeypatch.setattr(MlflowClient, "log_batch", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_job(cfg, hydra_cfg)
    monkeypatch.undo()
    assert calls, "the interrupt did not land while the run opened"
    (run,) = MlflowClient(store).search_runs([MlflowClient(store).get_experiment_by_name("opening").experiment_id])
    assert run.info.status == "KILLED" and "KeyboardInterrupt" in run.data.tags["error"]
