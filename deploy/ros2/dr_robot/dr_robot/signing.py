"""Ed25519 signatures: the workstation signs a bundle's manifest, each robot signs its answers.

The manifest lists every file's sha256, so signing its exact bytes covers the whole
bundle. The signature travels as ``manifest.sig`` (64 raw bytes); the manifest names
the signer's public key (``signature.public_key``, hex), and a robot accepts it only
if that key is one it trusts (its ``trusted_keys`` parameter) and the signature
verifies with it. A robot's own key (``dr-deploy keygen --robot``) signs every answer
it gives, so the workstation believes only what the robot itself said (``answer``).
"""
from __future__ import annotations

import hashlib
import stat
from pathlib import Path

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from .files import FileError, read_regular

ALGORITHM = "ed25519"
SIGNATURE = "manifest.sig"
MAX_KEY_FILE = 64 * 1024  # bytes: a PEM key is about 120


class SignatureError(Exception):
    """A signature or key that cannot be used; the message says why."""


def key_id(public_hex: str) -> str:
    """A short name for a public key: the first 16 hex digits of its sha256."""
    return hashlib.sha256(bytes.fromhex(public_hex)).hexdigest()[:16]


def normalise_key(public_hex: str) -> str:
    """A 32-byte Ed25519 public key as lower-case hex, or SignatureError."""
    text = str(public_hex).strip().lower()
    try:
        raw = bytes.fromhex(text)
    except ValueError:
        raise SignatureError(f"a public key must be 64 hex digits, got {str(public_hex)[:80]!r}") from None
    if len(raw) != 32:
        raise SignatureError(f"a public key must be 32 bytes (64 hex digits), got {len(raw)} bytes")
    return text


def verify_signature(manifest_bytes: bytes, signature: bytes, public_hex: str, trusted: list[str]) -> str:
    """The key id of ``public_hex`` if it is trusted and signed ``manifest_bytes``."""
    if not trusted:
        raise SignatureError("this robot trusts no signing key (set its trusted_keys parameter)")
    key = normalise_key(public_hex)
    if key not in {normalise_key(k) for k in trusted}:
        raise SignatureError(f"signed by key {key_id(key)}, which this robot does not trust")
    if not verifies(key, signature, manifest_bytes):
        raise SignatureError(f"the manifest's signature does not verify with key {key_id(key)}")
    return key_id(key)


def verifies(public_hex: str, signature: bytes, data: bytes) -> bool:
    """Whether ``signature`` is the Ed25519 signature of ``data`` by ``public_hex``."""
    try:
        Ed25519PublicKey.from_public_bytes(bytes.fromhex(normalise_key(public_hex))).verify(signature, data)
    except (InvalidSignature, ValueError, TypeError):
        return False
    return True


def public_hex(key: Ed25519PrivateKey) -> str:
    return key.public_key().public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw).hex()


def load_private_key(path, what: str = "the signing key") -> Ed25519PrivateKey:
    """The Ed25519 private key in the PEM file ``path``, or SignatureError naming the
    problem. A key that others may read is refused, as ssh refuses one."""
    path = Path(path)
    try:
        data = read_regular(path, MAX_KEY_FILE, what)
        mode = stat.S_IMODE(path.stat().st_mode)
    except FileNotFoundError:
        raise SignatureError(f"cannot read {what} {path}: No such file or directory") from None
    except (FileError, OSError) as e:
        raise SignatureError(str(e)) from None
    if mode & 0o077:
        raise SignatureError(f"{what} {path} can be read by others (mode {mode:04o}): chmod 600 {path}")
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as e:
        raise SignatureError(f"{what} {path} is not a PEM private key without a passphrase ({e})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise SignatureError(f"{what} {path} is not an Ed25519 key (make one with dr-deploy keygen)")
    return key
