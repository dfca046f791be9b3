# levr's default retargeting parameters: levr's defaults for every key, for any embodiment.
# The robot itself (URDFs, mount, limits, home, IK plugin, hand mapping) is the embodiment's.
version: 1
name: default
description: levr's defaults (the paper's arm mapping and DexPilot tuning, landmark scale 1.0)
hand:
  scale: 1.0                   # the human hand as tracked; the robot hand's size is the embodiment's hand_scale
arm:
  max_joint_step_rad: 0.05     # GeoFIK: a candidate further than this from the previous joints is not one
  within_limits: true          # arm targets within the embodiment's velocity and acceleration limits
