"""A stand-in for one robot's world in the ROS 2 test: odometry, POIs and Nav2.

    python tests/ros2_harness.py --robot robot1 --pose 3 4 0.5 --pois '[[6, 2], [1, 7]]'

An rclpy process of its own: publishes the robots' ``nav_msgs/Odometry`` (map frame)
and the POIs (``geometry_msgs/PoseArray``) at 10 Hz, serves Nav2's
``NavigateToPose`` action on ``/<robot>/navigate_to_pose`` (every goal accepted and
succeeded at once), and prints one JSON line per goal and per hub sensor message,
with the shared monotonic clock, until SIGINT.
"""
import argparse
import json
import math
import signal
import sys
import time


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--robot", required=True)
    ap.add_argument("--pose", type=float, nargs=3, required=True, metavar=("X", "Y", "YAW"))
    ap.add_argument("--pois", required=True, help="JSON [[x, y], ...] in metres, map frame")
    ap.add_argument("--other", nargs=4, action="append", default=[], metavar=("ROBOT", "X", "Y", "YAW"),
                    help="another robot whose odometry to publish (for the hub); repeatable")
    args = ap.parse_args()

    import rclpy
    from geometry_msgs.msg import Pose, PoseArray
    from nav2_msgs.action import NavigateToPose
    from nav_msgs.msg import Odometry
    from rclpy.action import ActionServer
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Float32MultiArray

    def emit(kind, **fields):
        print(json.dumps({"kind": kind, "t": time.monotonic(), **fields}), flush=True)

    for sig in (signal.SIGINT, signal.SIGTERM):  # rclpy's own handlers end spin: no KeyboardInterrupt
        signal.signal(sig, lambda signum, frame: None)  # inside one of its calls (it garbles them)
    rclpy.init()
    node = rclpy.create_node("dr_test_world")
    ns = f"/{args.robot}"
    poi_pub = node.create_publisher(PoseArray, "/dr_pois", 10)
    odoms = []
    for robot, x, y, yaw in [(args.robot, *args.pose), *args.other]:
        x, y, yaw = float(x), float(y), float(yaw)
        odom = Odometry()
        odom.header.frame_id = "map"
        odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        odoms.append((node.create_publisher(Odometry, f"/{robot}/odom", 10), odom))
    pois = PoseArray()
    pois.header.frame_id = "map"
    for px, py in json.loads(args.pois):
        p = Pose()
        p.position.x, p.position.y = float(px), float(py)
        pois.poses.append(p)

    def tick():
        try:
            stamp = node.get_clock().now().to_msg()
            for pub, odom in odoms:
                odom.header.stamp = stamp
                pub.publish(odom)
            pois.header.stamp = stamp
            poi_pub.publish(pois)
        except Exception:
            if rclpy.ok():
                raise  # a real failure, not a Ctrl-C that shut the context down during this tick

    def on_goal(handle):
        g = handle.request.pose
        q = g.pose.orientation
        emit("goal", frame=g.header.frame_id, x=g.pose.position.x, y=g.pose.position.y,
             yaw=math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))
        handle.succeed()
        return NavigateToPose.Result()

    node.create_timer(0.1, tick)
    node.create_subscription(Float32MultiArray, f"{ns}/quadrant_sensors",
                             lambda m: emit("sensors", values=list(m.data)), 10)
    ActionServer(node, NavigateToPose, f"{ns}/navigate_to_pose", on_goal)
    emit("ready")
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
