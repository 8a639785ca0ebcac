"""The continuous rover domain (paper Sec. 4.2, Eqs. 9-12).

Rovers move on a plane and observe points of interest (POIs). With
delta(x, y) = max(||x - y||^2, delta_min^2) (Eq. 9, read as a lower bound; see
paper-notes row 5), one step is worth

    G_t = sum_j V_j / min_i delta(L_j, L_i,t)                       (Eq. 10)

and an episode G = sum_t G_t (or max over t per POI, paper-notes row 7). Each rover
has eight sensors, two per quadrant (Eqs. 11-12), in the order
[POI q0..q3, rover q0..q3]; quadrant q covers angles [90q, 90q + 90) degrees
counter-clockwise from +x in the world frame, measured at the rover (row 14); a
point at the rover's own position counts in q0.

The pure functions take torch tensors or numpy arrays (returned as numpy) and are
batched over every leading axis. ``radius`` (paper-notes row 6) limits what counts:
POIs (and rovers, for the sensors) farther than ``radius`` are ignored.
"""
from __future__ import annotations

import torch

Tensor = torch.Tensor


def _torch(*arrays, dtype=None):
    """Convert inputs to tensors; report whether the caller gave numpy."""
    was_numpy = not isinstance(arrays[0], torch.Tensor)
    out = []
    for a in arrays:
        t = a if isinstance(a, torch.Tensor) else torch.as_tensor(a)
        if dtype is not None or not t.is_floating_point():
            t = t.to(dtype or torch.float64)
        out.append(t)
    return was_numpy, out


def _out(x: Tensor, was_numpy: bool):
    return x.detach().cpu().numpy() if was_numpy else x


def quadrant(dx: Tensor, dy: Tensor) -> Tensor:
    """Quadrant index of the vector (dx, dy): floor(angle / 90 deg), angle in [0, 360).

    Exact on the axes: +x -> 0, +y -> 1, -x -> 2, -y -> 3; the zero vector -> 0.
    """
    upper, lower = dy > 0, dy < 0
    q_upper = torch.where(dx > 0, 0, 1)
    q_lower = torch.where(dx < 0, 2, 3)
    q_axis = torch.where(dx < 0, 2, 0)
    return torch.where(upper, q_upper, torch.where(lower, q_lower, q_axis))


def bounded_sq_dist(a: Tensor, b: Tensor, delta_min: float) -> tuple[Tensor, Tensor]:
    """Pairwise (b - a) vectors' squared length, raw and bounded below by delta_min^2.

    ``a``: ``[..., N, 2]``, ``b``: ``[..., M, 2]`` -> ``[..., N, M]`` each.
    """
    diff = b.unsqueeze(-3) - a.unsqueeze(-2)
    d2 = (diff * diff).sum(-1)
    return d2, d2.clamp(min=delta_min * delta_min)


def sensors(rover_pos, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None,
            rover_radius: float | None = None):
    """Eight sensor values per rover, ``[..., N, 8]`` (Eqs. 11-12).

    ``rover_pos``: ``[..., N, 2]``; ``poi_pos``: ``[..., P, 2]``; ``poi_values``: ``[..., P]``.
    ``radius`` limits the POI sensors and ``rover_radius`` the rover sensors
    (``rover_radius`` defaults to ``radius``).
    """
    was_numpy, (rp, pp, pv) = _torch(rover_pos, poi_pos, poi_values)
    rover_radius = radius if rover_radius is None else rover_radius
    poi_part = _quadrant_sums(rp, pp, pv.unsqueeze(-2), delta_min, radius, exclude_self=False)
    ones = torch.ones(rp.shape[:-1], dtype=rp.dtype, device=rp.device).unsqueeze(-2)
    rover_part = _quadrant_sums(rp, rp, ones, delta_min, rover_radius, exclude_self=True)
    return _out(torch.cat([poi_part, rover_part], dim=-1), was_numpy)


def _quadrant_sums(at: Tensor, objs: Tensor, values: Tensor, delta_min: float,
                   radius: float | None, exclude_self: bool) -> Tensor:
    """sum over objects in each quadrant of value / delta, ``[..., N, 4]``."""
    diff = objs.unsqueeze(-3) - at.unsqueeze(-2)  # [..., N, M, 2]
    d2 = (diff * diff).sum(-1)
    contrib = values / d2.clamp(min=delta_min * delta_min)
    if radius is not None:
        contrib = torch.where(d2 <= radius * radius, contrib, torch.zeros_like(contrib))
    if exclude_self:
        n = at.shape[-2]
        contrib = contrib * (1 - torch.eye(n, dtype=contrib.dtype, device=contrib.device))
    q = quadrant(diff[..., 0], diff[..., 1])
    out = torch.zeros(*contrib.shape[:-1], 4, dtype=contrib.dtype, device=contrib.device)
    return out.scatter_add_(-1, q, contrib)


