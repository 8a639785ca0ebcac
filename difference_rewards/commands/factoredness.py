"""``dr-factoredness``: factoredness and learnability of a trained run or a fresh setting.

    dr-factoredness --run <run id>                 # a run's checkpoint; logs to that run
    dr-factoredness --experiment rover-study-quick # every finished run of an experiment
    dr-factoredness domain=rover reward=approx_difference   # a fresh (untrained) setting
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from ..config import ConfigError, compose, to_config, trial_seeds, validate
from ..config.tracking import add_uri_option
from ..experiment import Experiment
from ..experiment.checkpoints import CheckpointError
from ..experiment.experiment import numpy_state
from ..measures.configs import MEASURE_POIS, MEASURE_STATES, READINGS, MeasureConfig
from ..tracking.mlflow_store import client, log_metrics, read_run
from ..tracking.preflight import require_store
from .errors import command
from .parsers import parser

os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")


def _parser() -> argparse.ArgumentParser:
    p = parser("dr-factoredness", __doc__)
    src = p.add_mutually_exclusive_group()
    src.add_argument("--run", help="MLflow run id whose checkpoint to measure")
    src.add_argument("--experiment", help="measure every FINISHED run of this MLflow experiment")
    add_uri_option(p)
    p.add_argument("--samples", type=int, default=1_000_000, help="random states per trial (default: %(default)s)")
    p.add_argument("--seed", type=int, default=None, help="sampling seed (default: the run's seed)")
    p.add_argument("--reading", choices=READINGS, default=MeasureConfig.reading,
                   help="which reading the headline `factoredness` uses (paper-notes row 17)")
    p.add_argument("--pois", choices=MEASURE_POIS, default=MeasureConfig.pois,
                   help="redraw POIs per sample (Sec. 5.4) or keep the trained trial's")
    p.add_argument("--states", choices=MEASURE_STATES, default=MeasureConfig.states,
                   help="rovers uniform over the world (Sec. 5.4) or where the trained team goes")
    p.add_argument("--filter", default="", help="with --experiment: an MLflow search filter, "
                   "e.g. \"tags.reward = 'approx_difference'\"")
    p.add_argument("--skip-measured", action="store_true", help="with --experiment: skip runs that have `factoredness`")
    p.add_argument("--no-log", action="store_true", help="print only; do not log to the run")
    p.add_argument("--json", type=Path, help="also write the results to this JSON file")
    p.add_argument("overrides", nargs="*", help="Hydra overrides for a fresh setting (no --run/--experiment)")
    return p


def _apply(cfg, args):
    if not args.samples > 0:
        raise ConfigError("--samples", f"must be > 0 to measure anything, got {args.samples}")
    cfg.measure.samples = args.samples
    cfg.measure.reading, cfg.measure.pois, cfg.measure.states = args.reading, args.pois, args.states
    if args.seed is not None:
        cfg.measure.seed = args.seed
    cfg.measure.validate("measure")
    return cfg


def run_state(uri: str, run_id: str):
    """The typed config, checkpoint arrays and last logged step of a run."""
    run, cfg, state, _ = read_run(uri, run_id)
    history = client(uri).get_metric_history(run_id, "G")
    return validate(cfg), state, max((m.step for m in history), default=0), run


def measure_run(uri: str, run_id: str, args, log: bool = True):
    cfg, state, step, _ = run_state(uri, run_id)  # an unknown or unreadable run is refused first
    from ..experiment.measure import measure  # torch: 2.3 s, not needed for --help or a refused run

    _apply(cfg, args)
    m = measure(cfg, state)
    metrics = m.metrics(cfg.reward.name)
    if log:
        seeds = trial_seeds(cfg)
        log_metrics(uri, run_id, step, metrics, seeds)
        c = client(uri)
        pre = m.prefix.replace("/", ".")
        for k in ("samples", "reading", "pois", "states"):
            c.set_tag(run_id, f"{pre}factoredness.{k}", str(getattr(cfg.measure, k)))
        c.set_tag(run_id, f"{pre}factoredness.seed", str(cfg.measure.seed if cfg.measure.seed is not None else cfg.seed))
    return cfg, m, metrics


def _summary(m, metrics) -> dict:
    return {"samples_per_trial": m.samples, **{k: np.asarray(v).tolist() for k, v in metrics.items()}}


@command("dr-factoredness")
def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.json is not None and not args.json.parent.is_dir():
        raise ConfigError("--json", f"folder {str(args.json.parent)!r} does not exist")
    if not args.samples > 0:
        raise ConfigError("--samples", f"must be > 0 to measure anything, got {args.samples}")
    out, code = {}, 0
    try:
        if args.run or args.experiment:
            require_store(args.uri)
            if args.overrides:
                raise ConfigError("overrides", "give Hydra overrides only for a fresh setting, not with --run/--experiment")
            key = ("visited/" if args.states == "visited" else "") + "factoredness"
            ids = [args.run] if args.run else _experiment_runs(args.uri, args.experiment, args.skip_measured and key,
                                                                    args.filter)
            failed = []
            for run_id in ids:
                try:
                    cfg, m, metrics = measure_run(args.uri, run_id, args, log=not args.no_log)
                except CheckpointError as e:
                    if args.run:
                        raise
                    failed.append(run_id)  # one unreadable run does not stop the others
                    print(f"run {run_id}: skipped: {e}", file=sys.stderr)
                    continue
                print(f"run {run_id} ({cfg.domain.name}, {cfg.reward.name}):\n{m.table()}\n")
                out[run_id] = _summary(m, metrics)
            if failed:
                print(f"error: {len(failed)} of {len(ids)} runs could not be measured", file=sys.stderr)
                code = 1
        else:
            from ..experiment.measure import measure  # torch, as in measure_run

            cfg = _apply(validate(to_config(compose(args.overrides))), args)
            _, approximator, _, learner = Experiment(cfg).build()
            state = dict(learner.state_dict())
            if approximator is not None:
                state.update({k: numpy_state(v) for k, v in approximator.state_dict().items()})
            m = measure(cfg, state)
            metrics = m.metrics(cfg.reward.name)
            print(f"fresh {cfg.domain.name}, {cfg.reward.name}:\n{m.table()}")
            out["fresh"] = _summary(m, metrics)
    except (ConfigError, CheckpointError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return code


def _experiment_runs(uri: str, name: str, skip_measured, filter_string: str = "") -> list[str]:
    """FINISHED job runs of ``name``; without those that have metric ``skip_measured``."""
    c = client(uri)
    exp = c.get_experiment_by_name(name)
    if exp is None:
        raise ConfigError("--experiment", f"no MLflow experiment named {name!r} in {uri}")
    query = " and ".join(q for q in ("attributes.status = 'FINISHED'", filter_string) if q)
    runs = c.search_runs([exp.experiment_id], query, max_results=10_000)
    runs = [r for r in runs if "mlflow.parentRunId" in r.data.tags or "config_digest" in r.data.tags]
    if not runs:
        raise ConfigError("--experiment", f"experiment {name!r} has no FINISHED job run"
                          + (f" matching {filter_string!r}" if filter_string else ""))
    return [r.info.run_id for r in runs if not (skip_measured and skip_measured in r.data.metrics)]


if __name__ == "__main__":
    sys.exit(main())
