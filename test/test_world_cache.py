"""The world cache (apf_experiments.worlds.cache): the generator's worlds, read back unchanged."""

from __future__ import annotations

from pathlib import Path

import cloudpickle
import numpy as np
import pytest

from apf_experiments.worlds import cache as world_cache
from apf_experiments.worlds.cache import cached_world, entry_path, generator_key
from apf_experiments.worlds.generator import WorldParams, random_world
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import Scenario, scenario_to_yaml


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(world_cache.ENV_DIR, str(tmp_path / 'cache'))
    monkeypatch.delenv(world_cache.ENV_SWITCH, raising=False)
    return tmp_path / 'cache'


def same_world(a: Scenario, b: Scenario) -> None:
    assert scenario_to_yaml(a) == scenario_to_yaml(b)
    for x, y in ((a.obstacles.rows, b.obstacles.rows),
                 (a.obstacles.vertices, b.obstacles.vertices),
                 *((s.start, t.start) for s, t in zip(a.tests, b.tests, strict=True)),
                 *((s.goal, t.goal) for s, t in zip(a.tests, b.tests, strict=True))):
        assert x.tobytes() == y.tobytes() and x.shape == y.shape
        assert x.flags.writeable == y.flags.writeable
    assert a.obstacle_specs == b.obstacle_specs
    assert dict(a.tags) == dict(b.tags) and type(a.tags) is type(b.tags)


def test_cold_and_warm_reads_are_the_generators_world(cache_dir: Path) -> None:
    for k in (0, 5):
        fresh = random_world(3, k)
        cold = cached_world(3, k)
        assert entry_path(3, k).is_file()
        warm = cached_world(3, k)
        same_world(fresh, cold)
        same_world(fresh, warm)
    assert str(entry_path(3, 0)).startswith(str(cache_dir))


def test_the_key_holds_the_generators_source_and_parameters(cache_dir: Path) -> None:
    assert len(generator_key()) == 24
    assert entry_path(1, 0) != entry_path(1, 0, WorldParams(max_attempts=59))
    assert entry_path(1, 0) != entry_path(1, 0, apf=ApfParams(robust_grid_m=0.5))
    assert entry_path(1, 0) != entry_path(2, 0) != entry_path(1, 1)
    assert generator_key() in str(entry_path(1, 0))
    assert 'apf_experiments.worlds.generator' in world_cache.GENERATOR_MODULES


def test_the_key_changes_with_the_source_of_any_generator_module(
        cache_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A module of the generator's edited: a new key, so no world of the old source is read.
    module = tmp_path / 'generator_part.py'
    module.write_text('X = 1\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(world_cache, 'GENERATOR_MODULES',
                        (*world_cache.GENERATOR_MODULES, 'generator_part'))
    before = world_cache.generator_key.__wrapped__()
    module.write_text('X = 2\n')
    assert world_cache.generator_key.__wrapped__() != before


def test_a_broken_or_foreign_entry_is_generated_again(cache_dir: Path) -> None:
    path = entry_path(1, 2)
    path.parent.mkdir(parents=True)
    path.write_bytes(b'not a pickle')
    same_world(cached_world(1, 2), random_world(1, 2))
    # an entry of another world under this name is not taken
    path.write_bytes(cloudpickle.dumps(random_world(1, 3)))
    same_world(cached_world(1, 2), random_world(1, 2))


def test_switched_off_nothing_is_written(cache_dir: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(world_cache.ENV_SWITCH, '0')
    same_world(cached_world(1, 4), random_world(1, 4))
    assert not cache_dir.exists()


def test_an_unwritable_cache_is_no_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    monkeypatch.setenv(world_cache.ENV_DIR, str(blocker / 'below'))
    same_world(cached_world(1, 1), random_world(1, 1))
    assert np.all(np.isfinite(cached_world(1, 1).tests[0].start))
