"""Ed25519 signatures over a bundle's manifest: only the holder of the signing key
makes bundles a robot accepts.

The manifest lists every file's sha256, so signing its exact bytes covers the whole
bundle. The signature travels as ``manifest.sig`` (64 raw bytes); the manifest names
the signer's public key (``signature.public_key``, hex), and a robot accepts it only
if that key is one it trusts (its ``trusted_keys`` parameter) and the signature
verifies with it. Verifying needs the ``cryptography`` package, imported on use.
"""
from __future__ import annotations

import hashlib

ALGORITHM = "ed25519"
SIGNATURE = "manifest.sig"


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
        raise SignatureError(f"a trusted key must be 64 hex digits, got {public_hex!r}") from None
    if len(raw) != 32:
        raise SignatureError(f"a trusted key must be 32 bytes (64 hex digits), got {len(raw)} bytes")
    return text


def verify_signature(manifest_bytes: bytes, signature: bytes, public_hex: str, trusted: list[str]) -> str:
    """The key id of ``public_hex`` if it is trusted and signed ``manifest_bytes``."""
    from cryptography.exceptions import InvalidSignature
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

    if not trusted:
        raise SignatureError("this robot trusts no signing key (set its trusted_keys parameter)")
    key = normalise_key(public_hex)
    if key not in {normalise_key(k) for k in trusted}:
        raise SignatureError(f"signed by key {key_id(key)}, which this robot does not trust")
    try:
        Ed25519PublicKey.from_public_bytes(bytes.fromhex(key)).verify(signature, manifest_bytes)
    except InvalidSignature:
        raise SignatureError(f"the manifest's signature does not verify with key {key_id(key)}") from None
    return key_id(key)
