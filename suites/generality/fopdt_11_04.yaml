# Generated plant (fopdt): K=-0.893, tau=5.79 samples, dead time 0; output span 33.6, steady input at the top 83 % of its bound, rate limit 9/sample
name: fopdt_11_04
description: 'first order plus dead time: K=-0.893, tau=5.79, dead time 0'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: discrete_tf
  num: [-0.1416]
  den: [1.0, -0.8414]
  delay: 0
input_bounds:
  min: [-38.0]
  max: [7.6]
  rate: [9.0]
output_range:
  min: [-5.6]
  max: [28.0]
