# Generated plant (sopdt): K=-0.88, underdamped, zeta 0.5, 1/wn 3.73, dead time 8; output span 7.32, steady input at the top 85 % of its bound, rate limit 2.3/sample
name: sopdt_99_01
description: 'second order plus dead time: K=-0.88, underdamped, zeta 0.5, 1/wn 3.73, dead time 8'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: continuous_tf
  num: [-0.88]
  den: [13.91, 3.73, 1.0]
  delay: 8
input_bounds:
  min: [-8.2]
  max: [1.6]
  rate: [2.3]
output_range:
  min: [-1.22]
  max: [6.1]
