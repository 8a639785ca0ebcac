"""Sweeps of thousands of jobs: every job is checked to compose, at one composition per
distinct set of config-group choices (config/jobs.py), held here to Hydra's own
composition of each job; the launch lists 20 jobs, and an interrupted sweep
summarizes in a few lines."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import HydraException
from omegaconf import OmegaConf

from difference_rewards.config import register_configs
from difference_rewards.config.jobs import JobConfigs, check_jobs_compose
from difference_rewards.config.resources import conf_dir


@pytest.fixture
def hydra_context():
    """Hydra's config loader and a sweep's master config, as the sweeper has them."""
    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        master = compose(config_name="config", overrides=["scale=smoke"], return_hydra_config=True)
        yield GlobalHydra.instance().config_loader(), master
    GlobalHydra.instance().clear()


def _hydra_composes(loader, master, job) -> dict:
    cfg = loader.load_sweep_config(master, list(job))
    return OmegaConf.to_container(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]))


JOBS = [  # config groups' choices (the rover's picks its learner), values under each, a key given twice
    ["domain=rover", "seed=1", "learner.generations=5", "domain.n_pois=7"],
    ["domain=rover", "seed=2", "learner.generations=5", "domain.n_pois=9"],
    ["domain=bar", "seed=3", "learner.steps=6", "domain.n_agents=40"],
    ["domain=rover", "seed=4", "learner.generations=8", "domain.n_pois=7"],
    ["domain=bar", "seed=5", "learner.steps=6", "domain.n_agents=41"],
    ["domain=bar", "reward=difference", "seed=5", "learner.steps=6", "domain.n_agents=41"],
    ["domain=rover", "seed=6", "seed=7", "learner.generations=8", "domain.n_pois=7"],
]


def test_each_jobs_config_is_the_one_hydra_composes(hydra_context):
    loader, master = hydra_context
    configs = JobConfigs(loader, master)
    for job in JOBS:
        assert OmegaConf.to_container(configs(job)) == _hydra_composes(loader, master, job), job


@pytest.mark.parametrize("bad", [
    ["domain=rover", "seed=x", "learner.generations=5", "domain.n_pois=7"],   # a value of the wrong type
    ["domain=bar", "seed=9", "learner.steps=6", "domain.n_pois=7"],           # a key of the other domain
    ["domain=bar", "seed=9", "learner.nope=6", "domain.n_agents=40"],         # a key of no schema
    ["domain=nowhere", "seed=9", "learner.steps=6", "domain.n_agents=40"],    # an option that does not exist
])
def test_a_job_that_does_not_compose_is_refused_as_hydra_refuses_it(hydra_context, bad):
    loader, master = hydra_context
    with pytest.raises(HydraException) as hydra_says:
        loader.load_sweep_config(master, bad)
    jobs = [*JOBS, *(["domain=rover", f"seed={s}", "learner.generations=5", "domain.n_pois=7"] for s in range(3000)),
            bad]
    with pytest.raises(HydraException) as ours:
        check_jobs_compose(loader, master, jobs)
    assert type(ours.value) is type(hydra_says.value) and str(ours.value) == str(hydra_says.value)
    check_jobs_compose(loader, master, jobs[:-1])  # and without it, every job composes


def _dr_train(args, cwd, **kw):
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "CI": "true"}
    return subprocess.Popen([sys.executable, "-m", "difference_rewards", *args], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True, **kw)


@pytest.mark.slow
def test_a_job_past_the_first_thousands_that_does_not_compose_refuses_the_sweep_before_any_starts(tmp_path):
    sweep = tmp_path / "sweep"
    proc = _dr_train(["-m", "scale=smoke", "learner.steps=50,fifty", "seed=range(0,3000)",
                      f"hydra.sweep.dir={sweep}"], tmp_path)
    out, err = proc.communicate(timeout=300)
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert proc.returncode == 2 and len(lines) == 1 and "learner.steps takes a whole number" in lines[0], err[-3000:]
    assert "'fifty'" in lines[0]
    assert not sweep.exists() and not (tmp_path / "mlflow.db").exists()  # no job, no sweep folder, no store


@pytest.mark.slow
def test_a_5000_job_sweep_starts_at_once_lists_20_jobs_and_summarizes_an_interrupt_in_a_few_lines(tmp_path):
    sweep = tmp_path / "sweep"
    proc = _dr_train(["-m", "scale=smoke", "seed=range(0,5000)", "learner.steps=50", "hydra.launcher.n_jobs=1",
                      f"hydra.sweep.dir={sweep}"], tmp_path)
    deadline = time.monotonic() + 120  # (a hang guard, not a timing: every job composed first took 12 minutes)
    while not list((sweep / "jobs").glob("*.json")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert list((sweep / "jobs").glob("*.json")), "no job reported within 120 s"
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    listed = [ln for ln in out.splitlines() if "\t#" in ln]
    assert len(listed) == 20 and "\t... and 4,980 more jobs" in out, out[:3000]
    assert len(out.splitlines()) < 60 and len(err.splitlines()) < 40, (out[-2000:], err[-2000:])
    assert "NOT FINISHED in all)" in err and "every row is in" in out
    table = Path(sweep / "summary.md").read_text()
    assert table.count("seed=") >= 5000  # every row is kept where the output says
