# Plant suite: the plants (paths relative to this file) and the set points each is tested at.
name: generality
generated_by: neuroctl plants generate --family mix --count 24 --seed 11 --out suites/generality --name generality
plants:
- plant: fopdt_11_00.yaml
  family: fopdt
  setpoints:
  - [0.5]
  - [1.2]
  - [1.8]
- plant: sopdt_11_01.yaml
  family: sopdt
  setpoints:
  - [0.9]
  - [2.16]
  - [3.24]
- plant: mimo_well_11_02.yaml
  family: mimo_well
  setpoints:
  - [107.0, -116.0]
  - [73.3, 86.3]
  - [-107.0, 61.4]
- plant: mimo_ill_11_03.yaml
  family: mimo_ill
  setpoints:
  - [89.6, -80.8]
  - [-1.56, -1.37]
  - [-89.6, 81.1]
- plant: fopdt_11_04.yaml
  family: fopdt
  setpoints:
  - [7.0]
  - [16.8]
  - [25.2]
- plant: sopdt_11_05.yaml
  family: sopdt
  setpoints:
  - [1.9]
  - [4.56]
  - [6.84]
- plant: mimo_well_11_06.yaml
  family: mimo_well
  setpoints:
  - [8.21, 13.1]
  - [-10.7, 10.6]
  - [-8.15, -13.3]
- plant: mimo_ill_11_07.yaml
  family: mimo_ill
  setpoints:
  - [0.35, -20.7]
  - [0.145, 5.97]
  - [-0.347, 14.6]
- plant: fopdt_11_08.yaml
  family: fopdt
  setpoints:
  - [1.2]
  - [2.88]
  - [4.32]
- plant: sopdt_11_09.yaml
  family: sopdt
  setpoints:
  - [3.5]
  - [8.4]
  - [12.6]
- plant: mimo_well_11_10.yaml
  family: mimo_well
  setpoints:
  - [9.47, 12.3]
  - [9.09, -12.0]
  - [-9.75, -12.2]
- plant: mimo_ill_11_11.yaml
  family: mimo_ill
  setpoints:
  - [-108.0, 12.2]
  - [18.8, 2.71]
  - [91.2, -12.5]
- plant: fopdt_11_12.yaml
  family: fopdt
  setpoints:
  - [0.975]
  - [2.34]
  - [3.51]
- plant: sopdt_11_13.yaml
  family: sopdt
  setpoints:
  - [3.5]
  - [8.4]
  - [12.6]
- plant: mimo_well_11_14.yaml
  family: mimo_well
  setpoints:
  - [-12.3, -9.71]
  - [-12.7, 9.22]
  - [13.3, 9.5]
- plant: mimo_ill_11_15.yaml
  family: mimo_ill
  setpoints:
  - [4.38, 39.3]
  - [-0.756, 9.85]
  - [-3.28, -40.3]
- plant: fopdt_11_16.yaml
  family: fopdt
  setpoints:
  - [5.0]
  - [12.0]
  - [18.0]
- plant: sopdt_11_17.yaml
  family: sopdt
  setpoints:
  - [0.275]
  - [0.66]
  - [0.99]
- plant: mimo_well_11_18.yaml
  family: mimo_well
  setpoints:
  - [-51.2, 62.5]
  - [51.1, 63.4]
  - [52.1, -65.1]
- plant: mimo_ill_11_19.yaml
  family: mimo_ill
  setpoints:
  - [-8.88, -3.51]
  - [0.0605, -0.0359]
  - [8.85, 3.5]
- plant: fopdt_11_20.yaml
  family: fopdt
  setpoints:
  - [0.5]
  - [1.2]
  - [1.8]
- plant: sopdt_11_21.yaml
  family: sopdt
  setpoints:
  - [7.75]
  - [18.6]
  - [27.9]
- plant: mimo_well_11_22.yaml
  family: mimo_well
  setpoints:
  - [-23.5, 26.0]
  - [-22.4, -21.5]
  - [25.7, -25.9]
- plant: mimo_ill_11_23.yaml
  family: mimo_ill
  setpoints:
  - [18.7, 22.5]
  - [-0.123, 0.0501]
  - [-18.9, -22.5]
