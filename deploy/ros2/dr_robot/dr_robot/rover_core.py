"""The rover contract, in numpy only: what the simulator, the export and the robot share.

The observation is eight sensors per rover in the order :data:`SENSOR_LAYOUT`,
[POI q0..q3, rover q0..q3] (paper Eqs. 11-12, paper-notes row 14): quadrant q covers
angles [90q, 90q + 90) degrees counter-clockwise from +x in the world frame, seen
from the rover (a point at the rover's own position counts in q0), and

    poi_q   = sum over POIs j in q    of V_j / max(d^2, delta_min^2)
    rover_q = sum over other rovers in q of 1 / max(d^2, delta_min^2).

A policy is one flat float32 vector: W1 (8 x H, row-major), b1 (H), W2 (H x 2,
row-major), b2 (2); its action, a displacement (dx, dy) in world units in the world
frame, is ``tanh(tanh(s W1 + b1) W2 + b2) * move_limit``.

This module is the reference: the torch simulator (``difference_rewards.domains.rover``)
is tested against it, the export checks its ONNX models against it, and the robot's
hub computes its sensors with it, so a robot needs numpy (and onnxruntime) only.
Every function broadcasts over leading axes as numpy does.
"""
from __future__ import annotations

import numpy as np

SENSOR_LAYOUT = [f"poi_q{q}" for q in range(4)] + [f"rover_q{q}" for q in range(4)]
OBS_DIM = len(SENSOR_LAYOUT)
ACTION = ["dx", "dy"]
ACT_DIM = len(ACTION)
SPEC_FORMAT = "difference-rewards/rover-policy/v1"
OBSERVATION_DEFINITION = (
    "quadrant q covers [90q, 90q+90) deg CCW from +x, world frame at the rover; "
    "poi_q = sum V_j / max(d^2, delta_min^2); rover_q = sum 1 / max(d^2, delta_min^2)"
)


def n_params(hidden: int) -> int:
    """Length of a policy vector with ``hidden`` units: 8H + H + 2H + 2."""
    return OBS_DIM * hidden + hidden + hidden * ACT_DIM + ACT_DIM


def hidden_units(n: int) -> int:
    """The H of a policy vector of length ``n``; ValueError if no H fits."""
    hidden, rest = divmod(n - ACT_DIM, OBS_DIM + 1 + ACT_DIM)
    if rest or hidden < 1:
        raise ValueError(f"{n} parameters do not make an {OBS_DIM}-H-{ACT_DIM} policy (n = 11 H + 2)")
    return hidden


def split(flat) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """W1 ``[..., 8, H]``, b1 ``[..., H]``, W2 ``[..., H, 2]``, b2 ``[..., 2]`` of policy vectors."""
    flat = np.asarray(flat)
    h = hidden_units(flat.shape[-1])
    lead = flat.shape[:-1]
    a, b, c = OBS_DIM * h, OBS_DIM * h + h, OBS_DIM * h + h + h * ACT_DIM
    return (flat[..., :a].reshape(*lead, OBS_DIM, h), flat[..., a:b],
            flat[..., b:c].reshape(*lead, h, ACT_DIM), flat[..., c:])


def policy_forward(flat, observation, move_limit: float) -> np.ndarray:
    """The action of policy vectors ``flat [..., n_params]`` at ``observation [..., 8]``."""
    W1, b1, W2, b2 = split(flat)
    x = np.asarray(observation)
    if x.shape[-1:] != (OBS_DIM,):
        raise ValueError(f"an observation has {OBS_DIM} sensors {SENSOR_LAYOUT}, got shape {x.shape}")
    h = np.tanh(np.einsum("...i,...ih->...h", x, W1) + b1)
    return np.tanh(np.einsum("...h,...ho->...o", h, W2) + b2) * move_limit


