"""The workstation's bundle signing key: ``dr-deploy keygen`` makes it, export signs with it.

The private key is an unencrypted PKCS#8 PEM file readable by its owner only (keep it
out of the repository, like any credential); the public key, 64 hex digits, goes into
each robot's ``trusted_keys`` parameter.
"""
from __future__ import annotations

import os
from pathlib import Path

from dr_robot.signing import ALGORITHM, key_id

from .registry import DeployError

PRIVATE = "bundle-signing.pem"
PUBLIC = "bundle-signing.pub"


def keygen(folder: Path) -> str:
    """Write a new key pair into ``folder`` (never over an existing one); its public key."""
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise DeployError(f"--out {folder} is a file; give a folder for the key pair")
    folder.mkdir(parents=True, exist_ok=True)
    private, public = folder / PRIVATE, folder / PUBLIC
    if private.exists() or public.exists():
        raise DeployError(f"{folder} already holds a signing key; refusing to replace it")
    key = Ed25519PrivateKey.generate()
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    fd = os.open(private, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(pem)
    pub = public_hex(key)
    public.write_text(pub + "\n")
    return pub


def load_key(path: Path):
    """The Ed25519 private key in ``path`` (a file from keygen), or DeployError."""
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    try:
        key = serialization.load_pem_private_key(Path(path).read_bytes(), password=None)
    except (OSError, ValueError, TypeError) as e:
        raise DeployError(f"cannot read the signing key {path}: {e}") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise DeployError(f"{path} is not an Ed25519 key (make one with dr-deploy keygen)")
    return key


def public_hex(key) -> str:
    from cryptography.hazmat.primitives import serialization

    return key.public_key().public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw).hex()


def signer(key) -> dict:
    """The manifest's ``signature`` entry for ``key``."""
    pub = public_hex(key)
    return {"algorithm": ALGORITHM, "public_key": pub, "key_id": key_id(pub)}
