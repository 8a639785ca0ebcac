"""The fused rover episode (``rover_episode.c``) behind the CCEA's eager interface.

:class:`FusedRover` runs a generation's episodes and the epsilon-greedy selection
in C, with every random draw still made by the learner's torch generators, so a
seed draws the same starts, mutations, teams and picks on both paths. The eager
torch code stays the reference: tests/test_fused.py checks fitness, G, the
approximators' weights and the picks against it.
"""
from __future__ import annotations

import ctypes

import torch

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
    if cfg.reward.name not in REWARD_CODES:
        return f"reward={cfg.reward.name} (not in the kernel)"
    return None


def unsupported(learner) -> str | None:
    """Why ``learner``'s setting cannot run fused (None if it can)."""
    from ..approximators.mlp import MLPApproximator
    from ..rewards.critic import FitnessCriticReward
    from ..rewards.evaluations import ApproxDifferenceReward, DifferenceReward, GlobalReward

    dom = learner.domain
    if learner.device.type != "cpu":
        return f"device {learner.device} (the kernel is CPU-only)"
    if learner.dtype != torch.float32:
        return f"dtype {learner.dtype}"
    if dom.cfg.aggregate != "sum":
        return f"domain.aggregate={dom.cfg.aggregate}"
    if type(learner.reward) not in (GlobalReward, DifferenceReward, ApproxDifferenceReward, FitnessCriticReward):
        return f"reward {type(learner.reward).__name__} (not in the kernel)"
    if learner.approximator is not None and type(learner.approximator) is not MLPApproximator:
        return f"approximator {type(learner.approximator).__name__}"
    return None


LANES = 8  # teams per SIMD block (V in rover_episode.c): the kernel pads to a multiple


def padded(n: int) -> int:
    return -(-n // LANES) * LANES


def _ptr(t: torch.Tensor | None, kind=_f32):
    return None if t is None else ctypes.cast(t.data_ptr(), kind)


class FusedRover:
    """Episodes and selection of one CCEALearner, in C."""

    def __init__(self, learner):
        self.lib = load("rover_episode")
        self.lib.dr_rover_episode.restype = ctypes.c_int
        self.lib.dr_rover_episode.argtypes = [ctypes.POINTER(_Params), _f32, ctypes.c_int32, ctypes.c_void_p,
                                              _f32, _f32, _f32, _f32, _f32, _f32, _f64, _f32, _f32]
        self.lib.dr_select.restype = None
        self.lib.dr_select.argtypes = [ctypes.c_int32, ctypes.c_int32, _f32, ctypes.c_void_p, _f32, ctypes.c_void_p]
        self.lib.dr_top_m.restype = None
        self.lib.dr_top_m.argtypes = [ctypes.c_int64, ctypes.c_int32, ctypes.c_int32, _f32, ctypes.c_void_p]
        self.learner = learner
        dom, c = learner.domain, learner.domain.cfg
        approx = learner.approximator
        code = {"GlobalReward": 0, "DifferenceReward": 1, "ApproxDifferenceReward": 2,
                "FitnessCriticReward": 3}[type(learner.reward).__name__]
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

    def _run(self, members: torch.Tensor, perm: torch.Tensor, train: bool, measure: bool):
        """Episodes of the teams ``perm [R, N, B]`` (member indices) drawn from
        ``members [R, N, M, P]``, from fresh starts -> fitness ``[R, B, N]`` or None,
        G ``[R, B]``, D_hat_error ``[R]`` or None."""
        L = self.learner
        R, N, B = perm.shape
        p = _Params(R=R, B=padded(B), Bv=B, **self.base)
        p.measure = int(measure and train and p.reward == 2)
        if not train:
            p.reward = -1
        starts = L.domain.draw_starts(L.gens, B).contiguous()
        noise = None
        if train and L.cfg.action_noise > 0:  # the eager step's draws, in its order: one per step
            noise = torch.stack([L._normal(B, N, 2) * L.cfg.action_noise for _ in range(p.T)], dim=1).contiguous()
        members, perm = members.contiguous(), perm.contiguous()
        poi_pos, poi_val = (t.contiguous() for t in L.pois)
        fitness = torch.empty(R, N, B, dtype=torch.float32) if train else None
        g_sum = torch.empty(R, B, dtype=torch.float32)
        d_err = torch.zeros(p.T, R, dtype=torch.float32)
        approx = L.approximator if train else None
        if approx is not None:
            approx.params = approx.params.contiguous()  # trained in place by the kernel
        rc = self.lib.dr_rover_episode(
            ctypes.byref(p), _ptr(members), members.shape[2], ctypes.c_void_p(perm.data_ptr()),
            _ptr(approx.params if approx is not None else None), _ptr(starts), _ptr(poi_pos), _ptr(poi_val),
            _ptr(fitness), _ptr(g_sum), _ptr(approx.sq_err_sum if approx is not None else None, _f64), _ptr(d_err),
            _ptr(noise))
        if rc != 0:
            raise MemoryError("the fused rover episode could not allocate its scratch memory")
        if approx is not None:
            approx.sq_err_count += R * B * N * p.T
        return (fitness.permute(0, 2, 1) if train else None), g_sum, (d_err.mean(0) if p.measure else None)

    def generation(self, pop2: torch.Tensor, perm: torch.Tensor, measure: bool):
        """The training episodes of teams ``perm [R, N, 2k]`` drawn from ``pop2 [R, N, 2k, P]``."""
        fitness, g, d_err = self._run(pop2, perm, True, measure)
        return fitness, g, ({"D_hat_error": d_err} if d_err is not None else {})

    def evaluate(self, champion: torch.Tensor) -> torch.Tensor:
        """G of one episode of each trial's champion team ``[R, N, P]`` -> ``[R]``."""
        R, N, _ = champion.shape
        one = torch.zeros(R, N, 1, dtype=torch.int64)
        _, g, _ = self._run(champion.unsqueeze(2), one, False, False)
        return g[:, 0]

    def top_m(self, u: torch.Tensor, m: int) -> torch.Tensor:
        """``u.topk(m, dim=-1).indices`` for float32 ``u`` (ties to the lower index)."""
        if u.dtype != torch.float32 or not 0 < m <= u.shape[-1]:
            raise ValueError(f"top_m takes float32 rows and 0 < m <= {u.shape[-1]}, got {u.dtype} and m={m}")
        u = u.contiguous()
        idx = torch.empty(*u.shape[:-1], m, dtype=torch.int64)
        self.lib.dr_top_m(u.numel() // u.shape[-1], u.shape[-1], m, _ptr(u), ctypes.c_void_p(idx.data_ptr()))
        return idx

    def select(self, fitness: torch.Tensor, greedy: torch.Tensor, keys: torch.Tensor) -> torch.Tensor:
        """CCEALearner.select's picks: fitness ``[R, N, 2k]``, greedy ``[R, N, k]``, keys
        ``[R, N, k, 2k]`` -> ``[R, N, k]`` int64."""
        R, N, two_k = fitness.shape
        k = two_k // 2
        f, g, kk = fitness.contiguous(), greedy.to(torch.uint8).contiguous(), keys.contiguous()
        keep = torch.empty(R, N, k, dtype=torch.int64)
        self.lib.dr_select(R * N, k, _ptr(f), ctypes.c_void_p(g.data_ptr()), _ptr(kk), ctypes.c_void_p(keep.data_ptr()))
        return keep


def fused_or_reason(learner, engine: str):
    """A FusedRover for ``learner`` and ``"fused"``, or None and ``"eager (<why>)"``."""
    return choose(engine, lambda: unsupported(learner), lambda: FusedRover(learner))
