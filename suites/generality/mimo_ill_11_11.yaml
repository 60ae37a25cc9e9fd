# Generated plant (mimo_ill): ill-conditioned (kappa drawn 28.5), condition number 28.5, inputs +-100
name: mimo_ill_11_11
description: 2x2 ill-conditioned (kappa drawn 28.5)
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [0.06668]
    - [-1.646]
  - - [0.05226]
    - [0.1464]
  den:
  - - [44.4, 1.0]
    - [44.4, 1.0]
  - - [44.4, 1.0]
    - [44.4, 1.0]
  delay:
  - [2, 2]
  - [2, 2]
input_bounds:
  min: [-100.0, -100.0]
  max: [100.0, 100.0]
output_range:
  min: [-120.0, -14.0]
  max: [120.0, 14.0]
