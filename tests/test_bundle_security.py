"""Bundles nobody else can forge or bend: signed manifests, range-checked values on both
ends, and archives refused before they are decompressed when over the bounds."""
import io
import json
import math
import shutil
import stat
import zipfile

import pytest

from conftest import trusted_key
from dr_deploy.registry import DeployError
from dr_deploy.signing import PRIVATE, PUBLIC, keygen, load_key, signer
from dr_robot import bundle as B
from dr_robot.bundle import MANIFEST, Limits, pack
from dr_robot.policy import GoalPlanner, OnnxPolicy
from dr_robot.signing import SIGNATURE
from dr_robot.slot import PolicySlot

pytestmark = pytest.mark.slow


@pytest.fixture
def signed(trained_bundle, tmp_path):
    """(copy of the fixture bundle, a slot trusting its signer, the signer's private key)."""
    d = tmp_path / "b"
    shutil.copytree(trained_bundle, d)
    key = load_key(trained_bundle.parent / "keys" / PRIVATE)
    return d, PolicySlot("robot1", 0, OnnxPolicy, trusted_keys=[trusted_key(trained_bundle)]), key


def edit_manifest(d, change, key=None):
    """Change the manifest; re-sign it with ``key`` (None: leave the old signature)."""
    m = json.loads((d / MANIFEST).read_text())
    change(m)
    text = json.dumps(m, indent=2, sort_keys=True).encode()
    (d / MANIFEST).write_bytes(text)
    if key is not None:
        (d / SIGNATURE).write_bytes(key.sign(text))


def test_the_signed_bundle_is_accepted(signed):
    d, slot, _ = signed
    assert slot.offer(pack(d)).state == "accepted"


def test_an_edited_manifest_is_refused_without_the_key(signed):
    d, slot, _ = signed
    edit_manifest(d, lambda m: m["action"].update(metres_per_unit=1000.0, arena_metres=25000.0))
    status = slot.offer(pack(d))
    assert status.state == "rejected" and "signature does not verify" in status.reason
    assert slot.active() == (None, None)


def test_unsigned_foreign_and_untrusted_bundles_are_refused(signed, tmp_path):
    d, slot, _ = signed
    (d / SIGNATURE).unlink()
    assert "the bundle is not signed" in slot.offer(pack(d)).reason
    # signed by someone else's key, naming it
    keygen(tmp_path / "other")
    other = load_key(tmp_path / "other" / PRIVATE)
    edit_manifest(d, lambda m: m.update(signature=signer(other)), key=other)
    assert "which this robot does not trust" in slot.offer(pack(d)).reason
    # a robot that trusts no key takes nothing
    nobody = PolicySlot("robot1", 0, OnnxPolicy)
    assert "trusts no signing key" in nobody.offer(pack(d)).reason


@pytest.mark.parametrize("change,needle", [
    (lambda a: a.update(metres_per_unit=1000.0, arena_metres=a["world_size"] * 1000.0), "exceeds this robot's max_step"),
    (lambda a: a.update(move_limit=50.0), "exceeds this robot's max_step"),
    (lambda a: a.update(move_limit=float("nan")), "action.move_limit must be a finite number > 0, got nan"),
    (lambda a: a.update(metres_per_unit=float("inf")), "action.metres_per_unit must be a finite number > 0, got inf"),
    (lambda a: a.update(move_limit=-1.0), "action.move_limit must be a finite number > 0, got -1.0"),
    (lambda a: a.update(move_limit="1"), "action.move_limit must be a finite number > 0, got '1'"),
    (lambda a: a.update(move_limit=True), "action.move_limit must be a finite number > 0, got True"),
    (lambda a: a.update(world_size=700.0, arena_metres=700.0), "exceeds this robot's max_arena of 50 m"),
    (lambda a: a.update(arena_metres=10.0), "arena_metres is not world_size x metres_per_unit"),
    (lambda a: a.pop("metres_per_unit"), "action.metres_per_unit must be a finite number > 0, got None"),
])
def test_values_out_of_range_are_refused_even_when_signed(signed, change, needle):
    d, slot, key = signed
    edit_manifest(d, lambda m: change(m["action"]), key=key)
    status = slot.offer(pack(d))
    assert status.state == "rejected" and needle in status.reason, status.reason


def test_the_robot_limits_are_its_own(signed):
    d, _, key = signed
    edit_manifest(d, lambda m: m["action"].update(metres_per_unit=2.0, arena_metres=m["action"]["world_size"] * 2),
                  key=key)
    robots_key = [json.loads((d / MANIFEST).read_text())["signature"]["public_key"]]
    assert PolicySlot("r", 0, OnnxPolicy, trusted_keys=robots_key).offer(pack(d)).state == "rejected"
    wide = PolicySlot("r", 0, OnnxPolicy, trusted_keys=robots_key, limits=Limits(max_step=2.0, max_arena=60.0))
    assert wide.offer(pack(d)).state == "accepted"


