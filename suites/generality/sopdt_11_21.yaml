# Generated plant (sopdt): K=-0.359, overdamped, time constants 11.5 and 3.96, dead time 4; output span 37.2, steady input at the top 79 % of its bound
name: sopdt_11_21
description: 'second order plus dead time: K=-0.359, overdamped, time constants 11.5 and 3.96, dead time 4'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: continuous_tf
  num: [-0.359]
  den: [45.54, 15.46, 1.0]
  delay: 4
input_bounds:
  min: [-110.0]
  max: [21.0]
output_range:
  min: [-6.2]
  max: [31.0]