def _poi_terms(rover_pos: Tensor, poi_pos: Tensor, poi_values: Tensor, delta_min: float,
               radius: float | None, need_second: bool):
    """Per POI: V_j / (nearest bounded distance), its rover, and V_j / second nearest.

    Returns ``best [..., P]``, ``nearest [..., P]`` (rover index) and
    ``second [..., P]`` (0 where there is no second rover or it is out of range).
    """
    d2, bounded = bounded_sq_dist(poi_pos, rover_pos, delta_min)  # [..., P, N]
    if radius is not None:
        bounded = torch.where(d2 <= radius * radius, bounded, torch.full_like(bounded, float("inf")))
    k = 2 if (need_second and rover_pos.shape[-2] > 1) else 1
    vals, idx = torch.topk(bounded, k, dim=-1, largest=False)
    best = poi_values / vals[..., 0]
    second = poi_values / vals[..., 1] if k == 2 else torch.zeros_like(best)
    return best, idx[..., 0], second


def step_reward(rover_pos, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None):
    """G_t: ``rover_pos [..., N, 2]`` -> ``[...]`` (Eq. 10's inner sum)."""
    was_numpy, (rp, pp, pv) = _torch(rover_pos, poi_pos, poi_values)
    best, _, _ = _poi_terms(rp, pp, pv, delta_min, radius, need_second=False)
    return _out(best.sum(-1), was_numpy)


def step_difference(rover_pos, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None):
    """D_i,t = G_t - G_t without rover i, for every rover: ``[..., N, 2]`` -> ``[..., N]``.

    Only a POI's nearest rover changes G_t when removed, by V/nearest - V/second.
    """
    was_numpy, (rp, pp, pv) = _torch(rover_pos, poi_pos, poi_values)
    best, nearest, second = _poi_terms(rp, pp, pv, delta_min, radius, need_second=True)
    gain = best - second
    d = torch.zeros(*rp.shape[:-1], dtype=gain.dtype, device=gain.device)
    return _out(d.scatter_add_(-1, nearest, gain), was_numpy)


def _broadcast_pois(trajectory: Tensor, poi_pos: Tensor, poi_values: Tensor):
    """POIs ``[..., P, 2]`` against a trajectory ``[..., T, N, 2]``: add the T axis."""
    return poi_pos.unsqueeze(-3), poi_values.unsqueeze(-2)


def global_reward(trajectory, poi_pos, poi_values, delta_min: float = 1.0,
                  radius: float | None = None, aggregate: str = "sum"):
    """G of an episode, ``trajectory [..., T, N, 2]`` -> ``[...]`` (Eq. 10).

    ``aggregate="sum"`` sums G_t over steps; ``"max"`` takes, per POI, its best
    observation over the episode.
    """
    was_numpy, (tr, pp, pv) = _torch(trajectory, poi_pos, poi_values)
    pp, pv = _broadcast_pois(tr, pp, pv)
    best, _, _ = _poi_terms(tr, pp, pv, delta_min, radius, need_second=False)  # [..., T, P]
    g = best.sum((-1, -2)) if aggregate == "sum" else best.amax(-2).sum(-1)
    return _out(g, was_numpy)


def difference_rewards(trajectory, poi_pos, poi_values, delta_min: float = 1.0,
                       radius: float | None = None, aggregate: str = "sum"):
    """D_i = G - G without rover i for every rover, ``[..., T, N, 2]`` -> ``[..., N]``.

    One batched pass: per POI and step, the nearest and second-nearest rover.
    """
    was_numpy, (tr, pp, pv) = _torch(trajectory, poi_pos, poi_values)
    pp, pv = _broadcast_pois(tr, pp, pv)
    best, nearest, second = _poi_terms(tr, pp, pv, delta_min, radius, need_second=True)
    n = tr.shape[-2]
    if aggregate == "sum":
        gain = (best - second)  # [..., T, P]
        d = torch.zeros(*gain.shape[:-1], n, dtype=gain.dtype, device=gain.device)
        return _out(d.scatter_add_(-1, nearest, gain).sum(-2), was_numpy)
    # max over t per POI: without rover i, each (t, j) is worth `second` where i is
    # the nearest and `best` elsewhere; take the max over t of that, per rover.
    is_near = torch.nn.functional.one_hot(nearest, n).to(best.dtype)  # [..., T, P, N]
    without = torch.where(is_near.bool(), second.unsqueeze(-1), best.unsqueeze(-1))
    g_without = without.amax(-3).sum(-2)  # [..., N]
    g = best.amax(-2).sum(-1)
    return _out(g.unsqueeze(-1) - g_without, was_numpy)


