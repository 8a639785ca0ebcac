"""Learners: how agents turn rewards into behaviour. A new learner is a module here,
its schema in ``configs.py``, one ``register`` call below (the domains it learns and
its array backend) and ``conf/learner/<name>.yaml``."""
from ..options.registry import register
from .configs import CCEAConfig, ValueTableConfig

register("learner", "value_table", ValueTableConfig, "difference_rewards.learners.value_table:ValueTableLearner",
         domains=("bar",), backend="numpy")
register("learner", "ccea", CCEAConfig, "difference_rewards.learners.ccea:CCEALearner",
         domains=("rover",), backend="torch")
