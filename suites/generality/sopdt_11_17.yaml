# Generated plant (sopdt): K=0.596, underdamped, zeta 0.46, 1/wn 2.42, dead time 5; output span 1.32, steady input at the top 88 % of its bound
name: sopdt_11_17
description: 'second order plus dead time: K=0.596, underdamped, zeta 0.46, 1/wn 2.42, dead time 5'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: continuous_tf
  num: [0.596]
  den: [5.856, 2.226, 1.0]
  delay: 5
input_bounds:
  min: [-0.42]
  max: [2.1]
output_range:
  min: [-0.22]
  max: [1.1]
