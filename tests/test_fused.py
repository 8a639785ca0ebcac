"""The fused rover kernel (difference_rewards/fused) against the eager torch reference.

Both engines draw every random number from the same torch generators, so from one
seed they run the same teams from the same starts; what may differ is float32
rounding (tanh, sums in another order), so values agree to a tolerance and the
picks are equal. Rounding differences grow along an episode (a policy's tanh and
the 1/d^2 terms amplify them): measured as the largest relative fitness difference
of 12 teams of 10 rovers, 8e-6 after 1 step, 3.5e-5 after 8, 2.2e-3 after 25. So
the strict checks run 6-step episodes, and the paper's 25 steps are checked on the
generation's mean fitness. Over many generations the two trajectories drift apart at that
rounding level (selection is chaotic), which is why the pinned metrics of
test_pinned_metrics.py name the eager engine.
"""
import gc
import os
import subprocess
import sys
import weakref

import numpy as np
import pytest
import torch

from conftest import compose
from difference_rewards import Experiment
from difference_rewards.config import ConfigError, to_config, validate
from difference_rewards.fused import build
from difference_rewards.learners.ccea import top_m
from difference_rewards.nets import take_rows

BASE = ["experiment=rover10_paper", "trials=2", "seed=5", "tracking.enabled=false", "progress=off",
        "learner.population_size=6", "domain.steps=6"]
SETTINGS = {
    "G": ["reward=global", "approximator=none"],
    "D": ["reward=difference", "approximator=none"],
    "D_hat": ["reward=approx_difference"],
    "D_hat population, actual state": ["reward=approx_difference", "approximator.scope=population",
                                       "approximator.counterfactual_state=actual"],
    "D_hat radius, axis clip, 3 rovers": ["reward=approx_difference", "domain.radius=6", "domain.sensor_radius=4",
                                          "domain.move_clip=axis", "domain.n_rovers=3", "domain.n_pois=5"],
    "D_hat local, before": ["reward=approx_difference", "approximator.signal=local", "approximator.subtract=before"],
    "D_hat local, after, population": ["reward=approx_difference", "approximator.signal=local",
                                       "approximator.scope=population"],
    "D_hat before, population, actual": ["reward=approx_difference", "approximator.subtract=before",
                                          "approximator.scope=population", "approximator.counterfactual_state=actual"],
    "D_hat local, after, actual": ["reward=approx_difference", "approximator.signal=local",
                                   "approximator.counterfactual_state=actual"],
    "D 1 rover, 17 teams": ["reward=difference", "approximator=none", "domain.n_rovers=1",
                            "learner.population_size=17"],
    "G, action noise": ["reward=global", "approximator=none", "learner.action_noise=0.5"],
    "D_hat local, population, action noise": ["reward=approx_difference", "approximator.signal=local",
                                              "approximator.scope=population", "learner.action_noise=0.3"],
    "D_hat, action noise, axis clip": ["reward=approx_difference", "learner.action_noise=2.0",
                                       "domain.move_clip=axis"],
    "critic max, population": ["reward=fitness_critic", "approximator.scope=population"],
    "critic mean, individual": ["reward=fitness_critic", "reward.aggregate=mean"],
    "critic max, individual, noise, 3 rovers": ["reward=fitness_critic", "learner.action_noise=0.5",
                                                "domain.n_rovers=3", "domain.n_pois=4"],
}


def learners(over):
    out = []
    for engine in ("eager", "fused"):
        cfg = to_config(compose(BASE + over + [f"learner.engine={engine}"]))
        out.append(Experiment(cfg).build())
    return out


