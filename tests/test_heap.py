"""The run loop's frozen heap (difference_rewards/runtime/heap.py)."""
import gc
import weakref

from difference_rewards.base.heap import frozen_heap


class _Node:
    pass


def _cycle():
    a, b = _Node(), _Node()
    a.other, b.other = b, a
    return weakref.ref(a)


def test_the_block_skips_older_objects_collects_its_own_cycles_and_hands_all_back():
    gc.disable()  # no automatic collection between the steps below
    try:
        before = _cycle()  # cyclic garbage made before the block: frozen, so kept during it
        with frozen_heap():
            assert gc.get_freeze_count() > 0
            inside = _cycle()
            gc.collect()
            assert inside() is None, "garbage made during the run must still be collected"
            assert before() is not None, "objects older than the run must not be walked"
        assert gc.get_freeze_count() == 0
        gc.collect()
        assert before() is None, "after the run the older objects are collectable again"
    finally:
        gc.enable()


def test_a_heap_the_caller_froze_stays_frozen():
    gc.disable()
    try:
        before = _cycle()
        gc.freeze()  # the caller's own freeze
        with frozen_heap():
            pass
        gc.collect()
        assert before() is not None, "the caller's frozen objects were handed back to the collector"
        gc.unfreeze()
        gc.collect()
        assert before() is None
    finally:
        gc.unfreeze()
        gc.enable()
