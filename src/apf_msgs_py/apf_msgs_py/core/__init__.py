"""The rclpy-free floor of the project: what every package shares and nothing of the project
underlies (numpy + numba, no ROS, no other project package).

- ``obstacles``: obstacle shapes, their packed arrays and the surface-distance kernels;
- ``vehicle``: Corke's quadrotor, the packed vehicle layout (``V_*``) and the state layout;
- ``progress``: the reached/stuck rule, the flight states and how a flight ended;
- ``rates``: the loop rates of the graph and the in-process runner.
"""