@pytest.mark.parametrize("name", list(SETTINGS))
def test_a_generation_matches_the_eager_reference(name):
    (_, ae, _, le), (_, af, _, lf) = learners(SETTINGS[name])
    assert le.engine.startswith("eager") and lf.engine == "fused"
    for gen in range(2):
        me, mf = le.generation_step(measure=True), lf.generation_step(measure=True)
        for key in ("fitness", "team_fitness", "G_team"):
            torch.testing.assert_close(lf.last[key], le.last[key], rtol=1e-4, atol=1e-4, msg=f"{name}: {key}")
        assert torch.equal(lf.last["keep"], le.last["keep"]), f"{name}: survivors differ in generation {gen}"
        assert torch.equal(lf.pop, le.pop), f"{name}: the mutations differ in generation {gen}"
        assert me.keys() == mf.keys()
        for key in me:
            torch.testing.assert_close(mf[key], me[key], rtol=1e-4, atol=1e-4, msg=f"{name}: {key}")
        if ae is not None:
            torch.testing.assert_close(af.params, ae.params, rtol=1e-3, atol=1e-4)
            assert af.take_mse() == pytest.approx(ae.take_mse(), rel=1e-4)
        torch.testing.assert_close(lf.pop, le.pop)  # survivors and mutations: identical
        torch.testing.assert_close(lf.evaluate_champion(), le.evaluate_champion(), rtol=1e-4, atol=1e-4)


def test_full_length_episodes_agree_on_average():
    base = [o for o in BASE if not o.startswith("domain.steps")] + ["learner.population_size=25"]
    runs = [Experiment(to_config(compose(base + ["reward=approx_difference", f"learner.engine={e}"]))).build()[3]
            for e in ("eager", "fused")]
    (me, mf) = (learner.generation_step(measure=True) for learner in runs)
    for key in ("fitness_mean", "D_hat_error"):
        torch.testing.assert_close(mf[key], me[key], rtol=1e-3, atol=0)


def test_selection_and_mutation_indices_equal_torch():
    (_, _, _, le), (_, _, _, lf) = learners(SETTINGS["G"])
    g = torch.Generator().manual_seed(0)
    for trial in range(20):
        fitness = torch.randn(2, 3, 12, generator=g).round()  # many ties
        if trial % 3 == 0:
            fitness[0, 1, 4] = float("nan")
            fitness[1, 0, :5] = float("-inf")
        greedy = torch.rand(2, 3, 6, generator=g) > 0.3
        keys = torch.rand(2, 3, 6, 12, generator=g)
        # the eager loop, with the same draws
        taken = torch.zeros_like(fitness, dtype=torch.bool)
        picks = []
        for slot in range(6):
            best = fitness.masked_fill(taken, float("-inf")).argmax(-1)
            rand = keys[:, :, slot].masked_fill(taken, -1.0).argmax(-1)
            pick = torch.where(greedy[:, :, slot], best, rand)
            taken.scatter_(-1, pick.unsqueeze(-1), True)
            picks.append(pick)
        assert torch.equal(lf.fused.select(fitness, greedy, keys), torch.stack(picks, -1))
    for shape, m in (((3, 7, 25, 178), 10), ((2, 5, 1), 1), ((4, 178), 178)):
        u = torch.rand(*shape, generator=g)
        assert torch.equal(lf.fused.top_m(u, m), u.topk(m, dim=-1).indices)
        # tied draws: both engines take the largest first and, among equals, the lower index
        tied = (u * 6).floor() / 6
        order = sorted(range(shape[-1]), key=lambda j: (-float(tied.reshape(-1, shape[-1])[0, j]), j))[:m]
        assert torch.equal(lf.fused.top_m(tied, m), top_m(tied, m))
        assert top_m(tied, m).reshape(-1, m)[0].tolist() == order
    for u, m in ((torch.rand(2, 3), 4), (torch.rand(2, 3), 0), (torch.rand(2, 3, dtype=torch.float64), 2)):
        with pytest.raises(ValueError, match="top_m takes float32 rows and 0 < m <= 3"):
            lf.fused.top_m(u, m)  # not left to read out of the row or misread the floats


