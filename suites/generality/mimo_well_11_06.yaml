# Generated plant (mimo_well): well-conditioned, diagonally dominant, condition number 1.71, inputs +-10
name: mimo_well_11_06
description: 2x2 well-conditioned, diagonally dominant
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [1.36]
    - [-0.4155]
  - - [-0.2104]
    - [1.97]
  den:
  - - [17.3, 1.0]
    - [5.89, 1.0]
  - - [10.1, 1.0]
    - [14.8, 1.0]
  delay:
  - [2, 3]
  - [0, 0]
input_bounds:
  min: [-10.0, -10.0]
  max: [10.0, 10.0]
output_range:
  min: [-12.0, -15.0]
  max: [12.0, 15.0]
