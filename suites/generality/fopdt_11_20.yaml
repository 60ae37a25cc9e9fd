# Generated plant (fopdt): K=0.336, tau=9.37 samples, dead time 2; output span 2.4, steady input at the top 84 % of its bound, rate limit 1.8/sample
name: fopdt_11_20
description: 'first order plus dead time: K=0.336, tau=9.37, dead time 2'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: discrete_tf
  num: [0.034]
  den: [1.0, -0.8988]
  delay: 2
input_bounds:
  min: [-1.4]
  max: [7.1]
  rate: [1.8]
output_range:
  min: [-0.4]
  max: [2.0]
