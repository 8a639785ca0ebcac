"""What a sweep says is what happened: a rerun adds no parent run and marks its finished
jobs SKIPPED, the mean pools every trial, a run's MLflow Duration is the wall time the
table prints; a misspelt option is refused before anything is recorded; every command
finds the store the same way; dr-ui serves the real UI on it."""
import json
import re
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from mlflow.tracking import MlflowClient

from conftest import dr_train
from difference_rewards.config.tracking import DEFAULT_URI, store_uri

SWEEP = ["-m", "reward=global,difference", "seed=0,2", "trials=2", "scale=smoke"]


def rows(out: str) -> dict[str, list[str]]:
    """The sweep table's rows by job number: the columns after the overrides."""
    return {m.group(1): m.group(2).split() for m in re.finditer(r"^#(\d+) +\S.*?  +((?:COMPLETED|SKIPPED|FAILED).*)$",
                                                                  out, re.M)}


@pytest.mark.slow
def test_a_rerun_adds_no_parent_marks_skipped_and_the_numbers_agree(tmp_path, store):
    first = dr_train([*SWEEP, f"tracking.uri={store}"], tmp_path)
    assert first.returncode == 0, first.stderr[-2000:]
    c = MlflowClient(store)
    exp = c.get_experiment_by_name("difference-rewards").experiment_id
    runs = c.search_runs([exp])
    (parent,) = [r for r in runs if r.data.tags.get("kind") == "sweep"]
    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id]
    assert len(children) == 4
    # each job's wall time in the table is its run's Duration in MLflow
    table = rows(first.stdout)
    by_overrides = {r.data.tags["overrides"]: r for r in children}
    for num, cols in table.items():
        assert cols[0] == "COMPLETED"
    durations = sorted(round((r.info.end_time - r.info.start_time) / 1000, 1) for r in children)
    printed = sorted(float(cols[-1]) for cols in table.values())
    assert np.allclose(durations, printed, atol=0.11), (durations, printed)
    # the mean per reward pools every trial of its jobs: n = 4 trials of 2 jobs
    for reward in ("global", "difference"):
        finals = [r.data.metrics[f"G/seed_{s}"] for r in children if r.data.tags["reward"] == reward
                  for s in r.data.tags["seeds"].split(",")]
        assert len(finals) == 4
        mean, sem = np.mean(finals), np.std(finals, ddof=1) / 2
        assert f"mean final G, reward {reward}: {mean:.4g} +- {sem:.2g} (mean +- SEM, n = 4 trials of 2 jobs)" \
            in first.stdout, first.stdout
    assert "learning_curves.png" in {a.path for a in c.list_artifacts(parent.info.run_id)}
    assert f"--run {parent.info.run_id}" in first.stdout  # the link to the sweep's run
    assert len(by_overrides) == 4

    again = dr_train([*SWEEP, f"tracking.uri={store}"], tmp_path)
    assert again.returncode == 0, again.stderr[-2000:]
    runs = c.search_runs([exp])
    assert [r.info.run_id for r in runs if r.data.tags.get("kind") == "sweep"] == [parent.info.run_id]
    assert len(runs) == 5 and c.get_run(parent.info.run_id).info.status == "FINISHED"
    table = rows(again.stdout)
    assert len(table) == 4 and all(len(cols) == 2 and cols[0] == "SKIPPED" for cols in table.values()), \
        again.stdout  # status and G; no wall time
    assert "4 of 4 jobs completed (4 SKIPPED" in again.stdout
    assert "n = 4 trials of 2 jobs" in again.stdout
    # the parent deleted in the UI: the next rerun's new parent holds the skipped jobs
    c.delete_run(parent.info.run_id)
    third = dr_train([*SWEEP, f"tracking.uri={store}"], tmp_path)
    assert third.returncode == 0, third.stderr[-2000:]
    (new,) = [r for r in c.search_runs([exp]) if r.data.tags.get("kind") == "sweep"]
    assert new.info.run_id != parent.info.run_id
    assert sorted(r.data.tags["mlflow.parentRunId"] for r in c.search_runs([exp]) if "mlflow.parentRunId" in r.data.tags) \
        == [new.info.run_id] * 4


def test_a_misspelt_option_in_a_sweep_is_refused_before_anything_is_recorded(tmp_path):
    proc = dr_train(["-m", "reward=diference,global", "scale=smoke"], tmp_path)
    assert proc.returncode == 2
    assert proc.stderr == ("error: invalid override: no config 'reward/diference'; available: approx_difference, "
                           "difference, dpp, fitness_critic, global, learned_difference\n"), proc.stderr
    # refused in the parent: no store, no sweep folder, no worker started
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "multirun").exists()


