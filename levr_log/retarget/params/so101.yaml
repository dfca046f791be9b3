# Retargeting parameters for LeRobot's SO-101 (embodiment so101): a small arm (~0.3 m reach), so
# the operator's wrist moves it at half scale and the workspace clamp is tighter.
version: 1
name: so101
description: half-scale arm mapping and a 0.3 m clamp for the SO-101; levr's defaults otherwise
arm:
  scale: 0.5
  max_displacement_m: 0.3
hand:
  scale: 1.0
