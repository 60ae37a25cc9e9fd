# Generated plant (mimo_well): well-conditioned, diagonally dominant, condition number 1.43, inputs +-100
name: mimo_well_11_18
description: 2x2 well-conditioned, diagonally dominant
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [0.7309]
    - [0.09494]
  - - [0.1374]
    - [0.9002]
  den:
  - - [7.78, 1.0]
    - [15.7, 1.0]
  - - [9.33, 1.0]
    - [20.1, 1.0]
  delay:
  - [2, 0]
  - [0, 0]
input_bounds:
  min: [-100.0, -100.0]
  max: [100.0, 100.0]
output_range:
  min: [-58.0, -73.0]
  max: [58.0, 73.0]
