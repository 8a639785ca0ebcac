"""Workers die with their sweep: a joblib worker whose parent is gone stops its job.

When the sweep's parent process ends, however it ends (SIGKILL included), its loky
workers are re-parented and would go on training the jobs the parent's rerun will
start again. A daemon thread in each worker sees the parent change, interrupts the
job (its run is closed KILLED, its checkpoint kept) and, should the job not stop,
ends the process.
"""
from __future__ import annotations

import _thread
import os
import signal
import threading
import time

from ..base.interrupts import interrupt

_WATCHING = False
PARENT_GONE = threading.Event()


def watch_parent(interval: float = 0.5, grace: float = 20.0) -> None:
    """Start the watchdog in this (worker) process, once."""
    global _WATCHING
    if _WATCHING:
        return
    _WATCHING = True
    parent = os.getppid()
    # loky workers ignore SIGINT (Ctrl-C is the parent's), and interrupt_main does nothing
    # for an ignored signal: the watchdog interrupts the job through a signal of its own
    signal.signal(signal.SIGUSR1, _interrupted)

    def loop():
        while os.getppid() == parent:
            time.sleep(interval)
        PARENT_GONE.set()
        _thread.interrupt_main(signal.SIGUSR1)  # KeyboardInterrupt in the job: its run is closed KILLED
        time.sleep(grace)
        os._exit(1)  # the job did not stop in time

    threading.Thread(target=loop, name="dr-parent-watchdog", daemon=True).start()


def _interrupted(signum, frame):
    interrupt(KeyboardInterrupt())  # after a store call in progress (base/interrupts.py)
