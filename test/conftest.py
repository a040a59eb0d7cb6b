"""Test-wide settings: discovery stays on this machine and Numba caches under build/."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                      str(ROOT / 'src' / 'apf_msgs_py' / 'dds' / 'fastdds_localhost.xml'))
# Normally set by scripts/ros_env.sh (one folder per digest of the core sources, see there).
os.environ.setdefault('NUMBA_CACHE_DIR', str(ROOT / 'build' / 'numba_cache' / 'pytest'))


@pytest.fixture
def harnesses(tmp_path):
    """``harnesses(**kwargs)`` starts a graph (:class:`graph_harness.GraphHarness`) in its own
    folder and leased domain; every graph started is closed after the test."""
    from graph_harness import GraphHarness  # ROS only where a test flies a graph

    made: list[GraphHarness] = []

    def make(**kwargs) -> GraphHarness:
        h = GraphHarness(tmp_path / f'graph{len(made)}', **kwargs)
        made.append(h)
        h.start()
        return h

    yield make
    for h in made:
        h.close()


@pytest.fixture
def context():
    """A private rclpy ``Context`` initialised on a leased ROS domain, shut down after the test."""
    from graph_harness import lease_domain
    import rclpy  # ROS only where a test makes nodes of its own
    from rclpy.context import Context

    lease = lease_domain()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=lease.domain_id)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)
        lease.release()
