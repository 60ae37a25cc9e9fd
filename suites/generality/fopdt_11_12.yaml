# Generated plant (fopdt): K=-0.866, tau=3.4 samples, dead time 4; output span 4.68, steady input at the top 85 % of its bound, rate limit 0.45/sample
name: fopdt_11_12
description: 'first order plus dead time: K=-0.866, tau=3.4, dead time 4'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: discrete_tf
  num: [-0.2207]
  den: [1.0, -0.7451]
  delay: 4
input_bounds:
  min: [-5.3]
  max: [1.1]
  rate: [0.45]
output_range:
  min: [-0.78]
  max: [3.9]
