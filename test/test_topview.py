"""apf_experiments.reports.topview: every obstacle shape drawn as its true cut at the given
altitude."""

import math
from pathlib import Path

import numpy as np
import pytest

from apf_experiments.plotting import pyplot
from apf_experiments.reports.topview import (
    MOVER_COLOUR,
    POINT_RADIUS_M,
    cut,
    draw_obstacles,
    plot_top_view,
)
from apf_msgs_py.core.obstacles import ObstacleSet, box, cylinder, prism, sphere


@pytest.fixture
def ax():
    plt = pyplot()
    fig, axes = plt.subplots()
    yield axes
    plt.close(fig)


def _xy(patch) -> np.ndarray:
    """The patch's vertices without the closing repeat."""
    pts = np.asarray(patch.get_xy())
    return pts[:-1] if np.allclose(pts[0], pts[-1]) else pts


def test_box_is_its_rotated_rectangle(ax) -> None:
    obs = ObstacleSet.of([box((1.0, 2.0, 1.0), (2.0, 1.0, 2.0), yaw_rad=math.pi / 6)])
    (patch,) = draw_obstacles(ax, obs, 1.5)
    pts = _xy(patch)
    assert len(pts) == 4
    c, s = math.cos(math.pi / 6), math.sin(math.pi / 6)
    expected = [np.array([1.0, 2.0]) + np.array([[c, -s], [s, c]]) @ np.array([hx, hy])
                for hx, hy in ((1.0, 0.5), (-1.0, 0.5), (-1.0, -0.5), (1.0, -0.5))]
    for e in expected:
        assert min(np.linalg.norm(pts - e, axis=1)) < 1e-9
    # Above its top (z 0..2) the plane misses it.
    assert draw_obstacles(ax, obs, 2.5) == [None]


def test_sphere_is_its_cross_section_at_the_altitude(ax) -> None:
    obs = ObstacleSet.of([sphere((0.0, 0.0, 2.0), 1.0)])
    (patch,) = draw_obstacles(ax, obs, 2.6)
    radii = np.linalg.norm(_xy(patch), axis=1)
    np.testing.assert_allclose(radii, math.sqrt(1.0 - 0.6 ** 2), rtol=1e-12)
    (equator,) = draw_obstacles(ax, obs, 2.0)
    np.testing.assert_allclose(np.linalg.norm(_xy(equator), axis=1), 1.0)
    assert draw_obstacles(ax, obs, 3.1) == [None]


def test_capped_cylinder_is_drawn_only_within_its_z_range(ax) -> None:
    obs = ObstacleSet.of([cylinder((2.0, -1.0), 0.5, 0.0, 1.5), cylinder((0.0, 0.0), 0.3)])
    low, pole = draw_obstacles(ax, obs, 1.0)
    np.testing.assert_allclose(np.linalg.norm(_xy(low) - [2.0, -1.0], axis=1), 0.5)
    high, pole_high = draw_obstacles(ax, obs, 2.0)
    assert high is None
    assert pole_high is not None  # the unbounded one is everywhere


def test_prism_is_its_polygon(ax) -> None:
    verts = [(0.0, 0.0), (3.0, 0.0), (3.0, 1.0), (1.0, 1.0), (1.0, 3.0), (0.0, 3.0)]
    obs = ObstacleSet.of([prism(verts, 0.0, 4.0)])
    (patch,) = draw_obstacles(ax, obs, 2.0)
    np.testing.assert_allclose(_xy(patch), verts)


def test_point_obstacle_is_a_small_disc_and_rings_have_the_influence_radius(ax) -> None:
    obs = ObstacleSet.of([cylinder((1.0, 1.0), 0.0)])
    outline = cut(obs, 0, 2.0)
    np.testing.assert_allclose(np.linalg.norm(outline - [1.0, 1.0], axis=1), POINT_RADIUS_M)
    draw_obstacles(ax, obs, 2.0, influence_m=0.8, mark_centres=True)
    rings = [p for p in ax.patches if not p.get_fill()]
    assert len(rings) == 1
    np.testing.assert_allclose(np.linalg.norm(_xy(rings[0]) - [1.0, 1.0], axis=1), 0.8)
    labels = [h.get_label() for h in ax.get_legend_handles_labels()[0]]
    assert labels == ['influence radius r_O = 0.8 m', 'obstacle']


def test_moving_obstacle_is_drawn_where_it_is_at_that_time(ax) -> None:
    obs = ObstacleSet.of([sphere((0.0, 0.0, 2.0), 0.5, velocity=(1.0, 0.0, 0.0))])
    (patch,) = draw_obstacles(ax, obs, 2.0, t_s=3.0, shade_by_top=True)
    np.testing.assert_allclose(np.mean(_xy(patch), axis=0), [3.0, 0.0], atol=1e-9)
    assert np.allclose(patch.get_facecolor()[:3],
                       tuple(int(MOVER_COLOUR[k:k + 2], 16) / 255 for k in (1, 3, 5)))


def test_plot_top_view_writes_a_figure(tmp_path: Path) -> None:
    obs = ObstacleSet.of([cylinder((0.0, 0.0), 0.5), box((3.0, 0.0, 2.0), (1.0, 1.0, 4.0))])
    path = tmp_path / 'top.png'
    traj = np.array([[-3.0, 0.5], [0.0, 1.5], [4.0, 2.0]])
    plot_top_view(path, obs, 2.0, path_xy=traj, start_xy=traj[0], goals_xy=[traj[-1]],
                  title='a flight', influence_m=0.8)
    assert path.stat().st_size > 1000
