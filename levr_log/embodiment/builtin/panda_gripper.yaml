# Franka Emika Panda (FER) with the Franka Hand parallel gripper: example-robot-data's description,
# used from the installed package (panda.urdf; its second finger mimics the first).
version: 1
name: panda_gripper
description: Franka Panda arm + Franka Hand (example-robot-data), GeoFIK arm IK, pinch → gripper opening
robot_type: franka_panda_gripper
params: default
arm:
  urdf: package://example-robot-data/robots/panda_description/urdf/panda.urdf
  base_link: panda_link0
  flange_link: panda_link8
  home_rad: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
  limits:                      # the reference server's Ruckig limits (positions: the URDF's)
    velocity_rad_s: [1.5, 1.5, 1.8, 1.8, 2.0, 2.0, 2.0]
    acceleration_rad_s2: [4, 4, 4, 4, 6, 6, 6]
    jerk_rad_s3: [8, 8, 8, 8, 12, 12, 12]
  ik: {type: geofik}
end_effector:
  kind: gripper
  urdf: arm                    # the Franka Hand is part of panda.urdf, fixed to the flange
  root_link: panda_hand
  # The hand frame: z the approach, y the fingers' travel (the operator's thumb side), x = y × z.
  frame: {link: panda_hand}
  joints: [panda_finger_joint1]
  open_rad: [0.04]             # metres: a prismatic finger (80 mm stroke, both fingers)
  closed_rad: [0.0]
  limits:
    velocity_rad_s: [0.05]     # the real hand's ~0.05 m/s per finger
    default_acceleration_rad_s2: 0.5
    default_jerk_rad_s3: 5.0
sim:
  arm_drives:
    - {kp: 2000, kv: 100, damping: 1.0, armature: 0.3}
    - {kp: 2000, kv: 120, damping: 1.0, armature: 0.3}
    - {kp: 2000, kv: 100, damping: 1.0, armature: 0.3}
    - {kp: 2000, kv: 100, damping: 1.0, armature: 0.3}
    - {kp: 300, kv: 11, damping: 0.2, armature: 0.05}
    - {kp: 300, kv: 11, damping: 0.2, armature: 0.05}
    - {kp: 300, kv: 8, damping: 0.2, armature: 0.05}
  ee_drives:
    - {kp: 400, kv: 10, damping: 1.0, armature: 0.05}
backends: [sim]
