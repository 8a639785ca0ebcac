"""A learned model of G_t over the rovers' joint positions, for the learned difference.

The rover's counterpart of ``joint.py`` (after Proper and Tumer, AAMAS 2012): one
model per trial of the step evaluation over the positions of all rovers, fitted
online from the trials' own (positions, G_t) pairs, and each rover's reward its
counterfactual difference under the model, D_i = G_hat(z) - G_hat(z without i).
Nothing of G's form is used: the model sees each rover's offset to each POI, that
offset's length, the POI's value, and the value G_t took.

It is a Deep Sets model (Zaheer et al., 2017), invariant to the order of the rovers:

    G_hat(z) = sum_j rho(s_j),   s_j = 1/N sum_i phi(z_i - p_j, |z_i - p_j|, V_j)

with phi and rho two-layer tanh networks (parameters ``[R, ...]``, one set per
trial). The pooling is a sum (scaled by the fixed 1/N), so removing rover i takes
its phi out of every s_j: the N counterfactuals cost one pass of rho over
``[N, P]`` pooled vectors, not N passes of the model.

With ``neighbours = k`` (a locality prior, for many rovers) each s_j pools only the
k rovers nearest POI j (scaled by 1/k). Removing rover i then changes only the s_j
of the POIs it is among the k nearest of, where the (k+1)-th nearest takes its
place: the counterfactuals cost ``(k + 1) x P`` passes of rho, and phi runs on ``(k + 1) x
P`` pairs a sample instead of ``N x P``.
"""
from __future__ import annotations

import math

import torch

Tensor = torch.Tensor
N_FEATURES = 4  # offset x, offset y, its length (world units / world size), the POI's value
EXP_LIMIT = 30.0  # log_sum pooling: phi clipped to +-30 before exp (float32 holds e^30 * N)
LOG_FLOOR = 1e-30  # and its sums floored before the log


