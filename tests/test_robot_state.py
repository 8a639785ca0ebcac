"""What a robot keeps and whom it believes, without ROS 2: the stored bundle taken up at
start, the anti-rollback floor across restarts, the store's failures, the robot's
signed answers and the keys' files. The same under real rclpy: tests/test_ros2.py."""
import json
import os
import resource
import shutil
import signal
import stat

import pytest

from conftest import trusted_key
from dr_deploy.signing import PRIVATE, keygen, load_key
from dr_robot.answer import Answer, AnswerError, open_sealed, seal
from dr_robot.bundle import MANIFEST, pack
from dr_robot.policy import OnnxPolicy
from dr_robot.ros import Throttled, log_lines
from dr_robot.signing import SIGNATURE, SignatureError, load_private_key, public_hex
from dr_robot import slot as slot_module
from dr_robot.slot import RECORD, PolicySlot, StoreError

pytestmark = pytest.mark.slow


@pytest.fixture
def versions(trained_bundle, tmp_path):
    """Archives of the fixture bundle signed as versions 1, 2 and 3 (one model, three
    signatures), and a factory of robot1's slot over one store."""
    key = load_key(trained_bundle.parent / "keys" / PRIVATE)
    archives = {}
    for v in (1, 2, 3):
        d = tmp_path / f"v{v}"
        shutil.copytree(trained_bundle, d)
        m = json.loads((d / MANIFEST).read_text())
        m["version"] = v
        text = json.dumps(m, indent=2, sort_keys=True).encode()
        (d / MANIFEST).write_bytes(text)
        (d / SIGNATURE).write_bytes(key.sign(text))
        archives[v] = pack(d)
    store = tmp_path / "store"

    def robot(**kw):
        return PolicySlot("robot1", 0, OnnxPolicy, store=store, trusted_keys=[trusted_key(trained_bundle)], **kw)

    return archives, robot, store


def test_an_older_version_is_refused_and_the_same_bundle_again_is_already_running(versions):
    archives, robot, _ = versions
    slot = robot()
    assert slot.offer(archives[2]).state == "accepted"
    old = slot.offer(archives[1])
    assert old.state == "rejected" and old.reason == "bundle version 1 is older than the running version 2"
    again = slot.offer(archives[2])
    assert again.state == "accepted" and again.reason == "already running"
    assert slot.offer(archives[3]).state == "accepted" and slot.running["version"] == 3
    assert slot.report()["last_refusal"]["reason"] == "bundle version 1 is older than the running version 2"


def test_another_bundle_of_the_running_version_is_refused(versions, trained_bundle, tmp_path):
    archives, robot, _ = versions
    slot = robot()
    assert slot.offer(archives[2]).state == "accepted"
    d = tmp_path / "twin"  # version 2 again, other bytes (a later signing time)
    shutil.copytree(trained_bundle, d)
    m = json.loads((d / MANIFEST).read_text())
    m.update(version=2, signed_at="2030-01-01T00:00:00+00:00")
    text = json.dumps(m).encode()
    (d / MANIFEST).write_bytes(text)
    (d / SIGNATURE).write_bytes(load_key(trained_bundle.parent / "keys" / PRIVATE).sign(text))
    twin = slot.offer(pack(d))
    assert twin.state == "rejected" and "bundle version 2 is not above the running version 2" in twin.reason


@pytest.mark.parametrize("version", [None, 0, -1, True, 1.5, "2", 2**60])
def test_a_bundle_without_a_sane_version_is_refused(trained_bundle, tmp_path, version):
    d = tmp_path / "b"
    shutil.copytree(trained_bundle, d)
    m = json.loads((d / MANIFEST).read_text())
    m["version"] = version
    text = json.dumps(m).encode()
    (d / MANIFEST).write_bytes(text)
    (d / SIGNATURE).write_bytes(load_key(trained_bundle.parent / "keys" / PRIVATE).sign(text))
    slot = PolicySlot("robot1", 0, OnnxPolicy, trusted_keys=[trusted_key(trained_bundle)])
    out = slot.offer(pack(d))
    assert out.state == "rejected" and "manifest version must be a whole number >= 1" in out.reason, out.reason


def test_a_restarted_robot_takes_up_its_stored_bundle_and_keeps_its_floor(versions):
    archives, robot, store = versions
    first = robot()
    assert first.restore() is None  # nothing stored yet
    assert first.offer(archives[2]).state == "accepted"
    since = first.running["since"]
    again = robot()  # the robot restarted
    assert again.restore().state == "accepted"
    assert again.running["version"] == 2 and again.running["since"] == since
    assert again.active()[0] is not None
    assert again.offer(archives[1]).reason == "bundle version 1 is older than the running version 2"


