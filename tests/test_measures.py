"""Factoredness and learnability sampling (difference_rewards.measures)."""
import subprocess
import sys

import numpy as np
import pytest
import torch
from mlflow.tracking import MlflowClient

from conftest import dr_train
from difference_rewards.domains.bar import BarDomain, global_from_attendance
from difference_rewards.domains.configs import RoverConfig
from difference_rewards.domains.rover import RoverDomain, step_difference, step_reward
from difference_rewards.config import ConfigError
from difference_rewards.measures.bar import measure_bar
from difference_rewards.measures.configs import MeasureConfig
from difference_rewards.measures.rover import Approximation, measure_rover, rover_sensors, sample_terms


def _rover(**kw):
    return RoverDomain(RoverConfig(**kw), dtype=torch.float64)


@pytest.mark.parametrize("radius", [None, 6.0])
def test_rover_sample_terms_equal_the_simulator(radius):
    dom = _rover(n_rovers=7, n_pois=9, world_size=20.0, radius=radius)
    g = torch.Generator().manual_seed(3)
    R, C, N, M = 2, 50, 7, 9
    pos = torch.rand(R, C, N, 2, generator=g, dtype=torch.float64) * 20
    poi_pos = torch.rand(R, C, M, 2, generator=g, dtype=torch.float64) * 20
    poi_val = 1 + torch.rand(R, C, M, generator=g, dtype=torch.float64)
    i = torch.randint(N, (R, C), generator=g)
    sel = i[..., None, None].expand(-1, -1, 1, 2)
    new = dom.move(torch.gather(pos, 2, sel), torch.randn(R, C, 1, 2, generator=g, dtype=torch.float64))
    others = dom.move(pos, torch.randn(R, C, N, 2, generator=g, dtype=torch.float64)).scatter(
        2, sel, torch.gather(pos, 2, sel))
    t = sample_terms(dom, pos, i, new, others, poi_pos, poi_val)
    for k, p in enumerate((pos, pos.scatter(2, sel, new), others)):
        G = step_reward(p, poi_pos, poi_val, 1.0, radius)
        D = torch.gather(step_difference(p, poi_pos, poi_val, 1.0, radius), 2, i[..., None])[..., 0]
        torch.testing.assert_close(t["G"][k], G, rtol=1e-4, atol=1e-6)
        torch.testing.assert_close(t["D"][k], D, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(t["dG"], t["G"][1] - t["G"][0], rtol=1e-4, atol=1e-6)
    assert (t["dG"] == 0).any()  # a rover nobody has as nearest changes nothing, exactly


def test_rover_sensors_of_one_rover_equal_the_simulator():
    dom = _rover(n_rovers=6, n_pois=5, world_size=15.0, sensor_radius=5.0)
    g = torch.Generator().manual_seed(1)
    pos = torch.rand(2, 30, 6, 2, generator=g, dtype=torch.float64) * 15
    poi_pos = torch.rand(2, 5, 2, generator=g, dtype=torch.float64) * 15
    poi_val = torch.ones(2, 5, dtype=torch.float64)
    i = torch.randint(6, (2, 30), generator=g)
    full = dom.observe(pos, (poi_pos, poi_val))  # [R, B, N, 8]
    expected = torch.gather(full, 2, i[..., None, None].expand(-1, -1, 1, 8))[:, :, 0]
    got = rover_sensors(dom, pos, i, poi_pos[:, None].expand(2, 30, 5, 2), poi_val[:, None].expand(2, 30, 5))
    torch.testing.assert_close(got, expected)


def _check_controls(m):
    assert np.all(m.factoredness["G"] == 1.0)
    assert np.all(m.factoredness["D"] == 1.0)  # D is factored by construction
    assert np.all(m.factoredness["neg_G"] == 0.0)  # anti-aligned by construction
    assert np.all(np.abs(m.factoredness["noise"] - 0.5) < 0.02)
    assert np.all(m.learnability["D"] > 5 * m.learnability["G"])  # D filters the others out


def test_rover_controls_and_learnability():
    dom = _rover()
    params = torch.randn(2, 10, 3, 11 * 16 + 16 + 1, dtype=torch.float64) * 0.1
    m = measure_rover(dom, 20_000, [0, 1], Approximation(params, 16, "zero")).result("delta")
    _check_controls(m)
    assert m.factoredness["D_hat"].tolist() == [1.0, 1.0]  # frozen c: delta D_hat = delta G
    assert 0.3 < m.ties.mean() < 0.5  # a random rover is often nobody's nearest
    assert m.samples == 20_000


def test_bar_controls_and_taken_counterfactual():
    dom = BarDomain(200, 5, 4.0)
    rng = np.random.default_rng(0)
    table = rng.normal(size=(2, 200, 5)).astype(np.float32)
    m = measure_bar(dom, 40_000, [0, 1], table).result("delta")
    _check_controls(m)
    assert np.all(np.abs(m.factoredness["G_hat"] - 0.5) < 0.02)  # a random table knows nothing
    taken = measure_bar(dom, 40_000, [0, 1], table, counterfactual="taken").result("delta")
    assert np.all(taken.factoredness["D_hat"] < 0.9)  # G - G_hat(a_taken) moves with a_i


def test_bar_delta_G_equals_recomputed_G():
    """The per-night delta G equals G recomputed on the moved attendance."""
    dom = BarDomain(50, 4, 3.0)
    x0 = np.array([[20.0, 10, 15, 5]])
    a, b = np.array([1]), np.array([3])  # one agent from night 1 to night 3
    from difference_rewards.domains.bar import night_value

    dG = night_value(x0[0, 1] - 1, 3.0) - night_value(x0[0, 1], 3.0) + night_value(x0[0, 3] + 1, 3.0) - night_value(x0[0, 3], 3.0)
    x1 = x0.copy()
    x1[0, a] -= 1
    x1[0, b] += 1
    assert np.isclose(dG, global_from_attendance(x1, dom.capacity) - global_from_attendance(x0, dom.capacity))[0]


def test_sampling_is_reproducible_from_a_seed():
    dom = _rover(n_rovers=5, n_pois=5, world_size=15.0)
    params = torch.randn(1, 5, 2, 193, dtype=torch.float64) * 0.3
    approx = Approximation(params, 16, "actual")
    a = measure_rover(dom, 5_000, [7], approx).result("delta")
    b = measure_rover(dom, 5_000, [7], approx).result("delta")
    c = measure_rover(dom, 5_000, [8], approx).result("delta")
    assert a.metrics("approx_difference").keys() == b.metrics("approx_difference").keys()
    for k, v in a.metrics("approx_difference").items():
        np.testing.assert_array_equal(v, b.metrics("approx_difference")[k])
    assert a.factoredness["G_hat"] != c.factoredness["G_hat"]
    bar = BarDomain(100, 5, 4.0)
    t1 = measure_bar(bar, 3_000, [4]).result("literal")
    t2 = measure_bar(bar, 3_000, [4]).result("literal")
    assert t1.learnability["D"] == t2.learnability["D"]


def test_measure_config_is_validated():
    with pytest.raises(ConfigError, match="measure.reading"):
        MeasureConfig(reading="sideways").validate()
    with pytest.raises(ConfigError, match="measure.samples"):
        MeasureConfig(samples=-1).validate()


@pytest.mark.slow
def test_trained_run_logs_factoredness_and_dr_factoredness_remeasures(tmp_path, store):
    proc = dr_train(["domain=rover", "reward=approx_difference", "scale=smoke", "trials=2",
                     "measure.samples=4000", f"tracking.uri={store}", "tracking.experiment=fac"], tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    c = MlflowClient(store)
    run = c.search_runs([c.get_experiment_by_name("fac").experiment_id])[0]
    m = run.data.metrics
    for key in ("factoredness", "learnability", "factoredness/G", "factoredness/D", "factoredness/G_hat",
                "factoredness/seed_1", "learnability/D"):
        assert key in m, key
    assert m["factoredness/G"] == 1.0 and m["factoredness/D"] == 1.0
    assert m["factoredness"] == m["factoredness/G_hat"]  # an approximate run is judged by its G_hat
    step = max(x.step for x in c.get_metric_history(run.info.run_id, "G"))
    assert [x.step for x in c.get_metric_history(run.info.run_id, "factoredness")] == [step]
    # the command re-measures from the run's checkpoint and adds its points to the run
    cmd = [sys.executable, "-m", "difference_rewards.commands.factoredness", "--run", run.info.run_id, "--uri", store,
           "--samples", "3000", "--pois", "trial"]
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "G_hat" in out.stdout
    assert len(c.get_metric_history(run.info.run_id, "factoredness")) == 2
    assert c.get_run(run.info.run_id).data.tags["factoredness.pois"] == "trial"
    bad = subprocess.run([*cmd[:4], "0123456789abcdef0123456789abcdef", *cmd[5:]], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "0123456789abcdef" in bad.stderr


def test_visited_states_follow_the_trained_team():
    from difference_rewards.measures.rover import VisitedStates

    dom = _rover(n_rovers=4, n_pois=3, world_size=20.0, steps=5)
    g = torch.Generator().manual_seed(0)
    champion = torch.randn(2, 4, 8 * 16 + 16 + 16 * 2 + 2, generator=g, dtype=torch.float64)
    pois = (torch.rand(2, 3, 2, generator=g, dtype=torch.float64) * 20, torch.ones(2, 3, dtype=torch.float64))
    visited = VisitedStates(dom, champion, pois)
    pos = visited.draw(12, torch.Generator().manual_seed(1))  # 3 episodes of 5 steps, 12 kept
    assert pos.shape == (2, 12, 4, 2)
    first = pos[:, 0]  # after one step from the centre box: within box/2 + move limit of the centre
    assert ((first - 10).abs() <= 1.0 + 1.0 + 1e-9).all()
    steps = (pos[:, 1:5] - pos[:, 0:4]).norm(dim=-1)  # consecutive steps of one episode
    assert (steps <= 1.0 + 1e-9).all()
    m = measure_rover(dom, 3_000, [0, 1], trial_pois=pois, visited=visited).result("delta", prefix="visited/")
    assert m.factoredness["D"].tolist() == [1.0, 1.0]
    assert all(k.startswith("visited/") for k in m.metrics("difference"))


def test_dr_factoredness_refuses_an_unknown_run_and_zero_samples_in_one_line(tmp_path, store, capsys):
    from difference_rewards.commands.factoredness import main
    from difference_rewards.tracking.mlflow_store import client

    client(store)  # an existing, empty store: the run is what is missing
    for args, needle in ((["--run", "deadbeef"], "no such run in the store"),
                         (["domain=rover", "--samples", "0"], "--samples: must be > 0")):
        assert main(["--uri", store, *args]) == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err and err.strip().splitlines()[-1].startswith("error: "), err