def pooled_differences(terms: Tensor, rho, replaced: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """G_hat's pooled form at each sample and without each rover.

    ``terms [R, M, N, P, H]``: phi of every rover-POI pair, already scaled by the
    pooling's 1/N; ``rho``: pooled vectors ``[R, ..., P, H]`` -> ``[R, ..., P]``.
    ``replaced [R, 1, 1, P, H]``: the scaled phi of the position a rover is moved to
    instead of removed. Returns the totals ``[R, M]`` and the totals with each rover
    gone (or moved) ``[R, M, N]``, in the model's standardized units."""
    pooled = terms.sum(2)  # [R, M, P, H]
    total = rho(pooled).sum(-1)
    without = pooled.unsqueeze(2) - terms
    if replaced is not None:
        without = without + replaced
    return total, rho(without).sum(-1)


def per_sample(pois) -> tuple[Tensor, Tensor]:
    """POI positions and values, ``[R, P, 2]`` and ``[R, P]`` (a trial's) or per sample ``[R, M,
    P, 2]`` and ``[R, M, P]``, as ``[R, 1 or M, P, 2]`` and ``[R, 1 or M, P]``."""
    poi_pos, poi_val = pois
    if poi_pos.dim() == 3:
        return poi_pos[:, None], poi_val[:, None]
    return poi_pos, poi_val


def sums_of_the_others(t: Tensor) -> Tensor:
    """``out[:, :, r] = sum of t[:, :, s] over s != r`` for ``t [R, M, k, ...]``, from prefix and
    suffix sums (no subtraction, so no cancellation where one term dominates)."""
    zero = torch.zeros_like(t[:, :, :1])
    before = torch.cat([zero, t[:, :, :-1].cumsum(2)], dim=2)
    after = torch.cat([t.flip(2).cumsum(2).flip(2)[:, :, 1:], zero], dim=2)
    return before + after


def smallest(x: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """The k smallest of each row of ``x [..., N]``, smallest first, and their indices:
    ``topk``'s, by k passes of ``min``: on one CPU thread, rows of N = 100, best of 5
    (``torch.topk`` / this): 3.0x at k = 3 (``neighbours=2``), 1.6x at k = 5, 1.0x at k = 9."""
    x = x.clone()
    values, indices = [], []
    for _ in range(k):
        v, i = x.min(-1, keepdim=True)
        values.append(v)
        indices.append(i)
        x.scatter_(-1, i, float("inf"))
    return torch.cat(values, -1), torch.cat(indices, -1)


def counterfactual_differences(values, pos: Tensor, pois) -> tuple[Tensor, Tensor]:
    """``G_hat(z) - G_hat(z_i')`` for every rover ``[R, M, N]``, and G_hat(z) ``[R, M]``;
    ``values(pos, pois)`` gives G_hat at positions ``[R, M, N, 2]`` and at each
    counterfactual ``z_i'`` (``[R, M]``, ``[R, M, N]``): the model's, or G's own."""
    total, without = values(pos, pois)
    return total.unsqueeze(-1) - without, total


class PooledModel:
    """G_hat(z) per trial, fitted online; ``reward`` gives this step's differences from
    the model as it is, then fits it to the step (so the logged fit is held out)."""

    private = False  # one model per trial, not per agent: the CCEA keeps no copies per member

    def __init__(self, cfg, domain, n_trials: int):
        self.cfg, self.domain = cfg, domain
        R, H, N = n_trials, cfg.hidden, domain.n_agents
        dev, dt = domain.device, domain.dtype
        gen = torch.Generator().manual_seed(cfg.init_seed)

        def weights(*shape):  # N(0, 1 / fan-in), one draw per trial
            return (torch.randn(R, *shape, generator=gen, dtype=torch.float64) / math.sqrt(shape[0])).to(dev, dt)

        zeros = lambda *shape: torch.zeros(R, *shape, device=dev, dtype=dt)  # noqa: E731
        self.params = {"W1": weights(N_FEATURES, H), "b1": zeros(H), "W2": weights(H, H), "b2": zeros(H),
                       "U1": weights(H, H), "c1": zeros(H), "U2": weights(H), "c2": zeros()}
        self.adam = {k: (torch.zeros_like(v), torch.zeros_like(v)) for k, v in self.params.items()}
        self.updates = 0
        f64 = dict(device=dev, dtype=torch.float64)
        self.mean, self.var = torch.zeros(R, **f64), torch.ones(R, **f64)  # of G_t: the targets' standardization
        self.sq_err, self.g_var = torch.zeros(R, **f64), torch.zeros(R, **f64)  # held-out fit, running
        self.replay_pos = torch.zeros(R, cfg.replay, N, 2, device=dev, dtype=dt)
        self.replay_g = torch.zeros(R, cfg.replay, device=dev, dtype=dt)
        self.filled = 0
        self.rng = torch.Generator().manual_seed(cfg.init_seed + 1)
        self.k = cfg.neighbours if 0 < cfg.neighbours < N else 0  # 0: every rover in every sum
        self.scale = 1.0 / (self.k or N)
        # with neighbours: each replayed sample's k nearest rovers per POI, kept so a fit need not find them
        self.buffers = ("mean", "var", "sq_err", "g_var", "replay_pos", "replay_g") + (("replay_near",) if self.k else ())
        if self.k:
            self.replay_near = torch.zeros(R, cfg.replay, self.k, domain.cfg.n_pois, device=dev,
                                           dtype=torch.int16 if N <= 2 ** 15 else torch.int32)
        c = domain.cfg
        self.centre = torch.full((2,), c.world_size / 2, device=dev, dtype=dt)
        self.value_scale = max(c.poi_value_high, 1e-12)

    # -- the model ----------------------------------------------------------------
    def offsets(self, pos: Tensor, pois) -> tuple[Tensor, Tensor]:
        """Every rover-POI offset ``[R, M, N, P, 2]`` (over the world's size) from positions
        ``[R, M, N, 2]``, and the POIs' values ``[R, 1 or M, P]``."""
        poi_pos, poi_val = per_sample(pois)
        return (pos.unsqueeze(-2) - poi_pos.unsqueeze(-3)) / self.domain.cfg.world_size, poi_val

    def inputs(self, off: Tensor, poi_val: Tensor) -> Tensor:
        """phi's inputs ``[R, M, K, P, 4]`` from offsets ``[R, M, K, P, 2]``."""
        length = off.norm(dim=-1, keepdim=True)
        value = (poi_val / self.value_scale)[..., None, :, None].expand_as(length)
        return torch.cat([off, length, value], dim=-1)

    def features(self, pos: Tensor, pois) -> Tensor:
        """Every rover-POI pair's inputs ``[R, M, N, P, 4]`` from positions ``[R, M, N, 2]``."""
        return self.inputs(*self.offsets(pos, pois))

    def nearest(self, pos: Tensor, pois) -> tuple[Tensor, Tensor, Tensor]:
        """The k + 1 rovers nearest each POI, nearest first: their inputs ``[R, M, k + 1, P,
        4]``, indices ``[R, M, k + 1, P]`` and squared distances (over the world's size)."""
        poi_pos, poi_val = per_sample(pois)
        ws = self.domain.cfg.world_size  # POI-major [R, M, P, N], x and y apart: topk reads contiguous rows
        dx = (pos[..., None, :, 0] - poi_pos[..., :, None, 0]) / ws
        dy = (pos[..., None, :, 1] - poi_pos[..., :, None, 1]) / ws
        d2, idx = smallest(dx * dx + dy * dy, self.k + 1)
        off = torch.stack([dx.gather(-1, idx), dy.gather(-1, idx)], dim=-1).transpose(2, 3)
        return self.inputs(off, poi_val), idx.transpose(2, 3), d2.transpose(2, 3)

    @staticmethod
    def _layer(x: Tensor, W: Tensor, b: Tensor) -> Tensor:
        """``x [R, ..., F] @ W [R, F, H] + b [R, H]``, batched over the trials."""
        R = x.shape[0]
        y = torch.bmm(x.reshape(R, -1, x.shape[-1]), W) + b[:, None]
        return y.reshape(*x.shape[:-1], W.shape[-1])

    def phi(self, p: dict, f: Tensor) -> Tensor:
        return self._layer(torch.tanh(self._layer(f, p["W1"], p["b1"])), p["W2"], p["b2"])

    def rho(self, p: dict, s: Tensor) -> Tensor:
        h = torch.tanh(self._layer(s, p["U1"], p["c1"]))
        return self._layer(h, p["U2"].unsqueeze(-1), p["c2"].unsqueeze(-1)).squeeze(-1)

    def terms(self, p: dict, pos: Tensor, pois) -> Tensor:
        """Every rover-POI pair's pooled term ``[R, M, N, P, H]``."""
        return self.pooled_terms(p, self.features(pos, pois))

    def pooled_terms(self, p: dict, f: Tensor) -> Tensor:
        """The pooled terms of inputs ``f [..., 4]``, with the pooling's 1/N (or 1/k):
        phi itself (``pooling=sum``), or exp(phi) (``log_sum``, whose rho reads the
        log of the sum: a soft minimum or maximum over the rovers)."""
        out = self.phi(p, f)
        if self.cfg.pooling == "log_sum":
            out = out.clamp(-EXP_LIMIT, EXP_LIMIT).exp()
        return out * self.scale

    def pooled_rho(self, p: dict, s: Tensor) -> Tensor:
        """rho of pooled vectors ``[R, ..., P, H]`` -> ``[R, ..., P]``."""
        if self.cfg.pooling == "log_sum":  # a sum less one of its terms may round below 0
            s = s.clamp(min=LOG_FLOOR).log()
        return self.rho(p, s)

    def total(self, p: dict, pos: Tensor, pois, near: Tensor | None = None) -> Tensor:
        """G_hat at positions ``[R, M, N, 2]`` in standardized units, ``[R, M]``; ``near``:
        with neighbours, the k nearest rovers of each POI ``[R, M, k, P]``, if known."""
        if not self.k:
            terms = self.terms(p, pos, pois)
        else:
            if near is None:
                near = self.nearest(pos, pois)[1][:, :, :self.k]
            poi_pos, poi_val = per_sample(pois)
            R, M, N = pos.shape[:3]
            at = pos.unsqueeze(3).expand(R, M, N, near.shape[-1], 2).gather(
                2, near.long().unsqueeze(-1).expand(*near.shape, 2))  # [R, M, k, P, 2]
            off = (at - poi_pos.unsqueeze(2)) / self.domain.cfg.world_size
            terms = self.pooled_terms(p, self.inputs(off, poi_val))
        return self.pooled_rho(p, terms.sum(2)).sum(-1)

    def values(self, pos: Tensor, pois) -> tuple[Tensor, Tensor]:
        """G_hat at ``pos`` ``[R, M]`` and with each rover removed (or moved) ``[R, M, N]``,
        in G's units."""
        p = self.params
        if self.k:
            return self.in_g_units(*self.neighbour_values(p, pos, pois)[:2])
        terms = self.terms(p, pos, pois)
        replaced = None
        if self.cfg.counterfactual == "default":
            replaced = self.terms(p, self.centre.expand(pos.shape[0], 1, 1, 2), pois)
        return self.in_g_units(*pooled_differences(terms, lambda s: self.pooled_rho(p, s), replaced))

    def in_g_units(self, total: Tensor, without: Tensor) -> tuple[Tensor, Tensor]:
        """``[R, M]`` and ``[R, M, N]`` from the model's standardized units to G's."""
        sd, mean = self.var.sqrt().to(total.dtype), self.mean.to(total.dtype)
        return total * sd[:, None] + mean[:, None], without * sd[:, None, None] + mean[:, None, None]

    def neighbour_values(self, p: dict, pos: Tensor, pois) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`values` with ``neighbours = k`` (standardized units), and the k nearest
        rovers of each POI ``[R, M, k, P]``: a rover changes
        POI j's sum only as one of its k nearest, where the (k+1)-th (or, moved, itself
        at the centre, if nearer) takes its place; moved to the centre from outside
        them, it pushes out the k-th where the centre is nearer than that."""
        k = self.k
        f, idx, d2 = self.nearest(pos, pois)
        t = self.pooled_terms(p, f)  # [R, M, k + 1, P, H]
        pooled = t[:, :, :k].sum(2)  # [R, M, P, H]
        per_poi = self.pooled_rho(p, pooled)  # [R, M, P]
        others = sums_of_the_others(t[:, :, :k])  # each pool without rank r, added up, not subtracted:
        incoming = t[:, :, k]  # a pool of exp(phi) that one term dominates loses float32's digits to pool - t_r
        outside = None  # each POI's change when a rover from outside its k moves to the centre
        if self.cfg.counterfactual == "default":
            fc, d2c = self.centre_inputs(pos.shape[0], pois)  # [R, 1, 1, P, 4], [R, 1, P]
            tc = self.pooled_terms(p, fc).squeeze(2)  # [R, 1, P, H]
            incoming = torch.where((d2c < d2[:, :, k]).unsqueeze(-1), tc, incoming)
            pushed = self.pooled_rho(p, others[:, :, k - 1] + tc)
            outside = torch.where(d2c < d2[:, :, k - 1], per_poi - pushed, torch.zeros_like(per_poi))
        member = per_poi.unsqueeze(2) - self.pooled_rho(p, others + incoming.unsqueeze(2))
        R, M, N = pos.shape[:3]
        base = torch.zeros(R, M, N, device=pos.device, dtype=member.dtype)
        if outside is not None:
            member = member - outside.unsqueeze(2)  # counted once below for every rover
            base = base + outside.sum(-1, keepdim=True)
        diff = base.scatter_add(2, idx[:, :, :k].reshape(R, M, -1), member.reshape(R, M, -1))
        total = per_poi.sum(-1)
        return total, total.unsqueeze(-1) - diff, idx[:, :, :k]

    def centre_inputs(self, R: int, pois) -> tuple[Tensor, Tensor]:
        """The world's centre as a rover: inputs ``[R, 1, 1, P, 4]``, squared distances ``[R, 1, P]``."""
        off, poi_val = self.offsets(self.centre.expand(R, 1, 1, 2), pois)
        return self.inputs(off, poi_val), (off[..., 0] * off[..., 0] + off[..., 1] * off[..., 1])[:, :, 0]

    def of_one(self, pos: Tensor, i: Tensor, pois) -> tuple[Tensor, Tensor]:
        """G_hat at ``pos [R, M, N, 2]`` and rover ``i [R, M]``'s difference under it,
        each ``[R, M]``, in G's units (for the factoredness measure)."""
        p = self.params
        if self.k:  # (k + 1) x P rho passes give every rover's: take i's
            total, without = self.values(pos, pois)
            return total, total - without.gather(2, i.unsqueeze(-1)).squeeze(-1)
        terms = self.terms(p, pos, pois)  # [R, M, N, P, H]
        pooled = terms.sum(2)
        mine = torch.gather(terms, 2, i[:, :, None, None, None].expand(-1, -1, 1, *terms.shape[-2:])).squeeze(2)
        without = pooled - mine
        if self.cfg.counterfactual == "default":
            without = without + self.terms(p, self.centre.expand(pos.shape[0], 1, 1, 2), pois).squeeze(2)
        total = self.pooled_rho(p, pooled).sum(-1)
        sd, mean = self.var.sqrt().to(total.dtype)[:, None], self.mean.to(total.dtype)[:, None]
        return total * sd + mean, (total - self.pooled_rho(p, without).sum(-1)) * sd

    # -- the reward's calls -------------------------------------------------------
    def reward(self, outcome) -> Tensor:
        """Every rover's difference ``G_hat(z) - G_hat(z without i)`` ``[R, B, N]`` from the
        model before this step, which it is then fitted to."""
        pos, pois, _ = outcome.info
        if not self.k:
            differences, total = counterfactual_differences(self.values, pos, pois)
            self.fit(outcome, total)
            return differences
        total, without, near = self.neighbour_values(self.params, pos, pois)
        total, without = self.in_g_units(total, without)
        self.fit(outcome, total, near)
        return total.unsqueeze(-1) - without

    def fit(self, outcome, predicted: Tensor | None = None, near: Tensor | None = None) -> None:
        """Add this step's team-steps to the replay; one Adam step on a minibatch of it.
        ``predicted``: G_hat of this step's samples, as :meth:`values` gave it (else
        computed here), for the held-out fit; ``near``: with neighbours, their k nearest
        rovers of each POI (else found here)."""
        cfg = self.cfg
        pos, pois, _ = outcome.info
        g = outcome.G.detach()
        if self.k and near is None:
            near = self.nearest(pos, pois)[1][:, :, :self.k]
        if predicted is None:
            sd = self.var.sqrt().to(pos.dtype)
            predicted = self.total(self.params, pos, pois, near) * sd[:, None] + self.mean.to(pos.dtype)[:, None]
        gd, rate = g.double(), cfg.fit_rate
        self.sq_err += rate * (((predicted.double() - gd) ** 2).mean(-1) - self.sq_err)
        self.mean += rate * (gd.mean(-1) - self.mean)
        centred = ((gd - self.mean[:, None]) ** 2).mean(-1)
        self.var = (self.var + rate * (centred - self.var)).clamp(min=1e-12)
        self.g_var += rate * (centred - self.g_var)
        B = pos.shape[1]
        keep = min(B, cfg.replay)  # a step of more teams than the replay holds keeps its last
        slots = (self.filled + torch.arange(keep, device=pos.device)) % cfg.replay
        self.replay_pos[:, slots] = pos[:, B - keep:].detach()
        self.replay_g[:, slots] = g[:, B - keep:]
        if self.k:
            self.replay_near[:, slots] = near[:, B - keep:].to(self.replay_near.dtype)
        self.filled += keep
        pick = torch.randint(0, min(self.filled, cfg.replay), (cfg.batch,), generator=self.rng).to(pos.device)
        target = (self.replay_g[:, pick].double() - self.mean[:, None]) / self.var.sqrt()[:, None]
        near = self.replay_near[:, pick] if self.k else None
        self._adam_step(self.replay_pos[:, pick], pois, target.to(pos.dtype), near)

    def _adam_step(self, pos: Tensor, pois, target: Tensor, near: Tensor | None = None) -> None:
        with torch.enable_grad():
            p = {k: v.detach().requires_grad_() for k, v in self.params.items()}
            loss = ((self.total(p, pos, pois, near) - target) ** 2).mean(-1).sum()  # each trial's own mean
            grads = torch.autograd.grad(loss, list(p.values()))
        self.updates += 1
        b1, b2, eps, lr = 0.9, 0.999, 1e-8, self.cfg.lr
        c1, c2 = 1 - b1 ** self.updates, 1 - b2 ** self.updates
        for (name, w), grad in zip(self.params.items(), grads):
            m, v = self.adam[name]
            m.lerp_(grad, 1 - b1)
            v.mul_(b2).addcmul_(grad, grad, value=1 - b2)
            w.sub_(lr * (m / c1) / ((v / c2).sqrt() + eps))

    def fit_metrics(self) -> dict[str, Tensor]:
        """The model's held-out fit per trial, running over recent steps: ``model_mse``
        and ``model_r2`` = 1 - MSE / Var(G_t) (NaN while G_t has not varied)."""
        flat = self.g_var <= 1e-12 * (1.0 + self.mean ** 2)  # G_t has not varied: R^2 is undefined
        r2 = torch.where(flat, torch.full_like(self.g_var, float("nan")), 1.0 - self.sq_err / self.g_var.clamp(min=1e-300))
        return {"model_mse": self.sq_err.clone(), "model_r2": r2}

    # -- checkpoints ----------------------------------------------------------------
    def state_dict(self) -> dict[str, Tensor]:
        state = {f"approximator/{k}": v for k, v in self.params.items()}
        state.update({f"approximator/adam_{k}_{i}": mv[i] for k, mv in self.adam.items() for i in (0, 1)})
        for k in self.buffers:
            state[f"approximator/{k}"] = getattr(self, k)
        state["approximator/counts"] = torch.tensor([self.filled, self.updates])
        state["approximator/rng"] = self.rng.get_state()
        return state

    def check_near(self, near) -> None:
        """A checkpoint's ``replay_near``: this model's shape, whole numbers, rover indices."""
        want, N = tuple(self.replay_near.shape), self.domain.n_agents
        if near is None:
            raise ValueError(f"approximator/replay_near is missing: the checkpoint was written with "
                             f"approximator.neighbours=0, not {self.k}")
        near = torch.as_tensor(near)
        if tuple(near.shape) != want:
            raise ValueError(f"approximator/replay_near has shape {tuple(near.shape)}, not {want} (trials, replay, "
                             f"neighbours, POIs): the checkpoint was written with other settings")
        if near.is_floating_point() or near.is_complex() or near.dtype == torch.bool:
            raise ValueError(f"approximator/replay_near holds {near.dtype}, not rover indices")
        if near.numel() and (int(near.min()) < 0 or int(near.max()) >= N):
            raise ValueError(f"approximator/replay_near holds rover indices from {int(near.min())} to "
                             f"{int(near.max())}; this domain's are 0 to {N - 1}")

    def load_state_dict(self, state) -> None:
        put = lambda key, like: like.copy_(torch.as_tensor(state[key], device=like.device, dtype=like.dtype))  # noqa: E731
        for k, w in self.params.items():
            put(f"approximator/{k}", w)
        for k, mv in self.adam.items():
            for i in (0, 1):
                put(f"approximator/adam_{k}_{i}", mv[i])
        if self.k:
            self.check_near(state.get("approximator/replay_near"))
        for k in self.buffers:
            put(f"approximator/{k}", getattr(self, k))
        filled, updates = (int(c) for c in state["approximator/counts"])
        if filled < 0 or updates < 0 or updates > filled:
            raise ValueError(f"approximator/counts says {filled} samples seen and {updates} fits; "
                             f"neither can be negative, nor the fits more than the samples")
        self.filled, self.updates = filled, updates
        self.rng.set_state(torch.as_tensor(state["approximator/rng"], dtype=torch.uint8))
