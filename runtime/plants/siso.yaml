# SISO plant of the DDPG work [AdCONIP 2017 eq. 6, AIChE 2019 eq. 35].
#   G(z) = 0.05 z^-1 / (1 - 0.6 z^-1),  i.e.  y[k+1] = 0.6 y[k] + 0.05 u[k];  DC gain 0.125.
# The thesis prints it as 0.05 s / (1 - 0.6 s) with s the backshift operator.
name: siso
description: First-order SISO plant of the DDPG work (AdCONIP 2017, u in [0, 100])
ts: 1.0
inputs: [u]
outputs: [y]
# Labels only: u is an actuator command over 0-100 % of its range; the papers give y no unit.
units:
  inputs: ["%"]
  outputs: [""]
model:
  type: discrete_tf
  num: [0.05]
  den: [1, -0.6]
  delay: 0
input_bounds:
  min: [0.0]
  max: [100.0]
  rate: [100.0]
output_range:
  min: [0.0]
  max: [10.0]
noise:
  output_variance: [0.0]
  input_variance: [0.0]
gain_scale: 1.0
y0: [0.0]
