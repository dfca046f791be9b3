# levr's second parameter set for the Franka + XHand: xhand_franka plus what issue 18 measured
# (benchmarks/b7_hand_quality.py): pinched thumb–finger pairs closed after the DexPilot solve, a
# One-Euro filter instead of the EMA, release hysteresis, and the commanded hand joints kept within the XHand's
# velocity and acceleration limits. xhand_franka stays as recorded (old outputs reproduce).
version: 1
name: xhand_franka_v2
description: xhand_franka + pinch closure, One-Euro filter, hand velocity/acceleration limits
hand:
  scale: 1.05
  escape_dist_m: 0.036         # released 6 mm beyond the pinch threshold: no chatter at 3 cm
  pinch_closure: {iterations: 8, weight_pose: 1.0e-6}
  one_euro: {min_cutoff_hz: 2.0, beta: 10.0, d_cutoff_hz: 5.0}
  within_limits: true
