"""The quadrant-sensor hub: robot poses and POIs -> each robot's 8 sensor values.

The values come from the rover contract's ``rover_core.sensors`` (numpy only; the
simulator is tested against it), on positions converted from metres to world
units, so a robot sees exactly what its policy saw in training.
"""
from __future__ import annotations

import math

import numpy as np

from .rover_core import sensors


class QuadrantHub:
    def __init__(self, robots: list[str], metres_per_unit: float, delta_min: float = 1.0,
                 sensor_radius: float | None = None, poi_value: float = 1.0):
        self.robots = list(robots)
        self.mpu, self.delta_min, self.radius, self.poi_value = metres_per_unit, delta_min, sensor_radius, poi_value
        self.poses: dict[str, tuple[float, float, float]] = {}
        self.pois_world: list[tuple[float, float]] = []
        self.detections: dict[str, list[tuple[float, float]]] = {}

    def update_pose(self, robot: str, x: float, y: float, yaw: float) -> None:
        if robot not in self.robots:
            raise KeyError(f"unknown robot {robot!r}; the hub serves {self.robots}")
        self.poses[robot] = (x, y, yaw)

    def set_pois(self, points) -> None:
        """POIs (or people) in the map frame, metres."""
        self.pois_world = [(float(x), float(y)) for x, y in points]

    def set_detections(self, robot: str, points) -> None:
        """People a robot detected in its own base frame (metres); moved to the map frame."""
        x0, y0, yaw = self.poses[robot]
        c, s = math.cos(yaw), math.sin(yaw)
        self.detections[robot] = [(x0 + c * px - s * py, y0 + s * px + c * py) for px, py in points]

    def ready(self) -> bool:
        return all(r in self.poses for r in self.robots)

    def sensors(self) -> dict[str, np.ndarray]:
        """Sensor vectors per robot, float32 ``[8]``, in the order of ``SENSOR_LAYOUT``."""
        pois = self.pois_world + [p for r in self.robots for p in self.detections.get(r, [])]
        rover = np.array([self.poses[r][:2] for r in self.robots], dtype=np.float64) / self.mpu
        poi = np.array(pois, dtype=np.float64).reshape(-1, 2) / self.mpu
        values = np.full(len(poi), self.poi_value)
        s = sensors(rover, poi, values, self.delta_min, self.radius)
        return {r: s[k].astype(np.float32) for k, r in enumerate(self.robots)}
