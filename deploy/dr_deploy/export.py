"""Export a promoted rover policy as a bundle: one ONNX model per rover + manifest.

Each rover of the champion team evolved its own network; its ONNX model computes
``tanh(tanh(x W1 + b1) W2 + b2) * move_limit`` (the simulator's action, world units,
world frame). The export fails unless onnxruntime agrees with the simulator's own
policy function within ``tolerance`` on ``samples`` sensor vectors drawn from random
scenes of the trained world. Nothing is left behind on failure: the bundle is
written to a temporary folder and renamed into place.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from difference_rewards.config import trial_seeds
from difference_rewards.experiment.checkpoints import CheckpointError
from difference_rewards.tracking.mlflow_store import read_run
from dr_robot import rover_core
from dr_robot.bundle import FORMAT, MANIFEST, BundleError, Limits, check_action, sha256
from dr_robot.signing import SIGNATURE

from .registry import DeployError, resolve
from .signing import load_key, signer


def load_policy(uri: str, run_id: str) -> dict:
    """A run's policy spec, champion networks ``[trials, rovers, params]``, POIs, config
    and per-trial final G."""
    try:
        run, cfg, state, texts = read_run(uri, run_id, extra=("policy_spec.json",))
    except CheckpointError as e:
        raise DeployError(f"run {run_id} has no policy artifacts to export ({e})") from e
    seeds = trial_seeds(cfg)
    m = run.data.metrics
    G = [m.get(f"G/seed_{s}", m.get("G")) if len(seeds) > 1 else m.get("G") for s in seeds]
    return {"spec": json.loads(texts["policy_spec.json"]), "champion": state["policy/champion"],
            "pois": (state["domain/poi_pos"], state["domain/poi_val"]), "cfg": cfg, "G": G, "run": run, "seeds": seeds}


def check_spec(spec: dict) -> int:
    """The hidden units of the 8 -> H -> 2 network a policy spec describes."""
    try:
        hidden = rover_core.hidden_units(int(spec["n_params"]))
    except (KeyError, TypeError, ValueError) as e:
        raise DeployError(f"policy spec does not describe a rover policy: {e}") from None
    if spec.get("observation") != rover_core.SENSOR_LAYOUT:
        raise DeployError(f"the run's observation layout {spec.get('observation')} is not {rover_core.SENSOR_LAYOUT}")
    return hidden


def to_onnx(flat: np.ndarray, spec: dict) -> bytes:
    """The ONNX model of one policy vector: ``Gemm, Tanh, Gemm, Tanh, Mul`` over a
    ``sensors [batch, 8]`` input, built directly (opset 17, IR 8, which every
    onnxruntime since 1.14 reads). :func:`parity` checks it against
    ``rover_core.policy_forward``, the one definition of the policy."""
    from onnx import TensorProto, checker, helper, numpy_helper

    check_spec(spec)
    W1, b1, W2, b2 = rover_core.split(np.asarray(flat, dtype=np.float32))
    limit = np.asarray(spec["move_limit"], dtype=np.float32)
    weights = {"W1": W1, "b1": b1, "W2": W2, "b2": b2, "move_limit": limit}
    graph = helper.make_graph(
        [helper.make_node("Gemm", ["sensors", "W1", "b1"], ["pre_hidden"]),
         helper.make_node("Tanh", ["pre_hidden"], ["hidden"]),
         helper.make_node("Gemm", ["hidden", "W2", "b2"], ["pre_out"]),
         helper.make_node("Tanh", ["pre_out"], ["unit_displacement"]),
         helper.make_node("Mul", ["unit_displacement", "move_limit"], ["displacement"])],
        "rover_policy",
        [helper.make_tensor_value_info("sensors", TensorProto.FLOAT, ["batch", rover_core.OBS_DIM])],
        [helper.make_tensor_value_info("displacement", TensorProto.FLOAT, ["batch", rover_core.ACT_DIM])],
        [numpy_helper.from_array(np.ascontiguousarray(a), name) for name, a in weights.items()])
    model = helper.make_model(graph, producer_name="difference-rewards", opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    checker.check_model(model, full_check=True)
    return model.SerializeToString()


def sample_observations(cfg, n: int, seed: int = 0) -> np.ndarray:
    """Sensor vectors of random scenes of the trained world (rovers and POIs uniform)."""
    d = cfg.domain
    rng = np.random.default_rng(seed)
    scenes = -(-n // d.n_rovers)
    pos = rng.random((scenes, d.n_rovers, 2)) * d.world_size
    poi = rng.random((scenes, d.n_pois, 2)) * d.world_size
    val = rover_core.poi_values(rng.random((scenes, d.n_pois)), d.poi_value_low, d.poi_value_high)
    s = rover_core.sensors(pos, poi, val, d.delta_min, d.sensor_radius)
    return s.reshape(-1, rover_core.OBS_DIM)[:n].astype(np.float32)


def parity(model: bytes, flat: np.ndarray, spec: dict, obs: np.ndarray) -> float:
    """Max |onnxruntime - the contract's policy| over ``obs`` (both float32)."""
    import onnxruntime as ort

    ref = rover_core.policy_forward(np.asarray(flat, dtype=np.float32), obs, np.float32(spec["move_limit"]))
    got = ort.InferenceSession(model, providers=["CPUExecutionProvider"]).run(None, {"sensors": obs})[0]
    return float(np.abs(got - ref).max())


