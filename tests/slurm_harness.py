"""A one-node SLURM cluster on loopback for the cluster test: munged, slurmctld, slurmd.

Debian's SLURM 22.05 and MUNGE (installed when missing, as root). Everything the daemons
keep (configuration, key, state, spool, logs) is in one folder; ``env`` names the
configuration for the client commands (sbatch, squeue, scancel, scontrol), which is all
a sweep needs. There is no accounting (no slurmdbd), as on many small lab clusters.
``stop`` ends the three daemons by the pids this harness started them with.
"""
from __future__ import annotations

import os
import pwd
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

PACKAGES = ["slurmctld", "slurmd", "slurm-client", "munge"]


def ensure_slurm() -> None:
    """SLURM's daemons and clients, installed from Debian if missing (CI machines)."""
    if all(shutil.which(b) for b in ("slurmctld", "slurmd", "sbatch", "munged")):
        return
    if os.geteuid() != 0 or not shutil.which("apt-get"):
        raise RuntimeError("SLURM is not installed and cannot be installed here (needs root and apt-get)")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    install = ["apt-get", "install", "-y", "-qq", *PACKAGES]
    if subprocess.run(install, capture_output=True, env=env, timeout=900).returncode != 0:
        subprocess.run(["apt-get", "update", "-qq"], capture_output=True, env=env, timeout=900, check=True)
        subprocess.run(install, capture_output=True, env=env, timeout=900, check=True)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _memory_mb() -> int:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemTotal:"):
            return int(line.split()[1]) // 1024 - 1024  # what slurmd reports, less some room
    raise RuntimeError("no MemTotal in /proc/meminfo")


class SlurmCluster:
    """One controller and one node named ``drnode`` (all CPUs), partition ``cpu``."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.conf = folder / "slurm.conf"
        self.env = {**os.environ, "SLURM_CONF": str(self.conf)}
        self.pids: dict[str, int] = {}
        self._procs: list[subprocess.Popen] = []

    def start(self, timeout: float = 60) -> "SlurmCluster":
        self.folder.mkdir(parents=True)
        self.folder.chmod(0o755)  # munged checks every folder above its socket
        self._start_munge()
        (self.folder / "state").mkdir()
        (self.folder / "spool").mkdir()
        f = self.folder
        self.conf.write_text("\n".join([
            "ClusterName=drtest",
            "SlurmctldHost=localhost(127.0.0.1)",
            "SlurmUser=root",
            "AuthType=auth/munge",
            f"AuthInfo=socket={f / 'munge' / 'munge.socket'}",
            "CredType=cred/munge",
            f"StateSaveLocation={f / 'state'}",
            f"SlurmdSpoolDir={f / 'spool'}",
            f"SlurmctldPidFile={f / 'slurmctld.pid'}",
            f"SlurmdPidFile={f / 'slurmd.pid'}",
            f"SlurmctldLogFile={f / 'slurmctld.log'}",
            f"SlurmdLogFile={f / 'slurmd.log'}",
            f"SlurmctldPort={free_port()}",
            f"SlurmdPort={free_port()}",
            "ProctrackType=proctrack/linuxproc",
            "TaskPlugin=task/none",
            "JobAcctGatherType=jobacct_gather/none",
            "AccountingStorageType=accounting_storage/none",
            "SchedulerType=sched/backfill",
            "SchedulerParameters=sched_interval=2,bf_interval=1",  # a test should not wait a minute
            "SelectType=select/cons_tres",
            "SelectTypeParameters=CR_CPU",
            "ReturnToService=2",
            "MpiDefault=none",
            "KillWait=5",
            f"NodeName=drnode NodeAddr=127.0.0.1 NodeHostname={socket.gethostname()} CPUs={os.cpu_count()} "
            f"RealMemory={_memory_mb()} State=UNKNOWN",
            "PartitionName=cpu Nodes=ALL Default=YES MaxTime=INFINITE State=UP",
            "",
        ]))
        for name, cmd in (("slurmctld", ["slurmctld", "-D", "-f", str(self.conf)]),
                          ("slurmd", ["slurmd", "-D", "-f", str(self.conf), "-N", "drnode"])):
            out = open(f / f"{name}.out", "w")
            proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
            self._procs.append(proc)
            self.pids[name] = proc.pid
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            state = self.run(["sinfo", "--noheader", "--format=%T"], check=False).stdout.strip()
            if state == "idle":
                return self
            if any(p.poll() is not None for p in self._procs):
                break
            time.sleep(0.3)
        logs = "".join((f / n).read_text()[-1500:] for n in ("slurmctld.out", "slurmd.out") if (f / n).exists())
        self.stop()
        raise RuntimeError(f"the SLURM node did not come up: {logs}")

    def _start_munge(self) -> None:
        munge = self.folder / "munge"
        (munge / "key").mkdir(parents=True)
        key = munge / "key" / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o400)
        user = pwd.getpwnam("munge")
        for p in (munge, munge / "key", key):
            os.chown(p, user.pw_uid, user.pw_gid)
        munge.chmod(0o755)
        (munge / "key").chmod(0o700)
        proc = subprocess.run(["runuser", "-u", "munge", "--", "munged", f"--socket={munge / 'munge.socket'}",
                        f"--key-file={key}", f"--pid-file={munge / 'munged.pid'}", f"--log-file={munge / 'munged.log'}",
                        f"--seed-file={munge / 'munged.seed'}"], capture_output=True, text=True, timeout=30)
        if proc.returncode != 0:
            raise RuntimeError(f"munged did not start: {proc.stderr.strip()}")
        self.pids["munged"] = int((munge / "munged.pid").read_text())

    def run(self, cmd: list[str], check: bool = True) -> subprocess.CompletedProcess:
        """A SLURM client command against this cluster."""
        return subprocess.run(cmd, capture_output=True, text=True, env=self.env, timeout=60, check=check)

    def stop(self, timeout: float = 20) -> None:
        for name in ("slurmd", "slurmctld", "munged"):
            pid = self.pids.get(name)
            if pid is not None and alive(pid):
                os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for proc in self._procs:
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        while alive(self.pids.get("munged", -1)) and time.monotonic() < deadline:
            time.sleep(0.1)


def alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (exited, not yet reaped by its parent) is not running
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
