"""difference-rewards: credit assignment with difference evaluations and their local
approximation (Colby et al., AAMAS 2016), as an experiment platform."""
from .base import __version__
from .config import Config
from .experiment import Experiment, Result

__all__ = ["Config", "Experiment", "Result"]
