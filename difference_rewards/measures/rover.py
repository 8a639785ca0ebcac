"""Sampling factoredness and learnability in the rover domain (paper Sec. 5.4).

Each sample: rovers and POIs uniform over the world (or the trial's POIs), one
uniformly chosen rover i, a move with x and y uniform in [-move_limit, move_limit]
(clipped as the simulator clips moves); for learnability, every other rover takes
such a move instead. The approximation is rover i's trained network (a uniformly
chosen member of its population) fed its sensors and the executed move.

With w_j the value V_j / delta of POI j's nearest rover other than i and c_j rover
i's own, G_t = sum_j max(w_j, c_j) and D_i,t = sum_j max(c_j - w_j, 0) (Eq. 10 and
its counterfactual). So one pass over all rovers per configuration finds w, and i's
move only changes c: the change of G is summed per POI and is exactly 0 when i is
nobody's nearest rover. The nearest-other search is a float32 matmul on centred
coordinates (|r|^2 - 2 r.p, relative error below 1e-4 in the distance); i's own
terms are exact. Batched over trials and samples, in chunks.
"""
from __future__ import annotations

import numpy as np
import torch
from dr_robot import rover_core

from ..domains.rover import RoverDomain, pairs, quadrant_sums
from ..nets import MLPShape, forward
from .core import Tally, base_values

MEASURE_STREAM = 0x6D656173  # "meas": keeps the sampling stream apart from training's
ELEMENTS_PER_CHUNK = 20_000_000  # rover-POI pairs per chunk of samples
BLOCK_ELEMENTS = 2_000_000  # ... searched per matmul block: 8 MB stays in cache (3x faster than 80 MB)


def measure_generator(seed: int, device) -> torch.Generator:
    state = np.random.SeedSequence([seed, MEASURE_STREAM]).generate_state(1, dtype=np.uint64)[0]
    return torch.Generator(device=device).manual_seed(int(state & np.uint64(2**63 - 1)))


def _sq(v):
    """|v|^2 over a last axis of 2 (two multiplies: a size-2 reduction is slow in torch)."""
    x, y = v[..., 0], v[..., 1]
    return x * x + y * y


def _bounded_value(d2, poi_val, delta_min: float, radius):
    """V / max(d2, delta_min^2), 0 beyond ``radius`` (d2 may be inf: no rover)."""
    v = poi_val / d2.clamp(min=delta_min * delta_min)
    return v if radius is None else v * (d2 <= radius * radius)


