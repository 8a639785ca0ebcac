"""rclpy node: the quadrant-sensor hub (paper Sec. 6's central hub).

Subscribes every robot's ``odom`` and the POIs/people (``/dr_pois``, map frame);
publishes each robot's 8 sensor values (every POI or person counting ``poi_value``) on ``/<robot>/quadrant_sensors`` at ``rate``
Hz. The values come from :class:`~dr_robot.hub.QuadrantHub`, i.e. from the
simulator's own sensor function.
"""
from __future__ import annotations

import math

from . import topics
from .hub import QuadrantHub
from .ros import pose_from_odometry, read_parameters, refuse, spin


def main(args=None) -> None:
    from rclpy.node import Node  # rclpy first: without ROS 2 this is the import that fails
    from geometry_msgs.msg import PoseArray
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float32MultiArray

    class HubNode(Node):
        def __init__(self):
            super().__init__("dr_quadrant_hub")
            try:
                p = read_parameters(self, {"robots": ["robot1"], "metres_per_unit": 1.0, "delta_min": 1.0,
                                           "sensor_radius": 0.0, "rate": 2.0, "poi_value": 1.0})
                robots = [topics.check_robot(r) for r in p["robots"]]
                if not robots:
                    raise ValueError("parameter robots: name at least one robot")
                for key in ("metres_per_unit", "delta_min", "rate", "poi_value"):
                    if not p[key] > 0:
                        raise ValueError(f"parameter {key}: must be > 0, got {p[key]}")
                if p["sensor_radius"] < 0:
                    raise ValueError(f"parameter sensor_radius: must be >= 0 (0: unlimited), got {p['sensor_radius']}")
            except ValueError as e:
                raise refuse(self, f"dr_quadrant_hub: {e}") from None
            radius = p["sensor_radius"]
            self.hub = QuadrantHub(robots, p["metres_per_unit"], p["delta_min"], radius or None, p["poi_value"])
            self.pubs = {r: self.create_publisher(Float32MultiArray, topics.scoped(r, topics.SENSORS), 10)
                         for r in robots}
            for r in robots:
                self.create_subscription(Odometry, topics.scoped(r, topics.ODOM),
                                         lambda msg, r=r: self.on_odom(r, msg), 10)
            self.create_subscription(PoseArray, topics.POIS, self.on_pois, 10)
            self.create_timer(1.0 / p["rate"], self.tick)

        def on_odom(self, robot, msg):
            pose = pose_from_odometry(msg)
            if not all(math.isfinite(v) for v in pose):  # keep the last good pose: no NaN sensors downstream
                self.get_logger().warning(f"non-finite odometry of {robot} ignored", throttle_duration_sec=10.0)
                return
            self.hub.update_pose(robot, *pose)

        def on_pois(self, msg):
            self.hub.set_pois([(p.position.x, p.position.y) for p in msg.poses
                               if math.isfinite(p.position.x) and math.isfinite(p.position.y)])

        def tick(self):
            if not self.hub.ready():
                return
            for robot, values in self.hub.sensors().items():
                self.pubs[robot].publish(Float32MultiArray(data=[float(v) for v in values]))

    spin(HubNode, args)


if __name__ == "__main__":
    main()
