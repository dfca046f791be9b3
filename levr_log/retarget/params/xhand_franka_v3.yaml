# levr's default parameters for the Franka + XHand (franka_xhand, fr3_xhand, `levr demo`): what a
# robot can follow. xhand_franka_v2's hand, plus an arm that stays on its IK branch (a GeoFIK
# candidate further than 0.05 rad from the previous joints is not one; across GeoFIK's seams the
# numerical IK continues, else the arm holds with HOLD_BRANCH_SEAM) and arm targets kept within the
# embodiment's velocity and acceleration limits. xhand_franka stays as recorded (old outputs reproduce).
version: 1
name: xhand_franka_v3
description: arm on one IK branch and within its velocity/acceleration limits; xhand_franka_v2's hand
arm:
  max_joint_step_rad: 0.05
  within_limits: true
hand:
  scale: 1.05
  escape_dist_m: 0.036
  pinch_closure: {iterations: 8, weight_pose: 1.0e-6}
  one_euro: {min_cutoff_hz: 2.0, beta: 10.0, d_cutoff_hz: 5.0}
  within_limits: true