def test_the_generations_bookkeeping_in_c_is_the_eager_learners_bitwise():
    """ccea_ops.c's mutation, successor approximators, starts, member fitness, survivors
    and champion equal the eager learner's from the same generator states: noise * std
    + weight and the starts round as torch's float32 operations do, and a greedy draw
    at exactly float32(epsilon) counts as greedy, as torch's >= in float32 says."""
    (_, ae, _, le), (_, _, _, lf) = learners(SETTINGS["D_hat"] + ["learner.epsilon=0.7", "learner.mutation_std=0.3",
                                                                  "domain.start_box=3.3"])
    R, N, k, P = le.pop.shape
    u, z, rest, _ = lf.fused._draw()
    pop2 = torch.cat([le.pop, le.mutate(le.pop)], dim=2)  # the eager draws, in the eager order
    ae.extend(torch.arange(k).expand(R, N, k))
    team_keys, starts = le._uniform(N, 2 * k), le.domain.draw_starts(le.gens, 2 * k)
    greedy_u, pick_keys = le._uniform(N, k), le._uniform(N, k, 2 * k)
    pop2_c, params2_c, starts_c = lf.fused.prepare(u, z, rest)
    assert not torch.equal(pop2[:, :, k:], pop2[:, :, :k])
    assert torch.equal(pop2_c, pop2) and torch.equal(params2_c, ae.params) and torch.equal(starts_c, starts)
    head = N * 2 * k + 2 * k * N * 2
    assert torch.equal(rest[:, :N * 2 * k].view(R, N, 2 * k), team_keys)
    assert torch.equal(rest[:, head:head + N * k].view(R, N, k), greedy_u)
    assert torch.equal(rest[:, head + N * k:].view(R, N, k, 2 * k), pick_keys)
    greedy_u[0, :, :3] = torch.tensor(0.7)  # float32(0.7) < 0.7
    rest[:, head:head + N * k] = greedy_u.view(R, -1)
    perm = torch.argsort(team_keys, dim=-1)
    g = torch.Generator().manual_seed(3)
    team_fitness = torch.randn(R, N, 2 * k, generator=g).round()  # ties
    team_fitness[0, 1, 3], team_fitness[1, 0, :4] = float("nan"), float("-inf")
    fitness, keep, pop_new, params_new, champion = lf.fused.finish(team_fitness, perm, rest, pop2_c, params2_c)
    fit_ref = torch.empty(R, N, 2 * k).scatter_(2, perm, team_fitness)
    torch.testing.assert_close(fitness, fit_ref, rtol=0, atol=0, equal_nan=True)
    draws = iter([greedy_u, pick_keys])
    le._uniform = lambda *shape: next(draws)
    keep_ref = le.select(fit_ref)
    assert torch.equal(keep, keep_ref) and torch.equal(pop_new, take_rows(pop2, keep_ref))
    assert torch.equal(params_new, take_rows(ae.params, keep_ref))
    assert torch.equal(champion, take_rows(pop2, fit_ref.argmax(-1, keepdim=True)).squeeze(2))


def test_tied_team_keys_take_torchs_order_of_the_teams():
    """The C sort of the team keys is used only where they are distinct; equal keys
    (about once in 1,400 generations of 10 populations of 50) get torch.argsort's order,
    which for more than 16 keys is not the stable one."""
    (_, _, _, le), (_, _, _, lf) = learners(SETTINGS["D_hat"] + ["learner.population_size=25"])
    for _ in range(2):  # distinct keys, sorted in C
        le.generation_step(), lf.generation_step()
        assert torch.equal(lf.last["perm"], le.last["perm"])
    R, N, k, _ = lf.pop.shape
    draw, keys = lf.fused._draw, []

    def tied():
        u, z, rest, noise = draw()
        rest[:, :N * 2 * k] = (rest[:, :N * 2 * k] * 4).floor() / 4
        keys.append(rest[:, :N * 2 * k].view(R, N, 2 * k).clone())
        return u, z, rest, noise

    lf.fused._draw = tied
    lf.generation_step()
    assert torch.equal(lf.last["perm"], torch.argsort(keys[0], dim=-1))
    stable = torch.from_numpy(np.argsort(keys[0].numpy(), axis=-1, kind="stable"))
    assert not torch.equal(lf.last["perm"], stable)


