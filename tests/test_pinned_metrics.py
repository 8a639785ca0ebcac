"""Final metrics pinned before the issue-12 refactor: moving code must not move numbers.

Recorded from the code of commit 7229081 (before any of that refactor) by composing
each setting through conf/ exactly as below and running it; every logged metric's
last point per trial, and the factoredness / learnability of every function where
the setting measures them. Only an intended change of results may edit these.

The eager rover engine's numbers depend on the CPU kernels torch dispatches to (its
vectorised tanh and sums, and its matrix products). Most settings absorb that within
rtol 1e-6; the rover D with max aggregation does not: a last-bit difference flips a
selection. It has one row per kernel set seen on a machine, each recorded from the
code of 7229081 itself (PINNED: the machine of 41ca0a8; the other on AMD EPYC, where
HEAD gave the same numbers). Torch's capability does not name the set: AVX2 and
AVX512 gave the same numbers on AMD, and ATEN_CPU_CAPABILITY=default other ones again
(in more cases than this one; no machine of ours runs that way).
"""
import numpy as np
import pytest

from conftest import compose
from difference_rewards import Experiment

COMMON = ["scale=smoke", "seed=3", "trials=2", "tracking.enabled=false", "progress=off"]
CASES = {
    'bar-global': ['reward=global', 'approximator=none'],
    'bar-difference': ['reward=difference', 'approximator=none'],
    'bar-approx_difference': ['reward=approx_difference', 'measure.samples=3000'],
    # the eager engine: the reference the fused kernel is checked against (tests/test_fused.py)
    'rover-global': ['domain=rover', 'reward=global', 'approximator=none', 'learner.engine=eager'],
    'rover-difference': ['domain=rover', 'reward=difference', 'approximator=none', 'domain.aggregate=max',
                         'learner.engine=eager'],
    'rover-approx_difference': ['domain=rover', 'reward=approx_difference', 'measure.samples=3000',
                                'learner.engine=eager'],
}
PINNED = {
    'bar-global': {
        'G': [0.06014056380634079, 0.052007710723099496],
        'G_greedy': [0.059132262256623394, 0.05095528306096801],
    },
    'bar-difference': {
        'G': [24.622240375965553, 27.970770991013875],
        'G_greedy': [19.72177507048022, 22.87933285061473],
    },
    'bar-approx_difference': {
        'G': [1.9623575327302174, 3.0360397860700825],
        'G_greedy': [3.001072723572283, 3.493970655669059],
        'D_hat_error': [2.183472027027131, 3.40878825612975],
        'factoredness/G': [1.0, 1.0],
        'factoredness/D': [1.0, 1.0],
        'factoredness/neg_G': [0.0, 0.0],
        'factoredness/noise': [0.48710897215537985, 0.4865331491712707],
        'factoredness/D_hat': [1.0, 1.0],
        'factoredness/G_hat': [0.47782743210725337, 0.47306629834254144],
        'learnability/G': [0.044472643462503146, 0.044898230190857924],
        'learnability/D': [1.0187065953464225, 1.111709378870481],
        'learnability/neg_G': [0.044472643462503146, 0.044898230190857924],
        'learnability/noise': [1.0111290301779048, 0.9799616543406477],
        'learnability/D_hat': [0.044472643462503146, 0.044898230190857924],
    },
    'rover-global': {
        'G_best_team': [39.934478759765625, 44.69861602783203],
        'fitness_mean': [31.404598236083984, 36.83677291870117],
        'G': [33.332679748535156, 30.212230682373047],
    },
    'rover-difference': {
        'G_best_team': [7.657790184020996, 7.290104389190674],
        'fitness_mean': [0.36425089836120605, 0.3313845098018646],
        'G': [6.741147041320801, 5.911291599273682],
    },
    'rover-approx_difference': {
        'G_best_team': [43.947547912597656, 54.04430389404297],
        'fitness_mean': [13.198147773742676, 10.915692329406738],
        'D_hat_error': [0.8251156806945801, 0.7663224935531616],
        'G': [38.06690216064453, 40.8276481628418],
        'approx_mse': [1.0252878665924072, 1.0252878665924072],
        'factoredness/G': [1.0, 1.0],
        'factoredness/D': [1.0, 1.0],
        'factoredness/neg_G': [0.0, 0.0],
        'factoredness/noise': [0.5007890583903208, 0.5089044792228818],
        'factoredness/D_hat': [1.0, 1.0],
        'factoredness/G_hat': [0.5181483429773803, 0.4932541824069077],
        'learnability/G': [0.17801269709019757, 0.18430068800671143],
        'learnability/D': [4.89659693097951, 4.773288451350198],
        'learnability/neg_G': [0.17801269709019757, 0.18430068800671143],
        'learnability/noise': [1.0284267451416578, 1.0074995876994277],
        'learnability/D_hat': [0.17801269709019757, 0.18430068800671143],
    },
}

# the case whose numbers differ by CPU kernel set (see the module docstring): any row
# of its recorded ones; a change of code gives none of them
OTHER_KERNELS = {
    'rover-difference': [
        {  # AMD EPYC, torch's CPU capability AVX2 (2026-12-17) and AVX512 (2026-12-20)
            'G_best_team': [7.657790184020996, 7.290103912353516],
            'fitness_mean': [0.3463779091835022, 0.33138445019721985],
            'G': [7.150401592254639, 5.911291599273682],
        },
    ],
}


def _matches(got: dict, pinned: dict) -> bool:
    return sorted(got) == sorted(pinned) and all(np.allclose(got[k], v, rtol=1e-6, atol=0) for k, v in pinned.items())


@pytest.mark.parametrize("case", list(CASES))
def test_final_metrics_unchanged(case):
    pinned = PINNED[case]
    result = Experiment(compose([*COMMON, *CASES[case]])).run()
    got = {k: v[-1] for k, v in result.curve.items()}
    got.update({k: v for k, v in result.measured.items() if k.startswith(("factoredness/", "learnability/"))})
    if any(_matches(got, row) for row in OTHER_KERNELS.get(case, [])):
        return
    assert sorted(got) == sorted(pinned)
    for name, want in pinned.items():
        np.testing.assert_allclose(got[name], want, rtol=1e-6, err_msg=f"{case}: {name}")


def test_a_kernel_row_is_not_matched_by_other_numbers():
    row = OTHER_KERNELS['rover-difference'][0]
    assert _matches(dict(row), row)
    assert not _matches({**row, 'G': [row['G'][0] * (1 + 1e-5), row['G'][1]]}, row)
    assert not _matches({k: v for k, v in row.items() if k != 'G'}, row)
