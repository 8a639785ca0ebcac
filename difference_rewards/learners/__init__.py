"""Learners: how agents turn rewards into behaviour."""
from ..registry import Registry
from .value_table import ValueTableLearner

LEARNERS: Registry = Registry("learner")
LEARNERS.register("value_table")(ValueTableLearner)
LEARNERS.register_lazy("ccea", "difference_rewards.learners.ccea:CCEALearner")

__all__ = ["LEARNERS", "ValueTableLearner"]
