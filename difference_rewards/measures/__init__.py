"""Factoredness and learnability of the rewards, measured by sampling (paper Sec. 5.4).

``core`` holds the two statistics; ``rover`` and ``bar`` draw random states and one
agent's random move in each domain and evaluate every reward before and after;
``run`` measures a trained checkpoint or a fresh setting and logs to MLflow;
``cli`` is ``dr-factoredness``.
"""
from .configs import MeasureConfig
from .core import Measurement

__all__ = ["MeasureConfig", "Measurement"]