def policy_spec(hidden: int, move_limit: float, move_clip: str, delta_min: float,
                sensor_radius: float | None, world_size: float) -> dict:
    """How to run a policy outside the simulator: written beside checkpoints
    (``policy_spec.json``) and, through it, into every bundle's manifest."""
    return {
        "format": SPEC_FORMAT,
        "array": "policy/champion [trial, rover, n_params] float32",
        "layout": f"W1 ({OBS_DIM}x{hidden}, row-major), b1 ({hidden}), W2 ({hidden}x{ACT_DIM}, row-major), "
        f"b2 ({ACT_DIM})",
        "n_params": n_params(hidden),
        "hidden_activation": "tanh",
        "output": "tanh(x W1 + b1) W2 + b2 -> tanh -> times move_limit",
        "observation": list(SENSOR_LAYOUT),
        "observation_definition": OBSERVATION_DEFINITION,
        "action": list(ACTION),
        "action_units": "world units per step, world frame",
        "move_limit": move_limit,
        "move_clip": move_clip,
        "delta_min": delta_min,
        "sensor_radius": sensor_radius,
        "world_size": world_size,
    }


def start_positions(u, world_size: float, start_box: float):
    """Rover starts from uniform draws ``u`` in [0, 1): a ``start_box`` square at the
    world's centre (paper-notes row 9). Arithmetic only: numpy or torch alike."""
    return world_size / 2 + start_box * (u - 0.5)


def poi_values(u, low: float, high: float):
    """POI values from uniform draws ``u`` in [0, 1): uniform in [low, high]."""
    return low + (high - low) * u


def quadrant_masks(dx, dy) -> list[np.ndarray]:
    """Boolean masks of quadrants 0..3 of the vectors (dx, dy); the axes and the zero
    vector fall where the angle convention puts them (+x -> 0, +y -> 1, -x -> 2, -y -> 3)."""
    sx, sy = np.sign(dx), np.sign(dy)
    upper, right = 2 * sy + sx >= 0, 2 * sx - sy >= 0
    return [upper & right, upper & ~right, ~upper & ~right, ~upper & right]


def _quadrant_sums(at, objs, values, delta_min: float, radius, exclude_self: bool) -> np.ndarray:
    """Per point of ``at [..., N, 2]``: sum over ``objs [..., M, 2]`` of value / delta per quadrant."""
    d = objs[..., None, :, :] - at[..., :, None, :]  # [..., N, M, 2]
    d2 = (d * d).sum(-1)
    contrib = values[..., None, :] / np.maximum(d2, delta_min * delta_min)
    if radius is not None:
        contrib = contrib * (d2 <= radius * radius)
    if exclude_self:
        contrib = contrib * (1 - np.eye(at.shape[-2]))
    return np.stack([(contrib * m).sum(-1) for m in quadrant_masks(d[..., 0], d[..., 1])], axis=-1)


def sensors(rover_pos, poi_pos, poi_values, delta_min: float = 1.0, radius: float | None = None,
            rover_radius: float | None = None) -> np.ndarray:
    """The eight sensors of every rover, ``[..., N, 8]`` (float64).

    ``rover_pos [..., N, 2]``, ``poi_pos [..., P, 2]`` and ``poi_values [..., P]``
    broadcast over their leading axes. ``radius`` limits the POI sensors and
    ``rover_radius`` (default: ``radius``) the rover sensors; None for no limit.
    """
    rp, pp, pv = (np.asarray(a, dtype=np.float64) for a in (rover_pos, poi_pos, poi_values))
    lead = np.broadcast_shapes(rp.shape[:-2], pp.shape[:-2], pv.shape[:-1])
    rp = np.broadcast_to(rp, lead + rp.shape[-2:])
    pp = np.broadcast_to(pp, lead + pp.shape[-2:])
    pv = np.broadcast_to(pv, lead + pv.shape[-1:])
    rover_radius = radius if rover_radius is None else rover_radius
    poi_part = _quadrant_sums(rp, pp, pv, delta_min, radius, exclude_self=False)
    rover_part = _quadrant_sums(rp, rp, np.ones(rp.shape[:-1]), delta_min, rover_radius, exclude_self=True)
    return np.concatenate([poi_part, rover_part], axis=-1)
