# Generated plant (mimo_ill): ill-conditioned (kappa drawn 21.4), condition number 21.4, inputs +-50
name: mimo_ill_11_15
description: 2x2 ill-conditioned (kappa drawn 21.4)
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [0.01395]
    - [0.1272]
  - - [-0.2854]
    - [0.9885]
  den:
  - - [44.0, 1.0]
    - [44.0, 1.0]
  - - [44.0, 1.0]
    - [44.0, 1.0]
  delay:
  - [2, 2]
  - [2, 2]
input_bounds:
  min: [-50.0, -50.0]
  max: [50.0, 50.0]
output_range:
  min: [-4.9, -45.0]
  max: [4.9, 45.0]
