"""``dr-deploy``: promote a checkpoint, export it as an ONNX bundle, push it to robots.

    dr-deploy promote --experiment figure3-paper --metric G --reason "best of 150 trials"
    dr-deploy history
    dr-deploy export --out bundles/v3                 # the version behind @hardware
    dr-deploy push bundles/v3 --robots robot1,robot2,robot3 --timeout 60
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
from pathlib import Path

from difference_rewards.commands.errors import command
from difference_rewards.commands.parsers import parser
from difference_rewards.config.tracking import add_uri_option
from difference_rewards.tracking.preflight import require_store
from dr_robot.bundle import BundleError, Limits
from dr_robot.topics import check_robot

from .export import export
from .push import push
from .registry import DeployError, history, promote
from .signing import PRIVATE, keygen

os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


def _parser() -> argparse.ArgumentParser:
    ap = parser("dr-deploy", __doc__)
    add_uri_option(ap)
    ap.add_argument("--name", default="rover-policy", help="registered model name (default: %(default)s)")
    sub = ap.add_subparsers(dest="command", required=True)

    pr = sub.add_parser("promote", help="register a run's champion and point an alias at it")
    src = pr.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", help="run id")
    src.add_argument("--experiment", help="pick the best run of this MLflow experiment")
    pr.add_argument("--metric", default="G")
    pr.add_argument("--mode", choices=("max", "min"), default="max")
    pr.add_argument("--filter", default="", help="MLflow search filter, e.g. \"tags.reward = 'approx_difference'\"")
    pr.add_argument("--alias", default="hardware")
    pr.add_argument("--reason", default="", help="why (recorded on the model version)")

    hi = sub.add_parser("history", help="list the model's versions, aliases and promotion tags")

    ex = sub.add_parser("export", help="write an ONNX bundle of the policy behind an alias (or a run)")
    ex.add_argument("--out", type=Path, required=True)
    ex.add_argument("--alias", default="hardware")
    ex.add_argument("--run", help="export this run instead of the alias")
    ex.add_argument("--trial", type=int, help="which trial's champion team (default: the best)")
    ex.add_argument("--metres-per-unit", type=float, default=1.0, help="world unit -> metres (default: %(default)s)")
    ex.add_argument("--samples", type=int, default=10_000, help="observations in the parity check")
    ex.add_argument("--tolerance", type=float, default=1e-5)
    ex.add_argument("--key", type=Path, default=os.environ.get("DR_SIGNING_KEY"),
                    help="the private signing key from `dr-deploy keygen` (default: $DR_SIGNING_KEY)")
    ex.add_argument("--max-step", type=float, default=Limits.max_step,
                    help="the robots' max_step in metres: refuse a bundle they would refuse (default: %(default)s)")
    ex.add_argument("--max-arena", type=float, default=Limits.max_arena,
                    help="the robots' max_arena in metres (default: %(default)s)")

    for reads_runs in (pr, hi, ex):  # READS_RUNS; --tracking-uri after the subcommand too
        add_uri_option(reads_runs, argparse.SUPPRESS)

    kg = sub.add_parser("keygen", help="make the bundle signing key pair (public key for the robots' trusted_keys)")
    kg.add_argument("--out", type=Path, required=True, help="folder for bundle-signing.pem / .pub")

    pu = sub.add_parser("push", help="deliver a bundle to robots over ROS 2 and wait for their answers")
    pu.add_argument("bundle", type=Path)
    pu.add_argument("--robots", required=True, help="comma-separated robot namespaces")
    pu.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for every robot")
    pu.add_argument("--domain-id", type=int, default=None, help="ROS 2 domain (default: $ROS_DOMAIN_ID, else 0)")
    pu.add_argument("--loopback", action="store_true",
                    help="discover only this machine's nodes (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)")
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    return command(f"dr-deploy {args.command}", bad_input=(DeployError, BundleError))(_run)(args)


def _run(args) -> int:
    if args.command in READS_RUNS:  # a misspelt store is refused, not created empty
        require_store(args.uri)
    return COMMANDS[args.command](args)


def _promote(args) -> int:
    v = promote(args.uri, args.name, args.alias, args.run, args.experiment, args.metric, args.mode, args.filter,
                args.reason)
    print(f"{args.name} version {v.version} (run {v.run_id}) is now @{args.alias}")
    return 0


def _history(args) -> int:
    for v, aliases in history(args.uri, args.name):
        t = v.tags
        print(f"v{v.version} run {v.run_id} aliases {aliases} promoted {t.get('promoted_at')} by "
              f"{t.get('promoted_by')}: {t.get('reason')}")
    return 0


def _export(args) -> int:
    if args.key is None:
        raise DeployError("export signs the bundle: give --key (a key from `dr-deploy keygen`) or set $DR_SIGNING_KEY")
    if not args.samples > 0:
        raise DeployError(f"--samples must be > 0 (observations in the parity check), got {args.samples}")
    if args.out.exists() and not args.out.is_dir():
        raise DeployError(f"--out: {str(args.out)!r} exists and is not a folder")
    made = next((p for p in reversed(args.out.parents) if not p.exists()), None)  # the first folder to make
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)  # bundles/v1: bundles/ is made as needed
    except OSError as e:
        raise DeployError(f"--out: cannot make folder {str(args.out.parent)!r} ({e.strerror})") from None
    try:
        limits = Limits(args.max_step, args.max_arena)
    except ValueError as e:
        raise DeployError(str(e).replace("the robot's", "--")) from None
    try:
        m = export(args.uri, args.out, args.key, args.name, None if args.run else args.alias, args.run, args.trial,
                   args.metres_per_unit, args.samples, args.tolerance, limits)
    except BaseException:
        if made is not None:  # a refused export leaves no folder behind
            shutil.rmtree(made, ignore_errors=True)
        raise
    print(f"bundle {args.out}: {len(m['policies'])} rover policies from run {m['model']['run_id']} "
          f"(version {m['model']['version']}); parity max |error| {m['parity']['max_abs_err']:.2g} "
          f"on {m['parity']['samples']} observations")
    return 0


def _keygen(args) -> int:
    pub = keygen(args.out)
    print(f"private key {args.out / PRIVATE} (keep it secret); public key, for each robot's trusted_keys:\n{pub}")
    return 0


def _push(args) -> int:
    if args.loopback:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if args.timeout <= 0 or args.timeout != args.timeout or args.timeout == float("inf"):
        raise DeployError(f"--timeout must be a finite number of seconds > 0, not {args.timeout}")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise DeployError(f"--domain-id must be a ROS 2 domain, 0 to 232 (0 to 101 on most Linux hosts), not {args.domain_id}")
    robots = list(dict.fromkeys(r.strip().strip("/") for r in args.robots.split(",") if r.strip()))
    if not robots:
        raise DeployError("--robots: no robot given")
    try:
        robots = [check_robot(r) for r in robots]
    except ValueError as e:
        raise DeployError(f"--robots: {e}") from None
    signal.signal(signal.SIGTERM, _interrupt)  # the push's own rclpy context installs no handlers
    answers = push(args.bundle, robots, args.timeout, args.domain_id,
                   on_status=lambda s: print(f"{s.robot}: {s.state} {s.reason}".rstrip(), flush=True))
    failed = [r for r, s in answers.items() if s is None or s.state != "accepted"]
    for r in failed:
        s = answers[r]
        print(f"{r}: {'no answer within %gs' % args.timeout if s is None else 'rejected: ' + s.reason}",
              file=sys.stderr)
    if failed:
        print(f"error: not accepted by {', '.join(failed)}", file=sys.stderr)
        return 1
    print(f"accepted by all {len(robots)} robots")
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt  # SIGTERM ends a push as Ctrl-C does: one line, exit 130


READS_RUNS = ("promote", "history", "export")
COMMANDS = {"promote": _promote, "history": _history, "export": _export, "keygen": _keygen, "push": _push}

if __name__ == "__main__":
    sys.exit(main())
