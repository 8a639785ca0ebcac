"""The structure the code keeps: layers that import only downward (import-linter's
contracts in pyproject.toml, each shown to fail on one offending import), imports at
the top of each file, one check of a config per job, and the sweep expansion Hydra's
own sweeper would make."""
from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper  # Hydra's own order, to hold ours to
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException

import difference_rewards.config.digest as digest_module
from difference_rewards.config import compose
from difference_rewards.experiment import Experiment
from difference_rewards.runtime.job import prepare
from difference_rewards.runtime.sweep import expand_sweep

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")
# what the contracts read: the packages, laid out as in the checkout
TREES = ("difference_rewards", "deploy/dr_deploy", "deploy/ros2/dr_robot/dr_robot", "hydra_plugins/dr_launchers")
PACKAGE_PATHS = (".", "deploy", "deploy/ros2/dr_robot")


def lint(root: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(str(root / p) for p in PACKAGE_PATHS)}
    return subprocess.run([str(LINT), "--no-cache", "--config", str(root / "pyproject.toml")], cwd=root, env=env,
                          capture_output=True, text=True, timeout=120)


def test_every_import_contract_holds():
    proc = lint(ROOT)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert re.search(r"Contracts: (\d+) kept, 0 broken", proc.stdout)


# one offending import per contract: (file, line added, the contract's name as printed)
OFFENCES = {
    "packages": ("difference_rewards/base/errors.py", "import dr_deploy.registry", "The packages:"),
    "layers": ("difference_rewards/tracking/resume.py", "from ..runtime import lease", "The platform's layers:"),
    "axes": ("difference_rewards/rewards/evaluations.py", "from ..domains import outcome", "The science's axes"),
    "runtime-analysis": ("difference_rewards/analysis/stats.py", "from ..runtime import summary", "Running jobs and"),
    "robot": ("deploy/ros2/dr_robot/dr_robot/policy.py", "import torch", "The robot package runs"),
    "circle": ("difference_rewards/runtime/lease.py", "from . import orphans", "No circle anywhere"),
}


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("tree")
    for t in TREES:
        shutil.copytree(ROOT / t, root / t, ignore=shutil.ignore_patterns("__pycache__", "*.c", "*.so"))
    for init in ("hydra_plugins",):  # a namespace package in the checkout: no __init__ to copy
        (root / init).mkdir(exist_ok=True)
    shutil.copy(ROOT / "pyproject.toml", root / "pyproject.toml")
    return root


@pytest.mark.parametrize("case", sorted(OFFENCES))
def test_each_contract_fails_on_one_offending_import(tree, case):
    path, line, name = OFFENCES[case]
    target = tree / path
    original = target.read_text()
    added = [line]
    if case == "circle":  # lease -> orphans is allowed alone; with orphans -> lease it is a circle
        (tree / "difference_rewards/runtime/orphans.py").write_text(
            (tree / "difference_rewards/runtime/orphans.py").read_text() + "\nfrom . import lease  # noqa\n")
    try:
        target.write_text(original + f"\n{line}  # noqa\n")
        proc = lint(tree)
    finally:
        target.write_text(original)
        if case == "circle":
            shutil.copy(ROOT / "difference_rewards/runtime/orphans.py", tree / "difference_rewards/runtime/orphans.py")
    assert proc.returncode != 0, proc.stdout[-3000:]
    text = " ".join(proc.stdout.split())  # the report wraps long contract names
    verdict = re.search(re.escape(name) + r".*?\b(KEPT|BROKEN)\b", text)
    assert verdict and verdict.group(1) == "BROKEN", (added, proc.stdout[-3000:])


# An import inside a function must say what it saves, on its line or the comment line
# just above its block: "# torch: 2.3 s, ..." (or "as in ..." naming where that is said).
DEFERRED_NOTE = re.compile(r"#.*(\d+(\.\d+)? m?s\b|as in |as above)")


def _imports_in_functions(path: Path):
    tree = ast.parse(path.read_text())
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    yield node


def _noted(lines: list[str], lineno: int) -> bool:
    i = lineno - 1
    if DEFERRED_NOTE.search(lines[i]):
        return True
    while i > 0 and lines[i - 1].strip().startswith(("import ", "from ")):  # up the block of imports
        i -= 1
        if DEFERRED_NOTE.search(lines[i]):
            return True
    return i > 0 and lines[i - 1].strip().startswith("#") and bool(DEFERRED_NOTE.search(lines[i - 1]))


def test_imports_sit_at_the_top_unless_they_say_what_deferring_saves():
    hidden = []
    for path in sorted((ROOT / "difference_rewards").rglob("*.py")) + sorted((ROOT / "hydra_plugins").rglob("*.py")):
        lines = path.read_text().splitlines()
        hidden += [f"{path.relative_to(ROOT)}:{n.lineno}" for n in _imports_in_functions(path) if not _noted(lines, n.lineno)]
    assert not hidden, f"imports inside functions with no note of the start-up they save: {hidden}"


@pytest.mark.parametrize("overrides", [
    ["reward=global,difference,approx_difference", "seed=0,1,2"],
    ["seed=range(0,4)", "scale=smoke", "domain=bar,rover"],
    ["seed=0,1", "reward=global", "seed=5,6,7"],  # a key given twice: its first place, its last values
    ["+labels.x=a,b", "learner.epsilon=0.1", "trials=1,2"],
    ["experiment=figure2_bar,figure3_rover10", "hydra.sweep.dir=x"],
    ["learner.epsilon=interval(0,1)", "seed=1"],  # a range to sample: the basic sweeper refuses it
])
def test_the_sweep_expands_in_hydras_own_order(overrides):
    parsed = OverridesParser.create().parse_overrides(overrides)
    if any(o.is_sweep_override() and not o.is_discrete_sweep() for o in parsed):
        with pytest.raises(HydraException) as hydras:
            BasicSweeper.split_arguments(parsed, None)
        with pytest.raises(HydraException) as ours:
            expand_sweep(overrides)
        assert str(ours.value) == str(hydras.value)
        return
    hydra_jobs = [job for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]
    assert expand_sweep(overrides) == hydra_jobs


def test_a_job_checks_its_config_once_and_passes_it_down(monkeypatch, tmp_path):
    calls = {"validate": 0, "digest": 0}
    validate, config_digest = digest_module.validate, digest_module.config_digest

    def counting_validate(cfg):
        calls["validate"] += 1
        return validate(cfg)

    def counting_digest(cfg):
        calls["digest"] += 1
        return config_digest(cfg)

    monkeypatch.setattr(digest_module, "validate", counting_validate)
    monkeypatch.setattr(digest_module, "config_digest", counting_digest)
    job = prepare(compose(["scale=smoke", "learner.steps=200", "log_every=100", f"state_dir={tmp_path}"]))
    result = Experiment(job.checked).run()
    assert calls == {"validate": 1, "digest": 1}
    assert result.steps == [100, 200]
    Experiment(job.cfg)  # a plain Config is checked again: Experiment without the runtime still refuses bad values
    assert calls == {"validate": 2, "digest": 2}
