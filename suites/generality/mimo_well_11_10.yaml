# Generated plant (mimo_well): well-conditioned, diagonally dominant, condition number 1.36, inputs +-20
name: mimo_well_11_10
description: 2x2 well-conditioned, diagonally dominant
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [0.6264]
    - [-0.1336]
  - - [-0.1672]
    - [-0.853]
  den:
  - - [6.27, 1.0]
    - [5.22, 1.0]
  - - [34.5, 1.0]
    - [9.98, 1.0]
  delay:
  - [1, 2]
  - [2, 3]
input_bounds:
  min: [-20.0, -20.0]
  max: [20.0, 20.0]
output_range:
  min: [-11.0, -14.0]
  max: [11.0, 14.0]
