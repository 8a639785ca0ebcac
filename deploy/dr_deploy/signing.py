"""The keys of a deployment: ``dr-deploy keygen`` makes them.

- The bundle signing key (``bundle-signing.pem`` / ``.pub``): export signs each
  bundle's manifest with it; its public key goes into each robot's ``trusted_keys``.
- A robot's own key (``keygen --robot robot1``: ``robot1.pem`` / ``robot1.pub``): the
  private key goes onto that robot (its ``robot_key`` parameter) and signs every
  answer it gives; push and status keep the public key (``--robot-keys``) and believe
  only answers it verifies.

Private keys are unencrypted PKCS#8 PEM files readable by their owner only (keep
them out of the repository, like any credential); one that others can read is
refused where it is used.
"""
from __future__ import annotations

import os
from pathlib import Path

from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from dr_robot.files import FileError, read_regular
from dr_robot.signing import ALGORITHM, SignatureError, key_id, load_private_key, normalise_key, public_hex

from .registry import DeployError

PRIVATE = "bundle-signing.pem"
PUBLIC = "bundle-signing.pub"


def robot_key_files(robot: str) -> tuple[str, str]:
    """The file names of a robot's key pair (a namespace's / becomes a dot)."""
    stem = robot.strip("/").replace("/", ".")
    return f"{stem}.pem", f"{stem}.pub"


def keygen(folder: Path, robot: str | None = None) -> str:
    """Write a new key pair into ``folder`` (never over an existing one): the bundle
    signing key, or ``robot``'s own key. Returns its public key (hex)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise DeployError(f"--out {folder} is a file; give a folder for the key pair")
    folder.mkdir(parents=True, exist_ok=True)
    names = robot_key_files(robot) if robot else (PRIVATE, PUBLIC)
    private, public = (folder / n for n in names)
    if private.exists() or public.exists():
        raise DeployError(f"{folder} already holds {'a key of ' + robot if robot else 'a signing key'}; "
                          "refusing to replace it")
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
    try:
        return load_private_key(path, "the signing key")
    except SignatureError as e:
        raise DeployError(str(e)) from None


def robot_keys(folder: Path | None, robots: list[str]) -> dict[str, str]:
    """Each robot's public key (hex) from ``folder`` (``<robot>.pub`` files from
    ``keygen --robot``); DeployError naming every robot without one."""
    if folder is None:
        raise DeployError("push and status believe only answers the robots sign: give --robot-keys (the folder "
                          "of `dr-deploy keygen --robot <name>` public keys) or set $DR_ROBOT_KEYS")
    folder = Path(folder)
    if not folder.is_dir():
        raise DeployError(f"--robot-keys {folder} is not a folder")
    keys, missing = {}, []
    for robot in robots:
        path = folder / robot_key_files(robot)[1]
        try:
            keys[robot] = normalise_key(read_regular(path, 1024, "the public key").decode(errors="replace"))
        except FileNotFoundError:
            missing.append(robot)
        except FileError as e:
            raise DeployError(str(e)) from None
        except SignatureError as e:
            raise DeployError(f"{path}: {e}") from None
    if missing:
        raise DeployError(f"no public key for {', '.join(missing)} in {folder} (make one with "
                          f"`dr-deploy keygen --robot {missing[0]} --out {folder}` and put its .pem on the robot)")
    return keys


def signer(key) -> dict:
    """The manifest's ``signature`` entry for ``key``."""
    pub = public_hex(key)
    return {"algorithm": ALGORITHM, "public_key": pub, "key_id": key_id(pub)}
