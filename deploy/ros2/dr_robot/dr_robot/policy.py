"""Sensor vector -> displacement -> Nav2 goal in the robot's base frame.

The bundle's ONNX model gives the displacement in world units in the world frame
(the simulator's action); ``GoalPlanner`` turns it into metres, clips it to the
configured step, keeps the goal inside the arena, and rotates it into the base frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class OnnxPolicy:
    """One rover's policy, run by onnxruntime: ``[8]`` or ``[B, 8]`` -> ``[2]`` / ``[B, 2]``."""

    def __init__(self, model: bytes, manifest: dict):
        import onnxruntime as ort

        self.session = ort.InferenceSession(model, providers=["CPUExecutionProvider"])
        inp, out = self.session.get_inputs()[0], self.session.get_outputs()[0]
        n_obs = len(manifest["observation"]["layout"])
        if inp.shape[-1] != n_obs or out.shape[-1] != 2:
            raise ValueError(f"model maps {inp.shape} -> {out.shape}; expected [batch, {n_obs}] -> [batch, 2]")
        self.input, self.output = inp.name, out.name
        self.displacement(np.zeros(n_obs, dtype=np.float32))  # it runs, or the bundle is refused

    def displacement(self, sensors) -> np.ndarray:
        x = np.asarray(sensors, dtype=np.float32)
        y = self.session.run([self.output], {self.input: x.reshape(-1, x.shape[-1])})[0]
        return y[0] if x.ndim == 1 else y


@dataclass
class GoalPlanner:
    """World-unit displacement -> goal (x, y, yaw) in the base frame, metres.

    ``metres_per_unit``: the bundle's action scaling; ``max_step``: the longest goal
    in metres (the simulator's move limit, scaled, unless configured shorter);
    ``arena``: side of the square arena in metres with its corner at the map
    origin (goals are kept inside, as the simulator keeps rovers in its world), or None.
    """

    metres_per_unit: float
    max_step: float
    arena: float | None = None

    def world_step(self, displacement, x: float, y: float) -> tuple[float, float]:
        dx, dy = (float(v) * self.metres_per_unit for v in displacement)
        norm = math.hypot(dx, dy)
        if norm > self.max_step:
            dx, dy = dx * self.max_step / norm, dy * self.max_step / norm
        if self.arena is not None:
            dx = min(max(x + dx, 0.0), self.arena) - x
            dy = min(max(y + dy, 0.0), self.arena) - y
        return dx, dy

    def goal(self, displacement, x: float, y: float, yaw: float) -> tuple[float, float, float] | None:
        """The goal relative to the robot, in its base frame, facing the direction of
        travel; None (no goal) when the displacement or the pose is not finite."""
        if not all(math.isfinite(float(v)) for v in (*displacement, x, y, yaw)):
            return None
        dx, dy = self.world_step(displacement, x, y)
        c, s = math.cos(yaw), math.sin(yaw)
        bx, by = c * dx + s * dy, -s * dx + c * dy
        return bx, by, math.atan2(by, bx) if (bx or by) else 0.0


def yaw_from_quaternion(qx: float, qy: float, qz: float, qw: float) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)
