"""Sampling factoredness and learnability in the bar problem.

Each sample: a random joint action (every agent's night uniform), one uniformly
chosen agent i that moves to a different uniform night; for learnability, the other
agents redraw their nights. Only attendance matters to G and D, so a joint action
is drawn as agent i's night plus a multinomial count of the other N - 1 agents
(the same distribution as N - 1 uniform draws, at O(nights) per sample).
"""
from __future__ import annotations

import numpy as np

from ..approximators.joint import night_differences as model_night_differences
from ..domains.bar import BarDomain, global_from_attendance, night_differences, night_value
from .core import Tally, base_values

MEASURE_STREAM = 0x6D656173


def measure_bar(dom: BarDomain, n_samples: int, seeds: list[int], G_hat: np.ndarray | None = None,
                counterfactual: str = "default", default_action: int = 0, chunk: int = 50_000,
                tally: Tally | None = None, progress=None, model=None) -> Tally:
    """Accumulate ``n_samples`` per trial; ``G_hat [R, N, K]`` is each agent's table;
    ``model``: a trained joint model of G (approximators/joint.py), whose counterfactual
    difference ``D_learned`` and prediction ``G_hat`` are measured.

    ``counterfactual`` (paper-notes row 2): ``taken`` subtracts the entry of the
    action taken; ``default`` and ``expected`` subtract a value that the agent's
    own move does not change while the tables and policies are frozen (for
    ``expected``, the table's mean: exact for the delta reading, the uniform
    policy's value for the literal one).
    """
    rng = np.random.default_rng([seeds[0], MEASURE_STREAM])
    R, N, K, cap = len(seeds), dom.n_agents, dom.n_nights, dom.capacity
    tally = tally or Tally()
    uniform = np.full(K, 1.0 / K)
    if model is not None:  # its hidden layer for every sample and night: 1 + K attendances a sample
        chunk = min(chunk, 5_000)
    done = 0
    while done < n_samples:
        C = min(chunk, n_samples - done)
        a = rng.integers(K, size=(R, C))
        a_new = (a + rng.integers(1, K, size=(R, C))) % K
        eye = np.eye(K)
        x0 = rng.multinomial(N - 1, uniform, size=(R, C)) + eye[a]
        x1 = x0 - eye[a] + eye[a_new]
        xo = rng.multinomial(N - 1, uniform, size=(R, C)) + eye[a]
        G0, Go = global_from_attendance(x0, cap), global_from_attendance(xo, cap)
        # only nights a and a' change: summed per night, delta G is exactly 0 when
        # the move swaps two equal contributions
        n = lambda x, k: np.take_along_axis(x, k[..., None], -1)[..., 0]  # noqa: E731
        xa, xb = n(x0, a), n(x0, a_new)
        dG = (night_value(xa - 1, cap) - night_value(xa, cap)) + (night_value(xb + 1, cap) - night_value(xb, cap))
        G1 = G0 + dG
        D0, D1, Do = (n(night_differences(x, cap), k) for x, k in ((x0, a), (x1, a_new), (xo, a)))
        values = base_values(dG, (G0, G1, Go), (D0, D1, Do), rng.random((3, R, C)))
        if G_hat is not None:
            agent = rng.integers(N, size=(R, C))
            table = G_hat[np.arange(R)[:, None], agent].astype(np.float64)  # [R, C, K]
            e0, e1 = n(table, a), n(table, a_new)
            if counterfactual == "taken":
                values["D_hat"] = (dG - (e1 - e0), G1 - e1, Go - G0)
            else:
                c = table[..., default_action] if counterfactual == "default" else table.mean(-1)
                values["D_hat"] = (dG, G1 - c, Go - G0)
            values["G_hat"] = (e1 - e0, e1, None)
        if model is not None:
            cf = model.cfg.counterfactual == "remove", model.cfg.default_action
            L0, L1, Lo = (n(model_night_differences(model.predict, x, *cf), k) for x, k in ((x0, a), (x1, a_new), (xo, a)))
            values["D_learned"] = (L1 - L0, L1, Lo - L0)
            P0, P1, Po = (model.predict(x) for x in (x0, x1, xo))
            values["G_hat"] = (P1 - P0, P1, Po - P0)
        tally.add(dG, values)
        done += C
        if progress is not None:
            progress.update(C)
    return tally
