# Retargeting parameters for LeRobot's SO-101 (embodiment so101): a small arm (~0.3 m reach), so
# the operator's wrist moves it at 0.4 scale and the workspace clamp is tighter.
version: 1
name: so101
description: 0.4-scale arm mapping and a 0.3 m clamp for the SO-101; levr's defaults otherwise
arm:
  scale: 0.4                   # the stand-in's 0.26 m descent onto the cube becomes 0.10 m
  max_displacement_m: 0.3
  within_limits: true          # arm targets within the embodiment's velocity and acceleration limits
hand:
  scale: 1.0
