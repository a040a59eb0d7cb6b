# Antipodal swap of 4 vehicles around a pole at the centre (ENU m).
name: swap_4_pole
description: >-
  Antipodal swap of 4 vehicles on a circle of radius 5 m around a pole of radius 0.5 m at the
  centre, which every straight path crosses. Robust method.
altitude_m: 2.0
method: robust
time_limit_s: 60
obstacles:
  - {type: cylinder, center: [0, 0], radius: 0.5}
tests:
  - id: 1
    vehicles:
      - {start: [5, 0], goal: [-5, 0]}
      - {start: [0, 5], goal: [0, -5]}
      - {start: [-5, 0], goal: [5, 0]}
      - {start: [0, -5], goal: [0, 5]}
