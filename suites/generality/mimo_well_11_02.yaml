# Generated plant (mimo_well): well-conditioned, diagonally dominant, condition number 1.76, inputs +-100
name: mimo_well_11_02
description: 2x2 well-conditioned, diagonally dominant
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [-1.266]
    - [0.4595]
  - - [0.2669]
    - [-1.551]
  den:
  - - [10.4, 1.0]
    - [17.1, 1.0]
  - - [8.16, 1.0]
    - [26.5, 1.0]
  delay:
  - [3, 3]
  - [3, 0]
input_bounds:
  min: [-100.0, -100.0]
  max: [100.0, 100.0]
output_range:
  min: [-120.0, -130.0]
  max: [120.0, 130.0]