def test_the_engine_is_chosen_and_reported():
    auto = Experiment(to_config(compose(BASE + ["domain.aggregate=max", "reward=global", "approximator=none"])))
    assert auto.build()[3].engine == "eager (domain.aggregate=max)"
    with pytest.raises(ConfigError, match="learner.engine=fused.*domain.aggregate=max"):
        validate(to_config(compose(BASE + ["domain.aggregate=max", "learner.engine=fused"])))
    with pytest.raises(ConfigError, match="learner.engine"):
        validate(to_config(compose(BASE + ["learner.engine=turbo"])))
    result = Experiment(to_config(compose(BASE + ["learner.generations=2", "log_every=1"]))).run()
    assert result.engine == "fused" and result.threads.startswith("1 (")


def test_no_compiler_falls_back_to_eager_and_says_why(tmp_path):
    """A fresh cache and no compiler: the run goes on, eager, and names the reason."""
    code = ("from conftest import compose; from difference_rewards import Experiment; "
            "from difference_rewards.config import to_config; "
            f"r = Experiment(to_config(compose({BASE + ['learner.generations=2', 'log_every=1']!r}))).run(); "
            "print(r.engine); print(r.curve['G'][-1])")
    outs = {}
    for name, env in (("none", {"CC": "/nonexistent-cc", "PATH": str(tmp_path)}), ("off", {"DR_FUSED": "0"})):
        full = {**os.environ, "DR_KERNEL_CACHE": str(tmp_path / "cache"), **env}
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=full,
                              cwd=os.path.dirname(__file__), timeout=300)
        assert proc.returncode == 0, proc.stderr
        outs[name] = proc.stdout.splitlines()
    assert outs["none"][0] == "eager (no C compiler (set CC, or install gcc))"
    assert outs["off"][0] == "eager (disabled by DR_FUSED=0)"
    assert outs["none"][1] == outs["off"][1]  # the eager path is deterministic
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())


def test_concurrent_first_builds_leave_one_library(tmp_path):
    env = {**os.environ, "DR_KERNEL_CACHE": str(tmp_path)}
    code = "from difference_rewards.fused.build import load; load('rover_episode'); print('ok')"
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(3)]
    assert [p.communicate(timeout=300)[0].strip() for p in procs] == ["ok"] * 3
    files = sorted(p.name for p in tmp_path.iterdir())
    assert len(files) == 1 and files[0].startswith("rover_episode-") and files[0].endswith(".so"), files


def test_same_seed_same_metrics_on_the_fused_engine():
    over = BASE + ["reward=approx_difference", "learner.generations=6", "log_every=2"]
    a, b = (Experiment(to_config(compose(over))).run() for _ in range(2))
    assert a.engine == b.engine == "fused"
    for key in a.curve:
        np.testing.assert_array_equal(np.stack(a.curve[key]), np.stack(b.curve[key]))
    assert build.cache_dir().exists()


# 2k = 6 teams a trial: blocks of 8 lanes hold the teams of two trials
PACKED = {
    "D_hat, measured": ["reward=approx_difference", "log_every=1"],
    # a torch mean over [T, R] rounded a trial's D_hat_error differently by R here
    "D_hat, measured, 3 rovers, small world": ["reward=approx_difference", "log_every=1", "domain.n_rovers=3",
                                               "domain.n_pois=4", "domain.world_size=1.01", "domain.start_box=1.0",
                                               "learner.population_size=4", "domain.steps=25"],
    "D, action noise": ["reward=difference", "approximator=none", "learner.action_noise=0.5"],
    "critic max, individual": ["reward=fitness_critic"],
    "D_hat population": ["reward=approx_difference", "approximator.scope=population"],
}