def nearest_other_value(dom: RoverDomain, pos, i, poi_pos, poi_val):
    """w: per POI, V / delta of the nearest rover other than ``i``: ``[R, C, M]``.

    ``pos [R, C, N, 2]``, ``i [R, C]``, ``poi_pos [R, C, M, 2]``."""
    R, C, N, _ = pos.shape
    M = poi_pos.shape[-2]
    centre = dom.cfg.world_size / 2
    r = (pos - centre).reshape(R * C, N, 2).float()
    p = (poi_pos - centre).reshape(R * C, M, 2).float()
    rt = torch.cat([_sq(r).unsqueeze(-1), r], -1)
    rt[torch.arange(R * C, device=pos.device), i.reshape(-1), 0] = float("inf")  # i is not "other"
    pt = torch.cat([torch.ones_like(p[..., :1]), -2 * p], -1)
    rt = rt.transpose(1, 2)
    d2 = _sq(p)  # [RC, M]
    step = max(1, BLOCK_ELEMENTS // (M * N))
    for b in range(0, R * C, step):
        d2[b : b + step] += torch.bmm(pt[b : b + step], rt[b : b + step]).amin(-1)
    d2 = d2.to(pos.dtype).reshape(R, C, M).clamp(min=0)
    return _bounded_value(d2, poi_val, dom.cfg.delta_min, dom.cfg.radius)


def own_value(dom: RoverDomain, at, poi_pos, poi_val):
    """c: per POI, V / delta of the rover at ``at [R, C, 1, 2]``: ``[R, C, M]``."""
    d2 = _sq(poi_pos - at)
    return _bounded_value(d2, poi_val, dom.cfg.delta_min, dom.cfg.radius)


def rover_sensors(dom: RoverDomain, pos, i, poi_pos, poi_val):
    """The 8 sensors of rover ``i [R, C]`` at positions ``[R, C, N, 2]``: ``[R, C, 8]``.

    The simulator's quadrant sums, taken from one rover only (it does not sense itself)."""
    c, r = dom.cfg, dom.cfg.sensor_radius
    at = torch.gather(pos, 2, i[..., None, None].expand(-1, -1, 1, 2))  # [R, C, 1, 2]
    poi_part = quadrant_sums(*pairs(at, poi_pos), poi_val.movedim(-1, 0).unsqueeze(-1), c.delta_min, r, False)
    others = 1.0 - torch.nn.functional.one_hot(i, pos.shape[-2]).to(pos.dtype)  # [R, C, N]
    rover_part = quadrant_sums(*pairs(at, pos), others.movedim(-1, 0).unsqueeze(-1), c.delta_min, r, False)
    return torch.cat([poi_part, rover_part], dim=-1).squeeze(-2)


class Approximation:
    """Trained (or fresh) networks G_hat_i, ``[R, N, k, P]`` or ``[R, N, P]``."""

    def __init__(self, params: torch.Tensor, hidden: int, counterfactual_state: str):
        self.params, self.counterfactual_state = params, counterfactual_state
        self.shape = MLPShape(RoverDomain.obs_dim + RoverDomain.act_dim, hidden, 1)
        self.per_individual = params.dim() == 4
        if params.shape[-1] != self.shape.n_params:
            raise ValueError(f"approximator params have {params.shape[-1]} entries; hidden={hidden} needs "
                             f"{self.shape.n_params}")

    def pick(self, i, gen):
        """Rover i's network for each sample (a uniform member of its population)."""
        R, C = i.shape
        trial = torch.arange(R, device=i.device)[:, None].expand(R, C)
        if not self.per_individual:
            return self.params[trial, i]
        j = torch.randint(self.params.shape[2], (R, C), generator=gen, device=i.device)
        return self.params[trial, i, j]

    def __call__(self, flat, s, move):
        return forward(self.shape, flat, torch.cat([s, move], -1), out_tanh=False).squeeze(-1)


class VisitedStates:
    """Positions ``[R, C, N, 2]`` the champion team ``[R, N, P]`` passes through: fresh
    episodes from the simulator's starts, in float32 as in training, every step kept.

    Simulating a state costs a sensor pass over all rovers, O(N (N + P)), more than a
    sample itself, so each visited state serves ``reuse`` samples (each its own rover
    and moves): N // 10 by default, 1 for up to 19 rovers.
    """

    def __init__(self, dom: RoverDomain, champion: torch.Tensor, pois, hidden: int = 16, reuse: int | None = None):
        self.dom, self.champion = dom, champion.to(dom.dtype)
        self.pois = tuple(p.to(dom.dtype) for p in pois)
        self.shape = MLPShape(dom.obs_dim, hidden, dom.act_dim)
        self.reuse = reuse or max(1, dom.cfg.n_rovers // 10)

    def draw(self, C: int, gen) -> torch.Tensor:
        c, R, N = self.dom.cfg, self.champion.shape[0], self.champion.shape[1]
        S = -(-C // self.reuse)
        B = -(-S // c.steps)
        u = torch.rand(R, B, N, 2, generator=gen, dtype=torch.float64).to(self.dom.dtype)
        pos = rover_core.start_positions(u, c.world_size, c.start_box)
        flat, out = self.champion[:, None], []
        for _ in range(c.steps):
            act = forward(self.shape, flat, self.dom.observe(pos, self.pois), out_tanh=True) * c.move_limit
            pos = self.dom.move(pos, act)
            out.append(pos)
        states = torch.stack(out, 2).reshape(R, B * c.steps, N, 2)[:, :S].to(torch.float64)
        return states.repeat_interleave(self.reuse, dim=1)[:, :C]


def sample_terms(dom: RoverDomain, pos, i, new, pos_others, poi_pos, poi_val):
    """G and D_i before, after i's move to ``new`` and after the others' moves.

    Returns ``{"G": (G(z), G(z'), G(z'')), "D": (...), "dG": G(z') - G(z)}``, ``[R, C]`` each."""
    old = torch.gather(pos, 2, i[..., None, None].expand(-1, -1, 1, 2))
    w = nearest_other_value(dom, pos, i, poi_pos, poi_val)
    w_o = nearest_other_value(dom, pos_others, i, poi_pos, poi_val)
    c0, c1 = own_value(dom, old, poi_pos, poi_val), own_value(dom, new, poi_pos, poi_val)
    g0 = torch.maximum(w, c0)
    G = (g0.sum(-1), torch.maximum(w, c1).sum(-1), torch.maximum(w_o, c0).sum(-1))
    D = ((c0 - w).clamp(min=0).sum(-1), (c1 - w).clamp(min=0).sum(-1), (c0 - w_o).clamp(min=0).sum(-1))
    return {"G": G, "D": D, "dG": (torch.maximum(w, c1) - g0).sum(-1)}


def measure_rover(dom: RoverDomain, n_samples: int, seeds: list[int], approx: Approximation | None = None,
                  trial_pois=None, chunk: int = 50_000, tally: Tally | None = None, progress=None,
                  visited: VisitedStates | None = None, model=None) -> Tally:
    """Accumulate ``n_samples`` per trial into a :class:`Tally`.

    ``trial_pois``: ``(pos [R, M, 2], values [R, M])`` to keep, else POIs are drawn.
    ``visited``: draw the rovers' positions from the trained team's episodes.
    ``model``: a trained joint model of G_t (approximators/pooled.py), whose
    counterfactual difference ``D_learned`` and prediction ``G_hat`` are measured.
    One sampling stream per job, from its first seed (apart from training's), so
    the same (seeds, n_samples, chunk) give the same numbers.
    """
    c, dev, dt = dom.cfg, dom.device, torch.float64
    gen = measure_generator(seeds[0], dev)
    R, N, M = len(seeds), c.n_rovers, c.n_pois
    width = 1 if model is None else model.cfg.hidden  # a model holds a vector per rover-POI pair
    per_chunk = max(1, min(chunk, ELEMENTS_PER_CHUNK // (R * N * M * width)))
    tally = tally or Tally()
    lim, W = c.move_limit, c.world_size
    rand = lambda *s: torch.rand(*s, generator=gen, device=dev, dtype=dt)  # noqa: E731
    done = 0
    while done < n_samples:
        C = min(per_chunk, n_samples - done)
        pos = rand(R, C, N, 2) * W if visited is None else visited.draw(C, gen)
        if trial_pois is None:
            poi_pos = rand(R, C, M, 2) * W
            poi_val = rover_core.poi_values(rand(R, C, M), c.poi_value_low, c.poi_value_high)
        else:
            poi_pos = trial_pois[0][:, None].to(dt).expand(R, C, M, 2)
            poi_val = trial_pois[1][:, None].to(dt).expand(R, C, M)
        i = torch.randint(N, (R, C), generator=gen, device=dev)
        sel = i[..., None, None].expand(-1, -1, 1, 2)
        old = torch.gather(pos, 2, sel)
        new = dom.move(old, (2 * rand(R, C, 1, 2) - 1) * lim)
        pos_others = dom.move(pos, (2 * rand(R, C, N, 2) - 1) * lim).scatter(2, sel, old)
        t = sample_terms(dom, pos, i, new, pos_others, poi_pos, poi_val)
        (G0, G1, Go), dG = t["G"], t["dG"]
        values = base_values(dG, t["G"], t["D"], rand(3, R, C))
        if approx is not None:
            flat = approx.pick(i, gen).to(dt)
            s = rover_sensors(dom, pos, i, poi_pos, poi_val)
            move = (new - old).squeeze(-2)
            zero = torch.zeros_like(move)
            stay, moved = approx(flat, s, zero), approx(flat, s, move)
            g_c = approx(flat, s if approx.counterfactual_state == "actual" else torch.zeros_like(s), zero)
            # Eq. 3 with the broadcast G: the frozen counterfactual does not move with a_i
            values["D_hat"] = (dG, G1 - g_c, Go - G0)
            values["G_hat"] = (moved - stay, moved, None)
        if model is not None:
            at = lambda z: model.of_one(z.to(model.domain.dtype), i, (poi_pos.to(model.domain.dtype),  # noqa: E731
                                                                     poi_val.to(model.domain.dtype)))
            (P0, L0), (P1, L1), (Po, Lo) = at(pos), at(pos.scatter(2, sel, new)), at(pos_others)
            values["D_learned"] = (L1 - L0, L1, Lo - L0)
            values["G_hat"] = (P1 - P0, P1, Po - P0)
        tally.add(dG, values)
        done += C
        if progress is not None:
            progress.update(C)
    return tally
