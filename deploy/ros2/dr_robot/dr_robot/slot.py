"""The robot's active policy: which bundle it runs, since when, and what it last refused.

A bundle replaces the running one only once it is verified (``bundle.verify``), its
signed version is above every version this robot accepted before (anti-rollback; the
same bundle offered again is accepted as already running), its model loads and runs,
and it is stored. Any failure keeps the old policy and says why.

The store (``bundle_dir``) holds the accepted archive under its sha256
(``<sha256>.zip``) and the record of it (``state.json``: version, sha256, since). The
record is written last and is the commit: a failure before it leaves the old archive
and record as they were. At start the robot checks the archive the record names
exactly as a pushed one, against today's trusted keys and limits, and drives it, or
refuses it in one line and waits for a push. The recorded version stays the floor
either way, so an older bundle stays refused across restarts. Going back to old
weights is a new, higher version (``dr-deploy promote`` then ``export``).
"""
from __future__ import annotations

import json
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .answer import short_reason, utc_now
from .bundle import MAX_ARCHIVE, BundleError, Limits, sha256, unpack, verify
from .files import FileError, read_regular, write_atomically
from .rover_core import SENSOR_LAYOUT
from .signing import normalise_key

RECORD = "state.json"
RECORD_FORMAT = "dr_robot/state/v1"


class StoreError(Exception):
    """The robot's store cannot be read or written; the message says why."""


@dataclass(frozen=True)
class Outcome:
    """What became of one offered bundle."""

    state: str  # "accepted" | "rejected"
    bundle_id: str  # sha256 of the archive
    reason: str = ""
    version: int | None = None


