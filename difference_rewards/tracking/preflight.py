"""Fail fast, before any compute, when the tracking store cannot be used."""
from __future__ import annotations

import os
import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import urlparse

SQLITE_MAGIC = b"SQLite format 3\x00"


class TrackingStoreError(RuntimeError):
    """The tracking store named by ``tracking.uri`` cannot be reached or used."""

    def __init__(self, uri: str, problem: str):
        self.uri, self.problem = uri, problem
        super().__init__(f"tracking store {uri!r} cannot be used: {problem} (set tracking.uri=...)")

    def __reduce__(self):  # rebuilt from both arguments when it crosses processes
        return type(self), (self.uri, self.problem)


def check_store(uri: str, timeout: float = 5.0) -> None:
    """Raise TrackingStoreError unless ``uri`` looks usable; cheap, no schema created."""
    scheme = urlparse(uri).scheme
    if scheme == "sqlite":
        _check_sqlite(uri)
    elif scheme in ("http", "https"):
        _check_server(uri, timeout)


def _check_sqlite(uri: str) -> None:
    path = uri[len("sqlite:///"):] if uri.startswith("sqlite:///") else ""
    if not path or path == ":memory:":
        return
    db = Path(path)
    folder = db.parent if str(db.parent) else Path(".")
    if not folder.is_dir():
        raise TrackingStoreError(uri, f"folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise TrackingStoreError(uri, f"folder {str(folder)!r} is not writable")
    if db.exists():
        with open(db, "rb") as f:
            head = f.read(len(SQLITE_MAGIC))
        if head and head != SQLITE_MAGIC:
            raise TrackingStoreError(uri, f"{str(db)!r} exists and is not a sqlite database")


def _check_server(uri: str, timeout: float) -> None:
    url = uri.rstrip("/") + "/health"
    try:
        with urllib.request.urlopen(url, timeout=timeout) as resp:
            if resp.status != 200:
                raise TrackingStoreError(uri, f"{url} answered HTTP {resp.status}")
    except (urllib.error.URLError, OSError) as e:
        raise TrackingStoreError(uri, f"no answer from {url} within {timeout:g} s ({e})") from None
