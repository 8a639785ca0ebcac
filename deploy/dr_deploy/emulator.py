"""An emulated robot: the ``dr_robot`` bundle logic behind Cyclone DDS instead of rclpy.

    python -m dr_deploy.emulator --robot robot1 --rover-index 0 --seconds 60

It subscribes ``/<robot>/dr_policy/bundle`` with the same QoS as the policy node,
offers each bundle to a :class:`~dr_robot.bundle.PolicySlot` (sha256s, layout, ONNX
load), and answers on ``/<robot>/dr_policy/status``. For loopback tests and for
rehearsing a push without hardware.
"""
from __future__ import annotations

import argparse
import sys
import time

from dr_robot import topics
from dr_robot.bundle import Limits, PolicySlot
from dr_robot.signing import SignatureError, normalise_key
from dr_robot.policy import OnnxPolicy

from .dds import Bus, String, UInt8MultiArray, poll, use_loopback


def serve(robot: str, rover_index: int, seconds: float, bundles: int, domain_id: int = 0, store=None,
          trusted_keys=(), limits: Limits = Limits()) -> int:
    bus = Bus(domain_id)
    reader = bus.reader(topics.scoped(robot, topics.BUNDLE), UInt8MultiArray)
    writer = bus.writer(topics.scoped(robot, topics.STATUS), String)
    slot = PolicySlot(robot, rover_index, OnnxPolicy, store=store, trusted_keys=trusted_keys, limits=limits)
    print(f"{robot}: ready", flush=True)
    seen = 0
    for sample in poll(reader, time.monotonic() + seconds):
        status = slot.offer(bytes(sample.data))
        writer.write(String(data=status.to_json()))
        print(f"{robot}: {status.state} {status.bundle_id[:12]} {status.reason}", flush=True)
        seen += 1
        if bundles and seen >= bundles:
            time.sleep(1.0)  # let the reliable status reach the workstation before the writer goes
            break
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dr_deploy.emulator", description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True)
    ap.add_argument("--rover-index", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--bundles", type=int, default=0, help="exit after this many bundles (0: run until --seconds)")
    ap.add_argument("--domain-id", type=int, default=0)
    ap.add_argument("--store", default=None, help="persist accepted bundles here")
    ap.add_argument("--loopback", action="store_true", help="keep DDS on 127.0.0.1")
    ap.add_argument("--trusted-key", action="append", default=[], help="a signer's public key (hex); repeatable")
    ap.add_argument("--max-step", type=float, default=Limits.max_step, help="this robot's max_step (metres)")
    ap.add_argument("--max-arena", type=float, default=Limits.max_arena, help="this robot's max_arena (metres)")
    args = ap.parse_args(argv)
    if args.loopback:
        use_loopback()
    try:
        limits = Limits(args.max_step, args.max_arena)
        [normalise_key(k) for k in args.trusted_key]
    except (ValueError, SignatureError) as e:
        ap.error(str(e))
    return serve(args.robot, args.rover_index, args.seconds, args.bundles, args.domain_id, args.store,
                 args.trusted_key, limits)


if __name__ == "__main__":
    sys.exit(main())
