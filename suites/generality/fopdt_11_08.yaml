# Generated plant (fopdt): K=-1.38, tau=10.4 samples, dead time 6; output span 5.76, steady input at the top 94 % of its bound, rate limit 0.33/sample
name: fopdt_11_08
description: 'first order plus dead time: K=-1.38, tau=10.4, dead time 6'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: discrete_tf
  num: [-0.1264]
  den: [1.0, -0.9084]
  delay: 6
input_bounds:
  min: [-3.7]
  max: [0.73]
  rate: [0.33]
output_range:
  min: [-0.96]
  max: [4.8]
