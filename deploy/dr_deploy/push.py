"""Deliver a bundle to robots, each through its own ``load_bundle`` service, and read
their signed answers (``fleet``); ``status`` asks them what they run.

The bundle is checked here first, as any robot would check it whatever its keys and
limits, so a broken bundle never leaves. A robot's answer counts only if it is
sealed with that robot's key, names this request's nonce and this bundle's sha256.
"""
from __future__ import annotations

import json
from pathlib import Path

from dr_robot import topics
from dr_robot.answer import Answer
from dr_robot.bundle import MANIFEST, BundleError, pack, sha256, unpack, verify
from dr_robot.rover_core import SENSOR_LAYOUT

from .fleet import NO_RCLPY, Asked, Question, ask
from .registry import DeployError


def checked_archive(bundle: Path) -> bytes:
    """The bundle folder as the archive robots get, refused here if any robot would
    refuse it whatever its key and limits (so a broken bundle never leaves)."""
    if not Path(bundle).is_dir():
        raise DeployError(f"{bundle} {'is not a folder' if Path(bundle).exists() else 'does not exist'}: "
                          "give the folder `dr-deploy export` wrote")
    try:
        data = pack(Path(bundle))
        files = unpack(data)
        manifest = json.loads(files.get(MANIFEST, b"{}"))
        signature = manifest.get("signature") if isinstance(manifest, dict) else None
        signed_by = signature.get("public_key", "") if isinstance(signature, dict) else ""
        verify(files, SENSOR_LAYOUT, 0, [signed_by] if isinstance(signed_by, str) and signed_by else [], limits=None)
    except (BundleError, ValueError, AttributeError) as e:
        raise DeployError(f"{bundle} is not a valid bundle: {e}") from e
    return data


def push(data: bytes, robots: list[str], keys: dict[str, str], timeout: float = 30.0,
         domain_id: int | None = None, on_answer=None, on_refused=None, keep_open: bool = False) -> dict[str, Asked]:
    """Offer the archive ``data`` (``checked_archive``) to every robot; wait up to
    ``timeout`` s for their answers (accepted, or rejected with the reason).
    ``keys``: each robot's public key; ``keep_open``: as ``fleet.ask``."""
    bundle_id = sha256(data)
    wire = _wire()

    def about_this_bundle(answer: Answer) -> str:
        if answer.state not in ("accepted", "rejected"):
            return f"a signed answer of {answer.robot} that is not about a bundle (state {answer.state})"
        if answer.bundle_id != bundle_id:
            return f"a signed answer of {answer.robot} about another bundle ({answer.bundle_id[:12] or 'none'})"
        return ""

    question = Question(topics.LOAD_BUNDLE, wire.LoadBundle,
                        lambda nonce: wire.load_request(data, nonce), wire.sealed_of_load, about_this_bundle)
    return ask(question, robots, keys, timeout, domain_id, on_answer, on_refused, keep_open)


def status(robots: list[str], keys: dict[str, str], timeout: float = 10.0, domain_id: int | None = None,
           on_refused=None, keep_open: bool = False) -> dict[str, Asked]:
    """Each robot's signed report: what it runs (version, sha256, since) and its last refusal."""
    wire = _wire()

    def a_report(answer: Answer) -> str:
        return "" if answer.state == "report" else f"a signed answer of {answer.robot} that is not a report"

    question = Question(topics.STATUS, wire.Status, wire.status_request, wire.sealed_of_status, a_report)
    return ask(question, robots, keys, timeout, domain_id, on_refused=on_refused, keep_open=keep_open)


def _wire():
    """``dr_robot.wire``, which needs ROS 2's message packages."""
    try:
        from dr_robot import wire
    except ImportError as e:
        raise DeployError(f"{NO_RCLPY} ({e})") from None
    return wire