@pytest.mark.parametrize("name", list(PACKED))
def test_trials_that_share_lanes_run_as_each_trial_alone(name):
    over = ["experiment=rover10_paper", "tracking.enabled=false", "progress=off", "learner.population_size=3",
            "domain.steps=5", "learner.generations=4", *PACKED[name]]
    batched = Experiment(to_config(compose(over + ["trials=3", "seed=5"]))).run()
    assert batched.engine == "fused"
    for j in range(3):
        alone = Experiment(to_config(compose(over + ["trials=1", f"seed={5 + j}"]))).run()
        for key in alone.curve:
            if key != "approx_mse":  # pooled over a job's trials
                np.testing.assert_array_equal(np.stack(batched.curve[key])[:, j], np.stack(alone.curve[key])[:, 0],
                                              err_msg=f"{key} of trial {j}")
        for key in alone.state:
            if np.ndim(alone.state[key]):  # each trial's networks, approximators and POIs
                np.testing.assert_array_equal(batched.state[key][j], alone.state[key][0], err_msg=f"{key} of trial {j}")


@pytest.mark.parametrize("over", [["experiment=rover10_paper", "reward=approx_difference", "trials=2"],
                                  ["experiment=bar_paper", "trials=2"]], ids=["rover", "bar"])
def test_a_finished_learner_and_its_kernel_are_freed_without_the_cycle_collector(over):
    # a sweep worker runs job after job: a learner kept alive by a reference cycle until a
    # full collection grew a worker by 13 MB a job, until loky restarted it as leaking
    cfg = to_config(compose(over + ["tracking.enabled=false", "progress=off"]))
    gc.collect()
    gc.disable()
    try:
        built = Experiment(cfg).build()
        learner = built[-1]
        assert learner.engine == "fused"
        if hasattr(learner, "generation_step"):
            learner.generation_step(True)
        freed = weakref.ref(learner), weakref.ref(learner.fused)
        del built, learner
        assert [ref() for ref in freed] == [None, None]
    finally:
        gc.enable()


BAR = ["experiment=bar_paper", "trials=3", "seed=11", "learner.steps=700", "log_every=100",
       "tracking.enabled=false", "progress=off"]
BAR_SETTINGS = {
    "G": ["reward=global", "approximator=none"],
    "D": ["reward=difference", "approximator=none", "learner.ema=algorithm2", "learner.alpha=0.9"],
    "D_hat default": ["reward=approx_difference"],
    "D_hat taken": ["reward=approx_difference", "approximator.counterfactual=taken", "approximator.ema=algorithm2",
                    "approximator.alpha=0.9"],
    "D_hat expected, no exploration": ["reward=approx_difference", "approximator.counterfactual=expected",
                                       "learner.epsilon=0", "domain.n_agents=37", "domain.n_nights=3"],
    # tables start at exactly 0: every greedy choice begins as a tie; 2 and 3 nights
    # make the greedy entry and its runner-up trade places often
    "G, ties, 2 nights": ["reward=global", "approximator=none", "learner.tie_break=0", "domain.n_nights=2",
                          "domain.n_agents=41", "learner.epsilon=0.3"],
    "D, ties, 3 nights": ["reward=difference", "approximator=none", "learner.tie_break=0", "domain.n_nights=3",
                          "domain.n_agents=29", "learner.epsilon=0.5", "learner.alpha=0.5"],
}