def bundle_version(version: int | None, model_version) -> int:
    """The bundle's version: the one given, else the model version it comes from."""
    if version is None:
        if model_version is None:
            raise DeployError("a bundle of a plain run needs --version N (robots take only a version above the one "
                              "they run); or promote the run and export its alias, whose model version it takes")
        version = int(model_version.version)
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version < 2**53:
        raise DeployError(f"--version must be a whole number >= 1, got {version!r}")
    return version


def export(uri: str, out: Path, key: Path, name: str = "rover-policy", alias: str | None = "hardware",
           run_id: str | None = None, trial: int | None = None, metres_per_unit: float = 1.0, samples: int = 10_000,
           tolerance: float = 1e-5, limits: Limits = Limits(), version: int | None = None) -> dict:
    """Write the bundle folder ``out``, its manifest signed with the private ``key``
    (``dr-deploy keygen``); return the manifest. ``limits``: the robots' own (metres);
    a bundle they would refuse is not written. ``version``: the bundle's signed
    version, which robots take only above the one they run; by default the model
    version behind ``alias`` (each promotion is a higher one, so a roll-back is too)."""
    out = Path(out)
    signing_key = load_key(key)
    if not (math.isfinite(metres_per_unit) and metres_per_unit > 0):
        raise DeployError(f"metres_per_unit must be a finite number > 0, got {metres_per_unit!r}")
    if out.exists():
        raise DeployError(f"{out} exists; export to a new folder (bundles are immutable)")
    rid, model_version = resolve(uri, name, alias, run_id)
    p = load_policy(uri, rid)  # an unknown run or one without a policy is named first
    version = bundle_version(version, model_version)
    spec, champion, cfg = p["spec"], p["champion"], p["cfg"]
    check_spec(spec)
    if trial is None:  # the trial whose champion team scored best
        trial = int(np.nanargmax(np.asarray(p["G"], dtype=float))) if p["G"][0] is not None else 0
    if not 0 <= trial < champion.shape[0]:
        raise DeployError(f"trial {trial} out of range: the run has {champion.shape[0]}")
    obs = sample_observations(cfg, samples)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent if out.parent.exists() else None))
    try:
        files, policies, worst = {}, [], 0.0
        for r in range(champion.shape[1]):
            model = to_onnx(champion[trial, r], spec)
            err = parity(model, champion[trial, r], spec, obs)
            if not err <= tolerance:
                raise DeployError(f"parity check failed for rover {r}: max |onnxruntime - rover_core policy| = {err:.3g} "
                                  f"> {tolerance:g} on {len(obs)} observations")
            worst = max(worst, err)
            fname = f"rover_{r}.onnx"
            (tmp / fname).write_bytes(model)
            files[fname] = sha256(model)
            policies.append({"rover": r, "file": fname, "parity_max_abs_err": err})
        dom = cfg.domain
        manifest = {
            "format": FORMAT,
            "created_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "version": version,
            "model": {"name": name if model_version else None,
                      "version": model_version.version if model_version else None,
                      "alias": alias if model_version else None, "run_id": rid},
            "config_digest": p["run"].data.tags.get("config_digest", ""),
            "trial": trial, "seed": p["seeds"][trial],
            "observation": {"layout": rover_core.SENSOR_LAYOUT, "definition": spec["observation_definition"],
                            "delta_min": dom.delta_min, "sensor_radius": dom.sensor_radius,
                            "units": "world units (positions in metres / metres_per_unit)"},
            "action": {"names": rover_core.ACTION, "frame": "world", "units": "world units per step",
                       "move_limit": spec["move_limit"], "move_clip": spec["move_clip"],
                       "metres_per_unit": metres_per_unit, "world_size": dom.world_size,
                       "arena_metres": dom.world_size * metres_per_unit},
            "policies": policies,
            "parity": {"samples": len(obs), "max_abs_err": worst, "tolerance": tolerance},
            "files": files,
        }
        manifest["signature"] = signer(signing_key)
        manifest["signed_at"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        try:
            check_action(manifest["action"], limits)
        except BundleError as e:
            raise DeployError(f"the robots would refuse this bundle: {e}") from None
        text = json.dumps(manifest, indent=2, sort_keys=True).encode()
        (tmp / MANIFEST).write_bytes(text)
        (tmp / SIGNATURE).write_bytes(signing_key.sign(text))
        tmp.chmod(0o755)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest
