"""difference-rewards: credit assignment with difference evaluations and their local
approximation (Colby et al., AAMAS 2016), as an experiment platform."""
from .config import Config
from .experiment import Experiment, Result

__all__ = ["Config", "Experiment", "Result"]
__version__ = "0.1.0"
