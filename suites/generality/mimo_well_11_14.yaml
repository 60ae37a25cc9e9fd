# Generated plant (mimo_well): well-conditioned, diagonally dominant, condition number 1.41, inputs +-10
name: mimo_well_11_14
description: 2x2 well-conditioned, diagonally dominant
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [1.845]
    - [-0.2998]
  - - [0.2944]
    - [1.304]
  den:
  - - [9.12, 1.0]
    - [25.0, 1.0]
  - - [34.4, 1.0]
    - [11.8, 1.0]
  delay:
  - [0, 2]
  - [0, 0]
input_bounds:
  min: [-10.0, -10.0]
  max: [10.0, 10.0]
output_range:
  min: [-15.0, -11.0]
  max: [15.0, 11.0]
