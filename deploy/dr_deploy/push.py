"""Deliver a bundle to robots over ROS 2 (Cyclone DDS) and collect their answers.

The bundle archive goes out on ``/<robot>/dr_policy/bundle`` (reliable, transient
local: a robot that starts while the push waits still gets it); each robot answers
on ``/<robot>/dr_policy/status`` with a JSON Status naming the bundle's sha256.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from dr_robot import topics
from dr_robot.bundle import MANIFEST, SENSOR_LAYOUT, BundleError, Status, pack, sha256, unpack, verify

from .dds import Bus, String, UInt8MultiArray, poll
from .registry import DeployError


def push(bundle: Path, robots: list[str], timeout: float = 30.0, domain_id: int = 0,
         on_status=None) -> dict[str, Status | None]:
    """Publish ``bundle`` to every robot; wait up to ``timeout`` s for their answers.

    Returns robot -> Status (accepted or rejected with a reason), or None if the robot
    did not answer. The bundle is checked here first, so a broken one never leaves."""
    try:
        data = pack(Path(bundle))
        files = unpack(data)
        # signed by the key it names, complete, finite: what any robot checks before its own key and limits
        signed_by = json.loads(files.get(MANIFEST, b"{}")).get("signature", {}).get("public_key", "")
        verify(files, SENSOR_LAYOUT, 0, [signed_by] if signed_by else [], limits=None)
    except (BundleError, ValueError, AttributeError) as e:
        raise DeployError(f"{bundle} is not a valid bundle: {e}") from e
    bundle_id = sha256(data)
    bus = Bus(domain_id)
    readers = {r: bus.reader(topics.scoped(r, topics.STATUS), String) for r in robots}
    writers = {r: bus.writer(topics.scoped(r, topics.BUNDLE), UInt8MultiArray) for r in robots}
    msg = UInt8MultiArray(data=list(data))
    for w in writers.values():
        w.write(msg)
    answers: dict[str, Status | None] = {r: None for r in robots}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(a is None for a in answers.values()):
        for robot, reader in readers.items():
            if answers[robot] is not None:
                continue
            for sample in poll(reader, time.monotonic() + 0.05):
                try:
                    status = Status.from_json(sample.data)
                except (ValueError, TypeError):
                    continue  # not ours
                if status.bundle_id == bundle_id:  # an older bundle's answer is not this one's
                    answers[robot] = status
                    if on_status:
                        on_status(status)
    return answers
