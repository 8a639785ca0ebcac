"""The exponential moving average of Eqs. 4 and 6, shared by learners and approximators."""
from __future__ import annotations

EMA_FORMS = ("eq", "algorithm2")  # paper-notes row 1


def ema(old, target, alpha: float, form: str = "eq"):
    """One exponential-moving-average step, in either of the paper's two forms.

    ``eq`` (Eqs. 4 and 6): (1 - alpha) * old + alpha * target.
    ``algorithm2`` (as printed in Algorithm 2): alpha * old + (1 - alpha) * target.
    """
    if form == "eq":
        return old + alpha * (target - old)
    if form == "algorithm2":
        return alpha * old + (1.0 - alpha) * target
    raise ValueError(f"unknown EMA form {form!r}")
