# Generated plant (mimo_ill): ill-conditioned (kappa drawn 125), condition number 125, inputs +-10
name: mimo_ill_11_19
description: 2x2 ill-conditioned (kappa drawn 125)
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [0.7084]
    - [0.7032]
  - - [0.272]
    - [0.283]
  den:
  - - [38.3, 1.0]
    - [38.3, 1.0]
  - - [38.3, 1.0]
    - [38.3, 1.0]
  delay:
  - [1, 1]
  - [1, 1]
input_bounds:
  min: [-10.0, -10.0]
  max: [10.0, 10.0]
output_range:
  min: [-9.9, -3.9]
  max: [9.9, 3.9]