@pytest.mark.parametrize("name", list(BAR_SETTINGS))
def test_bar_steps_match_the_numpy_reference_exactly(name):
    """The bar kernel rounds as numpy does: equal tables, and G to an ulp (numpy's
    SIMD exp). Not covered bitwise: the ``expected`` counterfactual of an exploring
    policy sums K float32 products in another order than numpy's einsum (equal to
    1e-8 per step, then the greedy choices drift apart), so its case has epsilon 0."""
    runs = {e: Experiment(to_config(compose(BAR + BAR_SETTINGS[name] + [f"learner.engine={e}"]))).run()
            for e in ("eager", "fused")}
    assert runs["fused"].engine == "fused" and runs["eager"].engine.startswith("eager")
    np.testing.assert_array_equal(runs["fused"].state["learner/V"], runs["eager"].state["learner/V"])
    for key in runs["eager"].curve:
        np.testing.assert_allclose(np.stack(runs["fused"].curve[key]), np.stack(runs["eager"].curve[key]),
                                   rtol=1e-6, atol=1e-12, err_msg=f"{name}: {key}")


@pytest.mark.parametrize("name", ["D", "D_hat default", "D_hat taken", "G, ties, 2 nights"])
def test_the_scalar_kernels_match_the_reference_too(name, monkeypatch):
    """Where the CPU has no AVX-512 the kernels run their scalar loops, built here with
    DR_SIMD=0: the same tables as numpy's, and numpy's uniforms."""
    import ctypes

    from difference_rewards.fused.uniforms import uniform_filler

    monkeypatch.setenv("DR_SIMD", "0")
    build.load.cache_clear()
    try:
        lib = build.load("bar_steps")
        lib.dr_bar_ema.restype = ctypes.c_int32
        one = ctypes.c_float(0.0)
        assert lib.dr_bar_ema(ctypes.c_int64(1), ctypes.byref(one), ctypes.byref(one), ctypes.c_float(0.1),
                              ctypes.c_float(0.9), 0, 1, ctypes.byref(one)) == 0, "not the scalar build"
        runs = {e: Experiment(to_config(compose(BAR + BAR_SETTINGS[name] + [f"learner.engine={e}"]))).run()
                for e in ("eager", "fused")}
        assert runs["fused"].engine == "fused"
        np.testing.assert_array_equal(runs["fused"].state["learner/V"], runs["eager"].state["learner/V"])
        got, want = np.empty(1001, np.float32), np.empty(1001, np.float32)
        uniform_filler()(np.random.default_rng(5), got)
        np.random.default_rng(5).random(out=want, dtype=np.float32)
        np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))
    finally:
        build.load.cache_clear()


def test_the_bar_kernel_never_picks_a_night_outside_the_row():
    """u * K / epsilon beyond float32 (validation keeps it finite; forced here) with
    u = 0, which a run draws once in 2^24 numbers: inf * 0 is NaN, whose integer is
    negative. The kernel clamps the random night into the row instead of writing
    outside the table."""
    cfg = to_config(compose(BAR + BAR_SETTINGS["G"] + ["learner.epsilon=1e-30", "domain.n_agents=40",
                                                        "learner.steps=64", "log_every=64"]))
    _, _, _, learner = Experiment(cfg).build()
    learner.fused.base["scale"] = float("inf")
    learner.fused.fill = lambda rng, out: out.fill(0.0)  # every agent explores, at u = 0
    before = learner.V.copy()
    learner.run(64, 64, lambda step, metrics: None)
    assert np.isfinite(learner.V).all() and set(np.unique(learner._greedy)) <= set(range(learner.V.shape[-1]))
    # night 0 (the clamp's) is the only one taken
    assert (learner.V[:, :, 1:] == before[:, :, 1:]).all() and (learner.V[:, :, 0] != before[:, :, 0]).all()


def _float32s(bits):
    return np.asarray(bits, dtype=np.uint32).view(np.float32)


