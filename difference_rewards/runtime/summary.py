"""What a user reads when a job or a sweep ends: results, where they are, how to look.

``run_summary``: a finished run's final G per trial with mean +- SEM (and the other
final metrics), wall time, and the command that opens the store in the MLflow UI.
``sweep_table``: one row per job of a sweep (overrides, status, final G, wall time),
the mean G per setting (reward and the other swept options), the failed jobs named.
"""
from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path
from urllib.parse import urlparse

import numpy as np

from ..config.tracking import store_uri, without_password

UI_PORT = 5000
# MLflow 3.18's UI opens an experiment by its own GenAI / Model training switch (kept in
# the browser), not by the experiment's tag; this query flips it to the runs.
UI_VIEW = "?workflowType=machine_learning"


def mean_sem(values) -> tuple[float, float]:
    """Mean and standard error of the mean (0 for one value)."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else 0.0


def ui_command() -> str:
    """How to start ``dr-ui`` from here: its name where PATH finds this installation's,
    else its full path beside this interpreter (a .venv not activated)."""
    mine = Path(sys.executable).parent / "dr-ui"
    found = shutil.which("dr-ui")
    if found and Path(found).resolve() == mine.resolve():
        return "dr-ui"
    return str(mine) if mine.exists() else f"{sys.executable} -m difference_rewards.commands.ui"


def ui_hint(uri: str, experiment_id: str | None = None, run_id: str | None = None) -> str:
    """The command that opens ``uri`` in the MLflow UI on the run's page (or the link,
    for a tracking server)."""
    uri = without_password(uri)
    if urlparse(uri).scheme in ("http", "https"):
        page = ""
        if experiment_id is not None:
            page = f"#/experiments/{experiment_id}" + (f"/runs/{run_id}" if run_id else "/runs") + UI_VIEW
        return f"open {uri.rstrip('/')}/{page}"
    if uri.startswith("sqlite:///"):
        uri = "sqlite:///" + str(Path(uri[len("sqlite:///"):]).resolve())
    where = "" if uri == store_uri() else f" --tracking-uri {uri}"
    return f"{ui_command()}{where}" + (f" --run {run_id}" if run_id else "") + " (starts the UI and prints the link)"


def run_summary(name: str, run_id: str | None, final: dict[str, np.ndarray], seeds: list[int], seconds: float,
                uri: str | None = None, experiment_id: str | None = None, engine: str = "", threads: str = "",
                when: dict[str, str] | None = None) -> str:
    """A few lines on a finished job; ``final``: metric -> per-trial final values;
    ``when``: a metric -> the word for when it was measured, where not at the end
    (``fresh``: the selection measure on the initial populations)."""
    head = f"run {name}" + (f" ({run_id})" if run_id else "") + f" finished in {seconds:.1f} s"
    lines = [head + (f", engine {engine}" if engine else "") + (f", threads {threads}" if threads else "")]
    width = max(len(k) for k in final) + 1
    g = np.asarray(final["G"], dtype=np.float64).reshape(-1)
    m, s = mean_sem(g)
    per_trial = ", ".join(f"seed {seed}: {v:.4g}" for seed, v in zip(seeds, g))
    lines.append(f"  final {'G':<{width}}{m:.4g} +- {s:.2g} (mean +- SEM over {g.size} trial{'s' * (g.size > 1)}; "
                 f"{per_trial})")
    for key in sorted(k for k in final if k != "G"):
        km, ks = mean_sem(final[key])
        lines.append(f"  {(when or {}).get(key, 'final'):<5} {key:<{width}}{km:.4g} +- {ks:.2g}")
    if uri is not None:
        lines.append(f"  MLflow UI: {ui_hint(uri, experiment_id, run_id)}")
    return "\n".join(lines)


def reward_of(overrides: list[str]) -> str:
    """The reward a job's overrides choose (``reward=...``), else ``-``."""
    for o in overrides:
        if o.startswith("reward="):
            return o.split("=", 1)[1]
    return "-"


def sweep_table(jobs: list[dict]) -> str:
    """A fixed-width table of a sweep's jobs (each: num, overrides, status, G, seconds),
    then the mean final G of each setting (jobs that differ only in their seed) over the
    jobs that completed. The overrides every job shares are named once, above the table."""
    jobs = [{**j, "overrides": [without_password(o) for o in j["overrides"]]} for j in jobs]
    common = set.intersection(*(set(j["overrides"]) for j in jobs)) if len(jobs) > 1 else set()
    rows = [(f"#{j['num']}", " ".join(o for o in j["overrides"] if o not in common) or "-", j["status"],
             "" if j.get("G") is None else f"{j['G']:.4g}", "" if j.get("seconds") is None else f"{j['seconds']:.1f}")
            for j in jobs]
    header = ("job", "overrides", "status", "final G", "wall s")
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(5)]
    fmt = lambda r: "  ".join(c.ljust(w) if i < 3 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    lines = [f"every job: {' '.join(o for o in jobs[0]['overrides'] if o in common)}"] if common else []
    lines += [fmt(header), fmt(tuple("-" * w for w in widths)), *map(fmt, rows)]
    # replicates are the jobs that differ only in their seed; other swept options
    # (an approximator's scope, measure.selection_at, ...) name their own line
    # the mean pools every trial of those jobs (a job batches several): n = trials
    groups: dict[tuple[str, str], list[list[float]]] = {}
    for j in jobs:
        trials = j.get("G_trials") or ([j["G"]] if j.get("G") is not None else [])
        if j["status"] in ("COMPLETED", "SKIPPED") and trials:
            rest = " ".join(o for o in j["overrides"]
                            if o not in common and not o.startswith(("seed=", "reward=")))
            groups.setdefault((j.get("reward") or reward_of(j["overrides"]), rest), []).append(trials)
    if groups:
        lines.append("")
        for (reward, rest), per_job in sorted(groups.items()):
            values = [v for trials in per_job for v in trials]
            m, s = mean_sem(values)
            lines.append(f"mean final G, reward {reward}{', ' + rest if rest else ''}: {m:.4g} +- {s:.2g} "
                         f"(mean +- SEM, n = {len(values)} trial{'s' * (len(values) > 1)} "
                         f"of {len(per_job)} job{'s' * (len(per_job) > 1)})")
    return "\n".join(lines)