class PolicySlot:
    def __init__(self, robot: str, rover_index: int, loader: Callable[[bytes, dict], object],
                 sensor_layout: list[str] = SENSOR_LAYOUT, store: Path | None = None, trusted_keys=(),
                 limits: Limits = Limits(), clock: Callable[[], str] = utc_now):
        self.robot, self.rover_index, self.loader, self.clock = robot, rover_index, loader, clock
        self.trusted_keys = [normalise_key(k) for k in trusted_keys]  # a malformed key fails here, not per bundle
        self.limits = limits
        self.sensor_layout = list(sensor_layout)
        self.store = Path(store) if store else None
        self._offering = threading.Lock()  # one offer at a time, whatever the executor
        self._lock = threading.Lock()  # readers see the old policy or the new one, never a mix
        self.policy, self.manifest, self.running = None, None, None
        self.floor, self.floor_sha = 0, ""  # the highest version accepted, and its bundle
        self.last_refusal = None

    @property
    def bundle_id(self) -> str:
        return self.running["sha256"] if self.running else ""

    def active(self):
        with self._lock:
            return self.policy, self.manifest

    def report(self) -> dict:
        """What the robot runs and what it last refused (for its signed answers)."""
        with self._lock:
            return {"running": dict(self.running) if self.running else None,
                    "last_refusal": dict(self.last_refusal) if self.last_refusal else None}

    def stored(self, sha: str) -> Path:
        """Where the store keeps the archive of sha256 ``sha``."""
        return self.store / f"{sha}.zip"

    def restore(self) -> Outcome | None:
        """Take up the stored bundle, checked as a pushed one; None if none is stored.
        StoreError if the record is there but unreadable (the floor would be lost)."""
        if self.store is None:
            return None
        with self._offering:
            record = self._read_record()
            if record is None:
                return None
            self.floor, self.floor_sha = record["version"], record["sha256"]
            path = self.stored(record["sha256"])
            try:
                data = read_regular(path, MAX_ARCHIVE, "the stored bundle")
            except FileNotFoundError:
                return self.refuse(record["sha256"], f"the stored bundle {path} is missing", record["version"])
            except FileError as e:
                return self.refuse(record["sha256"], f"the stored bundle is refused: {e}", record["version"])
            outcome = self._consider(data, since=record["since"])
            if outcome.state == "rejected":
                return self.refuse(outcome.bundle_id, f"the stored bundle is refused: {outcome.reason}",
                                   outcome.version)
            return outcome

    def offer(self, data) -> Outcome:
        """Verify, check the version, load and store ``data``; swap it in only if all of
        that succeeds. Never raises."""
        try:
            data = bytes(data)
        except (TypeError, ValueError):
            return self.refuse("", f"not a bundle archive (got {type(data).__name__})")
        with self._offering:
            if self.running and sha256(data) == self.running["sha256"]:  # a retried push: no work, no log
                return Outcome("accepted", self.running["sha256"], "already running", self.running["version"])
            return self._consider(data)

    def _consider(self, data: bytes, since: str | None = None) -> Outcome:
        """``since``: the record's time, when this is the stored bundle at start."""
        bundle_id = sha256(data)
        if since is not None and bundle_id != self.floor_sha:
            return self.refuse(bundle_id, "its sha256 is not the one its record names (the file was changed)")
        version = None
        try:
            files = unpack(data)
            manifest = verify(files, self.sensor_layout, self.rover_index, self.trusted_keys, self.limits)
            version = manifest["version"]
            entry = manifest["policies"][self.rover_index]
            model = manifest.get("model") if isinstance(manifest.get("model"), dict) else {}
        except BundleError as e:
            return self.refuse(bundle_id, str(e), version)
        except Exception as e:  # a manifest shape verify() did not foresee
            return self.refuse(bundle_id, f"malformed manifest ({type(e).__name__}: {e})", version)
        too_old = self._too_old(version, bundle_id)
        if too_old:
            return self.refuse(bundle_id, too_old, version)
        try:
            policy = self.loader(files[entry["file"]], manifest)
        except Exception as e:  # the model itself does not load or run
            return self.refuse(bundle_id, f"model {self.rover_index} does not load: {e}", version)
        running = {"version": version, "sha256": bundle_id, "since": since or self.clock(),
                   "signed_at": manifest["signed_at"],
                   "model": {k: model.get(k) for k in ("name", "version", "run_id")}}
        if since is None and self.store is not None:
            try:
                self._write(data, running)
            except OSError as e:
                return self.refuse(bundle_id, f"cannot store the bundle in {self.store} ({e.strerror or e}); "
                                               "the old policy stays", version)
        with self._lock:
            self.policy, self.manifest, self.running = policy, manifest, running
            self.floor, self.floor_sha = version, bundle_id
        return Outcome("accepted", bundle_id, "", version)

    def _too_old(self, version: int, bundle_id: str) -> str:
        """Why ``version`` may not replace what this robot accepted before ('' if it may)."""
        if version > self.floor or (version == self.floor and bundle_id == self.floor_sha):
            return ""  # newer, or the recorded bundle again after its stored copy was refused
        if self.running and self.running["version"] == self.floor:
            base = f"the running version {self.floor}"
        else:
            base = f"version {self.floor}, the last this robot accepted"
        if version < self.floor:
            return f"bundle version {version} is older than {base}"
        return f"bundle version {version} is not above {base} (another bundle of that version: export a new one)"

    def refuse(self, bundle_id: str, reason: str, version: int | None = None) -> Outcome:
        reason = short_reason(reason)
        with self._lock:
            self.last_refusal = {"at": self.clock(), "bundle_id": bundle_id, "version": version, "reason": reason}
        return Outcome("rejected", bundle_id, reason, version)

    def _read_record(self) -> dict | None:
        path = self.store / RECORD
        try:
            record = json.loads(read_regular(path, 64 * 1024))
        except FileNotFoundError:
            return None
        except (FileError, ValueError) as e:
            raise StoreError(f"{path} is not this robot's record ({e}); move it away to start over "
                             "(the robot then takes any signed version)") from None
        ok = (isinstance(record, dict) and record.get("format") == RECORD_FORMAT
              and isinstance(record.get("version"), int) and not isinstance(record.get("version"), bool)
              and record["version"] >= 1 and isinstance(record.get("sha256"), str)
              and len(record["sha256"]) == 64 and all(c in "0123456789abcdef" for c in record["sha256"])
              and isinstance(record.get("since"), str))
        if not ok:
            raise StoreError(f"{path} is not this robot's record (format {RECORD_FORMAT}: version, sha256, since); "
                             "move it away to start over (the robot then takes any signed version)")
        return record

    def _write(self, data: bytes, running: dict) -> None:
        """The archive under its sha256, then the record naming it: the record is the
        commit, so a failure or a crash before it leaves the old pair as it was."""
        try:
            self.store.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise NotADirectoryError(f"bundle_dir {self.store} is not a folder") from None
        archive = self.stored(running["sha256"])
        write_atomically(archive, data)
        record = {"format": RECORD_FORMAT, **{k: running[k] for k in ("version", "sha256", "since")}}
        try:
            write_atomically(self.store / RECORD, json.dumps(record, sort_keys=True).encode())
        except BaseException:
            if running["sha256"] != self.floor_sha:
                archive.unlink(missing_ok=True)
            raise
        for old in self.store.glob("*.zip"):  # what the record no longer names
            if old != archive:
                old.unlink(missing_ok=True)