def test_a_value_of_the_wrong_type_names_what_the_field_takes(tmp_path):
    proc = dr_train(["learner.epsilon=abc"], tmp_path)
    assert proc.returncode == 2
    assert proc.stderr == "error: invalid override: learner.epsilon takes a number (e.g. 0.05), got 'abc'\n"


def test_every_command_finds_the_store_the_same_way(tmp_path, monkeypatch):
    project = tmp_path / "project"
    (project / "analysis" / "deep").mkdir(parents=True)
    (project / "pyproject.toml").write_text("")
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    # none yet: a new one in the working folder
    assert store_uri(cwd=str(project / "analysis")) == f"sqlite:///{project / 'analysis' / 'mlflow.db'}"
    (project / "mlflow.db").write_bytes(b"")
    assert store_uri(cwd=str(project / "analysis" / "deep")) == f"sqlite:///{project / 'mlflow.db'}"
    # the search stops at the project's root: a store above it is another project's
    (project / "pyproject.toml").unlink()
    (project / "mlflow.db").unlink()
    (project / "analysis" / ".git").mkdir()
    (project / "mlflow.db").write_bytes(b"")
    deep = project / "analysis" / "deep"
    assert store_uri(cwd=str(deep)) == f"sqlite:///{deep / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "http://127.0.0.1:5999")
    assert store_uri(cwd=str(deep)) == "http://127.0.0.1:5999"
    assert store_uri("sqlite:////elsewhere/x.db", cwd=str(deep)) == "sqlite:////elsewhere/x.db"  # given wins
    assert DEFAULT_URI == "sqlite:///mlflow.db"


@pytest.mark.slow
def test_dr_figures_from_a_subfolder_reads_the_store_dr_train_wrote(tmp_path):
    assert dr_train(["scale=smoke"], tmp_path).returncode == 0
    (tmp_path / "sub").mkdir()
    bin_dir = Path(sys.executable).parent
    proc = subprocess.run([bin_dir / "dr-figures", "figure2", "--scale", "smoke"], cwd=tmp_path / "sub",
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2  # the store is found; it has no figure2 sweep, and says where it looked
    assert proc.stderr.strip() == (f"error: invalid config: sweep: no MLflow experiment 'figure2-smoke' in "
                                   f"sqlite:///{tmp_path / 'mlflow.db'}: run `dr-sweep figure2 --scale smoke` first")


@pytest.mark.slow
def test_dr_ui_serves_the_real_ui_on_the_store_and_stops_on_ctrl_c(tmp_path):
    assert dr_train(["scale=smoke"], tmp_path).returncode == 0
    c = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    exp = c.get_experiment_by_name("difference-rewards").experiment_id
    ui = subprocess.Popen([Path(sys.executable).parent / "dr-ui", "--port", "5071"], cwd=tmp_path,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        link = next(line.split()[1] for line in ui.stdout if line.startswith("open "))
        assert link.startswith("http://127.0.0.1:50") and link.endswith(
            f"/#/experiments/{exp}/runs?viewStateShareKey=dr-runs&compareRunsMode=CHART&workflowType=machine_learning")
        # the shared view it opens: runs grouped by reward, one chart per measured mean metric, G first
        view = json.loads(c.get_experiment(exp).tags["mlflow.sharedViewState.dr-runs"])
        assert [ch["metricKey"] for ch in view["compareRunCharts"]] == ["G", "G_greedy", "D_hat_error"]
        assert view["groupBy"]["groupByKeys"] == [{"mode": "tag", "groupByData": "reward"}]
        base = link.split("/#/")[0]
        with urllib.request.urlopen(f"{base}/ajax-api/2.0/mlflow/experiments/get?experiment_id={exp}", timeout=10) as r:
            assert b"difference-rewards" in r.read()  # the real server, on this store
    finally:
        ui.send_signal(signal.SIGINT)
        assert ui.wait(timeout=30) == 0
    with pytest.raises(OSError):
        urllib.request.urlopen(f"{base}/health", timeout=2)  # its mlflow ui is gone too


def test_dr_ui_without_a_store_says_so_in_one_line(tmp_path):
    proc = subprocess.run([Path(sys.executable).parent / "dr-ui"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert f"no sqlite database at '{tmp_path / 'mlflow.db'}'" in proc.stderr
