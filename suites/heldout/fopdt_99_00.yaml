# Generated plant (fopdt): K=-0.962, tau=9.03 samples, dead time 8; output span 20.4, steady input at the top 88 % of its bound, rate limit 3.9/sample
name: fopdt_99_00
description: 'first order plus dead time: K=-0.962, tau=9.03, dead time 8'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: discrete_tf
  num: [-0.1008]
  den: [1.0, -0.8952]
  delay: 8
input_bounds:
  min: [-20.0]
  max: [4.0]
  rate: [3.9]
output_range:
  min: [-3.4]
  max: [17.0]
