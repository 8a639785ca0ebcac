"""Rewards: what each agent learns from. A new reward is a class (``evaluations.py``
or a module of its own), its schema in ``configs.py``, one ``register`` call below
(whether it needs an approximator or the domain's analytic counterfactual, the
domains it works on where not every one, and its label in tables) and
``conf/reward/<name>.yaml``."""
from ..options.registry import register
from .configs import (ApproxDifferenceRewardConfig, DifferenceRewardConfig, DppRewardConfig,
                      FitnessCriticRewardConfig, GlobalRewardConfig, LearnedDifferenceRewardConfig)

_AT = "difference_rewards.rewards.evaluations:"
register("reward", "global", GlobalRewardConfig, _AT + "GlobalReward", label="G")
register("reward", "difference", DifferenceRewardConfig, _AT + "DifferenceReward", label="D",
         needs_counterfactual=True)
register("reward", "dpp", DppRewardConfig, _AT + "DppReward", label="Dpp", needs_counterfactual=True,
         domains=("rover",))
register("reward", "approx_difference", ApproxDifferenceRewardConfig, _AT + "ApproxDifferenceReward", label="D_hat",
         needs_approximator=True)
register("reward", "learned_difference", LearnedDifferenceRewardConfig, _AT + "LearnedDifferenceReward",
         label="D_learned", needs_approximator=True, model="joint")
register("reward", "fitness_critic", FitnessCriticRewardConfig, "difference_rewards.rewards.critic:FitnessCriticReward",
         label="FC", needs_approximator=True, domains=("rover",))
