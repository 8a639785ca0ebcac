"""Typed config of the factoredness/learnability measurement (``measure.*``)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from ..options import checks

READINGS = ("delta", "literal")  # paper-notes row 17
MEASURE_POIS = ("random", "trial")
MEASURE_STATES = ("uniform", "visited")
SELECTION_AT = ("final", "fresh")  # the populations the selection measure scores


@dataclass
class MeasureConfig:
    """How ``dr-factoredness`` (and, with ``samples > 0``, every finished job) measures.

    ``samples``: random states per trial; 0 leaves a training job unmeasured.
    ``seed``: the sampling stream (``None``: the job's seed); independent of training.
    ``reading`` (paper-notes row 17): ``delta`` counts sign(delta G) == sign(delta r);
    ``literal`` counts sign(delta G) == sign(r after the move), the paper's wording.
    ``pois``: ``random`` redraws POIs uniformly per sample (Sec. 5.4); ``trial`` keeps
    the trained trial's POIs. ``states``: ``uniform`` draws the rovers uniformly over
    the world (Sec. 5.4); ``visited`` takes the positions the trained champion team
    passes through in episodes from the usual starts (rover runs; implies the trial's
    POIs; metrics then carry a ``visited/`` prefix). ``chunk``: samples evaluated at
    once (memory bound). ``selection_teams``: after a CCEA run, the selection quality
    of G, D and the run's D_hat reading (measures/selection.py), with each candidate's
    merit from this many further random-team episodes; 0: not measured.
    ``selection_at``: ``final`` measures the trained populations at the end of the
    run; ``fresh`` the initial ones, before any training (logged at step 0; the run
    then trains as it would unmeasured, as the measure draws from copies' streams).
    """

    samples: int = 0
    seed: Optional[int] = None
    reading: str = "delta"
    pois: str = "random"
    states: str = "uniform"
    chunk: int = 50_000
    selection_teams: int = 0
    selection_at: str = "final"

    def validate(self, prefix: str = "measure") -> None:
        checks.non_negative(f"{prefix}.samples", self.samples)
        checks.positive(f"{prefix}.chunk", self.chunk)
        checks.non_negative(f"{prefix}.selection_teams", self.selection_teams)
        checks.one_of(f"{prefix}.reading", self.reading, READINGS)
        checks.one_of(f"{prefix}.selection_at", self.selection_at, SELECTION_AT)
        checks.one_of(f"{prefix}.pois", self.pois, MEASURE_POIS)
        checks.one_of(f"{prefix}.states", self.states, MEASURE_STATES)
        if self.seed is not None:
            checks.non_negative(f"{prefix}.seed", self.seed)
