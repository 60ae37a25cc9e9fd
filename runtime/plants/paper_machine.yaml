# Paper machine: steam flow -> sheet moisture, with a 4-sample dead time [ADCHEM 2018].
#   G(z) = 0.05 z^-4 / (1 - 0.6 z^-1),  i.e.  y[k+1] = 0.6 y[k] + 0.05 u[k-3]
# Deviation variables.  No bounds were published; +-100 admits the steady input of SP 10 (u = 80).
name: paper_machine
description: Paper machine, steam flow to sheet moisture (ADCHEM 2018, 4-step dead time)
ts: 1.0
inputs: [steam_flow]
outputs: [moisture]
# One sample per second; steam flow and moisture are deviation variables without published units.
units:
  time: s
model:
  type: discrete_tf
  # python-control convention: polynomials in descending powers of z.  0.05/(z - 0.6) has one
  # sample of delay by itself; `delay` adds whole samples of input delay on top (3 + 1 = 4).
  num: [0.05]
  den: [1, -0.6]
  delay: 3
input_bounds:
  min: [-100.0]
  max: [100.0]
  # Largest move per sample; the MPC teacher and the runtime both respect it.
  rate: [100.0]
output_range:
  min: [-12.5]
  max: [12.5]
noise:
  output_variance: [0.0]
  input_variance: [0.0]
gain_scale: 1.0
y0: [0.0]
