# Generated plant (sopdt): K=-1.54, overdamped, time constants 4.6 and 0.72, dead time 1; output span 16.8, steady input at the top 95 % of its bound
name: sopdt_11_13
description: 'second order plus dead time: K=-1.54, overdamped, time constants 4.6 and 0.72, dead time 1'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: continuous_tf
  num: [-1.54]
  den: [3.312, 5.32, 1.0]
  delay: 1
input_bounds:
  min: [-9.6]
  max: [1.9]
output_range:
  min: [-2.8]
  max: [14.0]
