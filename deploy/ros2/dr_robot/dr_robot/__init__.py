"""dr_robot: run a difference-rewards rover policy on a ROS 2 robot.

The logic is plain Python (``bundle``, ``slot``, ``answer``, ``policy``, ``hub``) so it
is tested without ROS 2; ``hub_node`` and ``policy_node`` are thin rclpy wrappers
around it, and ``wire`` lays out their messages.
"""
