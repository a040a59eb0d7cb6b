"""The in-process closed loop, random worlds and benchmark figures (numpy + numba, no ROS)."""
