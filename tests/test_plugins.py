"""An option from outside the package: a module, its schema, one registration, one yaml.

The plugin below lives in a temporary folder, is found through the
``difference_rewards.plugins`` entry point group of a distribution there (what
``pip install`` of a plugin package writes), and runs through ``dr-train`` with its
yaml in a user config folder (``--config-dir``).
"""
from conftest import dr_train

PLUGIN = '''
from dataclasses import dataclass

from difference_rewards.config import ConfigError, register
from difference_rewards.rewards.configs import RewardConfig


@dataclass
class ScaledGlobalConfig(RewardConfig):
    """r_i = scale * G."""

    name: str = "scaled_global"
    scale: float = 0.5

    def validate(self, prefix="reward"):
        if not 0 < self.scale < float("inf"):
            raise ConfigError(f"{prefix}.scale", f"must be a finite number > 0, got {self.scale!r}")


class ScaledGlobal:
    def __init__(self, cfg, domain, approximator=None):
        self.scale = cfg.scale

    def __call__(self, outcome):
        return self.scale * outcome.G[..., None]


register("reward", "scaled_global", ScaledGlobalConfig, ScaledGlobal, label="sG")
'''


def plugin_env(tmp_path):
    site = tmp_path / "site"
    (site / "dr_scaled_reward-0.1.dist-info").mkdir(parents=True)
    (site / "dr_scaled_reward-0.1.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: dr-scaled-reward\nVersion: 0.1\n")
    (site / "dr_scaled_reward-0.1.dist-info" / "entry_points.txt").write_text(
        "[difference_rewards.plugins]\nscaled = dr_scaled_reward\n")
    (site / "dr_scaled_reward.py").write_text(PLUGIN)
    conf = tmp_path / "my_conf" / "reward"
    conf.mkdir(parents=True)
    (conf / "scaled_global.yaml").write_text("defaults:\n  - /schema/reward/scaled_global@_here_\n  - _self_\n")
    return {"PYTHONPATH": str(site)}, str(tmp_path / "my_conf")


def final_G(uri, experiment):
    from mlflow.tracking import MlflowClient

    c = MlflowClient(uri)
    (run,) = c.search_runs([c.get_experiment_by_name(experiment).experiment_id])
    return run, [m.value for m in sorted(c.get_metric_history(run.info.run_id, "G"), key=lambda m: m.step)]


def test_an_outside_reward_registers_and_trains_through_dr_train(tmp_path):
    env, conf = plugin_env(tmp_path)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    common = ["scale=smoke", "seed=2", "approximator=none", f"tracking.uri={uri}"]
    mine = dr_train(["--config-dir", conf, "reward=scaled_global", "reward.scale=1.0",
                     "tracking.experiment=plugin", *common], tmp_path, **env)
    assert mine.returncode == 0, mine.stderr[-3000:]
    # a plugin reward runs on the numpy engine (the fused kernel knows only the built-in
    # rewards), so the reference does too: equal step for step
    assert "engine eager (reward ScaledGlobal" in mine.stdout
    ref = dr_train(["reward=global", "tracking.experiment=ref", "learner.engine=eager", *common], tmp_path)
    assert ref.returncode == 0, ref.stderr[-3000:]
    run, curve = final_G(uri, "plugin")
    assert run.info.status == "FINISHED" and run.data.tags["reward"] == "scaled_global"
    assert run.data.params["reward.scale"] == "1.0"
    # scale 1 is G itself: the learner received the plugin's rewards, step for step
    assert curve == final_G(uri, "ref")[1] and len(curve) == 6


def test_an_outside_option_is_validated_before_any_compute(tmp_path):
    env, conf = plugin_env(tmp_path)
    proc = dr_train(["--config-dir", conf, "reward=scaled_global", "reward.scale=inf", "approximator=none"],
                    tmp_path, **env)
    assert proc.returncode == 2
    assert "reward.scale: must be a finite number > 0, got inf" in proc.stderr
    assert not (tmp_path / "mlflow.db").exists()


def test_a_plugin_that_does_not_import_is_named(tmp_path):
    proc = dr_train(["scale=smoke"], tmp_path, DR_PLUGINS="no_such_plugin_module")
    assert proc.returncode == 2
    assert "cannot import plugin module 'no_such_plugin_module'" in proc.stderr
    assert proc.stderr.strip().count("\n") == 0, proc.stderr  # one line, no traceback


def test_a_plugin_that_breaks_or_clashes_is_named_in_one_line(tmp_path):
    (tmp_path / "broken_plugin.py").write_text("raise RuntimeError('boom')\n")
    (tmp_path / "clash_plugin.py").write_text(
        "from difference_rewards.config import register\n"
        "from difference_rewards.domains.configs import BarConfig\n"
        "register('domain', 'bar', BarConfig)\n")
    for module, needle in (("broken_plugin", "RuntimeError: boom"), ("clash_plugin", "registered twice")):
        proc = dr_train(["scale=smoke"], tmp_path, DR_PLUGINS=module, PYTHONPATH=str(tmp_path))
        assert proc.returncode == 2, proc.stderr[-2000:]
        assert f"cannot import plugin module {module!r}" in proc.stderr and needle in proc.stderr
        assert proc.stderr.strip().count("\n") == 0, proc.stderr


def test_an_outside_class_that_does_not_import_is_refused_before_any_record(tmp_path):
    (tmp_path / "bad_target.py").write_text(PLUGIN.replace("ScaledGlobal, label", "'no_such_module_zz:Thing', label"))
    conf = tmp_path / "c" / "reward"
    conf.mkdir(parents=True)
    (conf / "scaled_global.yaml").write_text("defaults:\n  - /schema/reward/scaled_global@_here_\n  - _self_\n")
    proc = dr_train(["--config-dir", str(tmp_path / "c"), "reward=scaled_global", "approximator=none", "scale=smoke"],
                    tmp_path, DR_PLUGINS="bad_target", PYTHONPATH=str(tmp_path))
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "option 'scaled_global': its class 'no_such_module_zz:Thing' cannot be loaded" in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and not (tmp_path / "mlflow.db").exists()


def test_a_user_file_with_a_shipped_name_is_named_as_ignored(tmp_path):
    mine = tmp_path / "mine" / "domain"
    mine.mkdir(parents=True)
    (mine / "bar.yaml").write_text("defaults:\n  - /schema/domain/bar@_here_\n  - _self_\nn_agents: 7\n")
    proc = dr_train(["--config-dir", str(tmp_path / "mine"), "--cfg", "job"], tmp_path)
    assert proc.returncode == 0
    assert f"warning: {tmp_path / 'mine'}/domain/bar.yaml has the name of a shipped config" in proc.stderr
    assert "n_agents: 1000" in proc.stdout  # what Hydra does: the shipped file wins
