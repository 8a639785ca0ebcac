"""The package as a user installs it: a wheel built from the checkout, installed without
``-e`` into a new virtual environment, its commands run from a folder outside the checkout.

The new environment gets this environment's third-party packages through a ``.pth``
line (so CI does not download and install 2 GB again); the project itself comes only
from the wheel: the test checks that every command imports it from the new
environment's site-packages, never from the checkout. (A fully fresh ``pip install``
of the wheel with its dependencies is the README's recipe; see its Install section.)
"""
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest
from conftest import check_figure_outputs

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.slow, pytest.mark.integration]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(bin folder, env) of a new venv holding the wheel built from this checkout."""
    root = tmp_path_factory.mktemp("wheel")
    # build from a copy of the files git tracks or would track (no stale build/ folder)
    files = subprocess.check_output(["git", "-C", str(ROOT), "ls-files", "--cached", "--others",
                                     "--exclude-standard"], text=True).splitlines()
    src = root / "src"
    for name in files:
        if (ROOT / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                            "-w", str(root / "dist"), str(src)], capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-3000:]
    (wheel,) = (root / "dist").glob("difference_rewards-*.whl")
    env_dir = root / "venv"
    venv.create(env_dir, with_pip=False)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.check_output([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                        text=True).strip())
    # third-party packages from this environment, after the new one's own site-packages
    (site / "_deps_from_ci_venv.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    install = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                              str(wheel)], capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stderr[-3000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(CI="true", MLFLOW_DISABLE_TELEMETRY="true", PATH=f"{env_dir / 'bin'}:{env['PATH']}")
    return env_dir / "bin", env, site


def run(installed, cwd, *cmd, timeout=600):
    bin_dir, env, _ = installed
    proc = subprocess.run([str(bin_dir / cmd[0]), *cmd[1:]], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, f"{cmd}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc


def test_the_installed_package_is_the_wheel_not_the_checkout(installed, tmp_path):
    bin_dir, env, site = installed
    code = ("import difference_rewards, dr_robot, dr_deploy; from difference_rewards.config.resources import conf_dir;"
            "print(difference_rewards.__file__, dr_robot.__file__, dr_deploy.__file__, conf_dir())")
    out = subprocess.run([str(bin_dir / "python"), "-c", code], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    paths = out.stdout.split()
    assert all(p.startswith(str(site)) for p in paths), paths
    assert paths[-1].endswith("_shipped/conf")


def test_train_sweep_figures_and_factoredness_from_the_wheel(installed, tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    single = run(installed, tmp_path, "dr-train", "scale=smoke", "seed=4", f"tracking.uri={uri}",
                 "tracking.experiment=single", "hydra.run.dir=outputs/single")
    assert "error" not in single.stderr.lower()
    dry = run(installed, tmp_path, "dr-sweep", "figure3", "--scale", "paper", "--dry-run")
    assert "experiment=rover10_paper" in dry.stdout and "scale=paper" in dry.stdout
    # the multirun dr-sweep figure2 --scale smoke prints, run through the installed dr-train
    command, plot = run(installed, tmp_path, "dr-sweep", "figure2", "--scale", "smoke", f"tracking.uri={uri}",
                        "--dry-run").stdout.splitlines()
    assert command.startswith("dr-train -m ")
    assert plot == f"plot it: dr-figures figure2 --scale smoke --tracking-uri {uri}"
    run(installed, tmp_path, *command.split())
    fig = run(installed, tmp_path, "dr-figures", "figure2", "--scale", "smoke", "--tracking-uri", uri,
              "--out", str(tmp_path / "figs"))
    assert (tmp_path / "figs" / "figure2-smoke" / "figure2-smoke.png").exists(), fig.stdout
    assert f"  {tmp_path / 'figs' / 'figure2-smoke' / 'figure2-smoke.png'}" in fig.stdout.splitlines()  # what it wrote
    check_figure_outputs(tmp_path / "figs" / "figure2-smoke" / "figure2-smoke.ipynb", "figure2-smoke")

    from mlflow.tracking import MlflowClient

    c = MlflowClient(uri)
    runs = {e: c.search_runs([c.get_experiment_by_name(e).experiment_id], "attributes.status = 'FINISHED'")
            for e in ("single", "figure2-smoke")}
    assert len(runs["single"]) == 1
    jobs = [r for r in runs["figure2-smoke"] if r.data.tags.get("kind") != "sweep"]
    assert sorted(r.data.tags["reward"] for r in jobs) == ["approx_difference", "difference", "global"]
    assert runs["single"][0].data.tags["git_commit"].startswith("v")  # a wheel has no git history
    rid = runs["single"][0].info.run_id
    fac = run(installed, tmp_path, "dr-factoredness", "--run", rid, "--uri", uri, "--samples", "2000",
              "--json", str(tmp_path / "fac.json"))
    measured = json.loads((tmp_path / "fac.json").read_text())[rid]
    assert measured["samples_per_trial"] == 2000 and 0 <= measured["factoredness"][0] <= 1, fac.stdout


@pytest.mark.parametrize("command", ["dr-deploy", "dr-tracking-server", "dr-ui", "dr-sweep", "dr-figures",
                                     "dr-factoredness"])
def test_tool_commands_answer_help(installed, tmp_path, command):
    out = run(installed, tmp_path, command, "--help")
    assert "usage:" in out.stdout
    if command != "dr-tracking-server":  # each user-facing command shows examples of itself
        assert f"examples:\n  {command} " in out.stdout, out.stdout


def test_a_users_config_folder_composes_on_top(installed, tmp_path):
    mine = tmp_path / "my_conf" / "experiment"
    mine.mkdir(parents=True)
    (mine / "tiny_bar.yaml").write_text("# @package _global_\ndomain:\n  n_agents: 7\n  n_nights: 3\n"
                                        "tracking:\n  experiment: mine\n")
    out = run(installed, tmp_path, "dr-train", "--config-dir", str(tmp_path / "my_conf"), "experiment=tiny_bar",
              "scale=smoke", "--cfg", "job")
    assert "n_agents: 7" in out.stdout and "experiment: mine" in out.stdout
