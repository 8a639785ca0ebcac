"""The two statistics, accumulated over chunks of samples, per trial.

For a sampled state z and agent i, with z' = z after i's random move and z'' = z
after the *other* agents' random moves (Agogino and Tumer 2008):

* factoredness of r_i: P[sign(G(z') - G(z)) == sign(r_i(z') - r_i(z))] (``delta``
  reading, paper-notes row 17), or P[sign(G(z') - G(z)) == sign(r_i(z'))]
  (``literal``: the paper's wording, "the sign of G_hat_i(s_i, a_i)"), over the
  samples where G changes;
* learnability of r_i: E|r_i(z') - r_i(z)| / E|r_i(z'') - r_i(z)|, how much more an
  agent's own move changes its reward than everyone else's moves do.

The evaluated functions: ``G``, ``D`` (analytic), ``D_hat`` (Eq. 3 as the agents
receive it: broadcast G minus the frozen counterfactual G_hat_i(c)), ``G_hat`` (the
agent's own approximation G_hat_i(s_i, a_i), which Sec. 5.4 compares with G; its
change equals that of a fully local D_hat_i = G_hat_i(s_i, a_i) - G_hat_i(c)), and
two controls, ``neg_G`` (anti-aligned by construction) and ``noise`` (unrelated).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..options import option


def headline_functions(reward: str) -> tuple[str, str]:
    """The functions whose factoredness and learnability a run trained with ``reward``
    reports: the reward's own (its registered label: G, D, D_hat), except that a
    reward fitted from an approximator is judged by that approximation, G_hat (Sec. 5.4);
    the learned difference (a joint model of G) by its own counterfactual difference."""
    opt = option("reward", reward)
    if opt.needs_approximator and opt.model == "joint":  # a model of G itself: its difference is the reward
        return opt.label, opt.label
    return ("G_hat" if opt.needs_approximator else opt.label), opt.label


def _np(x) -> np.ndarray:
    return x.detach().cpu().double().numpy() if hasattr(x, "detach") else np.asarray(x, dtype=np.float64)


@dataclass
class Tally:
    """Running sums over chunks; every array is per trial, ``[R]``.

    Samples where i's move leaves G unchanged (delta G == 0: i is nobody's nearest
    rover before and after) say nothing about alignment; factoredness counts only
    the others and ``ties`` reports their share.
    """

    n: np.ndarray | None = None
    decisive: np.ndarray | None = None
    agree: dict[str, np.ndarray] = field(default_factory=dict)
    agree_literal: dict[str, np.ndarray] = field(default_factory=dict)
    own: dict[str, np.ndarray] = field(default_factory=dict)
    others: dict[str, np.ndarray] = field(default_factory=dict)

    def add(self, dG, values: dict[str, tuple]) -> None:
        """One chunk. ``dG [R, C]``: G(z') - G(z). ``values[name] = (r(z') - r(z),
        r(z'), r(z'') - r(z))``, each ``[R, C]``; a ``None`` third entry means the
        function does not see the other agents' moves (no learnability)."""
        sG = np.sign(_np(dG))
        keep = sG != 0
        acc = lambda d, key, x: d.__setitem__(key, d.get(key, 0.0) + x)  # noqa: E731
        n = np.full(sG.shape[0], sG.shape[1], dtype=np.float64)
        self.n = n if self.n is None else self.n + n
        k = keep.sum(-1).astype(np.float64)
        self.decisive = k if self.decisive is None else self.decisive + k
        for name, (d_own, after, d_others) in values.items():
            d_own = _np(d_own)
            acc(self.agree, name, ((np.sign(d_own) == sG) & keep).sum(-1))
            acc(self.agree_literal, name, ((np.sign(_np(after)) == sG) & keep).sum(-1))
            if d_others is not None:
                acc(self.own, name, np.abs(d_own).sum(-1))
                acc(self.others, name, np.abs(_np(d_others)).sum(-1))

    def result(self, reading: str, prefix: str = "") -> "Measurement":
        with np.errstate(divide="ignore", invalid="ignore"):
            learn = {k: self.own[k] / self.others[k] for k in self.own}
            dec = self.decisive
            return Measurement(
                samples=int(self.n[0]),
                reading=reading,
                ties=1.0 - dec / self.n,
                factoredness={k: v / dec for k, v in self.agree.items()},
                factoredness_literal={k: v / dec for k, v in self.agree_literal.items()},
                learnability=learn,
                prefix=prefix,
            )


def base_values(dG, G, D, noise) -> dict[str, tuple]:
    """The ``Tally.add`` entries every domain has: G, D and the two controls.

    ``G = (G0, G1, Go)`` and ``D`` likewise (before, after the agent's move, after
    the others'); ``noise``: three independent uniform draws."""
    (G0, G1, Go), (D0, D1, Do) = G, D
    return {
        "G": (dG, G1, Go - G0),
        "D": (D1 - D0, D1, Do - D0),
        "neg_G": (-dG, -G1, G0 - Go),
        "noise": (noise[1] - noise[0], noise[1], noise[2] - noise[0]),
    }


@dataclass
class Measurement:
    """Per-trial results ``[R]`` of every evaluated function."""

    samples: int
    reading: str
    ties: np.ndarray
    factoredness: dict[str, np.ndarray]
    factoredness_literal: dict[str, np.ndarray]
    learnability: dict[str, np.ndarray]
    prefix: str = ""  # "visited/" when the states came from the trained team's episodes

    def headline(self, reward: str) -> dict[str, np.ndarray]:
        """``factoredness`` and ``learnability`` of a run trained with ``reward``."""
        fac = self.factoredness if self.reading == "delta" else self.factoredness_literal
        out = {}
        f_name, l_name = headline_functions(reward)
        if f_name in fac:
            out["factoredness"] = fac[f_name]
        if l_name in self.learnability:
            out["learnability"] = self.learnability[l_name]
        return out

    def metrics(self, reward: str) -> dict[str, np.ndarray]:
        """Everything, as MLflow metric names: the headline pair and
        ``factoredness/<fn>``, ``factoredness_literal/<fn>``, ``learnability/<fn>``."""
        out = {**self.headline(reward), "factoredness_ties": self.ties}
        for name, table in (("factoredness", self.factoredness), ("factoredness_literal", self.factoredness_literal),
                            ("learnability", self.learnability)):
            out.update({f"{name}/{k}": v for k, v in table.items()})
        return {self.prefix + k: v for k, v in out.items()}

    def table(self) -> str:
        """A plain-text table, one row per function (means over trials)."""
        rows = [f"{'function':<8} {'factored':>9} {'literal':>9} {'learnability':>13}"]
        for k in self.factoredness:
            learn = self.learnability.get(k)
            learn_s = f"{np.mean(learn):13.4g}" if learn is not None else f"{'-':>13}"
            rows.append(f"{k:<8} {np.mean(self.factoredness[k]):9.4f} {np.mean(self.factoredness_literal[k]):9.4f} {learn_s}")
        rows.append(f"samples per trial {self.samples}; ties (delta G = 0, not counted) {np.mean(self.ties):.4f}")
        return "\n".join(rows)
