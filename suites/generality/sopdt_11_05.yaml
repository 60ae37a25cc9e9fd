# Generated plant (sopdt): K=0.667, underdamped, zeta 0.45, 1/wn 9.55, dead time 8; output span 9.12, steady input at the top 88 % of its bound, rate limit 1.6/sample
name: sopdt_11_05
description: 'second order plus dead time: K=0.667, underdamped, zeta 0.45, 1/wn 9.55, dead time 8'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: continuous_tf
  num: [0.667]
  den: [91.2, 8.595, 1.0]
  delay: 8
input_bounds:
  min: [-2.7]
  max: [13.0]
  rate: [1.6]
output_range:
  min: [-1.52]
  max: [7.6]
