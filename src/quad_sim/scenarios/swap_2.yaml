# Antipodal swap, N = 2: vehicle k starts at 5 m (cos, sin)(2 pi k / N) and flies to
# the opposite point; no obstacles (ENU m). Generated; see docs/design.md, "Several vehicles".
name: swap_2
description: >-
  Antipodal swap of 2 vehicles on a circle of radius 5 m at 2 m altitude: every vehicle flies to
  the opposite point, all at once (the classic multi-robot APF deadlock). Robust method.
altitude_m: 2.0
method: robust
time_limit_s: 60
obstacles: []
tests:
  - id: 1
    vehicles:
      - {start: [5, 0], goal: [-5, 0]}
      - {start: [-5, 0], goal: [5, 0]}
