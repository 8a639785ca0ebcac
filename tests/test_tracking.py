"""dr-train writes what a researcher needs into a real MLflow sqlite store."""
import numpy as np
import pytest
from mlflow.tracking import MlflowClient

from conftest import dr_train as run_cli

def dr_train(args, cwd):
    proc = run_cli(args, cwd)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.mark.slow
def test_smoke_multirun_with_two_joblib_workers(tmp_path, store):
    proc = dr_train(
        [
            "-m",
            "reward=global,difference,approx_difference",
            "seed=0,1",
            "scale=smoke",
            f"tracking.uri={store}",
            "tracking.experiment=smoke-sweep",
            f"hydra.sweep.dir={tmp_path / 'sweep'}",
        ],
        tmp_path,
    )
    assert "Joblib.Parallel(n_jobs=2" in proc.stdout + proc.stderr
    client = MlflowClient(store)
    exp = client.get_experiment_by_name("smoke-sweep")
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if r.data.tags.get("kind") == "sweep"]
    children = [r for r in runs if r.data.tags.get("kind") != "sweep"]
    assert len(parents) == 1 and len(children) == 6
    assert parents[0].info.status == "FINISHED"
    seen = set()
    for run in children:
        tags, params = run.data.tags, run.data.params
        assert run.info.status == "FINISHED"
        assert tags["mlflow.parentRunId"] == parents[0].info.run_id
        assert tags["scale"] == "smoke" and tags["domain"] == "bar" and tags["learner"] == "value_table"
        seen.add((tags["reward"], tags["seed"]))
        assert params["domain.n_agents"] == "1000" and params["learner.steps"] == "300"
        assert params["seed"] == tags["seed"]
        # 300 steps logged every 50 -> 6 points per metric
        assert len(client.get_metric_history(run.info.run_id, "G")) == 6
        has_error = "D_hat_error" in run.data.metrics
        assert has_error == (tags["reward"] == "approx_difference")
        arts = {a.path for a in client.list_artifacts(run.info.run_id)}
        assert arts == {"config.yaml", "checkpoint.npz", "curve.csv"}
    assert seen == {(r, s) for r in ("global", "difference", "approx_difference") for s in ("0", "1")}
    # the sweep's table: printed, in the sweep folder and on the parent run, each G as MLflow holds it
    import csv

    assert "6 of 6 jobs completed" in proc.stdout and "every job: scale=smoke" in proc.stdout
    rows = list(csv.DictReader(open(tmp_path / "sweep" / "summary.csv")))
    by_job = {(r.data.tags["reward"], r.data.tags["seed"]): r.data.metrics["G"] for r in children}
    assert len(rows) == 6
    for row in rows:
        job = dict(o.split("=", 1) for o in row["overrides"].split())
        assert row["status"] == "COMPLETED" and float(row["seconds"]) > 0
        assert float(row["G"]) == pytest.approx(by_job[(job["reward"], job["seed"])], rel=1e-9)
        assert f"{float(row['G']):.4g}" in proc.stdout
    for reward in ("global", "difference", "approx_difference"):
        mean = np.mean([g for (w, _), g in by_job.items() if w == reward])
        assert f"mean final G, reward {reward}: {mean:.4g}" in proc.stdout
    parent = parents[0]
    assert {a.path for a in client.list_artifacts(parent.info.run_id)} == {"summary.md", "summary.csv",
                                                                         "learning_curves.png"}
    assert parent.data.tags["mlflow.note.content"].startswith("dr-train -m reward=global,difference,approx_difference")
    assert exp.tags["mlflow.experimentKind"] == "custom_model_development"


@pytest.mark.slow
def test_single_run_artifacts_load_without_pickle(tmp_path, store):
    dr_train(["scale=smoke", "domain.n_agents=50", f"tracking.uri={store}"], tmp_path)
    client = MlflowClient(store)
    (run,) = client.search_runs([client.get_experiment_by_name("difference-rewards").experiment_id])
    assert run.data.tags["reward"] == "approx_difference" and run.data.tags["seed"] == "0"
    assert len(run.data.tags["git_commit"]) in (40, 7) or run.data.tags["git_commit"] == "unknown"
    path = client.download_artifacts(run.info.run_id, "checkpoint.npz", str(tmp_path))
    with np.load(path, allow_pickle=False) as ckpt:
        assert ckpt["learner/V"].shape == (1, 50, 10)
        assert ckpt["approximator/G_hat"].shape == (1, 50, 10)
        assert int(ckpt["learner/step"]) == 300
    curve = open(client.download_artifacts(run.info.run_id, "curve.csv", str(tmp_path))).read()
    assert curve.startswith("step,seed,metric,value") and curve.count("\n") == 1 + 6 * 3
    cfg = open(client.download_artifacts(run.info.run_id, "config.yaml", str(tmp_path))).read()
    assert "n_agents: 50" in cfg


