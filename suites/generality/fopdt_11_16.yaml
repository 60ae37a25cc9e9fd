# Generated plant (fopdt): K=0.372, tau=1.98 samples, dead time 6; output span 24, steady input at the top 88 % of its bound, rate limit 10/sample
name: fopdt_11_16
description: 'first order plus dead time: K=0.372, tau=1.98, dead time 6'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: discrete_tf
  num: [0.1476]
  den: [1.0, -0.6033]
  delay: 6
input_bounds:
  min: [-12.0]
  max: [61.0]
  rate: [10.0]
output_range:
  min: [-4.0]
  max: [20.0]
