"""Reading and writing the robot's small files (keys, the stored bundle, its record) so
that what sits in their place cannot hang, fool or redirect us: a FIFO, a directory
or a symbolic link is refused by name, a read never takes more than its bound, and a
write lands whole under its name or not at all."""
from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path


class FileError(Exception):
    """A file that cannot be used; the message names it and says why."""


def read_regular(path: Path, limit: int, what: str = "") -> bytes:
    """The bytes of the regular file ``path``, at most ``limit`` of them.
    FileNotFoundError if it is absent; FileError if it is anything else."""
    name = f"{what} {path}".strip()
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW)  # a FIFO does not block the open
    except FileNotFoundError:
        raise
    except OSError as e:
        if os.path.islink(path):
            raise FileError(f"{name} is a symbolic link; give the file itself") from None
        raise FileError(f"cannot read {name} ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise FileError(f"{name} is {kind}")
        if st.st_size > limit:
            raise FileError(f"{name} is {st.st_size} bytes, over the {limit}-byte bound")
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read(limit + 1)
    except OSError as e:
        raise FileError(f"cannot read {name} ({e.strerror})") from None
    finally:
        os.close(fd)


def write_atomically(path: Path, data: bytes) -> None:
    """``data`` under ``path``, written to a fresh temporary file beside it (never one
    already there, nor a link), fsynced and renamed over; on failure nothing is left."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)  # a full disk leaves nothing half-written behind
        raise
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)  # the rename itself survives a power cut
    finally:
        os.close(fd)
