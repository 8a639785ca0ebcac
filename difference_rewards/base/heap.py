"""Keep the interpreter's cyclic garbage collector off the objects that outlive a run."""
from __future__ import annotations

import contextlib
import gc


@contextlib.contextmanager
def frozen_heap():
    """Leave every object that exists now out of the collector's walks for the block.

    A run's loop allocates small objects each generation, and every so often that sets
    off a full collection, which walks all the objects torch, Hydra and MLflow made at
    import (about 200,000; 0.12 s a walk here, several percent of a rover run). The
    block's own garbage is still collected; the frozen objects are handed back after.
    A caller that froze the heap itself keeps its freeze as it was.
    """
    if gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
