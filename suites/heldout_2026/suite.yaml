# Plant suite: the plants (paths relative to this file) and the set points each is tested at.
name: heldout_2026
generated_by: neuroctl plants generate --family mix --count 4 --seed 2026 --out suites/heldout_2026 --name heldout_2026
  --held-out
plants:
- plant: fopdt_2026_00.yaml
  family: fopdt
  setpoints:
  - [1.27]
  - [3.06]
  - [4.59]
  held_out: true
- plant: sopdt_2026_01.yaml
  family: sopdt
  setpoints:
  - [4.75]
  - [11.4]
  - [17.1]
  held_out: true
- plant: mimo_well_2026_02.yaml
  family: mimo_well
  setpoints:
  - [-52.7, -20.9]
  - [34.8, -34.1]
  - [52.5, 22.8]
  held_out: true
- plant: mimo_ill_2026_03.yaml
  family: mimo_ill
  setpoints:
  - [18.9, 6.38]
  - [0.121, -0.0231]
  - [-18.9, -6.35]
  held_out: true
