# Plant suite: the plants (paths relative to this file) and the set points each is tested at.
name: heldout
generated_by: neuroctl plants generate --family mix --count 4 --seed 99 --out suites/heldout --name heldout --held-out
plants:
- plant: fopdt_99_00.yaml
  family: fopdt
  setpoints:
  - [4.25]
  - [10.2]
  - [15.3]
  held_out: true
- plant: sopdt_99_01.yaml
  family: sopdt
  setpoints:
  - [1.52]
  - [3.66]
  - [5.49]
  held_out: true
- plant: mimo_well_99_02.yaml
  family: mimo_well
  setpoints:
  - [-6.0, 4.75]
  - [4.42, 3.56]
  - [5.99, -4.77]
  held_out: true
- plant: mimo_ill_99_03.yaml
  family: mimo_ill
  setpoints:
  - [5.14, -13.4]
  - [-0.252, -1.06]
  - [-4.83, 13.3]
  held_out: true
