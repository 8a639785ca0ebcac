"""dr_deploy: the workstation side of deployment (``dr-deploy``).

``registry``: promote a run's champion to MLflow's model registry under an alias;
``export``: turn it into a bundle of ONNX models plus a manifest, with a parity
check; ``signing``: the key that signs bundles; ``push``: deliver a bundle to robots
as a ROS 2 node (rclpy) and collect their answers. The robot's own code is the ROS 2
package ``dr_robot``.
"""
