# Generated plant (fopdt): K=-0.453, tau=7.72 samples, dead time 0; output span 6.12, steady input at the top 94 % of its bound
name: fopdt_2026_00
description: 'first order plus dead time: K=-0.453, tau=7.72, dead time 0'
ts: 1.0
inputs: [u]
outputs: [y]
model:
  type: discrete_tf
  num: [-0.05504]
  den: [1.0, -0.8785]
  delay: 0
input_bounds:
  min: [-12.0]
  max: [2.5]
output_range:
  min: [-1.02]
  max: [5.1]
