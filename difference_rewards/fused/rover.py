"""The fused rover episode (``rover_episode.c``) behind the CCEA's eager interface.

:class:`FusedRover` runs a generation's episodes and the epsilon-greedy selection
in C, with every random draw still made by the learner's torch generators, so a
seed draws the same starts, mutations, teams and picks on both paths. The eager
torch code stays the reference: tests/test_fused.py checks fitness, G, the
approximators' weights and the picks against it.
"""
from __future__ import annotations

import ctypes
import weakref

import torch

from ..approximators.mlp import MLPApproximator
from ..rewards.critic import FitnessCriticReward
from ..rewards.evaluations import ApproxDifferenceReward, DifferenceReward, DppReward, GlobalReward
from .build import choose, load

_f32 = ctypes.POINTER(ctypes.c_float)
_f64 = ctypes.POINTER(ctypes.c_double)


class _Params(ctypes.Structure):
    _fields_ = [(n, ctypes.c_int32) for n in ("R", "B", "Bv", "N", "P", "T", "H", "HA", "reward", "clip_axis",
                                               "population", "cf_actual", "measure", "local", "before", "critic")] + \
               [(n, ctypes.c_float) for n in ("world", "move_limit", "delta_min", "radius", "sensor_radius", "lr")]


REWARD_CODES = {"global": 0, "difference": 1, "approx_difference": 2, "fitness_critic": 3}


def static_reason(cfg) -> str | None:
    """Why a whole config (a Config) cannot run fused, from its values alone."""
    if not str(cfg.device).startswith("cpu"):
        return f"device={cfg.device} (the kernel is CPU-only)"
    if getattr(cfg.domain, "aggregate", "sum") != "sum":
        return f"domain.aggregate={cfg.domain.aggregate}"
    if getattr(cfg.domain, "coupling", 1) != 1:
        return f"domain.coupling={cfg.domain.coupling} (the kernel's POIs are loosely coupled)"
    if cfg.reward.name not in REWARD_CODES and not _dpp_as_d(cfg.reward, cfg.domain):
        return f"reward={cfg.reward.name} (not in the kernel)"
    return None


def _dpp_as_d(reward_cfg, domain_cfg) -> bool:
    """D++ with no partner to add is D (rewards.evaluations.DppReward), which the kernel has."""
    return reward_cfg.name == "dpp" and reward_cfg.copies(getattr(domain_cfg, "coupling", 1)) == 0


def unsupported(learner) -> str | None:
    """Why ``learner``'s setting cannot run fused (None if it can)."""
    dom = learner.domain
    if learner.device.type != "cpu":
        return f"device {learner.device} (the kernel is CPU-only)"
    if learner.dtype != torch.float32:
        return f"dtype {learner.dtype}"
    if dom.cfg.aggregate != "sum":
        return f"domain.aggregate={dom.cfg.aggregate}"
    if dom.cfg.coupling != 1:
        return f"domain.coupling={dom.cfg.coupling} (the kernel's POIs are loosely coupled)"
    if type(learner.reward) not in (GlobalReward, DifferenceReward, ApproxDifferenceReward, FitnessCriticReward) \
            and not (type(learner.reward) is DppReward and not learner.reward.episodic):
        return f"reward {type(learner.reward).__name__} (not in the kernel)"
    if learner.approximator is not None and type(learner.approximator) is not MLPApproximator:
        return f"approximator {type(learner.approximator).__name__}"
    return None


LANES = 8  # teams per SIMD block (V in rover_episode.c): the kernel pads to a multiple


