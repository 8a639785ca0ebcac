"""How soon a big sweep's first job starts, and what its parent costs.

    python benchmarks/sweep_start.py [--jobs 5000] [--stock-jobs 300]

Runs ``dr-train -m scale=smoke seed=range(0,N) learner.steps=50`` on a fresh sqlite
store in a fresh folder, waits for the first job's record, reads the parent's peak
RSS, interrupts it (SIGINT) and counts the lines it printed. Then the same with
Hydra's own sweeper (``hydra/sweeper=basic``, which composes every job in full
first) for ``--stock-jobs`` jobs, so both are timed in one run.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _peak_rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def first_job(jobs: int, sweeper: str | None, limit_s: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        sweep = Path(tmp) / "sweep"
        args = [sys.executable, "-m", "difference_rewards", "-m", "scale=smoke", f"seed=range(0,{jobs})",
                "learner.steps=50", f"hydra.sweep.dir={sweep}"] + ([f"hydra/sweeper={sweeper}"] if sweeper else [])
        env = {**os.environ, "CI": "true", "MLFLOW_DISABLE_TELEMETRY": "true"}
        t0 = time.monotonic()
        proc = subprocess.Popen(args, cwd=tmp, env=env, text=True, start_new_session=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        started = None
        while proc.poll() is None and time.monotonic() - t0 < limit_s:
            if list((sweep / "jobs").glob("*.json")):
                started = time.monotonic() - t0
                break
            time.sleep(0.1)
        rss = _peak_rss_mib(proc.pid)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=300)
        return {"jobs": jobs, "sweeper": sweeper or "checked", "first_job_s": started, "parent_peak_rss_mib": rss,
                "stdout_lines": len(out.splitlines()), "stderr_lines": len(err.splitlines()), "exit": proc.returncode}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--jobs", type=int, default=5000)
    p.add_argument("--stock-jobs", type=int, default=300)
    a = p.parse_args()
    rows = [first_job(a.jobs, None, 600), first_job(a.stock_jobs, None, 600), first_job(a.stock_jobs, "basic", 600)]
    print(f"{'jobs':>6} {'sweeper':>8} {'first job s':>12} {'parent peak RSS MiB':>20} {'lines out/err':>14} {'exit':>5}")
    for r in rows:
        first = f"{r['first_job_s']:.1f}" if r["first_job_s"] is not None else "none"
        print(f"{r['jobs']:>6} {r['sweeper']:>8} {first:>12} {r['parent_peak_rss_mib']:>20.0f} "
              f"{r['stdout_lines']:>6}/{r['stderr_lines']:<7} {r['exit']:>5}")
    ours, stock = rows[1]["first_job_s"], rows[2]["first_job_s"]
    if ours and stock:
        print(f"first job of {a.stock_jobs}: hydra/sweeper=basic takes {stock / ours:.1f}x as long")


if __name__ == "__main__":
    main()