def _stored(store):
    (archive,) = store.glob("*.zip")  # the one archive the record names, under its sha256
    return archive


def test_a_tampered_stored_bundle_is_refused_and_the_floor_still_holds(versions):
    archives, robot, store = versions
    assert robot().offer(archives[2]).state == "accepted"
    data = bytearray(_stored(store).read_bytes())
    data[len(data) // 2] ^= 0xFF
    _stored(store).write_bytes(bytes(data))
    slot = robot()
    out = slot.restore()
    assert out.state == "rejected", out
    assert out.reason == "the stored bundle is refused: its sha256 is not the one its record names (the file was changed)"
    assert slot.active() == (None, None) and slot.report()["running"] is None
    assert slot.report()["last_refusal"]["reason"] == out.reason
    # the record still holds version 2: an older bundle stays refused, the recorded one is taken again
    assert slot.offer(archives[1]).reason == "bundle version 1 is older than version 2, the last this robot accepted"
    assert slot.offer(archives[2]).state == "accepted"


def test_a_genuine_older_archive_put_in_place_of_the_stored_one_is_refused(versions):
    archives, robot, store = versions
    robot().offer(archives[2])
    _stored(store).write_bytes(archives[1])  # someone put the genuine version 1 back
    out = robot().restore()
    assert out.state == "rejected" and "its sha256 is not the one its record names" in out.reason


def test_a_missing_stored_bundle_is_said_and_the_floor_kept(versions):
    archives, robot, store = versions
    robot().offer(archives[2])
    _stored(store).unlink()
    slot = robot()
    out = slot.restore()
    assert out.state == "rejected" and out.reason.startswith("the stored bundle ") and out.reason.endswith(" is missing")
    assert slot.offer(archives[1]).state == "rejected"


def test_a_failed_record_write_keeps_the_old_bundle_on_disk_and_running(versions, monkeypatch):
    archives, robot, store = versions
    slot = robot()
    slot.offer(archives[1])
    real = slot_module.write_atomically

    def record_fails(path, data):
        if path.name == RECORD:
            raise OSError(28, "No space left on device")
        real(path, data)

    monkeypatch.setattr(slot_module, "write_atomically", record_fails)
    out = slot.offer(archives[2])
    assert out.state == "rejected" and "No space left on device" in out.reason and "the old policy stays" in out.reason
    assert slot.running["version"] == 1
    monkeypatch.undo()
    again = robot()  # after a restart the old bundle, not the refused one, drives
    assert again.restore().state == "accepted" and again.running["version"] == 1
    assert len(list(store.glob("*.zip"))) == 1


def test_a_stored_bundle_is_checked_against_todays_keys(versions, trained_bundle, tmp_path):
    archives, robot, store = versions
    robot().offer(archives[1])
    keygen(tmp_path / "new")  # the fleet moved to a new signing key
    new = (tmp_path / "new" / "bundle-signing.pub").read_text().strip()
    slot = PolicySlot("robot1", 0, OnnxPolicy, store=store, trusted_keys=[new])
    out = slot.restore()
    assert out.state == "rejected" and "which this robot does not trust" in out.reason


def test_a_damaged_record_stops_the_robot_with_its_path(versions):
    archives, robot, store = versions
    robot().offer(archives[1])
    for text in ("{not json", json.dumps({"format": "dr_robot/state/v1", "version": "2"}), "[]"):
        (store / RECORD).write_text(text)
        with pytest.raises(StoreError, match="state.json is not this robot's record.*move it away"):
            robot().restore()


def test_a_fifo_a_folder_a_link_or_a_huge_file_in_the_store_is_refused_without_hanging(versions):
    archives, robot, store = versions
    robot().offer(archives[1])
    archive = _stored(store)
    archive.unlink()
    os.mkfifo(archive)
    assert "is not a regular file" in robot().restore().reason
    archive.unlink()
    archive.mkdir()
    assert "is a folder" in robot().restore().reason
    archive.rmdir()
    with open(archive, "wb") as f:
        f.truncate(40 * 2**20)
    assert "over the 33554432-byte bound" in robot().restore().reason
    archive.unlink()
    archive.symlink_to("/dev/zero")
    assert "is a symbolic link" in robot().restore().reason
    (store / RECORD).rename(store / "record")
    (store / RECORD).mkdir()
    with pytest.raises(StoreError, match="state.json is not this robot's record .*is a folder"):
        robot().restore()


def test_a_full_disk_refuses_the_bundle_keeps_the_old_one_and_leaves_no_partial_file(versions):
    archives, robot, store = versions
    slot = robot()
    assert slot.offer(archives[1]).state == "accepted"
    kept = _stored(store).read_bytes()
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG, as on a full disk
    resource.setrlimit(resource.RLIMIT_FSIZE, (1000, limit[1]))
    try:
        out = slot.offer(archives[2])
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, limit)
        signal.signal(signal.SIGXFSZ, handler)
    assert out.state == "rejected" and out.reason.startswith(f"cannot store the bundle in {store}"), out.reason
    assert "the old policy stays" in out.reason and slot.running["version"] == 1
    assert sorted(p.name for p in store.iterdir()) == sorted([_stored(store).name, RECORD])
    assert _stored(store).read_bytes() == kept


