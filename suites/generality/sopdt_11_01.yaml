# Generated plant (sopdt): K=-2.66, overdamped, time constants 9.25 and 3.99, dead time 0; output span 4.32, steady input at the top 85 % of its bound
name: sopdt_11_01
description: 'second order plus dead time: K=-2.66, overdamped, time constants 9.25 and 3.99, dead time 0'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: continuous_tf
  num: [-2.66]
  den: [36.91, 13.24, 1.0]
  delay: 0
input_bounds:
  min: [-1.6]
  max: [0.33]
output_range:
  min: [-0.72]
  max: [3.6]
