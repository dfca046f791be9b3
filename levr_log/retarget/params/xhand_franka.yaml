# levr retargeting parameters: Franka FER arm + RobotEra XHand (right), the paper's defaults.
# The operator mapping and the tuning only; the robot itself (URDFs, mount, limits, home and
# neutral poses, IK plugin) is the embodiment's (levr_log/embodiment/builtin/franka_xhand.yaml).
# Units: metres, radians. Every key is optional (defaults below are levr's); unknown keys are errors.
# The hash recorded in every output is over the resolved values, not this file's text.
version: 1
name: xhand_franka
description: LeVR / LeFranX reference parameters (recording configuration)
side: right                    # which /vr/*_hand drives the robot
clutch_on_left_fist: true      # legacy dialect: a closed left fist holds both branches

arm:
  # Unity (x right, y up, z forward) → robot base (x forward, y left, z up): p_base = M p_vr
  vr_to_base: [[0, 0, 1], [-1, 0, 0], [0, 1, 0]]
  scale: 1.0                   # robot displacement per operator displacement
  max_displacement_m: 0.75     # workspace clamp on ‖Δp‖ from the anchor
  weights: {manipulability: 1.0, neutral: 2.0, continuity: 2.0}  # w = (1, 2, 2), as recorded
  # neutral_joint_weights / continuity_joint_weights: one per arm joint (default all 1); the
  # neutral pose itself is the embodiment's (arm.neutral_rad)
  track_step_rad: 0.02         # q7 sample spacing of the near-previous search
  track_window_rad: 0.15       # how far q7 may move in one frame before the grid takes over
  grid_points: 24              # cold start: q7 grid, then a local Brent refinement
  refine_tol_rad: 1.0e-4
  fk_tol_mm: 0.1               # GeoFIK candidates missing the pose by more are discarded
  fk_tol_deg: 0.05
  limit_margin_rad: 0.02       # a joint this close to a limit counts as a limit hit
  max_joint_step_rad: null     # no continuity guard: GeoFIK may flip branches, as recorded (default.yaml: 0.15)
  numeric:                     # the numeric IK plugin (other arms); GeoFIK ignores these
    damping: 1.0e-3
    max_iterations: 30
    cold_restarts: 16
    tolerance_mm: 0.5
    tolerance_deg: 0.25
    step_limit_rad: 0.5
    posture_weight: 1.0e-3
    continuity_weight: 1.0e-2
    underactuated_orientation_tolerance_deg: 180.0

hand:
  scale: 1.05                  # landmark scale (the reference's; best pinch error on levr's synthetic hands)
  wrist_frame: svd             # svd (points 0/5/9, the reference) | local (the app's wrist axes)
  pinky_compensation: auto     # auto: only when a frame says pinky_shifted | on | off
  pinky_extension_range_m: [0.03, 0.10]
  pinky_gamma_range: [1.2, 2.2]
  project_dist_m: 0.03         # thumb–finger pair becomes a pinch below this...
  escape_dist_m: 0.03          # ... and is released above this
  finger_pair_dist_m: 0.03     # finger–finger pairs of two pinching fingers closer than this
  eta1_m: 1.0e-4               # pinch target length, thumb–finger
  eta2_m: 0.03                 # target length, finger–finger during a pinch
  weight_free: 1.0
  weight_thumb_pinch: 200.0
  weight_finger_pinch: 400.0
  weight_wrist: null           # dex-retargeting's: the number of vectors, 15 here; the paper says 1 (see dexpilot.py)
  huber_delta_m: 0.03
  regularization: 4.0e-3       # λ of λ‖q − q_prev‖²
  ftol_abs: 1.0e-8             # dex-retargeting uses 1e-6; see levr_log/retarget/ee/hand/dexpilot.py
  max_evaluations: 200
  filter_alpha: 0.6            # the one EMA on the hand output
  limit_margin_rad: 0.01

gripper:                       # grippers (other embodiments): thumb–index distance → opening
  closed_dist_m: 0.02
  open_dist_m: 0.09
  filter_alpha: 0.6
