# Generated plant (mimo_ill): ill-conditioned (kappa drawn 106), condition number 106, inputs +-20
name: mimo_ill_2026_03
description: 2x2 ill-conditioned (kappa drawn 106)
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [-0.9573]
    - [0.5359]
  - - [-0.3327]
    - [0.173]
  den:
  - - [36.6, 1.0]
    - [36.6, 1.0]
  - - [36.6, 1.0]
    - [36.6, 1.0]
  delay:
  - [0, 0]
  - [0, 0]
input_bounds:
  min: [-20.0, -20.0]
  max: [20.0, 20.0]
output_range:
  min: [-21.0, -7.1]
  max: [21.0, 7.1]
