# Generated plant (mimo_well): well-conditioned, diagonally dominant, condition number 2.16, inputs +-50
name: mimo_well_2026_02
description: 2x2 well-conditioned, diagonally dominant
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [1.571]
    - [-0.1162]
  - - [-0.2925]
    - [0.7998]
  den:
  - - [5.14, 1.0]
    - [12.7, 1.0]
  - - [10.7, 1.0]
    - [7.51, 1.0]
  delay:
  - [1, 2]
  - [1, 1]
input_bounds:
  min: [-50.0, -50.0]
  max: [50.0, 50.0]
output_range:
  min: [-59.0, -38.0]
  max: [59.0, 38.0]
