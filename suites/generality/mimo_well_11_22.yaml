# Generated plant (mimo_well): well-conditioned, diagonally dominant, condition number 1.23, inputs +-20
name: mimo_well_11_22
description: 2x2 well-conditioned, diagonally dominant
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [-1.818]
    - [0.2532]
  - - [0.5193]
    - [1.568]
  den:
  - - [20.3, 1.0]
    - [12.5, 1.0]
  - - [6.75, 1.0]
    - [19.0, 1.0]
  delay:
  - [2, 2]
  - [1, 1]
input_bounds:
  min: [-20.0, -20.0]
  max: [20.0, 20.0]
output_range:
  min: [-29.0, -29.0]
  max: [29.0, 29.0]
