# Franka Research 3 + RobotEra XHand (right). No installed package ships an FR3 with levr's frames,
# so the arm is levr's authored Franka (the FR3 has the FER's kinematics) with the FR3's position
# limits from its datasheet (spec/embodiments.md); tested against franky-sim's fr3.urdf.
version: 1
name: fr3_xhand
description: Franka Research 3 arm (FER kinematics, FR3 limits) + RobotEra XHand, GeoFIK, DexPilot
robot_type: franka_fr3_xhand
params: xhand_franka_v3
arm:
  urdf: levr:franka_fer.urdf
  base_link: fer_link0
  flange_link: fer_link8
  home_rad: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, -0.9]
  limits:
    position_min_rad: [-2.9007, -1.8361, -2.9007, -3.077, -2.8763, 0.4398, -3.0508]
    position_max_rad: [2.9007, 1.8361, 2.9007, -0.1169, 2.8763, 4.6216, 3.0508]
    velocity_rad_s: [1.5, 1.5, 1.8, 1.8, 2.0, 2.0, 2.0]
    acceleration_rad_s2: [4, 4, 4, 4, 6, 6, 6]
    jerk_rad_s3: [8, 8, 8, 8, 12, 12, 12]
  ik: {type: geofik}           # GeoFIK also refuses the FR3 poses beyond the FER's limits (j4, j6)
end_effector:
  kind: hand
  urdf: levr:xhand_right.urdf
  root_link: right_hand_base_link
  mount:
    xyz_m: [0.0, 0.0, 0.03]
    rpy_rad: [0.0, 0.0, -0.7853981633974483]
  frame: {link: right_hand_base_link}
  home_rad: [0.0, 1.407782574658626, 0.5794493116621174, 0.0, 0.08918632477691024, 0.08726646259971647,
             0.11397000015522972, 0.08726646259971647, 0.11798425743481668, 0.08726646259971647,
             0.1768018532270256, 0.08726646259971647]
  limits:
    default_acceleration_rad_s2: 60
    default_jerk_rad_s3: 600
  retargeting:
    type: dexpilot
    fingertips: [right_hand_thumb_rota_tip, right_hand_index_rota_tip, right_hand_mid_tip, right_hand_ring_tip,
                 right_hand_pinky_tip]
sim:                           # built from the two authored URDFs (MuJoCo's URDF import + MjSpec)
  arm_drives:
    - {kp: 2000, kv: 100, damping: 1.0, armature: 0.3}
    - {kp: 2000, kv: 120, damping: 1.0, armature: 0.3}
    - {kp: 2000, kv: 100, damping: 1.0, armature: 0.3}
    - {kp: 2000, kv: 100, damping: 1.0, armature: 0.3}
    - {kp: 300, kv: 11, damping: 0.2, armature: 0.05}
    - {kp: 300, kv: 11, damping: 0.2, armature: 0.05}
    - {kp: 300, kv: 8, damping: 0.2, armature: 0.05}
  ee_drives:
    - {kp: 2.0, kv: 0.06, damping: 0.02, armature: 0.001}
    - {kp: 4.0, kv: 0.12, damping: 0.02, armature: 0.002}
    - {kp: 2.0, kv: 0.06, damping: 0.02, armature: 0.001}
    - {kp: 2.0, kv: 0.06, damping: 0.02, armature: 0.001}
    - {kp: 4.0, kv: 0.12, damping: 0.02, armature: 0.002}
    - {kp: 2.0, kv: 0.06, damping: 0.02, armature: 0.001}
    - {kp: 4.0, kv: 0.12, damping: 0.02, armature: 0.002}
    - {kp: 2.0, kv: 0.06, damping: 0.02, armature: 0.001}
    - {kp: 4.0, kv: 0.12, damping: 0.02, armature: 0.002}
    - {kp: 2.0, kv: 0.06, damping: 0.02, armature: 0.001}
    - {kp: 4.0, kv: 0.12, damping: 0.02, armature: 0.002}
    - {kp: 2.0, kv: 0.06, damping: 0.02, armature: 0.001}
backends: [sim, franka]
