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

from ..options.errors import ConfigError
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


def _bounded(d2: Tensor, delta_min: float, radius: float | None) -> Tensor:
    """delta of Eq. 9 per rover and POI, inf beyond ``radius``: ``[P, ..., N]`` -> ``[..., N, P]``."""
    bounded = d2.clamp(min=delta_min * delta_min)
    if radius is not None:
        bounded = bounded.masked_fill(d2 > radius * radius, float("inf"))
    return bounded.movedim(0, -1)


def coupled_terms(d2: Tensor, poi_values: Tensor, delta_min: float, radius: float | None, coupling: int):
    """A POI's step value under coupling k (paper-notes, "Tight coupling"): V_j k / S_k,
    S_k the sum of the k smallest delta of rovers within ``radius``; 0 unless k are.

    Returns ``best [..., P]``, ``order [..., m, P]`` (the m = min(k + 1, N) nearest
    rovers' indices) and ``near [..., m, P]`` (their delta, ascending)."""
    bounded = _bounded(d2, delta_min, radius)
    m = min(coupling + 1, bounded.shape[-2])
    near, order = bounded.topk(m, dim=-2, largest=False, sorted=True)
    if near.shape[-2] < coupling:
        return torch.zeros_like(poi_values.expand(near.shape[:-2] + near.shape[-1:])), order, near
    return poi_values * coupling / near[..., :coupling, :].sum(-2), order, near


def coupled_without(best: Tensor, near: Tensor, poi_values: Tensor, coupling: int) -> Tensor:
    """Each POI's step value without the s-th of its k nearest rovers, ``[..., k, P]``:
    the (k + 1)-th takes its place. The k-sums are added up, not subtracted (no
    cancellation, and an absent rover's inf stays inf)."""
    k = coupling
    if near.shape[-2] <= k:  # no (k + 1)-th rover: any of the k leaving ends the observation
        return torch.zeros(*best.shape[:-1], min(k, near.shape[-2]), best.shape[-1], dtype=best.dtype,
                           device=best.device)
    others = torch.tensor([[j for j in range(k + 1) if j != s] for s in range(k)], device=near.device)
    sums = near[..., others.reshape(-1), :].unflatten(-2, (k, k)).sum(-2)  # [..., k, P]
    return poi_values.unsqueeze(-2) * k / sums


def coupled_difference_steps(d2: Tensor, poi_values: Tensor, delta_min: float, radius: float | None,
                             coupling: int):
    """Per step: ``best [..., P]``, and ``without [..., P, N]``, each POI's value
    without each rover (``best`` for a rover outside its k nearest)."""
    best, order, near = coupled_terms(d2, poi_values, delta_min, radius, coupling)
    n = d2.shape[-1]
    gone = coupled_without(best, near, poi_values, coupling)  # [..., s, P]
    s = gone.shape[-2]
    without = best.unsqueeze(-1).expand(*best.shape, n).clone()  # [..., P, N]
    return best, without.scatter_(-1, order[..., :s, :].transpose(-1, -2), gone.transpose(-1, -2))


def partners_values(d2: Tensor, poi_values: Tensor, delta_min: float, radius: float | None, coupling: int,
                    partners: int):
    """Each POI's step value without and with n counterfactual partners, copies of
    rover i at its place, added (D++): yields ``[..., P, 1]`` (none added) and then
    ``[..., P, N]`` for n = 1..``partners`` in turn (one at a time: a D++ of many
    partners holds one n's values, not all).

    With S(m) the sum of the m smallest delta and d_i rover i's, the k smallest of the
    list with n copies of d_i more sum to min over c = 0..min(n, k) of S(k - c) + c d_i.
    Every value comes from the same S, and a copy counts only where it lowers S(k) by
    more than rounding: where copies change nothing, the value is the first one's, bit
    for bit (D++'s escalation compares these values, and a rise of one ulp is none)."""
    k = coupling
    bounded = _bounded(d2, delta_min, radius)  # [..., N, P]
    m = min(k, bounded.shape[-2])
    near = bounded.topk(m, dim=-2, largest=False, sorted=True).values
    inf = torch.full_like(near[..., :1, :], float("inf"))
    near = torch.cat([near, inf.expand(*near.shape[:-2], k - m, near.shape[-1])], -2) if m < k else near
    prefix = torch.cat([torch.zeros_like(near[..., :1, :]), near.cumsum(-2)], -2)  # S(0..k): [..., k+1, P]
    mine = bounded.transpose(-1, -2)  # d_i: [..., P, N]
    s_k = prefix[..., k, :].unsqueeze(-1)  # [..., P, 1]
    yield poi_values.unsqueeze(-1) * k / s_k
    below = s_k * (1 - 4 * k * torch.finfo(s_k.dtype).eps)  # lower than this: a real change, not rounding
    total = s_k.expand_as(mine)
    for n in range(1, partners + 1):  # the running min over c = 0..min(n, k)
        if n <= k:
            candidate = prefix[..., k - n, :].unsqueeze(-1) + n * mine
            total = torch.where(candidate < below, torch.minimum(total, candidate), total)
        yield poi_values.unsqueeze(-1) * k / total


