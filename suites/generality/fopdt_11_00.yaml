# Generated plant (fopdt): K=0.403, tau=12.4 samples, dead time 6; output span 2.4, steady input at the top 94 % of its bound, rate limit 0.49/sample
name: fopdt_11_00
description: 'first order plus dead time: K=0.403, tau=12.4, dead time 6'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: discrete_tf
  num: [0.03131]
  den: [1.0, -0.9223]
  delay: 6
input_bounds:
  min: [-1.1]
  max: [5.3]
  rate: [0.49]
output_range:
  min: [-0.4]
  max: [2.0]