class RoverDomain:
    """The rover world as the CCEA sees it: batched episodes on one device.

    Positions are ``[R, B, N, 2]`` (trials, teams, rovers); POIs are per trial,
    ``[R, P, 2]`` with values ``[R, P]``, drawn once per trial.
    """

    has_counterfactual = True
    kind = "continuous"
    obs_dim = 8
    act_dim = 2

    def __init__(self, cfg, device: str = "cpu", dtype=torch.float32):
        self.cfg, self.device, self.dtype = cfg, torch.device(device), dtype

    @property
    def n_agents(self) -> int:
        return self.cfg.n_rovers

    @classmethod
    def from_config(cls, cfg, device: str = "cpu") -> "RoverDomain":
        return cls(cfg, device)

    @staticmethod
    def check_config(cfg) -> None:
        pass

    # -- random draws, one generator per trial ------------------------------------
    def _uniform(self, gens, *shape) -> Tensor:
        return torch.stack([torch.rand(*shape, generator=g, device=self.device, dtype=self.dtype) for g in gens])

    def draw_pois(self, gens) -> tuple[Tensor, Tensor]:
        c = self.cfg
        pos = self._uniform(gens, c.n_pois, 2) * c.world_size
        val = c.poi_value_low + (c.poi_value_high - c.poi_value_low) * self._uniform(gens, c.n_pois)
        return pos, val

    def draw_starts(self, gens, n_teams: int) -> Tensor:
        c = self.cfg
        box = self._uniform(gens, n_teams, c.n_rovers, 2) - 0.5
        return c.world_size / 2 + c.start_box * box

    # -- dynamics and evaluation --------------------------------------------------
    def move(self, pos: Tensor, action: Tensor) -> Tensor:
        """Apply displacements, at most ``move_limit`` long, staying inside the world."""
        lim = self.cfg.move_limit
        if self.cfg.move_clip == "norm":
            norm = action.norm(dim=-1, keepdim=True)
            action = action * torch.clamp(lim / norm.clamp(min=1e-12), max=1.0)
        else:
            action = action.clamp(-lim, lim)
        return (pos + action).clamp(0.0, self.cfg.world_size)

    def observe(self, pos: Tensor, pois) -> Tensor:
        poi_pos, poi_val = pois
        return sensors(pos, poi_pos.unsqueeze(1), poi_val.unsqueeze(1), self.cfg.delta_min,
                       self.cfg.sensor_radius)

    def evaluate(self, pos: Tensor, pois, actions=None, states=None):
        from .outcome import StepOutcome

        poi_pos, poi_val = pois
        G = step_reward(pos, poi_pos.unsqueeze(1), poi_val.unsqueeze(1), self.cfg.delta_min, self.cfg.radius)
        return StepOutcome(actions=actions, G=G, info=(pos, pois), states=states)

    def difference(self, outcome) -> Tensor:
        pos, (poi_pos, poi_val) = outcome.info
        return step_difference(pos, poi_pos.unsqueeze(1), poi_val.unsqueeze(1), self.cfg.delta_min, self.cfg.radius)

    def episode_global(self, trajectory: Tensor, pois) -> Tensor:
        """G of whole episodes, ``[R, B, T, N, 2]`` -> ``[R, B]`` (the domain's aggregate)."""
        poi_pos, poi_val = pois
        return global_reward(trajectory, poi_pos[:, None], poi_val[:, None], self.cfg.delta_min,
                             self.cfg.radius, self.cfg.aggregate)

    def episode_difference(self, trajectory: Tensor, pois) -> Tensor:
        poi_pos, poi_val = pois
        return difference_rewards(trajectory, poi_pos[:, None], poi_val[:, None], self.cfg.delta_min,
                                  self.cfg.radius, self.cfg.aggregate)
