# Generated plant (mimo_ill): ill-conditioned (kappa drawn 129), condition number 129, inputs +-20
name: mimo_ill_11_07
description: 2x2 ill-conditioned (kappa drawn 129)
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [0.01122]
    - [-0.01646]
  - - [0.0952]
    - [1.575]
  den:
  - - [72.1, 1.0]
    - [72.1, 1.0]
  - - [72.1, 1.0]
    - [72.1, 1.0]
  delay:
  - [2, 2]
  - [2, 2]
input_bounds:
  min: [-20.0, -20.0]
  max: [20.0, 20.0]
output_range:
  min: [-0.39, -23.0]
  max: [0.39, 23.0]
