"""Tightly coupled rovers and D++ against slow, obviously-correct loops: G at coupling
k, D by removing the rover, D++ by adding copies of it (paper-notes, "Tight coupling"
and "D++")."""
import math
from fractions import Fraction

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from difference_rewards.config import check
from difference_rewards.config.compose import compose
from difference_rewards.domains import rover
from difference_rewards.domains.configs import RoverConfig
from difference_rewards.experiment import Experiment
from difference_rewards.options import ConfigError


def ref_delta(a, b, dmin):
    return max((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2, dmin * dmin)


def ref_step(rovers, pois, vals, dmin, radius, k):
    """A POI counts while k rovers within radius observe it: V / (mean of their k delta)
    (exact on Fractions)."""
    total = 0
    for j, p in enumerate(pois):
        near = sorted(ref_delta(p, r, dmin) for r in rovers
                      if radius is None or (r[0] - p[0]) ** 2 + (r[1] - p[1]) ** 2 <= radius * radius)
        if len(near) >= k:
            total += vals[j] / (sum(near[:k]) / k)
    return total


def ref_global(traj, pois, vals, dmin, radius, k, aggregate):
    if aggregate == "sum":
        return sum(ref_step(step, pois, vals, dmin, radius, k) for step in traj)
    return sum(max(ref_step(step, [p], [vals[j]], dmin, radius, k) for step in traj) for j, p in enumerate(pois))


def ref_escalation(d, dpp):
    """D++'s choice as paper-notes reads Algorithm 1, one rover at a time."""
    if not dpp or dpp[-1] <= d:
        return d
    previous = d
    for value in dpp:
        if value > previous:
            return value
        previous = value
    return d


def scenes(n):
    rng = np.random.default_rng(36)
    for trial in range(n):
        N, P, T, k = int(rng.integers(2, 7)), int(rng.integers(1, 5)), int(rng.integers(1, 4)), int(rng.integers(1, 5))
        traj = rng.uniform(0, 5, (T, N, 2))
        pois, vals = rng.uniform(0, 5, (P, 2)), rng.uniform(0.5, 2.0, P)
        traj[:, 1] = traj[:, 0]  # a tie: two rovers at one place
        if N > 3:
            traj[0, 3] = pois[0] + [0.2, 0.1]  # closer than delta_min
        yield trial, traj, pois, vals, k, (None, 2.5)[trial % 2], ("sum", "max")[trial // 2 % 2]


@pytest.mark.parametrize("trial, traj, pois, vals, k, radius, aggregate", list(scenes(24)))
def test_G_D_and_Dpp_match_brute_force(trial, traj, pois, vals, k, radius, aggregate):
    N = traj.shape[1]
    G = ref_global(traj, pois, vals, 1.0, radius, k, aggregate)
    assert rover.global_reward(traj, pois, vals, 1.0, radius, aggregate, coupling=k) == pytest.approx(G, rel=1e-12)
    D = rover.difference_rewards(traj, pois, vals, 1.0, radius, aggregate, coupling=k)
    partners = k + 1  # beyond k - 1, to check the copies' sums past the coupling too
    raw = [rover.dpp_rewards(traj, pois, vals, 1.0, radius, aggregate, coupling=k, partners=n, escalation=False)
           for n in range(1, partners + 1)]
    chosen = rover.dpp_rewards(traj, pois, vals, 1.0, radius, aggregate, coupling=k)
    for i in range(N):
        without = ref_global(np.delete(traj, i, axis=1), pois, vals, 1.0, radius, k, aggregate)
        assert D[i] == pytest.approx(G - without, abs=1e-10)
        dpp = []
        for n in range(1, partners + 1):
            copies = np.repeat(traj[:, i : i + 1], n, axis=1)
            added = ref_global(np.concatenate([traj, copies], axis=1), pois, vals, 1.0, radius, k, aggregate)
            dpp.append((added - G) / n)
            assert raw[n - 1][i] == pytest.approx(dpp[-1], abs=1e-10)
        assert chosen[i] == pytest.approx(ref_escalation(G - without, dpp[: k - 1]), abs=1e-10)


def exact(a):
    """A float array as nested lists of the Fractions its floats are."""
    return [exact(x) for x in a] if np.ndim(a) else Fraction(float(a))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("traj, pois, vals, dmin, radius, partners", [
    # integer-grid scenes (an adversarial test's) where D++(partners) equals D exactly, and
    # D (G less G without the rover) and D++ (G with copies less G) round apart
    ([[[1, 3], [3, 1], [3, 3], [2, 0]], [[1, 2], [2, 3], [2, 2], [2, 3]], [[3, 3], [2, 0], [2, 3], [2, 3]]],
     [[3, 3]], [1.7628737897156073], 0.5, None, 4),
    ([[[1, 1], [3, 2], [2, 2]], [[0, 3], [2, 0], [0, 2]]], [[3, 1], [3, 1], [1, 1]], [1, 1, 1], 1.0, 2.0, 2),
])
def test_a_tie_between_D_and_the_most_partners_goes_to_D_in_either_precision(dtype, traj, pois, vals, dmin, radius,
                                                                             partners):
    traj, pois, vals = (np.asarray(x, dtype) for x in (traj, pois, vals))
    chosen = rover.dpp_rewards(traj, pois, vals, dmin, radius, "max", coupling=2, partners=partners)
    t, p, v, dm = exact(traj), exact(pois), exact(vals), Fraction(float(dtype(dmin)))
    r = None if radius is None else Fraction(radius)
    G = ref_global(t, p, v, dm, r, 2, "max")
    ties = 0
    for i in range(traj.shape[1]):
        d = G - ref_global([[x for a, x in enumerate(step) if a != i] for step in t], p, v, dm, r, 2, "max")
        dpp = [(ref_global([step + [step[i]] * n for step in t], p, v, dm, r, 2, "max") - G) / n
               for n in range(1, partners + 1)]
        ties += dpp[-1] == d
        assert chosen[i] == pytest.approx(float(ref_escalation(d, dpp)), rel=1e-5 if dtype == np.float32 else 1e-12)
    assert ties >= 1  # the scene is a tie where rounding decided it


def test_a_small_real_rise_beside_a_large_G_elsewhere_still_escalates():
    """The rounding bound follows what each rover's D and D++ sum, not the whole G: here
    a POI worth 1e5 far off (G about 1e5) beside rover 3's D++(1) rise of 0.0105."""
    traj = np.array([[[1.5149778440816364, 4.5221252627322475], [3.312527039900041, 1.891173856161188],
                      [2.803251436858118, 2.1776621101003975], [3.2147269079107614, 2.5839033750983105],
                      [100.0, 100.2], [100.2, 100.0]]], np.float32)
    pois = np.array([[1.427860222222318, 4.898338031850231], [4.426398001679347, 3.7933707906931584],
                     [100.0, 100.0]], np.float32)
    vals = np.array([1.0, 1.0, 1e5], np.float32)
    chosen = rover.dpp_rewards(traj, pois, vals, 1.0, 4.0, "sum", coupling=2)
    t, p, v = exact(traj), exact(pois), exact(vals)
    G = ref_global(t, p, v, 1, 4, 2, "sum")
    d = G - ref_global([[x for a, x in enumerate(step) if a != 3] for step in t], p, v, 1, 4, 2, "sum")
    dpp = ref_global([step + [step[3]] for step in t], p, v, 1, 4, 2, "sum") - G
    assert dpp - d > Fraction(1, 100) and chosen[3] == pytest.approx(float(dpp), rel=1e-5)


def test_coupling_one_is_the_loosely_coupled_domain_and_dpp_is_D_there():
    rng = np.random.default_rng(1)
    traj, pois, vals = rng.uniform(0, 6, (4, 5, 2)), rng.uniform(0, 6, (3, 2)), rng.uniform(0.5, 2, 3)
    for aggregate in ("sum", "max"):
        d = rover.difference_rewards(traj, pois, vals, 1.0, 3.0, aggregate)
        assert np.array_equal(rover.difference_rewards(traj, pois, vals, 1.0, 3.0, aggregate, coupling=1), d)
        assert np.array_equal(rover.dpp_rewards(traj, pois, vals, 1.0, 3.0, aggregate, coupling=1), d)


def test_a_lone_rover_at_coupling_two_gets_nothing_from_D_and_its_partner_from_Dpp():
    traj = np.array([[[1.0, 1.0], [20.0, 20.0]]])  # T=1: rover 0 beside the POI, rover 1 far off
    pois, vals = np.array([[1.5, 1.0]]), np.array([1.0])
    assert rover.global_reward(traj, pois, vals, 1.0, 4.0, coupling=2) == 0.0
    np.testing.assert_array_equal(rover.difference_rewards(traj, pois, vals, 1.0, 4.0, coupling=2), [0.0, 0.0])
    # one copy of rover 0 completes the pair: V / mean(delta) = 1 / 1 (delta_min), over 1 partner
    np.testing.assert_allclose(rover.dpp_rewards(traj, pois, vals, 1.0, 4.0, coupling=2), [1.0, 0.0])


def test_dpp_in_float32_escalates_past_partners_that_change_nothing():
    """One copy of rover 2 changes no POI's k = 3 nearest, two complete them: D++ is
    D++(2), in float32 (the engines') as in float64. A rise of rounding noise at one
    copy is no rise (it once stopped the escalation there, at about 0)."""
    traj = torch.tensor([[[0.12128390371799469, 0.018278444185853004], [4.148390769958496, 2.0013668537139893],
                          [2.810304641723633, 3.0731914043426514], [1.6811857223510742, 0.7684564590454102],
                          [3.11518931388855, 1.7145205736160278]],
                         [[4.283230304718018, 4.008907318115234], [3.0100977420806885, 3.5847463607788086],
                          [4.6947712898254395, 3.4326601028442383], [0.6981695294380188, 0.995771586894989],
                          [1.216951608657837, 2.9359936714172363]]])
    poi, val = torch.tensor([[0.5703223943710327, 4.973249435424805]]), torch.ones(1)
    kw = dict(delta_min=1.0, radius=4.0, aggregate="sum", coupling=3)
    for dtype in (torch.float32, torch.float64):
        args = (traj.to(dtype), poi.to(dtype), val.to(dtype))
        one = rover.dpp_rewards(*args, partners=1, escalation=False, **kw)
        two = rover.dpp_rewards(*args, partners=2, escalation=False, **kw)
        assert rover.difference_rewards(*args, **kw)[2] == 0 and one[2] == 0 and two[2] > 0.05
        assert rover.dpp_rewards(*args, **kw)[2] == two[2]


def test_the_domains_hot_path_equals_the_pure_functions_when_coupled():
    cfg = RoverConfig(n_rovers=6, n_pois=4, world_size=6.0, radius=3.0, sensor_radius=2.5, coupling=3)
    dom = rover.RoverDomain(cfg, dtype=torch.float64)
    g = [torch.Generator().manual_seed(s) for s in (0, 1)]
    pois = dom.draw_pois(g)
    traj = dom.draw_starts(g, 3)[:, :, None] + torch.randn(2, 3, 5, 6, 2, dtype=torch.float64, generator=g[0])
    pp, pv = pois[0][:, None], pois[1][:, None]
    out = dom.evaluate(traj[:, :, 0], pois)
    torch.testing.assert_close(out.G, rover.step_reward(traj[:, :, 0], pp, pv, 1.0, 3.0, coupling=3))
    torch.testing.assert_close(dom.difference(out), rover.step_difference(traj[:, :, 0], pp, pv, 1.0, 3.0, coupling=3))
    torch.testing.assert_close(dom.episode_dpp(traj, pois),
                               rover.dpp_rewards(traj, pp[:, :, None], pv[:, :, None], 1.0, 3.0, coupling=3))


@pytest.mark.parametrize("overrides, field, words", [
    (["domain.coupling=0"], "domain.coupling", ">= 1"),
    (["domain.coupling=11"], "domain.coupling", "at most n_rovers (10)"),
    (["domain.coupling=2", "measure.samples=1000"], "measure.samples", "coupling 1"),
    (["domain=bar", "reward=dpp"], "reward", "works on domain ['rover']"),
    (["reward=dpp", "reward.partners=0"], "reward.partners", "> 0"),
    (["reward=dpp", "reward.partners=10"], "reward.partners", "at most n_rovers - 1 (9)"),
    (["reward=dpp", "domain.n_rovers=1", "reward.partners=1"], "reward.partners", "at most n_rovers - 1 (0)"),
    (["domain.coupling=2", "learner.engine=fused"], "learner.engine", "loosely coupled"),
])
def test_a_coupled_config_a_part_cannot_serve_is_refused_before_compute(overrides, field, words):
    base = [] if overrides[0].startswith("domain=") else ["domain=rover"]
    with pytest.raises(ConfigError) as e:
        check(compose([*base, *overrides]))
    assert e.value.field == field and words in str(e.value)


def test_the_coupling_option_leaves_earlier_runs_digests_alone():
    cfg = compose(["domain=rover", "scale=smoke"])
    same = compose(["domain=rover", "scale=smoke", "domain.coupling=1"])
    other = compose(["domain=rover", "scale=smoke", "domain.coupling=2"])
    assert check(cfg).digest == check(same).digest != check(other).digest
    assert "coupling" not in OmegaConf.to_yaml(cfg.domain) or cfg.domain.coupling == 1


@pytest.mark.parametrize("reward", ["dpp", "learned_difference"])
def test_coupled_runs_train_and_the_same_seed_gives_the_same_metrics(reward, tmp_path):
    over = ["domain=rover", f"reward={reward}", "scale=smoke", "trials=2", "domain.coupling=2", "domain.radius=4",
            "learner.generations=4", "log_every=2", "measure.selection_teams=2", "progress=off"]
    runs = [Experiment(compose(over)).run() for _ in range(2)]
    a, b = ({**{k: r.final(k) for k in r.curve}, **r.measured} for r in runs)
    assert runs[0].engine.startswith("eager (domain.coupling=2")
    assert set(a) >= {"G", "selection/G", "selection/D", "selection/Dpp"}
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert np.isfinite(a["G"]).all()


@pytest.mark.parametrize("engine", ["eager", "fused"])
def test_dpp_with_no_partner_to_add_runs_Ds_runs_bit_for_bit(engine):
    over = ["domain=rover", "scale=smoke", "trials=2", "learner.generations=6", "log_every=2", "progress=off",
            f"learner.engine={engine}"]
    d, dpp = (Experiment(compose([*over, f"reward={r}"])) for r in ("difference", "dpp"))
    # one generation's fitness of every member: D's step sums, not the same values summed another way
    (*_, fd, _, _, _), (*_, fp, _, _, _) = (e.build()[-1].candidates() for e in (d, dpp))
    assert torch.equal(fd, fp) and fd.abs().sum() > 0
    d, dpp = d.run(), dpp.run()
    assert d.engine == dpp.engine and d.engine.startswith(engine)
    np.testing.assert_array_equal(np.asarray(d.curve["G"]), np.asarray(dpp.curve["G"]))
    # one partner at coupling 1 is D++ proper: scored on the episode, on the eager path
    with pytest.raises(ConfigError, match="learner.engine=fused cannot run with reward=dpp"):
        check(compose([*over[:-1], "learner.engine=fused", "reward=dpp", "reward.partners=1"]))