def escalate(d: Tensor, dpp: Tensor, tol: Tensor | float = 0.0) -> Tensor:
    """D++'s choice per rover (paper-notes, "D++"): D unless D++ with k - 1 partners is
    above it; then D++ with the fewest partners n at which it rises over n - 1's (D
    being 0 partners'). ``d [..., N]``, ``dpp [..., k-1, N]`` -> ``[..., N]``.

    ``tol`` (broadcast to ``[..., N]``): what a rise must exceed, the rounding of the
    values compared; D++(k - 1) must exceed D by (k - 1) tol, so that one of the k - 1
    steps between them rises by more than tol."""
    if dpp.shape[-2] == 0:
        return d
    seq = torch.cat([d.unsqueeze(-2), dpp], -2)  # [..., k, N]: 0..k-1 partners
    tol = torch.as_tensor(tol, dtype=d.dtype, device=d.device)
    rises = seq[..., 1:, :] - seq[..., :-1, :] > (tol.unsqueeze(-2) if tol.dim() else tol)
    first = rises.to(torch.int8).argmax(-2, keepdim=True)  # the first rise (one exists when escalating)
    chosen = dpp.gather(-2, first).squeeze(-2)
    return torch.where(dpp[..., -1, :] - d > dpp.shape[-2] * tol, chosen, d)


def difference_from_terms(best: Tensor, nearest: Tensor, second: Tensor, n_rovers: int) -> Tensor:
    """D_i from :func:`poi_terms`: a POI's nearest rover is worth V/nearest - V/second."""
    d = torch.zeros(*best.shape[:-1], n_rovers, dtype=best.dtype, device=best.device)
    return d.scatter_add_(-1, nearest, best - second)


def step_values(d2: Tensor, poi_values: Tensor, delta_min: float, radius: float | None, coupling: int = 1):
    """Each POI's G_t term ``[..., P]`` from :func:`pairs`' ``d2``, at any coupling."""
    if coupling == 1:
        return poi_terms(d2, poi_values, delta_min, radius, need_second=False)[0]
    return coupled_terms(d2, poi_values, delta_min, radius, coupling)[0]


def step_difference_from(d2: Tensor, poi_values: Tensor, delta_min: float, radius: float | None,
                         coupling: int = 1) -> Tensor:
    """D_i,t ``[..., N]`` from :func:`pairs`' ``d2``, at any coupling."""
    if coupling == 1:
        return difference_from_terms(*poi_terms(d2, poi_values, delta_min, radius, True), d2.shape[-1])
    best, without = coupled_difference_steps(d2, poi_values, delta_min, radius, coupling)
    return (best.unsqueeze(-1) - without).sum(-2)


def step_reward(rover_pos, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None,
                coupling: int = 1):
    """G_t: ``rover_pos [..., N, 2]`` -> ``[...]`` (Eq. 10's inner sum); POIs broadcast."""
    was_numpy, (rp, pp, pv) = _torch(rover_pos, poi_pos, poi_values)
    rp, pp, pv = _shared(rp, pp, pv)
    return _out(step_values(pairs(rp, pp)[2], pv, delta_min, radius, coupling).sum(-1), was_numpy)


