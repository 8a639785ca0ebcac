"""Typed config schemas of the learner options (``conf/learner/*.yaml``)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from dr_robot import rover_core

from ..options import checks
from ..options.errors import ConfigError
from ..ema import EMA_FORMS

EXPLORATION = ("epsilon_greedy", "softmax")


@dataclass
class LearnerConfig:
    name: str = "?"

    def validate(self, prefix: str = "learner") -> None:
        pass


@dataclass
class ValueTableConfig(LearnerConfig):
    """Stateless value-table RL, one table V_i(a) per agent (paper Alg. 2, Eq. 6).

    ``ema``: ``eq`` is Eq. 6, V <- (1-alpha) V + alpha r; ``algorithm2`` is the
    printed Algorithm 2 form, V <- alpha V + (1-alpha) r (paper-notes row 1).
    ``tie_break``: tables start at 0 plus a uniform jitter in [0, tie_break), so the
    first greedy choices are broken at random instead of all agents taking action 0;
    0 gives the literal all-zero start. ``engine``: ``auto`` runs the steps in the
    fused C kernel (difference_rewards/fused) where the setting and machine allow,
    else the numpy code; ``fused`` requires the kernel; ``eager`` the numpy code, the
    reference.
    """

    name: str = "value_table"
    steps: int = 500_000
    alpha: float = 0.1
    ema: str = "eq"
    exploration: str = "epsilon_greedy"
    epsilon: float = 0.05
    temperature: float = 0.1
    tie_break: float = 1e-6
    checkpoint_every: int = 0  # steps between full-state checkpoints; 0: none
    engine: str = "auto"

    def validate(self, prefix: str = "learner") -> None:
        checks.positive(f"{prefix}.steps", self.steps)
        checks.rate(f"{prefix}.alpha", self.alpha)
        checks.one_of(f"{prefix}.ema", self.ema, EMA_FORMS)
        checks.one_of(f"{prefix}.exploration", self.exploration, EXPLORATION)
        checks.note(f"{prefix}.epsilon", f"0, or in [{MIN_EPSILON:g}, 1]")
        checks.probability(f"{prefix}.epsilon", self.epsilon)
        if 0 < self.epsilon < MIN_EPSILON:  # u / epsilon picks the random night, in float32
            raise ConfigError(f"{prefix}.epsilon", f"must be 0 (no exploration) or at least {MIN_EPSILON:g}: below "
                              f"it the random action u * n_nights / epsilon overflows float32, got {self.epsilon!r}")
        checks.positive(f"{prefix}.temperature", self.temperature)
        checks.non_negative(f"{prefix}.tie_break", self.tie_break)
        checks.non_negative(f"{prefix}.checkpoint_every", self.checkpoint_every)
        checks.one_of(f"{prefix}.engine", self.engine, ("auto", "fused", "eager"))


# beyond this, a noisy move's float32 norm overflows (about 1.8e19) and rovers stop dead
MAX_ACTION_NOISE = 1e6


# value_table: the smallest exploring epsilon (256 actions / 1e-30 is far inside float32)
MIN_EPSILON = 1e-30


@dataclass
class CCEAConfig(LearnerConfig):
    """Cooperative coevolution (paper Alg. 3): one population of policies per rover.

    Each generation every population adds ``population_size`` mutated successors
    (N(0, ``mutation_std``) added to ``mutation_count`` random weights each), the
    2k members are shuffled into 2k teams (one member per population), each team
    runs one episode, a member's fitness is the sum over steps of its reward, and
    epsilon-greedy selection keeps k: each pick takes the best remaining member with
    probability 1 - epsilon, else a random remaining one (paper-notes rows 11-12).
    Policies are 8 -> ``hidden`` tanh -> 2 tanh networks scaled to the move limit
    (row 10), initialised N(0, ``init_std``).

    ``engine``: ``auto`` runs episodes and selection in the fused C kernel
    (difference_rewards/fused) where the setting and machine allow, else the eager
    torch code; ``fused`` requires the kernel; ``eager`` the torch code, the reference.

    ``action_noise`` (beyond the paper; issue 17): the standard deviation of Gaussian
    noise added to every action of the training episodes, in world units before the
    move clip, drawn from the trial's stream (so any value above 0 also shifts every
    later draw of the run: mutations, teams, starts). Evaluation episodes (the plotted G)
    stay noise-free. With noise, an approximator sees what different actions from
    the same state do, which a deterministic policy never shows it. Both engines (the
    fused one takes the same draws, one per step, before its episode).
    """

    name: str = "ccea"
    generations: int = 3000
    population_size: int = 25
    hidden: int = 16
    init_std: float = 1.0
    mutation_count: int = 10
    mutation_std: float = 1.0
    epsilon: float = 0.1
    checkpoint_every: int = 0
    engine: str = "auto"
    action_noise: float = 0.0

    def validate(self, prefix: str = "learner") -> None:
        checks.positive(f"{prefix}.generations", self.generations)
        checks.note(f"{prefix}.action_noise", f"in [0, {MAX_ACTION_NOISE:g}]")
        checks.non_negative(f"{prefix}.action_noise", self.action_noise)
        if not (math.isfinite(self.action_noise) and self.action_noise <= MAX_ACTION_NOISE):
            raise ConfigError(f"{prefix}.action_noise", f"must be finite and at most {MAX_ACTION_NOISE:g} (world "
                              f"units; a move is clipped to move_limit), got {self.action_noise!r}")
        checks.at_least(f"{prefix}.population_size", self.population_size, 1)
        checks.positive(f"{prefix}.hidden", self.hidden)
        checks.positive(f"{prefix}.init_std", self.init_std)
        checks.positive(f"{prefix}.mutation_std", self.mutation_std)
        checks.probability(f"{prefix}.epsilon", self.epsilon)
        checks.non_negative(f"{prefix}.checkpoint_every", self.checkpoint_every)
        checks.one_of(f"{prefix}.engine", self.engine, ("auto", "fused", "eager"))
        n_weights = rover_core.n_params(self.hidden)
        checks.note(f"{prefix}.mutation_count", "in [0, the policy's weights] (" + f"{n_weights} at hidden={self.hidden})")
        if not 0 <= self.mutation_count <= n_weights:
            raise ConfigError(
                f"{prefix}.mutation_count", f"must be in [0, {n_weights}] (the policy's weights), got {self.mutation_count}"
            )
