"""A job runs at most once at a time: an exclusive lease per job key (its config
digest, store and experiment).

The lease is an ``flock`` on ``<folder>/leases/<key>.lock``; the kernel drops it
when its holder exits, however it exits, so a killed job never blocks its rerun, and
an orphaned worker still running a job makes the rerun refuse it instead of running
it twice. The folder is this user's on this machine (:func:`machine_folder`), so two
sweeps of one store started from two working folders hold one lease per job too.
"""
from __future__ import annotations

import fcntl
import os
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path


def machine_folder() -> Path | None:
    """``<tmp>/difference-rewards-<uid>``, made private to this user; None where it is
    not this user's own private folder (another user made it first)."""
    folder = Path(tempfile.gettempdir()) / f"difference-rewards-{os.getuid()}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        st = folder.lstat()
    except OSError:
        return None
    mine = stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & 0o077
    return folder if mine else None


class LeaseError(RuntimeError):
    """Another live process holds this job's lease."""

    def __init__(self, digest: str, holder: str):
        self.digest, self.holder = digest, holder
        super().__init__(f"this job (config digest {digest}) is running in another process ({holder}); "
                         "wait for it, or stop it, then run again")

    def __reduce__(self):
        return type(self), (self.digest, self.holder)


@contextmanager
def lease(state_dir: str | Path, key: str, digest: str | None = None):
    """Hold the lease ``key`` for the ``with`` block; raise LeaseError, naming the job's
    config ``digest`` (the run's ``config_digest`` tag; default: the key), if it is held."""
    folder = Path(state_dir) / "leases"
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / f"{key}.lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "pid unknown"
            raise LeaseError(digest or key, holder) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the flock
