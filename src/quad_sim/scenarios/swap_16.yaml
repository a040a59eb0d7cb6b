# Antipodal swap, N = 16: vehicle k starts at 5 m (cos, sin)(2 pi k / N) and flies to
# the opposite point; no obstacles (ENU m). Generated; see docs/design.md, "Several vehicles".
name: swap_16
description: >-
  Antipodal swap of 16 vehicles on a circle of radius 5 m at 2 m altitude: every vehicle flies
  to the opposite point, all at once (the classic multi-robot APF deadlock). Robust method.
altitude_m: 2.0
method: robust
time_limit_s: 60
obstacles: []
tests:
  - id: 1
    vehicles:
      - {start: [5, 0], goal: [-5, 0]}
      - {start: [4.6194, 1.9134], goal: [-4.6194, -1.9134]}
      - {start: [3.5355, 3.5355], goal: [-3.5355, -3.5355]}
      - {start: [1.9134, 4.6194], goal: [-1.9134, -4.6194]}
      - {start: [0, 5], goal: [0, -5]}
      - {start: [-1.9134, 4.6194], goal: [1.9134, -4.6194]}
      - {start: [-3.5355, 3.5355], goal: [3.5355, -3.5355]}
      - {start: [-4.6194, 1.9134], goal: [4.6194, -1.9134]}
      - {start: [-5, 0], goal: [5, 0]}
      - {start: [-4.6194, -1.9134], goal: [4.6194, 1.9134]}
      - {start: [-3.5355, -3.5355], goal: [3.5355, 3.5355]}
      - {start: [-1.9134, -4.6194], goal: [1.9134, 4.6194]}
      - {start: [0, -5], goal: [0, 5]}
      - {start: [1.9134, -4.6194], goal: [-1.9134, 4.6194]}
      - {start: [3.5355, -3.5355], goal: [-3.5355, 3.5355]}
      - {start: [4.6194, -1.9134], goal: [-4.6194, 1.9134]}
