# LeRobot's SO-101 follower arm (5 joints) and its single-jaw gripper: example-robot-data's
# so101.urdf, used from the installed package. Its joint names are LeRobot's motor names.
version: 1
name: so101
description: LeRobot SO-101 (5-DOF arm + gripper, example-robot-data), numerical IK (position first), pinch → gripper
robot_type: so101_follower
params: so101
arm:
  urdf: package://example-robot-data/robots/so_arm_description/urdf/so101.urdf
  base_link: base_link
  flange_link: gripper_link
  home_rad: [0.0, -0.566, 0.363, 1.502, 0.0]    # the jaws down, 0.18 m in front, 0.2 m above the table
  limits:
    velocity_rad_s: [2.5, 2.5, 2.5, 3.0, 3.0]
    acceleration_rad_s2: [8, 8, 8, 10, 10]
    jerk_rad_s3: [40, 40, 40, 50, 50]
  ik: {type: numeric}
end_effector:
  kind: gripper
  urdf: arm                    # the gripper (fixed + moving jaw) is part of so101.urdf
  root_link: gripper_link
  # The operator frame on the wrist-roll axis: z the approach (towards the jaw tips), y the jaw's
  # travel (the operator's thumb side), x = y × z.
  frame:
    link: gripper_link
    pose: {rpy_rad: [3.141592653589793, 0.0, 1.5707963267948966]}
  joints: [gripper]
  open_rad: [1.2]
  closed_rad: [0.0]
  limits:
    velocity_rad_s: [4.0]
    default_acceleration_rad_s2: 20
    default_jerk_rad_s3: 200
sim:
  # Where the orange-cube motion takes the jaws at the so101 parameters' 0.4 scale: over the cube
  # at home + 0.4 × (0.16, 0), over the bin at home + 0.4 × (0.10, −0.25).
  cube_xy_m: [0.245, 0.02]
  bin_xy_m: [0.22, -0.10]
  cube_edge_m: 0.03
  bin_height_m: 0.04
  table_x_m: [0.08, 0.55]
  third_person_camera: [[0.75, 0.5, 0.45], [0.2, 0.0, 0.08]]
  arm_drives:
    - {kp: 30, kv: 1.0, damping: 0.2, armature: 0.01}
    - {kp: 40, kv: 1.2, damping: 0.2, armature: 0.01}
    - {kp: 30, kv: 1.0, damping: 0.2, armature: 0.01}
    - {kp: 15, kv: 0.5, damping: 0.1, armature: 0.005}
    - {kp: 10, kv: 0.3, damping: 0.1, armature: 0.005}
  ee_drives:
    - {kp: 8, kv: 0.25, damping: 0.05, armature: 0.002}
backends: [sim, lerobot]
