"""Policy bundles: pack, unpack, verify.

A bundle is a directory (or its zip archive, as pushed): ``manifest.json``, its
Ed25519 signature ``manifest.sig`` (see ``signing``) and one ONNX model per rover of
the champion team. The manifest lists every file with its sha256. A robot accepts a
bundle only if the archive is within the size bounds below, the manifest is signed
by a key the robot trusts, every file is complete and untampered, the format is this
one, the observation layout equals the robot's sensor layout, it holds a policy for
the robot's rover slot, and every action value is a finite positive number within the
robot's own limits (step and arena, in metres), and it carries a signed version.
Which versions a robot takes is the slot's rule (``slot``).
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .signing import SIGNATURE, SignatureError, verify_signature

FORMAT = "difference-rewards/bundle/v3"  # v3: a signed, monotonic version
MANIFEST = "manifest.json"
_EPOCH = (1980, 1, 1, 0, 0, 0)  # fixed zip timestamps: the same bundle packs to the same bytes
# Bounds checked before anything is decompressed (a 100-rover bundle is about 0.5 MB).
MAX_ARCHIVE = 32 * 2**20  # bytes of a pushed archive
MAX_MEMBERS = 1024  # files in it
MAX_MEMBER = 16 * 2**20  # bytes of one file, uncompressed
MAX_TOTAL = 64 * 2**20  # bytes of all files, uncompressed


class BundleError(Exception):
    """A bundle was refused; the message says why."""


@dataclass(frozen=True)
class Limits:
    """A robot's own bounds on what a bundle may ask of it (metres): the longest goal
    (``max_step``) and the largest arena (``max_arena``)."""

    max_step: float = 1.0
    max_arena: float = 50.0

    def __post_init__(self):
        for key in ("max_step", "max_arena"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"the robot's {key} must be a finite number of metres > 0, got {v!r}")


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def pack(directory: Path) -> bytes:
    """The archive of a bundle directory: its manifest, signature and the files the
    manifest lists (sorted names, fixed timestamps, deflated). Stray files stay out."""
    directory = Path(directory)
    names = {MANIFEST, SIGNATURE}
    manifest = directory / MANIFEST
    if manifest.is_file() and manifest.stat().st_size <= MAX_MEMBER:
        try:
            listed = json.loads(manifest.read_bytes()).get("files", {})
            names |= {n for n in listed if isinstance(n, str) and "/" not in n and n not in ("", ".", "..")}
        except (ValueError, AttributeError):
            pass  # verify() names the problem
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name in sorted(names):
            path = directory / name
            if not path.is_file():
                continue
            if path.stat().st_size > MAX_MEMBER:
                raise BundleError(f"{path} is {path.stat().st_size} bytes, over the {MAX_MEMBER}-byte bound")
            info = zipfile.ZipInfo(name, _EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED  # a ZipInfo is stored uncompressed unless told
            z.writestr(info, path.read_bytes())
    return buf.getvalue()


def unpack(data: bytes) -> dict[str, bytes]:
    """The files of an archive, refused before decompressing when over the bounds."""
    if len(data) > MAX_ARCHIVE:
        raise BundleError(f"the archive is {len(data)} bytes, over the {MAX_ARCHIVE}-byte bound")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            infos = z.infolist()
            names = [i.filename for i in infos]
            if len(set(names)) != len(names):
                raise BundleError("the archive holds two files of the same name")
            if len(infos) > MAX_MEMBERS:
                raise BundleError(f"the archive holds {len(infos)} files, over the bound of {MAX_MEMBERS}")
            for i in infos:
                if "/" in i.filename or i.filename in ("", ".", "..") or i.is_dir():
                    raise BundleError(f"the archive holds {i.filename!r}; a bundle holds plain file names only")
                if i.file_size > MAX_MEMBER:
                    raise BundleError(f"{i.filename} is {i.file_size} bytes, over the {MAX_MEMBER}-byte bound")
            if sum(i.file_size for i in infos) > MAX_TOTAL:
                raise BundleError(f"the archive unpacks to more than {MAX_TOTAL} bytes")
            files = {}
            for i in infos:
                with z.open(i) as f:  # never more than the header promised, whatever the stream says
                    files[i.filename] = f.read(i.file_size + 1)
                if len(files[i.filename]) != i.file_size:
                    raise BundleError(f"{i.filename} does not unpack to the size its header states")
            return files
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError, RuntimeError) as e:
        raise BundleError(f"not a bundle archive ({e})") from e


def check_action(action, limits: Limits | None) -> None:
    """The manifest's action values: finite and positive, within this robot's limits
    (``None``: no robot's, only finite and positive, as the workstation checks)."""
    if not isinstance(action, dict):
        raise BundleError("the manifest has no action section")
    for key in ("move_limit", "metres_per_unit", "world_size", "arena_metres"):
        v = action.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise BundleError(f"manifest action.{key} must be a finite number > 0, got {v!r}")
    if not math.isclose(action["arena_metres"], action["world_size"] * action["metres_per_unit"], rel_tol=1e-9):
        raise BundleError("manifest action.arena_metres is not world_size x metres_per_unit")
    if limits is None:
        return
    step = action["move_limit"] * action["metres_per_unit"]
    if step > limits.max_step:
        raise BundleError(f"the bundle's step of {step:g} m exceeds this robot's max_step of {limits.max_step:g} m")
    if action["arena_metres"] > limits.max_arena:
        raise BundleError(f"the bundle's arena of {action['arena_metres']:g} m exceeds this robot's "
                          f"max_arena of {limits.max_arena:g} m")


def verify(files: dict[str, bytes], sensor_layout: list[str], rover_index: int, trusted_keys=(),
           limits: Limits | None = Limits()) -> dict:
    """The manifest of a signed, complete, untampered bundle that fits this robot,
    else BundleError. ``trusted_keys``: the Ed25519 public keys (hex) it accepts."""
    if MANIFEST not in files:
        raise BundleError(f"{MANIFEST} is missing")
    try:
        manifest = json.loads(files[MANIFEST])
    except ValueError as e:
        raise BundleError(f"{MANIFEST} is not JSON ({e})") from e
    if not isinstance(manifest, dict):
        raise BundleError(f"{MANIFEST} is not a JSON object")
    if manifest.get("format") != FORMAT:
        raise BundleError(f"bundle format {manifest.get('format')!r} is not {FORMAT!r}")
    if SIGNATURE not in files:
        raise BundleError(f"the bundle is not signed ({SIGNATURE} is missing)")
    try:
        verify_signature(files[MANIFEST], files[SIGNATURE], manifest.get("signature", {}).get("public_key", ""),
                         list(trusted_keys))
    except (SignatureError, AttributeError, ValueError) as e:
        raise BundleError(f"signature refused: {e}") from None
    return _check_contents(files, manifest, sensor_layout, rover_index, limits)


def _check_contents(files, manifest, sensor_layout, rover_index, limits) -> dict:
    listed = manifest.get("files", {})
    if not isinstance(listed, dict):
        raise BundleError("the manifest's files entry is not a mapping")
    for name in sorted(listed):
        if name not in files:
            raise BundleError(f"file {name} listed in the manifest is missing")
        if sha256(files[name]) != listed[name]:
            raise BundleError(f"sha256 of {name} does not match the manifest")
    extra = sorted(set(files) - set(listed) - {MANIFEST, SIGNATURE})
    if extra:
        raise BundleError(f"files not in the manifest: {extra}")
    observation = manifest.get("observation")
    layout = observation.get("layout") if isinstance(observation, dict) else None
    if layout != list(sensor_layout):
        n = len(layout) if isinstance(layout, list) else "no"
        raise BundleError(f"observation layout differs from this robot's: the bundle has {n} sensors "
                          f"{layout}, the robot {len(sensor_layout)} {list(sensor_layout)}")
    policies = manifest.get("policies", [])
    if not isinstance(policies, list) or not 0 <= rover_index < len(policies):
        n = len(policies) if isinstance(policies, list) else "no"
        raise BundleError(f"no policy for rover slot {rover_index}: the bundle has {n}")
    if not isinstance(policies[rover_index], dict) or policies[rover_index].get("file") not in listed:
        raise BundleError(f"the policy of rover slot {rover_index} names no file of the manifest")
    check_action(manifest.get("action"), limits)
    check_version(manifest)
    return manifest


def check_version(manifest: dict) -> int:
    """The manifest's signed version: a whole number >= 1, which a robot compares with
    the version it runs (anti-rollback, ``slot``), with the time it was signed."""
    v = manifest.get("version")
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v < 2**53:
        raise BundleError(f"manifest version must be a whole number >= 1, got {v!r}")
    if not isinstance(manifest.get("signed_at"), str):
        raise BundleError("the manifest does not say when it was signed (signed_at)")
    return v