def test_an_answer_counts_only_signed_by_its_robot_for_this_nonce(tmp_path):
    keygen(tmp_path, "robot1")
    keygen(tmp_path, "mallory")
    key, other = load_key(tmp_path / "robot1.pem"), load_key(tmp_path / "mallory.pem")
    pub, nonce = public_hex(key), "ab" * 16
    good = Answer("robot1", nonce, "accepted", bundle_id="f" * 64)
    assert open_sealed(seal(good, key), "robot1", pub, nonce) == good
    cases = {
        "not signed by robot1's key": seal(good, other),
        "names robot 'robot2'": seal(Answer("robot2", nonce, "accepted"), key),
        "a replay: its nonce is not this one's": seal(Answer("robot1", "cd" * 16, "accepted"), key),
        "with state 'installed'": seal(Answer("robot1", nonce, "installed"), key),
        "not a sealed answer": "accepted",
    }
    edited = json.loads(seal(good, key))
    edited["answer"] = edited["answer"].replace("accepted", "rejected")
    cases["not signed by robot1's key "] = json.dumps(edited)
    cases["over 64 KiB"] = "x" * (2**16 + 1)
    for needle, sealed in cases.items():
        with pytest.raises(AnswerError, match=needle.strip().replace("(", r"\(").replace(")", r"\)")):
            open_sealed(sealed, "robot1", pub, nonce)


def test_a_private_key_others_can_read_is_refused(tmp_path):
    keygen(tmp_path, "robot1")
    path = tmp_path / "robot1.pem"
    assert load_private_key(path)
    for mode in (0o644, 0o666, 0o640):
        path.chmod(mode)
        with pytest.raises(SignatureError, match=f"can be read by others \\(mode 0{mode:o}\\): chmod 600 {path}"):
            load_private_key(path, "the robot key")
    path.chmod(0o600)
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(SignatureError, match="not a regular file"):
        load_private_key(tmp_path / "fifo")
    with pytest.raises(SignatureError, match="is a folder"):
        load_private_key(tmp_path)
    (tmp_path / "junk.pem").write_text("junk")
    (tmp_path / "junk.pem").chmod(0o600)
    with pytest.raises(SignatureError, match="not a PEM private key"):
        load_private_key(tmp_path / "junk.pem")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_refusals_are_written_at_most_once_a_second_with_a_count():
    lines, now = [], [0.0]
    warn = Throttled(lines.append, every=1.0, clock=lambda: now[0])
    for k in range(1000):  # a flood: 1000 refusals in 2 s
        now[0] = k * 0.002
        warn(f"refused {k}")
    assert lines == ["refused 0", "refused 500 (and 499 more refused in the last 1 s)"]
    now[0] = 2.5
    warn.flush()  # the flood ended: its last count is written by the node's timer
    assert lines[-1] == "499 more refused in the last 2 s"


def test_throttled_warnings_and_infos_log_through_one_rclpy_logger():
    """rclpy ties each line of code that logs to one severity: the robot's throttled
    warnings and infos each log from a line of their own (seen: a policy node that
    logged a refusal, then "already running", died with a ValueError)."""
    rclpy_logging = pytest.importorskip("rclpy.logging")
    logger = rclpy_logging.get_logger("dr_test_throttled")
    warning, info = log_lines(logger)
    for write in (Throttled(warning), Throttled(info, what="answered"), Throttled(warning, what="dropped")):
        write("a line")
    shared = [Throttled(logger.warning), Throttled(logger.info)]  # one line of Throttled logging at both
    shared[0]("a line")
    with pytest.raises(ValueError, match="severity cannot be changed"):
        shared[1]("a line")
