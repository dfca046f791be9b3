# Franka FER (Panda) arm + RobotEra XHand (right), the LeVR / LeFranX reference embodiment.
# Both descriptions are authored by levr from the fact tables (levr_log/models, urdf/).
version: 1
name: franka_xhand
description: Franka FER arm with a 12-DOF RobotEra XHand (right), GeoFIK arm IK, DexPilot hand
robot_type: franka_fer_xhand
params: xhand_franka_v3
arm:
  urdf: levr:franka_fer.urdf
  base_link: fer_link0
  flange_link: fer_link8
  home_rad: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, -0.9]
  neutral_rad: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, -0.9]
  limits:                      # the reference server's Ruckig limits (positions: the URDF's)
    velocity_rad_s: [1.5, 1.5, 1.8, 1.8, 2.0, 2.0, 2.0]
    acceleration_rad_s2: [4, 4, 4, 4, 6, 6, 6]
    jerk_rad_s3: [8, 8, 8, 8, 12, 12, 12]
  ik: {type: geofik}
end_effector:
  kind: hand
  urdf: levr:xhand_right.urdf
  root_link: right_hand_base_link
  mount:                       # coaxial 30 mm adapter, hand turned like the Franka Hand (levr_log/models/mount.py)
    xyz_m: [0.0, 0.0, 0.03]
    rpy_rad: [0.0, 0.0, -0.7853981633974483]
  frame: {link: right_hand_base_link}   # its axes are already MANO's: x out of the palm, y thumb, z fingers
  home_rad: [0.0, 1.407782574658626, 0.5794493116621174, 0.0, 0.08918632477691024, 0.08726646259971647,
             0.11397000015522972, 0.08726646259971647, 0.11798425743481668, 0.08726646259971647,
             0.1768018532270256, 0.08726646259971647]
  limits:                      # a full close (~1.9 rad) in ~0.35 s, like the real XHand
    default_acceleration_rad_s2: 60
    default_jerk_rad_s3: 600
  hand_scale: 1.0
  retargeting:
    type: dexpilot
    fingertips: [right_hand_thumb_rota_tip, right_hand_index_rota_tip, right_hand_mid_tip, right_hand_ring_tip,
                 right_hand_pinky_tip]
  effort_unit: Nm
sim:
  mjcf: levr:scene.xml         # the authored orange-cube scene (levr_log/models/mjcf.py)
backends: [sim, franka, xhand]
