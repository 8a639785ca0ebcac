"""dr_deploy: the workstation side of deployment (``dr-deploy``).

``registry``: promote a run's champion to MLflow's model registry under an alias;
``export``: turn it into a bundle of ONNX models plus a manifest, with a parity
check; ``dds``: ROS 2 message types over Cyclone DDS; ``push``: deliver a bundle to
robots and collect their answers; ``emulator``: a robot's bundle handling behind
DDS, for loopback tests. The robot's own code is the ROS 2 package ``dr_robot``.
"""
