"""Typed config schemas of the approximator options (``conf/approximator/*.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass

from ..options import checks
from ..ema import EMA_FORMS

BAR_COUNTERFACTUALS = ("default", "taken", "expected")


@dataclass
class ApproximatorConfig:
    name: str = "?"

    def validate(self, prefix: str = "approximator") -> None:
        pass


@dataclass
class NoApproximatorConfig(ApproximatorConfig):
    """No private approximator (rewards G and D do not need one)."""

    name: str = "none"


@dataclass
class TableApproximatorConfig(ApproximatorConfig):
    """Each agent's private vector G_hat_i(a), one entry per action (paper Eqs. 4-5).

    ``ema``: ``eq`` is Eq. 4, x <- (1-alpha) x + alpha G; ``algorithm2`` is the form
    printed in Algorithm 2, x <- alpha x + (1-alpha) G (paper-notes row 1).
    ``counterfactual``: which entry D_hat subtracts (paper-notes row 2): ``default``
    is G_hat_i(c) with c = ``default_action`` (Eq. 5), ``taken`` is the entry of the
    action taken (Algorithm 2), ``expected`` is the mean of G_hat_i under the agent's
    own current policy.
    """

    name: str = "table"
    alpha: float = 0.1
    ema: str = "eq"
    counterfactual: str = "default"
    default_action: int = 0

    def validate(self, prefix: str = "approximator") -> None:
        checks.rate(f"{prefix}.alpha", self.alpha)
        checks.one_of(f"{prefix}.ema", self.ema, EMA_FORMS)
        checks.one_of(f"{prefix}.counterfactual", self.counterfactual, BAR_COUNTERFACTUALS)
        checks.non_negative(f"{prefix}.default_action", self.default_action)


def check_online_fit(cfg, prefix: str) -> None:
    """The checks of a joint model's online fit, shared by the bar's and the rover's."""
    checks.positive(f"{prefix}.hidden", cfg.hidden)
    checks.rate(f"{prefix}.lr", cfg.lr)
    checks.positive(f"{prefix}.replay", cfg.replay)
    checks.positive(f"{prefix}.batch", cfg.batch)
    checks.rate(f"{prefix}.fit_rate", cfg.fit_rate)
    checks.non_negative(f"{prefix}.warmup", cfg.warmup)
    checks.one_of(f"{prefix}.counterfactual", cfg.counterfactual, ("remove", "default"))
    checks.non_negative(f"{prefix}.init_seed", cfg.init_seed)


@dataclass
class JointModelConfig(ApproximatorConfig):
    """One model G_hat(x) of G over the joint state per trial (the bar: the nights'
    attendance), for ``reward=learned_difference`` (approximators/joint.py).

    A two-layer tanh network of ``hidden`` units, trained online every step by Adam
    (``lr``) on that step's (x, G) and ``batch`` samples replayed from the last
    ``replay`` steps; the targets standardized by running moments (rate ``fit_rate``,
    also that of the logged fit). For the first ``warmup`` steps the agents are
    rewarded with G while the model fits. ``counterfactual``: ``remove`` the agent
    (x - e_a) or move it to night ``default_action``. ``init_seed``: the initial
    weights' and the replay's stream.
    """

    name: str = "joint_bar"
    hidden: int = 32
    lr: float = 0.003
    replay: int = 2048
    batch: int = 32
    fit_rate: float = 0.01
    warmup: int = 200
    counterfactual: str = "remove"
    default_action: int = 0
    init_seed: int = 0

    def validate(self, prefix: str = "approximator") -> None:
        check_online_fit(self, prefix)
        checks.non_negative(f"{prefix}.default_action", self.default_action)


@dataclass
class PooledModelConfig(ApproximatorConfig):
    """One model G_hat(z) of G_t over the joint positions per trial (the rover), for
    ``reward=learned_difference`` (approximators/pooled.py): a sum-pooled Deep Sets
    model, G_hat(z) = sum_j rho(log(1/N sum_i exp(phi(z_i - p_j, |z_i - p_j|, V_j))))
    (``pooling=log_sum``), with phi and rho two-layer tanh networks of ``hidden`` units.

    Each step the model gives every rover's difference, then takes one Adam step
    (``lr``) on ``batch`` samples drawn from the last ``replay`` team-steps (this
    step's teams among them); the targets standardized by running moments (rate
    ``fit_rate``, also that of the logged fit). For the first ``warmup`` steps the
    rovers are rewarded with G_t while the model fits. ``counterfactual``:
    ``remove`` the rover (its phi leaves the sums) or move it to the world's centre
    (``default``). ``pooling``: ``sum`` pools phi itself; ``log_sum`` pools exp(phi)
    and rho reads the log of the sum (a soft minimum or maximum over the rovers, still
    a sum that a rover leaves by subtraction). ``neighbours``: k > 0 pools, for each
    POI, only its k nearest rovers (scaled by 1/k; a locality prior that makes a step
    cost ``k x P`` pairs, not ``N x P``); 0, or k >= N, pools every rover.
    ``init_seed``: the initial weights' and the replay's stream.
    """

    name: str = "joint_rover"
    hidden: int = 16
    lr: float = 0.01
    replay: int = 4096
    batch: int = 64
    fit_rate: float = 0.01
    warmup: int = 250
    counterfactual: str = "remove"
    pooling: str = "log_sum"
    neighbours: int = 0
    init_seed: int = 0

    def validate(self, prefix: str = "approximator") -> None:
        check_online_fit(self, prefix)
        checks.one_of(f"{prefix}.pooling", self.pooling, ("sum", "log_sum"))
        checks.non_negative(f"{prefix}.neighbours", self.neighbours)


@dataclass
class MLPApproximatorConfig(ApproximatorConfig):
    """Each agent's two-layer network G_hat_i(s_i, a_i) (paper Sec. 3.2, Alg. 3).

    Trained online by backpropagation on (s_i, a_i, G_t) every step with plain SGD
    (learning rate ``lr``) on the squared error. ``scope``: ``individual`` keeps one
    network per population member (Alg. 3; a successor starts from a copy of its
    parent's), ``population`` one per rover population (Alg. 1; paper-notes row 4).
    ``counterfactual_state``: the c_s of D_hat = G - G_hat(c_s, c_a), ``zero``
    sensors or the agent's ``actual`` state; c_a is the zero move (row 3).

    Readings beyond the paper's Eq. 3 (issue 17): ``signal``: D_hat's first term,
    ``broadcast`` G_t (Eq. 3) or ``local`` the agent's own prediction
    G_hat_i(s_i, a_i), the fully local reading of Sec. 5.2 ("D_hat is simply a noisy
    version of G_hat"); ``subtract``: both G_hat terms from the network ``after``
    this step's update (Alg. 3) or ``before`` it.
    """

    name: str = "mlp"
    hidden: int = 16
    lr: float = 0.01
    init_std: float = 0.1
    scope: str = "individual"
    counterfactual_state: str = "zero"
    signal: str = "broadcast"
    subtract: str = "after"

    def validate(self, prefix: str = "approximator") -> None:
        checks.one_of(f"{prefix}.signal", self.signal, ("broadcast", "local"))
        checks.one_of(f"{prefix}.subtract", self.subtract, ("after", "before"))
        checks.positive(f"{prefix}.hidden", self.hidden)
        checks.rate(f"{prefix}.lr", self.lr)
        checks.positive(f"{prefix}.init_std", self.init_std)
        checks.one_of(f"{prefix}.scope", self.scope, ("individual", "population"))
        checks.one_of(f"{prefix}.counterfactual_state", self.counterfactual_state, ("zero", "actual"))
