# Generated plant (sopdt): K=-0.451, overdamped, time constants 36.2 and 20.3, dead time 3; output span 22.8, steady input at the top 92 % of its bound
name: sopdt_2026_01
description: 'second order plus dead time: K=-0.451, overdamped, time constants 36.2 and 20.3, dead time 3'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: continuous_tf
  num: [-0.451]
  den: [734.9, 56.5, 1.0]
  delay: 3
input_bounds:
  min: [-46.0]
  max: [9.2]
output_range:
  min: [-3.8]
  max: [19.0]
