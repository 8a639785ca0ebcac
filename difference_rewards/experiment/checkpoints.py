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
import stat
import tempfile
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
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **state, meta=np.array(json.dumps({"format": FORMAT, **meta})))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)  # a full disk leaves no partial file behind
        raise


def load_state(path: Path, digest: str) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and meta of checkpoint ``path``, checked to belong to ``digest``.
    What sits at ``path`` is checked before anything is read: a FIFO would block, and
    an array whose header declares more bytes than its file holds is refused before
    it is inflated."""
    try:
        st = os.stat(path)
    except OSError as e:
        raise CheckpointError(path, f"cannot be read ({e.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise CheckpointError(path, "is not a regular file")
    try:
        _check_declared_sizes(path)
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
    if not isinstance(meta, dict):
        raise CheckpointError(path, f"its meta record is a JSON {type(meta).__name__}, not an object")
    if meta.get("format") != FORMAT:
        raise CheckpointError(path, f"foreign format {meta.get('format')!r}, expected {FORMAT!r}")
    if meta.get("config_digest") != digest:
        raise CheckpointError(
            path, f"made for config {meta.get('config_digest')!r}, not this job's {digest!r}"
        )
    step = meta.get("step", 0)
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        raise CheckpointError(path, f"its step must be a whole number >= 0, got {step!r}")
    rows = meta.get("rows", [])
    if not isinstance(rows, list) or not all(_is_row(r) for r in rows):
        raise CheckpointError(path, "its learning-curve rows are not a list of {step, seed, metric, value} records")
    for key, a in state.items():
        if a.dtype.kind in "fc" and not np.isfinite(a).all():
            raise CheckpointError(path, f"array {key!r} holds NaN or infinite values")
    return state, meta


def _is_row(r) -> bool:
    return (isinstance(r, dict) and isinstance(r.get("metric"), str) and isinstance(r.get("value"), (int, float))
            and isinstance(r.get("step"), int) and not isinstance(r.get("step"), bool) and "seed" in r)


def _check_declared_sizes(path: Path) -> None:
    """Each array's header (shape, dtype) against the bytes its member holds: np.savez
    stores arrays uncompressed, so the two agree in every checkpoint this code wrote."""
    with zipfile.ZipFile(path) as z:
        for info in z.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with z.open(info) as f:
                version = np.lib.format.read_magic(f)
                if version not in ((1, 0), (2, 0)):
                    raise CheckpointError(path, f"array {info.filename[:-4]!r} is in .npy format {version}, "
                                                "which this code does not write")
                read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                shape, _, dtype = read(f)
                header = f.tell()
            declared = int(np.prod(shape, dtype=object)) * dtype.itemsize
            if declared != info.file_size - header:
                raise CheckpointError(path, f"array {info.filename[:-4]!r} declares {declared:,} bytes "
                                            f"{tuple(shape)} {dtype} but holds {info.file_size - header:,}")


def check_shapes(path, state: dict[str, np.ndarray], expected: dict[str, np.ndarray]) -> None:
    """Every array the job needs is there with the shape the job would make."""
    for key, ref in expected.items():
        if key not in state:
            raise CheckpointError(path, f"missing array {key!r}")
        if np.shape(state[key]) != np.shape(ref):
            raise CheckpointError(path, f"{key!r} has shape {np.shape(state[key])}, expected {np.shape(ref)}")
        want = np.asarray(ref).dtype
        if not np.can_cast(state[key].dtype, want, casting="same_kind"):
            raise CheckpointError(path, f"{key!r} holds {state[key].dtype} values, expected {want}")
