"""``dr-deploy``: promote a checkpoint, export it as an ONNX bundle, push it to robots.

    dr-deploy promote --experiment figure3-paper --metric G --reason "best of 150 trials"
    dr-deploy history
    dr-deploy keygen --out ~/.dr-keys                  # the bundle signing key, once
    dr-deploy keygen --robot robot1 --out ~/.dr-keys/robots   # each robot's own key, once
    dr-deploy export --out bundles/v3 --key ~/.dr-keys/bundle-signing.pem   # the version behind @hardware
    dr-deploy push bundles/v3 --robots robot1,robot2,robot3 --robot-keys ~/.dr-keys/robots --timeout 60
    dr-deploy status --robots robot1,robot2,robot3 --robot-keys ~/.dr-keys/robots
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

from . import fleet
from .export import export
from .push import checked_archive, push, status
from .registry import DeployError, history, promote
from .signing import PRIVATE, keygen, robot_key_files, robot_keys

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
    ex.add_argument("--version", type=int, default=None,
                    help="the bundle's signed version; robots take only one above the version they run "
                         "(default: the model version behind --alias; needed with --run)")

    for reads_runs in (pr, hi, ex):  # READS_RUNS; --tracking-uri after the subcommand too
        add_uri_option(reads_runs, argparse.SUPPRESS)

    kg = sub.add_parser("keygen", help="make the bundle signing key pair (public key for the robots' trusted_keys), "
                                       "or with --robot a robot's own key pair (private key for the robot)")
    kg.add_argument("--out", type=Path, required=True, help="folder for bundle-signing.pem / .pub (or <robot>.pem / .pub)")
    kg.add_argument("--robot", help="make this robot's key: <robot>.pem goes onto the robot (its robot_key parameter), "
                                    "<robot>.pub stays here for push and status (--robot-keys)")

    pu = sub.add_parser("push", help="deliver a bundle to robots over ROS 2 and wait for their signed answers")
    pu.add_argument("bundle", type=Path)
    st = sub.add_parser("status", help="what each robot runs (version, sha256, since when) and its last refusal, "
                                       "from the robots' signed answers")
    for asks in (pu, st):
        asks.add_argument("--robots", required=True, help="comma-separated robot namespaces")
        asks.add_argument("--robot-keys", type=Path, default=os.environ.get("DR_ROBOT_KEYS"),
                          help="folder of the robots' public keys, <robot>.pub from `keygen --robot` "
                               "(default: $DR_ROBOT_KEYS)")
        asks.add_argument("--domain-id", type=int, default=None, help="ROS 2 domain (default: $ROS_DOMAIN_ID, else 0)")
        asks.add_argument("--loopback", action="store_true",
                          help="discover only this machine's nodes (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)")
    pu.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for every robot (default: %(default)s)")
    st.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for every robot (default: %(default)s)")
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    code = command(f"dr-deploy {args.command}", bad_input=(DeployError, BundleError))(_run)(args)
    fleet.finish(code)  # after push or status: shut ROS 2 down, bounded, once all is said
    return code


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
                   args.metres_per_unit, args.samples, args.tolerance, limits, args.version)
    except BaseException:
        if made is not None:  # a refused export leaves no folder behind
            shutil.rmtree(made, ignore_errors=True)
        raise
    print(f"bundle {args.out}: version {m['version']}, {len(m['policies'])} rover policies from run "
          f"{m['model']['run_id']} (model version {m['model']['version']}); parity max |error| {m['parity']['max_abs_err']:.2g} "
          f"on {m['parity']['samples']} observations")
    return 0


def _keygen(args) -> int:
    if args.robot:
        robot = _robots(args.robot)
        if len(robot) != 1:
            raise DeployError("--robot: one robot at a time")
        pub = keygen(args.out, robot[0])
        private, public = (args.out / n for n in robot_key_files(robot[0]))
        print(f"private key {private}: copy it onto {robot[0]} (mode 600; its robot_key parameter) and delete it "
              f"here; public key {public} stays here for push and status (--robot-keys {args.out}):\n{pub}")
        return 0
    pub = keygen(args.out)
    print(f"private key {args.out / PRIVATE} (keep it secret); public key, for each robot's trusted_keys:\n{pub}")
    return 0


def _asking(args) -> tuple[list[str], dict[str, str]]:
    """The robots and their public keys of push and status, refused before ROS 2 starts."""
    if args.loopback:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if not 0 < args.timeout < float("inf"):
        raise DeployError(f"--timeout must be a finite number of seconds > 0, not {args.timeout}")
    if args.domain_id is None and os.environ.get("ROS_DOMAIN_ID", "").strip():
        text = os.environ["ROS_DOMAIN_ID"].strip()
        args.domain_id = int(text) if text.isdigit() else -1
        where = f"$ROS_DOMAIN_ID ({text!r})"
    else:
        where = "--domain-id"
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise DeployError(f"{where} must be a ROS 2 domain, 0 to 232 (0 to 101 on most Linux hosts), "
                          f"not {args.domain_id if where == '--domain-id' else 'that'}")
    robots = _robots(args.robots)
    keys = robot_keys(args.robot_keys, robots)
    signal.signal(signal.SIGTERM, _interrupt)  # the command's own rclpy context installs no SIGTERM handler
    return robots, keys


def _robots(text: str) -> list[str]:
    robots = list(dict.fromkeys(r.strip().strip("/") for r in text.split(",") if r.strip()))
    if not robots:
        raise DeployError("--robots: no robot given")
    try:
        return [check_robot(r) for r in robots]
    except ValueError as e:
        raise DeployError(f"--robots: {e}") from None


def _push(args) -> int:
    data = checked_archive(args.bundle)  # a broken bundle is refused before ROS 2 starts
    robots, keys = _asking(args)

    def said(a):
        why = f" ({a.reason})" if a.state == "accepted" and a.reason else f": {a.reason}" if a.reason else ""
        print(f"{a.robot}: {a.state}{why}", flush=True)

    def refused(robot, why):
        print(f"{robot}: refused {why}", file=sys.stderr, flush=True)

    asked = push(data, robots, keys, args.timeout, args.domain_id, said, refused, keep_open=True)
    failed = [r for r, a in asked.items() if a.answer is None or a.answer.state != "accepted"]
    for r in failed:
        a = asked[r]
        print(f"{r}: {_silence(r, a, args.timeout) if a.answer is None else 'rejected: ' + a.answer.reason}",
              file=sys.stderr)
    if failed:
        print(f"error: not accepted by {', '.join(failed)}", file=sys.stderr)
        return 1
    print(f"accepted by all {len(robots)} robots")
    return 0


def _status(args) -> int:
    robots, keys = _asking(args)
    asked = status(robots, keys, args.timeout, args.domain_id, keep_open=True)
    for r, a in asked.items():
        if a.answer is None:
            print(f"{r}: {_silence(r, a, args.timeout)}")
            continue
        run, last = a.answer.running, a.answer.last_refusal
        line = (f"{r}: version {run['version']} (sha256 {run['sha256'][:12]}, model {_model(run)}), since "
                f"{run['since']}, signed {run.get('signed_at')}" if run else f"{r}: no policy")
        if last:
            line += f"; last refusal {last['at']}: {last['reason']}"
        print(line + f" [robot's clock {a.answer.at}]")
    silent = [r for r, a in asked.items() if a.answer is None]
    if silent:
        print(f"error: no signed answer from {', '.join(silent)}", file=sys.stderr)
        return 1
    return 0


def _model(run: dict) -> str:
    m = run.get("model") or {}
    return f"{m.get('name')} v{m.get('version')}, run {m.get('run_id')}" if m.get("name") else f"run {m.get('run_id')}"


def _silence(robot: str, asked, timeout: float) -> str:
    """Why no answer counts: none came, or every one was refused."""
    if asked.refused:
        return (f"no answer signed by {robot} within {timeout:g}s; refused {len(asked.refused)}: "
                f"{asked.refused[-1]}")
    return f"no answer within {timeout:g}s"


def _interrupt(signum, frame):
    raise KeyboardInterrupt  # SIGTERM ends a push as Ctrl-C does: one line, exit 130


READS_RUNS = ("promote", "history", "export")
COMMANDS = {"promote": _promote, "history": _history, "export": _export, "keygen": _keygen, "push": _push,
            "status": _status}

if __name__ == "__main__":
    sys.exit(main())
