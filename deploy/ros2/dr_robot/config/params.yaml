# Parameters of one deployment: five Pioneers as in the paper's Sec. 6.
# Each robot's policy node runs in the robot's namespace (/robot1, ...).
/**/dr_policy:
  ros__parameters:
    base_frame: base_link
    max_step: 1.0          # metres: the longest goal this robot takes; a bundle asking more is refused
    max_arena: 50.0        # metres: the largest arena a bundle may name
    bundle_dir: /var/lib/dr_robot   # accepted bundles persist here (active.zip)
    trusted_keys: [""]     # Ed25519 public keys (hex) whose signed bundles this robot takes (dr-deploy keygen)
/robot1/dr_policy:
  ros__parameters: {robot: robot1, rover_index: 0}
/robot2/dr_policy:
  ros__parameters: {robot: robot2, rover_index: 1}
/robot3/dr_policy:
  ros__parameters: {robot: robot3, rover_index: 2}
/robot4/dr_policy:
  ros__parameters: {robot: robot4, rover_index: 3}
/robot5/dr_policy:
  ros__parameters: {robot: robot5, rover_index: 4}
/dr_quadrant_hub:
  ros__parameters:
    robots: [robot1, robot2, robot3, robot4, robot5]
    metres_per_unit: 1.0   # must equal the bundle's action.metres_per_unit
    delta_min: 1.0         # the trained domain's delta_min (world units)
    sensor_radius: 0.0     # world units; 0 = none
    rate: 2.0              # Hz