def test_export_refuses_what_robots_would_refuse(trained_bundle, tmp_path):
    from dr_deploy.export import export

    uri = f"sqlite:///{trained_bundle.parent / 'mlflow.db'}"
    key = trained_bundle.parent / "keys" / PRIVATE
    for mpu, needle in ((float("nan"), "finite number > 0"), (float("inf"), "finite number > 0"),
                        (3.0, "the robots would refuse this bundle")):
        with pytest.raises(DeployError, match=needle):
            export(uri, tmp_path / f"out{mpu}", key, metres_per_unit=mpu, samples=100)
        assert not (tmp_path / f"out{mpu}").exists()
    with pytest.raises(DeployError, match="cannot read the signing key"):
        export(uri, tmp_path / "nokey", tmp_path / "missing.pem", samples=100)


def test_keygen_writes_a_private_key_only_its_owner_reads_and_never_overwrites(tmp_path):
    pub = keygen(tmp_path / "k")
    assert len(bytes.fromhex(pub)) == 32 and (tmp_path / "k" / PUBLIC).read_text().strip() == pub
    assert stat.S_IMODE((tmp_path / "k" / PRIVATE).stat().st_mode) == 0o600
    with pytest.raises(DeployError, match="already holds a signing key"):
        keygen(tmp_path / "k")


def _zip(members):
    import warnings

    buf = io.BytesIO()
    with warnings.catch_warnings(), zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        warnings.simplefilter("ignore")  # duplicate names are one of the attacks
        for name, data in members:
            z.writestr(name, data)
    return buf.getvalue()


def test_archives_over_the_bounds_are_refused_before_decompressing():
    slot = PolicySlot("r", 0, OnnxPolicy, trusted_keys=["00" * 32])
    assert "over the 33554432-byte bound" in slot.offer(b"\0" * (B.MAX_ARCHIVE + 1)).reason
    bomb = _zip([("rover_0.onnx", b"\0" * (B.MAX_MEMBER + 1))])  # 16 MiB of zeros deflates to 16 KB
    assert len(bomb) < 100_000 and "over the 16777216-byte bound" in slot.offer(bomb).reason
    many = _zip([(f"f{i}", b"") for i in range(B.MAX_MEMBERS + 1)])
    assert "over the bound of 1024" in slot.offer(many).reason
    assert "plain file names only" in slot.offer(_zip([("../etc/passwd", b"x")])).reason
    total = _zip([(f"f{i}", b"\0" * (B.MAX_MEMBER - 1)) for i in range(B.MAX_TOTAL // B.MAX_MEMBER + 1)])
    assert "unpacks to more than" in slot.offer(total).reason


def test_pack_leaves_stray_files_out(signed):
    d, slot, _ = signed
    (d / "stray.bin").write_bytes(b"\xff" * (40 * 2**20))  # 40 MB that the manifest does not list
    data = pack(d)
    assert "stray.bin" not in zipfile.ZipFile(io.BytesIO(data)).namelist() and len(data) < 2**20
    assert slot.offer(data).state == "accepted"


def test_a_non_finite_action_or_pose_sends_no_goal():
    plan = GoalPlanner(metres_per_unit=1.0, max_step=1.0, arena=25.0)
    assert plan.goal([math.nan, 0.0], 1.0, 1.0, 0.0) is None
    assert plan.goal([0.5, 0.0], math.inf, 1.0, 0.0) is None
    assert plan.goal([0.5, 0.0], 1.0, 1.0, 0.0) == pytest.approx((0.5, 0.0, 0.0))


def test_offer_never_raises_and_swaps_only_a_whole_bundle(signed):
    d, slot, key = signed
    edit_manifest(d, lambda m: m.update(model=None), key=key)  # metadata of an odd shape is not fatal
    status = slot.offer(pack(d))
    assert status.state == "accepted" and slot.running["model"] == {"name": None, "version": None, "run_id": None}
    for junk in ("a string", None, 42):
        assert slot.offer(junk).state == "rejected"
    edit_manifest(d, lambda m: m.update(observation="not a section"), key=key)
    assert "observation layout differs" in slot.offer(pack(d)).reason


def test_two_archive_members_of_one_name_are_refused(signed):
    d, slot, _ = signed
    files = B.unpack(pack(d))
    dup = _zip([*files.items(), (MANIFEST, files[MANIFEST])])
    assert slot.offer(dup).reason == "the archive holds two files of the same name"


def test_the_robots_own_limits_and_keys_must_be_sane(trained_bundle, tmp_path):
    for bad in (math.nan, math.inf, 0.0, -1.0):
        with pytest.raises(ValueError, match="must be a finite number of metres > 0"):
            Limits(max_step=bad)
    from dr_robot.signing import SignatureError

    with pytest.raises(SignatureError, match="64 hex digits"):
        PolicySlot("r", 0, OnnxPolicy, trusted_keys=["not-a-key"])
    import subprocess
    import sys

    uri = f"sqlite:///{trained_bundle.parent / 'mlflow.db'}"
    proc = subprocess.run([sys.executable, "-m", "dr_deploy.cli", "--tracking-uri", uri, "export", "--out",
                           str(tmp_path / "x"), "--key", str(trained_bundle.parent / "keys" / PRIVATE),
                           "--max-step", "nan"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "max_step must be a finite number" in proc.stderr, proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and not (tmp_path / "x").exists()
