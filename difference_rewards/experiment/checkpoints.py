"""Full-state checkpoints of a running job: written atomically, refused when unsafe.

A checkpoint is one ``.npz`` of plain arrays (no pickled objects) holding the
learner's and approximator's state plus a ``meta`` JSON string: the format tag, the
config digest it belongs to, the step, the MLflow run and the learning-curve rows
logged so far. It is written to a temporary file and renamed over the old one, so a
kill mid-write leaves the previous checkpoint intact.
"""
from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from ..base.errors import BadInput

FORMAT = "difference-rewards/state/v1"


class CheckpointError(BadInput, ValueError):
    """A checkpoint that cannot be used: corrupt, truncated, foreign or mismatched."""

    def __init__(self, path, problem: str):
        self.path, self.problem = path, problem
        super().__init__(f"checkpoint {str(path)!r} refused: {problem}", path, problem)


def save_state(path: Path, state: dict[str, np.ndarray], meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **state, meta=np.array(json.dumps({"format": FORMAT, **meta})))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load_state(path: Path, digest: str) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and meta of checkpoint ``path``, checked to belong to ``digest``."""
    try:
        with np.load(path, allow_pickle=False) as z:
            state = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as e:
        raise CheckpointError(path, f"corrupt or truncated ({type(e).__name__}: {e})") from None
    if "meta" not in state:
        raise CheckpointError(path, "not a difference-rewards checkpoint (no meta record)")
    try:
        meta = json.loads(str(state.pop("meta")))
    except json.JSONDecodeError:
        raise CheckpointError(path, "its meta record is not valid JSON") from None
    if meta.get("format") != FORMAT:
        raise CheckpointError(path, f"foreign format {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("config_digest") != digest:
        raise CheckpointError(
            path, f"made for config {meta.get('config_digest')!r}, not this job's {digest!r}"
        )
    return state, meta


def check_shapes(path, state: dict[str, np.ndarray], expected: dict[str, np.ndarray]) -> None:
    """Every array the job needs is there with the shape the job would make."""
    for key, ref in expected.items():
        if key not in state:
            raise CheckpointError(path, f"missing array {key!r}")
        if np.shape(state[key]) != np.shape(ref):
            raise CheckpointError(path, f"{key!r} has shape {np.shape(state[key])}, expected {np.shape(ref)}")
