# Generated plant (mimo_ill): ill-conditioned (kappa drawn 76.9), condition number 76.9, inputs +-20
name: mimo_ill_11_23
description: 2x2 ill-conditioned (kappa drawn 76.9)
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [-0.4957]
    - [1.009]
  - - [-0.624]
    - [1.189]
  den:
  - - [47.8, 1.0]
    - [47.8, 1.0]
  - - [47.8, 1.0]
    - [47.8, 1.0]
  delay:
  - [1, 1]
  - [1, 1]
input_bounds:
  min: [-20.0, -20.0]
  max: [20.0, 20.0]
output_range:
  min: [-21.0, -25.0]
  max: [21.0, 25.0]
