"""``dr-sweep``: launch one of the paper's experiments as a multirun.

A sweep spec, ``sweeps/<name>.yaml``, names the pinned experiment, the rewards, and
per scale the number of statistical trials and how many run batched in one job. The
sweep fills MLflow experiment ``<name>-<scale>`` (the analysis finds it by that name;
the sweep folder's ``mlflow_sweep.json`` records it too).

    dr-sweep figure2 --scale smoke                    # seconds: the bar, G vs D vs D_hat
    dr-sweep figure3 --scale quick                    # prints, then runs, the dr-train command
    dr-sweep figure2 --scale paper --dry-run          # print the command only
    dr-sweep figure3 --scale paper --trials 10 tracking=server   # paper sizes, 10 trials, a shared store
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import yaml

from ..config import SCALES, ConfigError
from ..config.resources import sweeps_dir
from ..config.tracking import DEFAULT_URI, store_uri
from .errors import command
from .parsers import parser



def known_sweeps() -> list[str]:
    return sorted(p.stem for p in sweeps_dir().glob("*.yaml"))


def load_spec(name: str) -> dict:
    path = sweeps_dir() / f"{name}.yaml"
    if "/" in name or not path.is_file():
        raise ConfigError("sweep", f"no sweep {name!r}; known: {', '.join(known_sweeps())} (dr-sweep --help)")
    return yaml.safe_load(path.read_text())


def experiment_name(name: str, scale: str) -> str:
    return f"{name}-{scale}"


class SweepContext(NamedTuple):
    """What an analysis notebook of one sweep reads, and where it writes."""
    spec: dict
    experiment: str  # the MLflow experiment the sweep filled
    tracking_uri: str
    out: Path  # <out_dir>/<experiment>, made


def sweep_context(name: str, scale: str, tracking_uri: str | None = None, out_dir: str = "analysis/out") -> SweepContext:
    """The preamble every notebook shares; ``tracking_uri`` None is the default store."""
    experiment = experiment_name(name, scale)
    out = Path(out_dir) / experiment
    out.mkdir(parents=True, exist_ok=True)
    return SweepContext(load_spec(name), experiment, store_uri(tracking_uri or DEFAULT_URI), out)


def dr_train_args(name: str, scale: str, extra: list[str] = (), trials: int | None = None) -> list[list[str]]:
    """The multiruns of sweep ``name`` at ``scale``, each a dr-train argument list
    (``trials`` overrides the spec's number of trials per setting, e.g. paper sizes
    with fewer trials).

    A spec names one ``experiment`` and its ``rewards`` (one multirun), or several
    ``experiments`` and ``multiruns``, lists of overrides each swept over all of
    them; ``overrides`` (and the scale's) apply to every job."""
    spec = load_spec(name)
    if scale not in spec["scales"]:
        raise SystemExit(f"error: sweep {name!r} has no scale {scale!r}; known: {list(spec['scales'])}")
    s = spec["scales"][scale]
    n = trials or s["trials"]
    per_job = min(s["trials_per_job"], n)
    seeds = [str(j * per_job) for j in range(math.ceil(n / per_job))]
    experiments = spec.get("experiments") or [spec["experiment"]]
    multiruns = spec.get("multiruns") or [[f"reward={','.join(spec['rewards'])}"]]
    common = [
        f"experiment={','.join(experiments)}",
        f"scale={scale}",
        f"seed={','.join(seeds)}",
        f"trials={per_job}",
        f"tracking.experiment={experiment_name(name, scale)}",
        *spec.get("overrides", []),
        *s.get("overrides", []),
    ]
    out = []
    for k, overrides in enumerate(multiruns):
        folder = experiment_name(name, scale) + (f"/{k}" if len(multiruns) > 1 else "")
        out.append(["-m", *common, *overrides, f"hydra.sweep.dir=multirun/{folder}", *extra])
    return out


MAX_TRIALS = 100_000  # per setting: more is no study, and a billion seeds would not fit in memory


@command("dr-sweep")
def main(argv: list[str] | None = None) -> int:
    ap = parser("dr-sweep", __doc__)
    ap.add_argument("name", help=f"the sweep: {', '.join(known_sweeps())} (a file in sweeps/)")
    ap.add_argument("--scale", default="quick", choices=SCALES, help="the budget (default: %(default)s)")
    ap.add_argument("--trials", type=int, help="trials per reward instead of the spec's")
    ap.add_argument("--dry-run", action="store_true", help="print the command only")
    ap.add_argument("overrides", nargs="*", help="extra dr-train overrides, e.g. tracking.uri=...")
    args = ap.parse_intermixed_args(argv)  # overrides may follow --scale
    if args.trials is not None and not 1 <= args.trials <= MAX_TRIALS:
        raise ConfigError("--trials", f"must be from 1 to {MAX_TRIALS:,} trials per setting, got {args.trials:,}")
    code = 0
    for multirun in dr_train_args(args.name, args.scale, args.overrides, args.trials):
        print("dr-train " + " ".join(multirun), flush=True)
        if not args.dry_run:  # every multirun runs, even after one fails; resume skips done jobs
            code = subprocess.call([sys.executable, "-m", "difference_rewards", *multirun]) or code
    uri = next((o.split("=", 1)[1] for o in args.overrides if o.startswith("tracking.uri=")), None)
    print(f"plot it: dr-figures {args.name} --scale {args.scale}" + (f" --tracking-uri {uri}" if uri else ""))
    return code


if __name__ == "__main__":
    sys.exit(main())
