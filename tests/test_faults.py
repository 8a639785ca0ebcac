"""Fault injection: a failing job is isolated, recorded and reported."""
import os
import subprocess
import sys

import pytest
from mlflow.tracking import MlflowClient


def dr_train(args, cwd, **env):
    full = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "CI": "true", **env}
    return subprocess.run(
        [sys.executable, "-m", "difference_rewards", *args],
        cwd=cwd, capture_output=True, text=True, env=full, timeout=600,
    )


@pytest.mark.slow
def test_a_failing_job_is_marked_failed_and_the_sweep_goes_on(tmp_path, store):
    # DR_FAULT_SEEDS limits the injected fault to the two seed=1 jobs
    proc = dr_train(
        [
            "-m",
            "reward=global,difference",
            "seed=0,1",
            "scale=smoke",
            f"tracking.uri={store}",
            "tracking.experiment=faults",
            f"hydra.sweep.dir={tmp_path / 'sweep'}",
        ],
        tmp_path,
        DR_INJECT_FAULT="raise@0",
        DR_FAULT_SEEDS="1",
    )
    assert proc.returncode != 0
    assert "2 of 4 jobs failed" in proc.stderr
    assert proc.stderr.count("seed=1") >= 2
    client = MlflowClient(store)
    exp = client.get_experiment_by_name("faults")
    runs = client.search_runs([exp.experiment_id])
    by_status = {}
    for r in runs:
        if r.data.tags.get("kind") == "sweep":
            assert r.info.status == "FAILED"
            continue
        by_status.setdefault(r.info.status, []).append(r)
    assert len(by_status["FINISHED"]) == 2 and len(by_status["FAILED"]) == 2
    for r in by_status["FAILED"]:
        assert r.data.tags["seed"] == "1"
        assert "fault injected" in r.data.tags["error"]
        text = open(client.download_artifacts(r.info.run_id, "error.txt", str(tmp_path))).read()
        assert "Traceback" in text and "fault injected" in text
    for r in by_status["FINISHED"]:
        assert len(client.get_metric_history(r.info.run_id, "G")) == 6