def step_difference(rover_pos, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None,
                    coupling: int = 1):
    """D_i,t = G_t - G_t without rover i, for every rover: ``[..., N, 2]`` -> ``[..., N]``.

    Only a POI's k nearest rovers change G_t when removed (the nearest, by
    V/nearest - V/second, at coupling 1). POIs broadcast as in :func:`step_reward`.
    """
    was_numpy, (rp, pp, pv) = _torch(rover_pos, poi_pos, poi_values)
    rp, pp, pv = _shared(rp, pp, pv)
    return _out(step_difference_from(pairs(rp, pp)[2], pv, delta_min, radius, coupling), was_numpy)


def global_reward(trajectory, poi_pos, poi_values, delta_min: float = 1.0,
                  radius: float | None = None, aggregate: str = "sum", coupling: int = 1):
    """G of an episode, ``trajectory [..., T, N, 2]`` -> ``[...]`` (Eq. 10).

    ``poi_pos [..., P, 2]`` and ``poi_values [..., P]`` broadcast against the leading
    axes and are shared by the T steps (``[P, 2]``, ``[B, P, 2]``, ...), or change per
    step when given with the step axis (``[..., T, P, 2]``, values ``[..., T, P]``).
    ``aggregate="sum"`` sums G_t over steps; ``"max"`` takes, per POI, its best
    observation over the episode.
    """
    was_numpy, (tr, pp, pv) = _torch(trajectory, poi_pos, poi_values)
    tr, pp, pv = _per_step(tr, pp, pv)
    best = step_values(pairs(tr, pp)[2], pv, delta_min, radius, coupling)  # [..., T, P]
    return _out(_aggregate(best, aggregate), was_numpy)


def _aggregate(best: Tensor, aggregate: str) -> Tensor:
    """G from per-step POI terms ``[..., T, P]``."""
    return best.sum((-1, -2)) if aggregate == "sum" else best.amax(-2).sum(-1)


def difference_rewards(trajectory, poi_pos, poi_values, delta_min: float = 1.0,
                       radius: float | None = None, aggregate: str = "sum", coupling: int = 1):
    """D_i = G - G without rover i for every rover, ``[..., T, N, 2]`` -> ``[..., N]``.

    One batched pass: per POI and step, the nearest and second-nearest rover (the
    k + 1 nearest at coupling k). POIs broadcast as in :func:`global_reward`.
    """
    was_numpy, (tr, pp, pv) = _torch(trajectory, poi_pos, poi_values)
    tr, pp, pv = _per_step(tr, pp, pv)
    d2 = pairs(tr, pp)[2]
    if coupling > 1:
        return _out(_coupled_difference(d2, pv, delta_min, radius, aggregate, coupling), was_numpy)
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


def _coupled_difference(d2: Tensor, pv: Tensor, delta_min: float, radius, aggregate: str, coupling: int):
    best, without = coupled_difference_steps(d2, pv, delta_min, radius, coupling)  # [..., T, P], [..., T, P, N]
    if aggregate == "sum":
        return (best.unsqueeze(-1) - without).sum((-2, -3))
    return _aggregate(best, "max").unsqueeze(-1) - without.amax(-3).sum(-2)


ROUNDING_ULPS = 4  # the rounding D++ allows a rise, in ulps of what was summed (about 0.5 seen)


