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
from dr_robot import rover_core

from .outcome import StepOutcome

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


def _shared(points: Tensor, pois: Tensor, values: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Broadcast ``points [..., N, 2]``, ``pois [..., P, 2]`` and ``values [..., P]``
    over their leading axes, as numpy would (views, no copies)."""
    lead = torch.broadcast_shapes(points.shape[:-2], pois.shape[:-2], values.shape[:-1])
    return (points.expand(*lead, *points.shape[-2:]), pois.expand(*lead, *pois.shape[-2:]),
            values.expand(*lead, values.shape[-1]))


def _per_step(trajectory: Tensor, pois: Tensor, values: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`_shared` for a trajectory ``[..., T, N, 2]``: POIs with as many axes as the
    trajectory (``[..., T, P, 2]``, values ``[..., T, P]``) change per step; fewer
    (``[P, 2]``, ``[B, P, 2]``, ...) are shared by the T steps."""
    if pois.dim() < trajectory.dim():
        pois = pois.unsqueeze(-3)
    if values.dim() < trajectory.dim() - 1:
        values = values.unsqueeze(-2)
    return _shared(trajectory, pois, values)


def _out(x: Tensor, was_numpy: bool):
    return x.detach().cpu().numpy() if was_numpy else x


def quadrant(dx: Tensor, dy: Tensor) -> Tensor:
    """Quadrant index of the vector (dx, dy): floor(angle / 90 deg), angle in [0, 360).

    Exact on the axes: +x -> 0, +y -> 1, -x -> 2, -y -> 3; the zero vector -> 0.
    """
    masks = quadrant_masks(dx, dy)
    return sum(q * m for q, m in enumerate(masks)).round().long()


def half_planes(dx: Tensor, dy: Tensor) -> tuple[Tensor, Tensor]:
    """0/1 float masks of the upper half (q0 or q1) and the right half (q0 or q3).

    With sx, sy the signs of dx, dy: upper = [2 sy + sx >= 0], right = [2 sx - sy >= 0],
    which puts each axis and the zero vector in the quadrant the angle convention
    gives. Pure arithmetic on purpose: torch's CPU comparisons cost about 5x a multiply.
    """
    sx, sy = torch.sign(dx), torch.sign(dy)
    upper = torch.add(sx, sy, alpha=2).add_(1).clamp_(0, 1)
    right = torch.add(sy, sx, alpha=-2).neg_().add_(1).clamp_(0, 1)
    return upper, right


def quadrant_masks(dx: Tensor, dy: Tensor) -> list[Tensor]:
    """Four 0/1 float masks, one per quadrant (q0 = upper right, counter-clockwise)."""
    upper, right = half_planes(dx, dy)
    return [upper * right, upper * (1 - right), (1 - upper) * (1 - right), (1 - upper) * right]


def pairs(at: Tensor, objs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Offsets and squared distances from points ``at [..., N, 2]`` to ``objs [..., M, 2]``.

    Object-major on purpose: each is ``[M, ..., N]``, so sums over objects are
    reductions over the leading axis, which vectorise across everything else.
    """
    ox = objs[..., 0].movedim(-1, 0).unsqueeze(-1)
    oy = objs[..., 1].movedim(-1, 0).unsqueeze(-1)
    dx = ox - at[..., 0].unsqueeze(0)
    dy = oy - at[..., 1].unsqueeze(0)
    return dx, dy, dx * dx + dy * dy


def quadrant_sums(dx: Tensor, dy: Tensor, d2: Tensor, values, delta_min: float,
                  radius: float | None, exclude_self: bool) -> Tensor:
    """Sum over objects in each quadrant of value / delta: ``[M, ..., N]`` -> ``[..., N, 4]``.

    ``values`` broadcasts against ``[M, ..., N]``; ``exclude_self`` drops the pairs
    m == n (a rover does not sense itself).
    """
    contrib = values / d2.clamp(min=delta_min * delta_min)
    if radius is not None:
        contrib = contrib * (d2 <= radius * radius)
    if exclude_self:
        m = d2.shape[0]
        eye = torch.eye(m, dtype=contrib.dtype, device=contrib.device)
        contrib = contrib * (1 - eye).reshape(m, *([1] * (d2.dim() - 2)), m)
    upper, right = half_planes(dx, dy)
    # split the contributions exactly (each mask is 0 or 1, so x - x*m is x or 0)
    c_up = contrib * upper
    c_down = contrib - c_up
    c_q0 = c_up * right
    c_q3 = c_down * right
    parts = (c_q0, c_up - c_q0, c_down - c_q3, c_q3)
    return torch.stack([p.sum(0) for p in parts], dim=-1)


def sensors(rover_pos, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None,
            rover_radius: float | None = None):
    """Eight sensor values per rover, ``[..., N, 8]`` (Eqs. 11-12).

    ``rover_pos``: ``[..., N, 2]``; ``poi_pos``: ``[..., P, 2]``; ``poi_values``: ``[..., P]``,
    broadcast over their leading axes. ``radius`` limits the POI sensors and
    ``rover_radius`` the rover sensors (``rover_radius`` defaults to ``radius``).
    The reference, in numpy, is ``dr_robot.rover_core.sensors``.
    """
    was_numpy, (rp, pp, pv) = _torch(rover_pos, poi_pos, poi_values)
    rp, pp, pv = _shared(rp, pp, pv)
    rover_radius = radius if rover_radius is None else rover_radius
    return _out(sensors_from(pairs(rp, pp), pairs(rp, rp), pv, delta_min, radius, rover_radius), was_numpy)


def sensors_from(poi_pairs, rover_pairs, poi_values: Tensor, delta_min: float,
                 radius: float | None, rover_radius: float | None) -> Tensor:
    """:func:`sensors` from precomputed :func:`pairs` (POI values ``[..., P]``)."""
    values = poi_values.movedim(-1, 0).unsqueeze(-1)
    poi_part = quadrant_sums(*poi_pairs, values, delta_min, radius, exclude_self=False)
    rover_part = quadrant_sums(*rover_pairs, 1.0, delta_min, rover_radius, exclude_self=True)
    return torch.cat([poi_part, rover_part], dim=-1)


def poi_terms(d2: Tensor, poi_values: Tensor, delta_min: float, radius: float | None, need_second: bool):
    """Per POI: V_j / nearest bounded distance, that rover's index, V_j / second nearest.

    ``d2``: rover-to-POI squared distances ``[P, ..., N]`` (from :func:`pairs`);
    ``poi_values``: ``[..., P]``. Returns ``best``, ``nearest`` and ``second``, each
    ``[..., P]`` (the last two None unless ``need_second``); ``second`` is 0 where no
    second rover is in range.
    """
    bounded = d2.clamp(min=delta_min * delta_min)
    if radius is not None:
        bounded = bounded.masked_fill(d2 > radius * radius, float("inf"))
    bounded = bounded.movedim(0, -1)  # [..., N, P]: reductions over N vectorise over P
    if not need_second:
        return poi_values / bounded.amin(-2), None, None
    first, nearest = bounded.min(-2)
    best = poi_values / first
    if bounded.shape[-2] == 1:
        return best, nearest, torch.zeros_like(best)
    second = bounded.scatter(-2, nearest.unsqueeze(-2), float("inf")).amin(-2)
    return best, nearest, poi_values / second


def difference_from_terms(best: Tensor, nearest: Tensor, second: Tensor, n_rovers: int) -> Tensor:
    """D_i from :func:`poi_terms`: a POI's nearest rover is worth V/nearest - V/second."""
    d = torch.zeros(*best.shape[:-1], n_rovers, dtype=best.dtype, device=best.device)
    return d.scatter_add_(-1, nearest, best - second)


def step_reward(rover_pos, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None):
    """G_t: ``rover_pos [..., N, 2]`` -> ``[...]`` (Eq. 10's inner sum); POIs broadcast."""
    was_numpy, (rp, pp, pv) = _torch(rover_pos, poi_pos, poi_values)
    rp, pp, pv = _shared(rp, pp, pv)
    best, _, _ = poi_terms(pairs(rp, pp)[2], pv, delta_min, radius, need_second=False)
    return _out(best.sum(-1), was_numpy)


def step_difference(rover_pos, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None):
    """D_i,t = G_t - G_t without rover i, for every rover: ``[..., N, 2]`` -> ``[..., N]``.

    Only a POI's nearest rover changes G_t when removed, by V/nearest - V/second.
    POIs broadcast as in :func:`step_reward`.
    """
    was_numpy, (rp, pp, pv) = _torch(rover_pos, poi_pos, poi_values)
    rp, pp, pv = _shared(rp, pp, pv)
    terms = poi_terms(pairs(rp, pp)[2], pv, delta_min, radius, need_second=True)
    return _out(difference_from_terms(*terms, rp.shape[-2]), was_numpy)


def global_reward(trajectory, poi_pos, poi_values, delta_min: float = 1.0,
                  radius: float | None = None, aggregate: str = "sum"):
    """G of an episode, ``trajectory [..., T, N, 2]`` -> ``[...]`` (Eq. 10).

    ``poi_pos [..., P, 2]`` and ``poi_values [..., P]`` broadcast against the leading
    axes and are shared by the T steps (``[P, 2]``, ``[B, P, 2]``, ...), or change per
    step when given with the step axis (``[..., T, P, 2]``, values ``[..., T, P]``).
    ``aggregate="sum"`` sums G_t over steps; ``"max"`` takes, per POI, its best
    observation over the episode.
    """
    was_numpy, (tr, pp, pv) = _torch(trajectory, poi_pos, poi_values)
    tr, pp, pv = _per_step(tr, pp, pv)
    best, _, _ = poi_terms(pairs(tr, pp)[2], pv, delta_min, radius, False)
    g = best.sum((-1, -2)) if aggregate == "sum" else best.amax(-2).sum(-1)  # best: [..., T, P]
    return _out(g, was_numpy)


def difference_rewards(trajectory, poi_pos, poi_values, delta_min: float = 1.0,
                       radius: float | None = None, aggregate: str = "sum"):
    """D_i = G - G without rover i for every rover, ``[..., T, N, 2]`` -> ``[..., N]``.

    One batched pass: per POI and step, the nearest and second-nearest rover. POIs
    broadcast as in :func:`global_reward`.
    """
    was_numpy, (tr, pp, pv) = _torch(trajectory, poi_pos, poi_values)
    tr, pp, pv = _per_step(tr, pp, pv)
    d2 = pairs(tr, pp)[2]
    best, nearest, second = poi_terms(d2, pv, delta_min, radius, need_second=True)
    n = tr.shape[-2]
    if aggregate == "sum":
        return _out(difference_from_terms(best, nearest, second, n).sum(-2), was_numpy)
    # max over t per POI: without rover i, each (t, j) is worth `second` where i is
    # the nearest and `best` elsewhere; take the max over t of that, per rover.
    is_near = torch.nn.functional.one_hot(nearest, n).bool()  # [..., T, P, N]
    without = torch.where(is_near, second.unsqueeze(-1), best.unsqueeze(-1))
    g_without = without.amax(-3).sum(-2)  # [..., N]
    g = best.amax(-2).sum(-1)
    return _out(g.unsqueeze(-1) - g_without, was_numpy)


class RoverDomain:
    """The rover world as the CCEA sees it: batched episodes on one device.

    Positions are ``[R, B, N, 2]`` (trials, teams, rovers); POIs are per trial,
    ``[R, P, 2]`` with values ``[R, P]``, drawn once per trial.
    """

    kind = "continuous"
    obs_dim = rover_core.OBS_DIM
    act_dim = rover_core.ACT_DIM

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
        val = rover_core.poi_values(self._uniform(gens, c.n_pois), c.poi_value_low, c.poi_value_high)
        return pos, val

    def draw_starts(self, gens, n_teams: int) -> Tensor:
        c = self.cfg
        return rover_core.start_positions(self._uniform(gens, n_teams, c.n_rovers, 2), c.world_size, c.start_box)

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

    def poi_pairs(self, pos: Tensor, pois):
        """Rover-to-POI offsets and distances at ``pos [R, B, N, 2]`` (see :func:`pairs`)."""
        return pairs(pos, pois[0].unsqueeze(1))

    def observe(self, pos: Tensor, pois, poi_pairs=None) -> Tensor:
        """Sensors ``[R, B, N, 8]``; pass ``poi_pairs`` to reuse this step's distances."""
        poi_pairs = self.poi_pairs(pos, pois) if poi_pairs is None else poi_pairs
        r = self.cfg.sensor_radius
        return sensors_from(poi_pairs, pairs(pos, pos), pois[1].unsqueeze(1), self.cfg.delta_min, r, r)

    def evaluate(self, pos: Tensor, pois, actions=None, states=None, poi_pairs=None):
        """G_t of every team at ``pos``, as a StepOutcome the rewards read."""
        poi_pairs = self.poi_pairs(pos, pois) if poi_pairs is None else poi_pairs
        best, _, _ = poi_terms(poi_pairs[2], pois[1].unsqueeze(1), self.cfg.delta_min, self.cfg.radius, False)
        return StepOutcome(actions=actions, G=best.sum(-1), info=(pos, pois, poi_pairs), states=states)

    def difference(self, outcome) -> Tensor:
        """Analytic D_i,t of every rover, ``[R, B, N]``."""
        pos, pois, poi_pairs = outcome.info
        terms = poi_terms(poi_pairs[2], pois[1].unsqueeze(1), self.cfg.delta_min, self.cfg.radius, True)
        return difference_from_terms(*terms, pos.shape[-2])

    def episode_global(self, trajectory: Tensor, pois) -> Tensor:
        """G of whole episodes, ``[R, B, T, N, 2]`` -> ``[R, B]`` (the domain's aggregate)."""
        poi_pos, poi_val = pois
        return global_reward(trajectory, poi_pos[:, None], poi_val[:, None], self.cfg.delta_min,
                             self.cfg.radius, self.cfg.aggregate)

    def episode_difference(self, trajectory: Tensor, pois) -> Tensor:
        poi_pos, poi_val = pois
        return difference_rewards(trajectory, poi_pos[:, None], poi_val[:, None], self.cfg.delta_min,
                                  self.cfg.radius, self.cfg.aggregate)
