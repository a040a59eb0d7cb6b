# Take-off scene: the vehicle stands on the ground (start z = ground_z_m) with its rotors idle,
# climbs away from the ground and flies to a goal 2 m up, past one pole (ENU m).
name: takeoff
description: >-
  Start landed at (0, 0, 0) on the ground plane z = 0, rotors idle; take off and fly to
  (3, 2, 2) past one pole standing 1.1 m beside the straight line. New APF.
altitude_m: 2.0
method: new
time_limit_s: 60
ground_z_m: 0.0
obstacles:
  - {type: cylinder, center: [2.0, 0.0], radius: 0.1}
tests:
  - {id: 1, start: [0, 0, 0], goal: [3, 2, 2]}
