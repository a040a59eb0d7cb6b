"""Test-wide settings: discovery stays on this machine and Numba caches under build/."""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                      str(ROOT / 'src' / 'apf_msgs_py' / 'dds' / 'fastdds_localhost.xml'))
# Normally set by scripts/ros_env.sh (one folder per digest of the core sources, see there).
os.environ.setdefault('NUMBA_CACHE_DIR', str(ROOT / 'build' / 'numba_cache' / 'pytest'))
