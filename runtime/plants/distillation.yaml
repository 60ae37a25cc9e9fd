# High-purity distillation column (Skogestad, Morari & Doyle 1988), used in [AdCONIP eq. 7,
# AIChE eq. 37].  Inputs: reflux L and boilup V; outputs: top and bottom composition.
#   G(s) = 1/(75 s + 1) [[0.878, -0.864], [1.0819, -1.0958]],  zoh-discretised at Ts = 1.
# tau = 75 is not stated in the papers; it is the original source's value (minutes).
# Ill-conditioned (condition number ~ 140): not every set-point pair is reachable in the bounds.
name: distillation
description: 2x2 high-purity distillation column (Skogestad 1988), ill-conditioned
ts: 1.0
inputs: [reflux, boilup]
outputs: [y_top, x_bottom]
# Time in minutes (the source's tau = 75 min), so ts = 1 is one minute.  Inputs and outputs are
# scaled deviation variables here, without a unit of their own.
units:
  time: min
model:
  type: continuous_tf
  # num[i][j], den[i][j]: element from input j to output i, descending powers of s.
  num: [[[0.878], [-0.864]], [[1.0819], [-1.0958]]]
  den: [[[75, 1], [75, 1]], [[75, 1], [75, 1]]]
input_bounds:
  min: [0.0, 0.0]
  max: [50.0, 50.0]
  rate: [50.0, 50.0]
output_range:
  min: [0.0, 0.0]
  max: [5.0, 5.0]
noise:
  output_variance: [0.0, 0.0]
  input_variance: [0.0, 0.0]
gain_scale: 1.0
y0: [0.0, 0.0]
