# Universal Robots UR5 (CB series) + Wonik Allegro hand (right, 16 DOF, 4 fingers): both from
# example-robot-data, used from the installed package.
version: 1
name: ur5_allegro
description: UR5 arm + Allegro right hand (example-robot-data), numerical IK, DexPilot on 4 fingers
robot_type: ur5_allegro
params: default
arm:
  urdf: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
  base_link: base_link
  flange_link: tool0
  # The operator frame at the FER + XHand's home pose (0.31 m in front, 0.56 m up, pointing down):
  # a recording made on the Franka moves this robot through the same scene (solved with levr's IK).
  home_rad: [-0.363, -1.97, 1.545, -1.146, -1.571, 2.664]
  limits:
    velocity_rad_s: [1.5, 1.5, 1.8, 2.0, 2.0, 2.0]   # teleoperation's, far below the 3.15 rad/s datasheet
    acceleration_rad_s2: [4, 4, 4, 6, 6, 6]
    jerk_rad_s3: [8, 8, 8, 12, 12, 12]
  ik: {type: numeric}
end_effector:
  kind: hand
  urdf: package://example-robot-data/robots/allegro_hand_description/urdf/allegro_right_hand.urdf
  root_link: palm_link
  # palm_link sits at the finger bases, 95 mm above the mounting face, with the MANO axes already:
  # z along the fingers, y to the thumb (index) side, x out of the palm (the flexion direction).
  mount:
    xyz_m: [0.0, 0.0, 0.095]
  frame:                       # the robot's wrist point: the middle of the mounting face
    link: palm_link
    pose: {xyz_m: [0.0, 0.0, -0.095]}
  home_rad: [0.0, 0.2, 0.2, 0.2, 0.0, 0.2, 0.2, 0.2, 0.0, 0.2, 0.2, 0.2, 0.5, 0.2, 0.2, 0.2]
  limits:
    velocity_rad_s: [6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6]
    default_acceleration_rad_s2: 40
    default_jerk_rad_s3: 400
  # The robot's wrist point → middle tip is 231 mm straight, a typical operator's ~194 mm: 1.2 makes an
  # open hand an open hand (mean fingertip-vector error 21 mm; dex-retargeting's 1.6 is measured from
  # the finger bases and gives 49 mm from this wrist point, the fingers never straighten).
  hand_scale: 1.2
  retargeting:
    type: dexpilot
    fingertips: [link_15.0_tip, link_3.0_tip, link_7.0_tip, link_11.0_tip]
    human_fingers: [thumb, index, middle, ring]
sim:
  arm_drives:
    - {kp: 3000, kv: 150, damping: 2.0, armature: 0.5}
    - {kp: 3000, kv: 150, damping: 2.0, armature: 0.5}
    - {kp: 2000, kv: 100, damping: 2.0, armature: 0.4}
    - {kp: 400, kv: 15, damping: 0.5, armature: 0.1}
    - {kp: 400, kv: 15, damping: 0.5, armature: 0.1}
    - {kp: 300, kv: 10, damping: 0.5, armature: 0.1}
  ee_drives:
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
    - {kp: 3.0, kv: 0.09, damping: 0.03, armature: 0.002}
backends: [sim]                 # a UR backend (ur-rtde) is not written yet
