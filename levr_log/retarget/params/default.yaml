# levr's default retargeting parameters: levr's defaults for every key, for any embodiment.
# The robot itself (URDFs, mount, limits, home, IK plugin, hand mapping) is the embodiment's.
version: 1
name: default
description: levr's defaults (the paper's arm mapping and DexPilot tuning, landmark scale 1.0)
hand:
  scale: 1.0                   # the human hand as tracked; the robot hand's size is the embodiment's hand_scale
arm:
  max_joint_step_rad: 0.15     # GeoFIK: no branch flips while tracking (levr_log/retarget/params.py)
