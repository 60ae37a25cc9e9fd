# Generated plant (mimo_ill): ill-conditioned (kappa drawn 61.5), condition number 61.5, inputs +-100
name: mimo_ill_11_03
description: 2x2 ill-conditioned (kappa drawn 61.5)
ts: 1.0
inputs: [u1, u2]
outputs: [y1, y2]
model:
  type: continuous_tf
  num:
  - - [1.075]
    - [-0.4112]
  - - [-0.9373]
    - [0.3942]
  den:
  - - [62.3, 1.0]
    - [62.3, 1.0]
  - - [62.3, 1.0]
    - [62.3, 1.0]
  delay:
  - [1, 1]
  - [1, 1]
input_bounds:
  min: [-100.0, -100.0]
  max: [100.0, 100.0]
output_range:
  min: [-100.0, -93.0]
  max: [100.0, 93.0]
