# Generated plant (mimo_ill): ill-conditioned (kappa drawn 20.3), condition number 20.3, inputs +-10
name: mimo_ill_99_03
description: 2x2 ill-conditioned (kappa drawn 20.3)
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [0.6856]
    - [-0.1369]
  - - [-1.617]
    - [0.5682]
  den:
  - - [35.5, 1.0]
    - [35.5, 1.0]
  - - [35.5, 1.0]
    - [35.5, 1.0]
  delay:
  - [0, 0]
  - [0, 0]
input_bounds:
  min: [-10.0, -10.0]
  max: [10.0, 10.0]
output_range:
  min: [-5.8, -15.0]
  max: [5.8, 15.0]
