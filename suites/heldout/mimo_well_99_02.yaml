# Generated plant (mimo_well): well-conditioned, diagonally dominant, condition number 1.61, inputs +-10
name: mimo_well_99_02
description: 2x2 well-conditioned, diagonally dominant
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [-0.8443]
    - [0.1272]
  - - [0.2347]
    - [0.5289]
  den:
  - - [18.3, 1.0]
    - [16.9, 1.0]
  - - [17.4, 1.0]
    - [19.5, 1.0]
  delay:
  - [0, 2]
  - [3, 0]
input_bounds:
  min: [-10.0, -10.0]
  max: [10.0, 10.0]
output_range:
  min: [-6.8, -5.3]
  max: [6.8, 5.3]
