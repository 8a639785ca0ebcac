"""Factoredness and learnability of the rewards, measured by sampling (paper Sec. 5.4).

``core`` holds the two statistics; ``rover`` and ``bar`` draw random states and one
agent's random move in each domain and evaluate every reward before and after;
``selection`` how well a reward picks a population's members. A job's config and
checkpoint reach them through ``experiment.measure``; ``dr-factoredness`` is
``commands.factoredness``.
"""
from .configs import MeasureConfig
from .core import Measurement

__all__ = ["MeasureConfig", "Measurement"]