def padded(n: int) -> int:
    return -(-n // LANES) * LANES


def _ptr(t: torch.Tensor | None, kind=_f32):
    return None if t is None else ctypes.cast(t.data_ptr(), kind)


def _ops() -> ctypes.CDLL:
    """``ccea_ops.c``: the generation's bookkeeping, with its C signatures."""
    lib = load("ccea_ops")
    i32, i64, f32, ptr = ctypes.c_int32, ctypes.c_int64, ctypes.c_float, ctypes.c_void_p
    lib.dr_top_m.restype = ctypes.c_int
    lib.dr_top_m.argtypes = [i64, i32, i32, _f32, ptr]
    lib.dr_select.restype = None
    lib.dr_select.argtypes = [i32, i32, _f32, ptr, _f32, ptr]
    lib.dr_ccea_prepare.restype = ctypes.c_int
    lib.dr_ccea_prepare.argtypes = [i32] * 6 + [ptr, ptr, ptr, f32, ptr, ptr, ptr, ptr, i64, i64, i32, f32, f32, ptr]
    lib.dr_ccea_finish.restype = ctypes.c_int
    lib.dr_ccea_finish.argtypes = [i32] * 5 + [f32, ptr, ptr, ptr, i64, i64, i64] + [ptr] * 7
    lib.dr_ccea_generation.restype = ctypes.c_int
    lib.dr_ccea_generation.argtypes = [ptr] * 8 + [i32] + [ptr] * 21
    return lib


def _addr(t: torch.Tensor | None) -> int | None:
    return None if t is None else t.data_ptr()


class FusedRover:
    """Episodes and selection of one CCEALearner, in C."""

    def __init__(self, learner):
        self.lib = load("rover_episode")
        self.lib.dr_rover_episode.restype = ctypes.c_int
        self.lib.dr_rover_episode.argtypes = [ctypes.POINTER(_Params), _f32, ctypes.c_int32, ctypes.c_void_p,
                                              _f32, _f32, _f32, _f32, _f32, _f32, _f64, _f32, _f32]
        self.ops = _ops()
        self._param_cache: dict[tuple, _Params] = {}
        self._buffers: dict[str, torch.Tensor] = {}
        self._episode_fn = ctypes.cast(self.lib.dr_rover_episode_hooked, ctypes.c_void_p).value
        # the learner owns this object: a strong reference back would make a cycle that keeps a
        # finished job's learner and tensors (13 MB at 10 trials of 10 rovers) until a full
        # collection, and a sweep worker's memory grows job by job
        self.learner = weakref.proxy(learner)
        dom, c = learner.domain, learner.domain.cfg
        approx = learner.approximator
        code = {"GlobalReward": 0, "DifferenceReward": 1, "ApproxDifferenceReward": 2,
                "FitnessCriticReward": 3, "DppReward": 1}[type(learner.reward).__name__]
        self.base = dict(
            N=dom.n_agents, P=c.n_pois, T=c.steps, H=learner.policy.hidden,
            HA=approx.shape.hidden if approx is not None else 0, reward=code,
            clip_axis=int(c.move_clip == "axis"),
            population=int(approx is not None and not approx.per_individual),
            cf_actual=int(approx is not None and approx.cfg.counterfactual_state == "actual"),
            local=int(approx is not None and approx.cfg.signal == "local"),
            before=int(approx is not None and approx.cfg.subtract == "before"),
            critic={"max": 1, "mean": 2}[learner.reward.cfg.aggregate] if code == 3 else 0,
            world=c.world_size, move_limit=c.move_limit, delta_min=c.delta_min,
            radius=c.radius if c.radius is not None else -1.0,
            sensor_radius=c.sensor_radius if c.sensor_radius is not None else -1.0,
            lr=approx.cfg.lr if approx is not None else 0.0,
        )

    def team_G(self, members: torch.Tensor, perm: torch.Tensor) -> torch.Tensor:
        """G ``[R, B]`` of evaluation episodes (no reward, no learning) of the teams ``perm
        [R, N, B]`` (member indices) of ``members [R, N, M, P]``, from fresh starts."""
        L = self.learner
        R, N, B = perm.shape
        p = self._params(R, B, False, False)
        starts = L.domain.draw_starts(L.gens, B).contiguous()
        members, perm = members.contiguous(), perm.contiguous()
        poi_pos, poi_val = (t.contiguous() for t in L.pois)
        g_sum = torch.empty(R, B, dtype=torch.float32)
        rc = self.lib.dr_rover_episode(ctypes.byref(p), _ptr(members), members.shape[2],
                                       ctypes.c_void_p(perm.data_ptr()), None, _ptr(starts), _ptr(poi_pos),
                                       _ptr(poi_val), None, _ptr(g_sum), None, None, None)
        if rc != 0:
            raise MemoryError("the fused rover episode could not allocate its scratch memory")
        return g_sum

    def _params(self, R: int, B: int, train: bool, measure: bool) -> _Params:
        key = (R, B, train, measure)
        p = self._param_cache.get(key)
        if p is None:
            p = self._param_cache[key] = _Params(R=R, B=padded(B), Bv=B, **self.base)
            p.measure = int(measure and train and p.reward == 2)
            if not train:
                p.reward = -1
        return p

    def _scratch(self, name: str, *shape: int, dtype=torch.float32) -> torch.Tensor:
        """A buffer this object keeps between generations (never handed out)."""
        t = self._buffers.get(name)
        if t is None or t.shape != shape:
            t = self._buffers[name] = torch.empty(*shape, dtype=dtype)
        return t

    def generation_step(self, measure: bool) -> dict[str, torch.Tensor]:
        """CCEALearner.generation_step with its bookkeeping in C (``ccea_ops.c``), in one
        call: the same random draws from each trial's generator, in the same order, and
        the same teams, mutations, survivors and champion. Few torch calls: between two
        kernel calls torch's own code and data are out of the caches (an argsort of the
        team keys took 135 us there, 30 us in a loop of its own)."""
        L, approx = self.learner, self.learner.approximator
        R, N, k, P, n_head, n_rest = self._sizes()
        K2, m, c = 2 * k, L.cfg.mutation_count, L.domain.cfg
        u, z, rest, noise = self._draw()
        individual = approx is not None and approx.per_individual
        NA = approx.params.shape[-1] if individual else 0
        params = approx.params.contiguous() if individual else None
        pop2, starts = self._scratch("pop2", R, N, K2, P), self._scratch("starts", R, K2, N, 2)
        params2 = self._scratch("params2", R, N, K2, NA) if individual else None
        # what the episodes train in place: the successors' copies (individual scope; the
        # approximator keeps its own until the call is done, so a Ctrl-C between two
        # statements here leaves it whole) or the per-population networks
        trained = params2 if individual else None
        if approx is not None and not individual:
            trained = approx.params = approx.params.contiguous()
        p = self._params(R, K2, True, measure)
        d_err = self._scratch("d_err", p.T, R)
        perm, team_fitness, G_team = torch.empty(R, N, K2, dtype=torch.int64), torch.empty(R, N, K2), torch.empty(R, K2)
        fitness, keep = torch.empty(R, N, K2), torch.empty(R, N, k, dtype=torch.int64)
        pop_new, champion, stats = torch.empty(R, N, k, P), torch.empty(R, N, P), torch.empty(3, R)
        params_new = torch.empty(R, N, k, NA) if individual else None
        # every array the call reads is bound here: a temporary's memory would be freed
        # before the call reads it
        pop, poi_pos, poi_val = L.pop.contiguous(), L.pois[0].contiguous(), L.pois[1].contiguous()
        noise = noise.contiguous() if noise is not None else None
        args = [(ctypes.c_int32 * 8)(R, N, k, P, m, NA, p.T, p.measure),
                (ctypes.c_int64 * 4)(n_rest, N * K2, n_head, n_head + N * k),
                (ctypes.c_float * 4)(L.cfg.mutation_std, L.cfg.epsilon, c.world_size / 2, c.start_box),
                pop.data_ptr(), _addr(u), _addr(z), _addr(params), rest.data_ptr(), 0, perm.data_ptr(),
                pop2.data_ptr(), _addr(params2), starts.data_ptr(), self._episode_fn, ctypes.addressof(p),
                _addr(trained), poi_pos.data_ptr(), poi_val.data_ptr(),
                team_fitness.data_ptr(), G_team.data_ptr(), _addr(approx.sq_err_sum if approx is not None else None),
                _addr(approx.sq_err_count if approx is not None else None), d_err.data_ptr(),
                _addr(noise), fitness.data_ptr(), keep.data_ptr(),
                pop_new.data_ptr(), _addr(params_new), champion.data_ptr(), stats.data_ptr()]
        rc = self.ops.dr_ccea_generation(*args)
        if rc == 1:  # two equal team keys: the teams in torch's own order of ties
            perm.copy_(torch.argsort(rest[:, :N * K2].view(R, N, K2), dim=-1))
            args[8] = 1
            rc = self.ops.dr_ccea_generation(*args)
        if rc != 0:
            raise MemoryError("the CCEA generation could not allocate its scratch memory")
        L.pop, L.champion = pop_new, champion
        if individual:
            approx.params = params_new
        L.last = {"perm": perm, "fitness": fitness, "team_fitness": team_fitness.permute(0, 2, 1), "G_team": G_team,
                  "keep": keep}
        L.generation += 1
        metrics = {"G_best_team": stats[0], "fitness_mean": stats[1]}
        if p.measure:
            metrics["D_hat_error"] = stats[2]
        return metrics

    def _sizes(self):
        L = self.learner
        R, N, k, P = L.pop.shape
        n_head = N * 2 * k + 2 * k * N * 2  # team keys, starts
        return R, N, k, P, n_head, n_head + N * k + N * k * 2 * k  # + greedy draws, pick keys

    def _draw(self):
        """A generation's random numbers, each trial's from its generator in the eager
        order: the mutation's uniforms ``u`` and normals ``z``, then ``rest`` (team keys,
        starts, greedy draws, pick keys; the action noise, if any, after the starts)."""
        L, rand = self.learner, self.learner._rand
        R, N, k, P, n_head, n_rest = self._sizes()
        m = L.cfg.mutation_count
        u = self._scratch("u", R, N * k * P) if m else None
        z = self._scratch("z", R, N * k * m) if m else None
        rest = self._scratch("rest", R, n_rest)
        noise = [] if L.cfg.action_noise > 0 else None
        for r, g in enumerate(L.gens):
            if m:
                rand(g, out=u[r])
                torch.randn(N * k * m, generator=g, out=z[r])
            if noise is None:
                rand(g, out=rest[r])
                continue
            rand(g, out=rest[r, :n_head])
            noise.append(torch.stack([torch.randn(2 * k, N, 2, generator=g) for _ in range(L.domain.cfg.steps)]))
            rand(g, out=rest[r, n_head:])
        if noise is not None:
            noise = torch.stack(noise) * L.cfg.action_noise  # as _normal(...) * action_noise
        return u, z, rest, noise

    def prepare(self, u, z, rest):
        """pop2 ``[R, N, 2k, P]`` (parents, then mutated successors), the successors'
        approximators (individual scope, else None) and the starts ``[R, 2k, N, 2]``."""
        L, approx = self.learner, self.learner.approximator
        R, N, k, P, _, n_rest = self._sizes()
        individual = approx is not None and approx.per_individual
        NA = approx.params.shape[-1] if individual else 0
        params = approx.params.contiguous() if individual else None
        pop, c = L.pop.contiguous(), L.domain.cfg
        pop2, starts = torch.empty(R, N, 2 * k, P), torch.empty(R, 2 * k, N, 2)
        params2 = torch.empty(R, N, 2 * k, NA) if individual else None
        if self.ops.dr_ccea_prepare(R, N, k, P, L.cfg.mutation_count, NA, pop.data_ptr(), _addr(u), _addr(z),
                                    L.cfg.mutation_std, _addr(params), pop2.data_ptr(), _addr(params2),
                                    rest.data_ptr(), n_rest, N * 2 * k, 2 * k, c.world_size / 2, c.start_box,
                                    starts.data_ptr()):
            raise MemoryError("the CCEA's mutation could not allocate its scratch memory")
        return pop2, params2, starts

    def finish(self, team_fitness, perm, rest, pop2, params2):
        """Members' fitness ``[R, N, 2k]`` from the teams' ``[R, N, 2k]``, the survivors
        ``keep [R, N, k]``, their networks and approximators, and the champion ``[R, N, P]``."""
        R, N, k, P, n_head, n_rest = self._sizes()
        NA = params2.shape[-1] if params2 is not None else 0
        fitness, keep = torch.empty(R, N, 2 * k), torch.empty(R, N, k, dtype=torch.int64)
        pop_new, champion = torch.empty(R, N, k, P), torch.empty(R, N, P)
        params_new = torch.empty(R, N, k, NA) if params2 is not None else None
        if self.ops.dr_ccea_finish(R, N, k, P, NA, self.learner.cfg.epsilon, team_fitness.data_ptr(),
                                   perm.data_ptr(), rest.data_ptr(), n_rest, n_head, n_head + N * k,
                                   pop2.data_ptr(), _addr(params2), fitness.data_ptr(), keep.data_ptr(),
                                   pop_new.data_ptr(), _addr(params_new), champion.data_ptr()):
            raise MemoryError("the CCEA's selection could not allocate its scratch memory")
        return fitness, keep, pop_new, params_new, champion

    def evaluate(self, champion: torch.Tensor) -> torch.Tensor:
        """G of one episode of each trial's champion team ``[R, N, P]`` -> ``[R]``."""
        R, N, _ = champion.shape
        return self.team_G(champion.unsqueeze(2), torch.zeros(R, N, 1, dtype=torch.int64))[:, 0]

    def top_m(self, u: torch.Tensor, m: int) -> torch.Tensor:
        """``learners.ccea.top_m(u, m)`` for float32 ``u``: the m largest, ties to the lower index."""
        if u.dtype != torch.float32 or not 0 < m <= u.shape[-1]:
            raise ValueError(f"top_m takes float32 rows and 0 < m <= {u.shape[-1]}, got {u.dtype} and m={m}")
        u = u.contiguous()
        idx = torch.empty(*u.shape[:-1], m, dtype=torch.int64)
        if self.ops.dr_top_m(u.numel() // u.shape[-1], u.shape[-1], m, _ptr(u), ctypes.c_void_p(idx.data_ptr())):
            raise MemoryError("top_m could not allocate its scratch memory")
        return idx

    def select(self, fitness: torch.Tensor, greedy: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
        """CCEALearner.select's picks: fitness ``[R, N, 2k]``, greedy ``[R, N, k]``, keys
        ``[R, N, k, 2k]`` -> ``[R, N, k]`` int64."""
        R, N, two_k = fitness.shape
        k = two_k // 2
        f, g, kk = fitness.contiguous(), greedy.to(torch.uint8).contiguous(), keys.contiguous()
        keep = torch.empty(R, N, k, dtype=torch.int64)
        self.ops.dr_select(R * N, k, _ptr(f), ctypes.c_void_p(g.data_ptr()), _ptr(kk), ctypes.c_void_p(keep.data_ptr()))
        return keep


def fused_or_reason(learner, engine: str):
    """A FusedRover for ``learner`` and ``"fused"``, or None and ``"eager (<why>)"``."""
    return choose(engine, lambda: unsupported(learner), lambda: FusedRover(learner))
