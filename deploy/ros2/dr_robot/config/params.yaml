# Parameters of one deployment: five Pioneers as in the paper's Sec. 6.
# Each robot's policy node runs in the robot's namespace (/robot1, ...).
/**/dr_policy:
  ros__parameters:
    base_frame: base_link
    max_step: 1.0          # metres: the longest goal this robot takes; a bundle asking more is refused
    max_arena: 50.0        # metres: the largest arena a bundle may name
    bundle_dir: /var/lib/dr_robot   # the accepted bundle and its record persist here; taken up again at start
    trusted_keys: [""]     # Ed25519 public keys (hex) whose signed bundles this robot takes (dr-deploy keygen)
# robot_key: this robot's private key (dr-deploy keygen --robot <name>, mode 600); it signs the robot's answers
/robot1/dr_policy:
  ros__parameters: {robot: robot1, rover_index: 0, robot_key: /etc/dr_robot/robot1.pem}
/robot2/dr_policy:
  ros__parameters: {robot: robot2, rover_index: 1, robot_key: /etc/dr_robot/robot2.pem}
/robot3/dr_policy:
  ros__parameters: {robot: robot3, rover_index: 2, robot_key: /etc/dr_robot/robot3.pem}
/robot4/dr_policy:
  ros__parameters: {robot: robot4, rover_index: 3, robot_key: /etc/dr_robot/robot4.pem}
/robot5/dr_policy:
  ros__parameters: {robot: robot5, rover_index: 4, robot_key: /etc/dr_robot/robot5.pem}
/dr_quadrant_hub:
  ros__parameters:
    robots: [robot1, robot2, robot3, robot4, robot5]
    metres_per_unit: 1.0   # must equal the bundle's action.metres_per_unit
    delta_min: 1.0         # the trained domain's delta_min (world units)
    sensor_radius: 0.0     # world units; 0 = none
    rate: 2.0              # Hz
    poi_value: 1.0         # the value each POI or person counts in the sensors (V_j of the sensor formula)