@pytest.mark.parametrize("alpha", [0.1, 0.9, 0.5, 1.0, 0.3183099])
def test_the_kernels_tiny_value_arithmetic_rounds_as_numpys_float32(alpha):
    """The bar kernel computes updates of tiny values scaled by 2^64 (the CPU's subnormal
    path is ~100x slower); the results must be numpy's float32 ones, bit for bit, for
    every exponent, signed zeros, huge and non-finite values included."""
    import ctypes

    lib = build.load("bar_steps")
    f32 = ctypes.POINTER(ctypes.c_float)
    lib.dr_bar_ema.argtypes = [ctypes.c_int64, f32, f32, ctypes.c_float, ctypes.c_float, ctypes.c_int32,
                               ctypes.c_int32, f32]
    lib.dr_bar_ema.restype = ctypes.c_int32
    rng = np.random.default_rng(7)
    n = 200_000
    sign = rng.integers(0, 2, n, dtype=np.uint32) << 31

    def draw(max_exp, min_exp=0):  # bit patterns: every exponent in [min_exp, max_exp), random mantissas
        return sign[rng.permutation(n)] | (rng.integers(min_exp, max_exp, n, dtype=np.uint32) << 23) | \
            rng.integers(0, 1 << 23, n, dtype=np.uint32)

    edge = np.array([0, 1 << 31, 1, (1 << 31) | 1, 0x7FFFFF, 0x800000, 0x80800000, (17 << 23) - 1, 17 << 23,
                     (16 << 23) | 0x7FFFFF, 0x3F800000, 0x00400000, 2 << 23, (9 << 23) | 12345, 0x5F800000,
                     0x5F000000, 0x7F7FFFFF, 0x7F800000, 0xFF800000, 0x7FC00000], dtype=np.uint32)  # 2^64, inf, NaN
    # the last block: ordinary sizes only (2^-100 and up, finite), so whole 16-lane
    # groups take the vector form's plain ops; some entries zero, some near 2^-100
    ordinary = [draw(255, 27), draw(255, 27)]
    for o in ordinary:
        o[rng.integers(0, n, n // 20)] = 0
        o[rng.integers(0, n, n // 5)] &= 0x80FFFFFF  # exponent 27..29: close to the threshold
        o[o & 0x7F800000 < (27 << 23)] |= 27 << 23
        o[rng.integers(0, n, n // 20)] = 0
    olds = np.concatenate([draw(17), draw(3), draw(40), draw(256), draw(192), np.repeat(edge, len(edge)), ordinary[0]])
    targets = np.concatenate([draw(17), draw(3), draw(17), draw(256), draw(17), np.tile(edge, len(edge)), ordinary[1]])
    old, target = _float32s(olds), _float32s(targets)
    a, a_c = np.float32(alpha), np.float32(1.0 - alpha)
    with np.errstate(all="ignore"):  # inf - inf and overflow are part of the check
        wants = ((0, old + a * (target - old)), (1, a * old + a_c * target))
    # where both are NaN, which one's payload a sum keeps is the compiler's choice of
    # operand order: numpy's own vector loops gave target's on an AVX-512 CPU, and
    # old's in a 3-element array; either, quieted, is a right answer (IEEE 754)
    both_nan = np.isnan(old) & np.isnan(target)
    quiet = [v.view(np.uint32) | np.uint32(0x00400000) for v in (old, target)]
    paths = []
    for form, want in wants:
        for simd in (0, 1):  # the scalar ema() and, where the build has AVX-512, its 16-lane form
            got = np.empty_like(old)
            paths.append(lib.dr_bar_ema(len(old), old.ctypes.data_as(f32), target.ctypes.data_as(f32), a, a_c,
                                        form, simd, got.ctypes.data_as(f32)))
            bits = got.view(np.uint32)
            either = both_nan & ((bits == quiet[0]) | (bits == quiet[1]))
            bad = np.flatnonzero((bits != want.view(np.uint32)) & ~either)
            assert bad.size == 0, (form, simd, [[hex(x) for x in v[bad[:3]].view(np.uint32)] for v in (old, target, got, want)])
    assert paths[0] == 0 and paths[1] == ("avx512f" in open("/proc/cpuinfo").read())


def test_uniforms_drawn_in_c_are_numpys_numbers_and_leave_its_state():
    """pcg64.c draws the bar learner's uniforms from the Generator's own state: the same
    float32 numbers as rng.random, and the same state after (the spare 32 bits too),
    for odd and even counts and counts below, at and past the interleaved lanes."""
    from difference_rewards.fused.uniforms import _numpy_fill, uniform_filler

    fill = uniform_filler()
    assert fill is not _numpy_fill, "pcg64.c did not build"
    for seed in (0, 1, 2**63 + 5):
        ours, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
        for n in (64_000, 1, 7, 0, 8, 9, 16, 17, 31, 32, 33, 63, 64, 65, 96, 64_001, 3):  # 4 and 16 lanes
            got, want = np.empty(n, np.float32), np.empty(n, np.float32)
            fill(ours, got)
            theirs.random(out=want, dtype=np.float32)
            np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32), err_msg=f"seed {seed}, n {n}")
            assert ours.bit_generator.state == theirs.bit_generator.state, (seed, n)
        assert ours.random() == theirs.random() and ours.integers(1 << 62) == theirs.integers(1 << 62)
    frozen = np.empty(4, np.float32)
    frozen.flags.writeable = False
    with pytest.raises(ValueError):  # numpy's refusal, not a silent write
        fill(np.random.default_rng(0), frozen)
    other = np.random.Generator(np.random.Philox(3))  # not PCG64: numpy's own draw
    got, want = np.empty(5, np.float32), np.random.Generator(np.random.Philox(3)).random(5, dtype=np.float32)
    fill(other, got)
    np.testing.assert_array_equal(got, want)


def test_torch_uniforms_drawn_in_c_are_torch_rands_numbers_and_leave_its_state():
    """mt19937.c draws the CCEA's uniforms from a torch Generator's own state: the same
    float32 numbers as torch.rand and the same state after, across the 624-word
    regenerations, with normal draws (and their cached spare) in between."""
    from difference_rewards.fused.torch_uniforms import _torch_rand, rand_fn

    rand = rand_fn()
    assert rand is not _torch_rand, "mt19937.c did not build or disagreed with torch"
    for seed in (0, 1, 2**63 - 1):
        ours, theirs = torch.Generator().manual_seed(seed), torch.Generator().manual_seed(seed)
        for shape in [(10, 25, 178), (1,), (623,), (624,), (625,), (0,), (3, 7, 11), (1, 1248)]:
            got, want = rand(ours, *shape), torch.rand(*shape, generator=theirs)
            assert got.shape == want.shape and torch.equal(got, want), (seed, shape)
            assert torch.equal(torch.randn(3, generator=ours), torch.randn(3, generator=theirs))
            assert torch.equal(ours.get_state(), theirs.get_state()), (seed, shape)


def test_the_fused_learner_draws_its_uniforms_in_c_and_the_eager_one_in_torch():
    fused = Experiment(to_config(compose(BASE + SETTINGS["G"] + ["learner.engine=fused"]))).build()[3]
    eager = Experiment(to_config(compose(BASE + SETTINGS["G"] + ["learner.engine=eager"]))).build()[3]
    assert fused._rand is not None and eager._rand is None
    torch.testing.assert_close(fused._uniform(4, 9), eager._uniform(4, 9), rtol=0, atol=0)


def test_bar_softmax_runs_eager_and_fused_is_refused():
    over = BAR + ["reward=global", "approximator=none", "learner.exploration=softmax"]
    assert Experiment(to_config(compose(over))).build()[3].engine == "eager (learner.exploration=softmax)"
    with pytest.raises(ConfigError, match="learner.engine=fused cannot run with learner.exploration=softmax"):
        validate(to_config(compose(over + ["learner.engine=fused"])))