@pytest.mark.slow
def test_batched_trials_log_one_curve_per_seed(tmp_path, store):
    proc = dr_train(["scale=smoke", "trials=3", "seed=4", f"tracking.uri={store}"], tmp_path)
    client = MlflowClient(store)
    (run,) = client.search_runs([client.get_experiment_by_name("difference-rewards").experiment_id])
    assert run.data.tags["seeds"] == "4,5,6"
    for s in (4, 5, 6):
        assert len(client.get_metric_history(run.info.run_id, f"G/seed_{s}")) == 6
    mean = np.mean([client.get_metric_history(run.info.run_id, f"G/seed_{s}")[-1].value for s in (4, 5, 6)])
    assert run.data.metrics["G"] == pytest.approx(mean)
    # the summary it printed: the run, each trial's final G and the mean +- SEM MLflow holds
    out = proc.stdout
    assert f"run {run.info.run_name} ({run.info.run_id}) finished in" in out
    finals = [run.data.metrics[f"G/seed_{s}"] for s in (4, 5, 6)]
    sem = np.std(finals, ddof=1) / np.sqrt(3)
    import re

    g, greedy = run.data.metrics["G"], run.data.metrics["G_greedy"]
    assert re.search(r"final G +" + re.escape(f"{g:.4g} +- {sem:.2g} (mean +- SEM over 3 trials;"), out), out
    assert all(f"seed {s}: {v:.4g}" in out for s, v in zip((4, 5, 6), finals))
    assert re.search(r"final G_greedy +" + re.escape(f"{greedy:.4g} +- "), out), out
    assert f"dr-ui --run {run.info.run_id} (starts the UI" in out  # the store it finds from here is this one
    exp = client.get_experiment_by_name("difference-rewards")
    assert exp.tags["mlflow.experimentKind"] == "custom_model_development"  # opens on its runs in the UI


@pytest.mark.slow
def test_rover_smoke_multirun_logs_every_reward_and_checkpoints(tmp_path, store):
    dr_train(
        [
            "-m",
            "domain=rover",
            "reward=global,difference,approx_difference",
            "scale=smoke",
            "learner.checkpoint_every=2",
            f"tracking.uri={store}",
            "tracking.experiment=rover-smoke",
            f"hydra.sweep.dir={tmp_path / 'sweep'}",
        ],
        tmp_path,
    )
    client = MlflowClient(store)
    exp = client.get_experiment_by_name("rover-smoke")
    runs = [r for r in client.search_runs([exp.experiment_id]) if r.data.tags.get("kind") != "sweep"]
    assert sorted(r.data.tags["reward"] for r in runs) == ["approx_difference", "difference", "global"]
    for run in runs:
        assert run.info.status == "FINISHED"
        assert run.data.tags["learner"] == "ccea"
        expected = {"G", "G_best_team", "fitness_mean"}
        if run.data.tags["reward"] == "approx_difference":
            expected |= {"approx_mse", "D_hat_error"}
        assert set(run.data.metrics) == expected
        assert len(client.get_metric_history(run.info.run_id, "G")) == 4  # 4 generations, log_every 1
        arts = {a.path for a in client.list_artifacts(run.info.run_id)}
        assert {"checkpoint.npz", "policy_spec.json", "config.yaml", "checkpoints"} <= arts
        steps = {a.path for a in client.list_artifacts(run.info.run_id, "checkpoints")}
        assert steps == {"checkpoints/step_0000002"}  # the end's is checkpoint.npz itself
        path = client.download_artifacts(run.info.run_id, "checkpoint.npz", str(tmp_path / run.info.run_id))
        with np.load(path, allow_pickle=False) as ckpt:
            assert ckpt["policy/champion"].shape == (1, 10, 178)
