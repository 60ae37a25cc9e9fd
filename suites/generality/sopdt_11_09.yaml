# Generated plant (sopdt): K=-0.371, underdamped, zeta 0.59, 1/wn 2.95, dead time 2; output span 16.8, steady input at the top 94 % of its bound, rate limit 11/sample
name: sopdt_11_09
description: 'second order plus dead time: K=-0.371, underdamped, zeta 0.59, 1/wn 2.95, dead time 2'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: continuous_tf
  num: [-0.371]
  den: [8.703, 3.481, 1.0]
  delay: 2
input_bounds:
  min: [-40.0]
  max: [8.0]
  rate: [11.0]
output_range:
  min: [-2.8]
  max: [14.0]
