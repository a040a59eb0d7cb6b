"""The top of the project: what composes the planner, the controller and the simulator.

The in-process closed loop (``core.runner``), the seeded random worlds (``core.worlds``), the
benchmark figures of flight records (``core.benchmark``), the launcher's flight monitor, and the
experiments library. Nothing below imports this package.
"""
