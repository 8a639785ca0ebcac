"""Compile and load the fused C kernels, once per machine, cached by content.

A kernel is built with the system C compiler (``$CC``, else ``cc`` or ``gcc``) for
this CPU (``-march=native``), into ``$DR_KERNEL_CACHE`` (default
``~/.cache/difference-rewards/kernels``). The file name hashes the source, the
flags, the compiler's version and the CPU's flags, so nodes of a cluster that share
a home folder never load each other's builds. Concurrent first builds are safe: each
compiles to its own temporary file and renames it into place.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from functools import lru_cache
from pathlib import Path

HERE = Path(__file__).parent

# tried in order: SIMD tanh from glibc's libmvec, then the scalar libm one, then portable
FLAG_SETS = (
    ["-O3", "-march=native", "-fno-math-errno", "-fopenmp-simd", "-lmvec", "-lm"],
    ["-O3", "-march=native", "-fno-math-errno", "-fopenmp-simd", "-DDR_NO_MVEC", "-lm"],
    ["-O2", "-DDR_NO_MVEC", "-lm"],
)


# a kernel's own flags, added to each set: the bar's float32 updates must round as
# numpy's do, and the CCEA's mutations and starts as torch's, so no fused multiply-adds there
KERNEL_FLAGS = {"bar_steps": ["-ffp-contract=off"], "ccea_ops": ["-ffp-contract=off"]}


class KernelUnavailable(RuntimeError):
    """No fused kernel on this machine; the eager path runs instead."""


def choose(engine: str, unsupported, make):
    """``(make(), "fused")`` or ``(None, "eager (<why>)")`` for ``learner.engine``:
    ``auto`` takes the kernel where ``unsupported()`` names no reason and it builds,
    ``fused`` raises KernelUnavailable instead of falling back, ``eager`` never builds."""
    if engine == "eager":
        return None, "eager (learner.engine=eager)"
    why = unsupported()
    if why is None:
        try:
            return make(), "fused"
        except KernelUnavailable as e:
            why = str(e)
    if engine == "fused":
        raise KernelUnavailable(f"learner.engine=fused cannot run: {why}")
    return None, f"eager ({why})"


def cache_dir() -> Path:
    env = os.environ.get("DR_KERNEL_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "difference-rewards" / "kernels"


def compiler() -> str | None:
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _cpu_id() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            flags = next((line for line in f if line.startswith(("flags", "Features"))), "")
    except OSError:
        flags = ""
    return platform.machine() + flags


def _version(cc: str) -> str:
    try:
        return subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        return ""


@lru_cache(maxsize=None)
def load(name: str) -> ctypes.CDLL:
    """The compiled ``<name>.c`` of this package, building it if needed.

    Raises KernelUnavailable (with the reason) where there is no compiler or no
    flag set compiles; ``DR_FUSED=0`` disables the kernels.
    """
    if os.environ.get("DR_FUSED", "1") == "0":
        raise KernelUnavailable("disabled by DR_FUSED=0")
    cc = compiler()
    if cc is None:
        raise KernelUnavailable("no C compiler (set CC, or install gcc)")
    source = (HERE / f"{name}.c").read_bytes()
    # DR_SIMD=0 builds the kernels' scalar loops only (the AVX-512 ones are the default
    # where the CPU has them); the tests run both
    own = KERNEL_FLAGS.get(name, []) + (["-DDR_NO_SIMD"] if os.environ.get("DR_SIMD", "1") == "0" else [])
    errors = []
    for flags in FLAG_SETS:
        flags = [*flags[:1], *own, *flags[1:]]
        key = hashlib.sha256(b"\0".join([source, " ".join(flags).encode(), _version(cc).encode(),
                                         _cpu_id().encode()])).hexdigest()[:20]
        target = cache_dir() / f"{name}-{key}.so"
        if not target.exists():
            try:
                _compile(cc, HERE / f"{name}.c", target, flags)
            except (OSError, subprocess.SubprocessError) as e:
                errors.append(str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__)
                continue
        try:
            return ctypes.CDLL(str(target))
        except OSError as e:
            errors.append(str(e))
    raise KernelUnavailable(f"{name}.c did not build: {errors[-1] if errors else 'unknown error'}")


def _compile(cc: str, source: Path, target: Path, flags: list[str]) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}-", suffix=".so")
    os.close(fd)
    try:
        libs = [f for f in flags if f.startswith("-l")]
        opts = [f for f in flags if not f.startswith("-l")]
        proc = subprocess.run([cc, *opts, "-shared", "-fPIC", str(source), "-o", tmp, *libs],
                              capture_output=True, text=True, timeout=120)
        if proc.returncode != 0:
            raise subprocess.SubprocessError(proc.stderr or f"{cc} exited {proc.returncode}")
        os.replace(tmp, target)  # atomic: a concurrent loader sees no half-written file
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