def dpp_rewards(trajectory, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None,
                aggregate: str = "sum", coupling: int = 1, partners: int | None = None,
                escalation: bool = True):
    """D++ of every rover (Rahmattalabi et al., IROS 2016), ``[..., T, N, 2]`` -> ``[..., N]``.

    D++_i(n) = (G(z + n copies of rover i) - G(z)) / n, the copies at rover i's place
    at every step; ``partners`` (default k - 1) the most copies. With ``escalation``
    the rover gets :func:`escalate`'s choice between D and D++(1..partners); without,
    D++(partners) itself (``[..., N]`` either way). POIs broadcast as in :func:`global_reward`.
    """
    was_numpy, (tr, pp, pv) = _torch(trajectory, poi_pos, poi_values)
    tr, pp, pv = _per_step(tr, pp, pv)
    d2 = pairs(tr, pp)[2]
    partners = coupling - 1 if partners is None else partners
    d = (_coupled_difference(d2, pv, delta_min, radius, aggregate, coupling) if coupling > 1
         else difference_rewards(tr, pp, pv, delta_min, radius, aggregate))
    if partners < 1:
        return _out(d, was_numpy)
    values = partners_values(d2, pv, delta_min, radius, coupling, partners)
    best = next(values)  # [..., T, P, 1]: from the same sums as the partners' values
    gains = []
    for n, with_n in enumerate(values, 1):  # [..., T, P, N]
        if aggregate == "sum":  # the gains summed, not two sums subtracted: 0 where no copy counts
            gain = (with_n - best).sum((-2, -3))
        else:
            g, g_most = best.amax(-3).sum(-2), with_n.amax(-3).sum(-2)
            gain = g_most - g
        gains.append(gain / n)
    dpp = torch.stack(gains, -2)  # [..., n, N]
    if not escalation:
        return _out(dpp[..., -1, :], was_numpy)
    # D and D++ come from different sums: where they are equal, rounding may put either
    # above, so a rise counts only beyond the rounding of what was summed, and a tie goes
    # to D in float32 and float64 alike. With the sum, D adds up its terms without
    # cancelling and D++ its gains, each a value less another: the values of the steps
    # the copies change. With the max both are G less another G.
    if aggregate == "sum":
        scale = d.abs() + ((with_n + best) * (with_n != best)).sum((-2, -3))
    else:
        scale = g + g_most
    return _out(escalate(d, dpp, ROUNDING_ULPS * torch.finfo(d.dtype).eps * scale), was_numpy)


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
        """A coupled domain where a part of the platform computes coupling 1 only is
        refused before compute."""
        k = cfg.domain.coupling
        partners = getattr(cfg.reward, "partners", None)
        most = cfg.domain.n_rovers - 1
        if partners is not None and partners > most:
            raise ConfigError("reward.partners", f"counts copies of a rover beside the others: at most n_rovers - 1 "
                              f"({most}), got {partners}")
        if k > 1 and cfg.measure.samples > 0:
            raise ConfigError("measure.samples", f"the factoredness sampler's closed form is for coupling 1, not "
                              f"domain.coupling={k}; set measure.samples=0 (measure.selection_teams serves any coupling)")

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
        c = self.cfg
        poi_pairs = self.poi_pairs(pos, pois) if poi_pairs is None else poi_pairs
        best = step_values(poi_pairs[2], pois[1].unsqueeze(1), c.delta_min, c.radius, c.coupling)
        return StepOutcome(actions=actions, G=best.sum(-1), info=(pos, pois, poi_pairs), states=states)

    def difference(self, outcome) -> Tensor:
        """Analytic D_i,t of every rover, ``[R, B, N]``."""
        c = self.cfg
        pos, pois, poi_pairs = outcome.info
        return step_difference_from(poi_pairs[2], pois[1].unsqueeze(1), c.delta_min, c.radius, c.coupling)

    def _episode(self, fn, trajectory: Tensor, pois, **kw) -> Tensor:
        c = self.cfg
        poi_pos, poi_val = pois
        return fn(trajectory, poi_pos[:, None], poi_val[:, None], c.delta_min, c.radius, c.aggregate,
                  coupling=c.coupling, **kw)

    def episode_global(self, trajectory: Tensor, pois) -> Tensor:
        """G of whole episodes, ``[R, B, T, N, 2]`` -> ``[R, B]`` (the domain's aggregate)."""
        return self._episode(global_reward, trajectory, pois)

    def episode_difference(self, trajectory: Tensor, pois) -> Tensor:
        """D_i of whole episodes, ``[R, B, N]``."""
        return self._episode(difference_rewards, trajectory, pois)

    def episode_dpp(self, trajectory: Tensor, pois, partners: int | None = None, escalation: bool = True) -> Tensor:
        """D++_i of whole episodes, ``[R, B, N]`` (:func:`dpp_rewards`)."""
        return self._episode(dpp_rewards, trajectory, pois, partners=partners, escalation=escalation)
