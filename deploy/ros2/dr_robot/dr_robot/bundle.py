"""Policy bundles: pack, unpack, verify; the robot's active policy slot.

A bundle is a directory (or its zip archive, as pushed): ``manifest.json`` and one
ONNX model per rover of the champion team. The manifest lists every file with its
sha256; a robot accepts a bundle only if the archive is complete and untampered,
its format is this one, its observation layout equals the robot's sensor layout and
it holds a policy for the robot's rover slot. Until then the old policy stays.
"""
from __future__ import annotations

import hashlib
import io
import json
import threading
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .rover_core import SENSOR_LAYOUT

FORMAT = "difference-rewards/bundle/v1"
MANIFEST = "manifest.json"
_EPOCH = (1980, 1, 1, 0, 0, 0)  # fixed zip timestamps: the same bundle packs to the same bytes


class BundleError(Exception):
    """A bundle was refused; the message says why."""


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def pack(directory: Path) -> bytes:
    """The archive of a bundle directory (sorted names, fixed timestamps)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for path in sorted(Path(directory).iterdir()):
            if path.is_file():
                z.writestr(zipfile.ZipInfo(path.name, _EPOCH), path.read_bytes())
    return buf.getvalue()


def unpack(data: bytes) -> dict[str, bytes]:
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            return {n: z.read(n) for n in z.namelist()}
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise BundleError(f"not a bundle archive ({e})") from e


def verify(files: dict[str, bytes], sensor_layout: list[str], rover_index: int) -> dict:
    """The manifest of a complete, untampered bundle that fits this robot, else BundleError."""
    if MANIFEST not in files:
        raise BundleError(f"{MANIFEST} is missing")
    try:
        manifest = json.loads(files[MANIFEST])
    except ValueError as e:
        raise BundleError(f"{MANIFEST} is not JSON ({e})") from e
    if manifest.get("format") != FORMAT:
        raise BundleError(f"bundle format {manifest.get('format')!r} is not {FORMAT!r}")
    listed = manifest.get("files", {})
    for name in sorted(listed):
        if name not in files:
            raise BundleError(f"file {name} listed in the manifest is missing")
        if sha256(files[name]) != listed[name]:
            raise BundleError(f"sha256 of {name} does not match the manifest")
    extra = sorted(set(files) - set(listed) - {MANIFEST})
    if extra:
        raise BundleError(f"files not in the manifest: {extra}")
    layout = manifest.get("observation", {}).get("layout")
    if layout != list(sensor_layout):
        n = len(layout) if isinstance(layout, list) else "no"
        raise BundleError(f"observation layout differs from this robot's: the bundle has {n} sensors "
                          f"{layout}, the robot {len(sensor_layout)} {list(sensor_layout)}")
    policies = manifest.get("policies", [])
    if not 0 <= rover_index < len(policies):
        raise BundleError(f"no policy for rover slot {rover_index}: the bundle has {len(policies)}")
    return manifest


@dataclass
class Status:
    robot: str
    bundle_id: str
    state: str  # "accepted" | "rejected"
    reason: str = ""
    model_version: str = ""

    def to_json(self) -> str:
        return json.dumps(self.__dict__, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "Status":
        return cls(**json.loads(text))


class PolicySlot:
    """The robot's active policy. A new bundle replaces it only once it is verified
    and its model loads; any failure keeps the old one and says why."""

    def __init__(self, robot: str, rover_index: int, loader: Callable[[bytes, dict], object],
                 sensor_layout: list[str] = SENSOR_LAYOUT, store: Path | None = None):
        self.robot, self.rover_index, self.loader = robot, rover_index, loader
        self.sensor_layout = list(sensor_layout)
        self.store = Path(store) if store else None  # accepted archives persist here
        self._lock = threading.Lock()
        self.policy, self.manifest, self.bundle_id = None, None, ""

    def offer(self, data: bytes) -> Status:
        bundle_id = sha256(data)
        try:
            files = unpack(data)
            manifest = verify(files, self.sensor_layout, self.rover_index)
            entry = manifest["policies"][self.rover_index]
            policy = self.loader(files[entry["file"]], manifest)
        except BundleError as e:
            return Status(self.robot, bundle_id, "rejected", str(e))
        except Exception as e:  # the model itself does not load or run
            return Status(self.robot, bundle_id, "rejected", f"model {self.rover_index} does not load: {e}")
        if self.store is not None:
            self.store.mkdir(parents=True, exist_ok=True)
            tmp = self.store / "active.zip.tmp"
            tmp.write_bytes(data)
            tmp.replace(self.store / "active.zip")  # atomic on one filesystem
        with self._lock:  # readers see the old policy or the new one, never a mix
            self.policy, self.manifest, self.bundle_id = policy, manifest, bundle_id
        version = str(manifest.get("model", {}).get("version", ""))
        return Status(self.robot, bundle_id, "accepted", "", version)

    def active(self):
        with self._lock:
            return self.policy, self.manifest
