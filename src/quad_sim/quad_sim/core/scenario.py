"""Scenario (world) files: obstacles, start/goal tests and the planner method they exercise.

A scenario file is YAML in ENU metres (world frame ``odom``)::

    name: table_viii
    description: New APF, local minimum and GNRON
    altitude_m: 2.0              # z of 2-D points
    method: new                  # khatib | virtual | virtual_printed | new | robust
    time_limit_s: 60
    obstacles:
      - {type: cylinder, center: [-0.8, 0.8], radius: 0.0}   # optional z_min, z_max
      - {type: sphere, center: [1.0, 2.0, 2.0], radius: 0.5}
      - {type: box, center: [0.0, 0.0, 1.0], size: [1.0, 2.0, 2.0], yaw: 0.0}
      - {type: prism, vertices: [[0, 0], [1, 0], [0, 1]], z_min: 0.0, z_max: 4.0}
    tests:
      - {id: 1, start: [0, 8], goal: [2, -2], paper_reached: true}
      - {id: 2, start: [-8, 8, 2.0], goal: [2, -2, 3.0]}
    tags: {category: gap, density: 0.031}   # optional: what generated the world
    ground_z_m: 0.0              # optional: height of the ground plane (default 0)

A test may give ``vehicles: [{start: [x, y(, z)], goal: [x, y(, z)]}, ...]`` instead of
``start``/``goal``: one entry per vehicle, every vehicle flying at once (the 2-D form takes
``altitude_m``; no other key in an entry). Its vehicles' starts must lie more than
``MIN_VEHICLE_SPACING_M`` apart, and so must their goals. ``ScenarioTest.start``/``goal`` of such
a test are its first vehicle's; ``ScenarioTest.vehicles`` holds every one.

Every obstacle may carry ``velocity: [vx, vy, vz]`` (m/s, constant; default static). Box ``size``
holds full edge lengths (m), box ``yaw`` is in radians. A 2-D ``start``/``goal`` flies at
``altitude_m``. Unknown keys at any level are an error: every problem raises ``ValueError`` that
names the file, the path into the document and the reason, e.g.
``table_i.yaml: obstacles[1].radius: must be finite and >= 0``.

``ground_z_m`` (optional, default 0.0) is the height of the ground plane the simulator stops the
vehicle on (:mod:`quad_sim.core.dynamics`) and the planner keeps its safety radius above. No test
point may lie below it; a ``start`` exactly on it starts landed, rotors idle.

``tags`` (optional) is a flat mapping of names to strings, numbers or booleans that the planner
ignores: the random world generator (:mod:`apf_experiments.worlds.generator`) records a world's
seed,
index, category, density and whether it has moving obstacles there, so results can be grouped by
them.

This module is part of the ``quad_sim`` core: it never imports rclpy.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
import math
from pathlib import Path
import re
from types import MappingProxyType
from typing import Any

import numpy as np
import yaml

from apf_msgs_py.core.obstacles import (
    ObstacleSet,
    ObstacleSpec,
    box,
    containing_obstacle,
    cylinder,
    prism,
    sphere,
)
from apf_msgs_py.core.vehicle import QuadrotorParams

METHODS: tuple[str, ...] = ('khatib', 'virtual', 'virtual_printed', 'new', 'robust')
"""Planner method names a scenario may ask for (``apf_planner.core.fields.Method``, lower case)."""

OBSTACLE_TYPES: tuple[str, ...] = ('cylinder', 'sphere', 'box', 'prism')

PAPER_TABLES: tuple[str, ...] = (
    'table_i', 'table_ii', 'table_iii', 'table_iv',
    'table_v', 'table_vi', 'table_vii', 'table_viii',
)
"""Built-in scenarios reproducing Tables I-VIII of the paper, in order."""

SWARM_SCENARIOS: tuple[str, ...] = (
    'swap_2', 'swap_4', 'swap_8', 'swap_16', 'swap_4_pole', 'gap_crossing',
)
"""Built-in multi-vehicle scenarios: antipodal swaps of N = 2, 4, 8, 16 on a 5 m circle, a swap
around a pole at the centre, two groups crossing through a gap; in order."""

_TOP_REQUIRED = ('name', 'altitude_m', 'method', 'time_limit_s', 'obstacles', 'tests')
_TOP_OPTIONAL = ('description', 'tags', 'ground_z_m')
DEFAULT_GROUND_Z_M = 0.0
"""Height of the ground plane of a scenario that does not set ``ground_z_m``, m."""
_TEST_REQUIRED = ('id', 'start', 'goal')
_TEST_OPTIONAL = ('paper_reached',)
_SWARM_TEST_REQUIRED = ('id', 'vehicles')
_VEHICLE_KEYS = ('start', 'goal')
MIN_VEHICLE_SPACING_M = 2.0 * QuadrotorParams().vehicle_radius_m
"""Closest two vehicles' starts (or goals) of one test may lie, m: twice Corke's quadrotor's
radius (0.96 m), where the vehicles would touch."""
# Obstacle fields per type: (required, optional); 'type' and 'velocity' are common to all.
_OBSTACLE_FIELDS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    'cylinder': (('center', 'radius'), ('z_min', 'z_max')),
    'sphere': (('center', 'radius'), ()),
    'box': (('center', 'size'), ('yaw',)),
    'prism': (('vertices', 'z_min', 'z_max'), ()),
}
_NAME_RE = re.compile(r'^[A-Za-z0-9_\-]+$')


@dataclass(frozen=True, eq=False)
class VehicleTask:
    """One vehicle of a multi-vehicle test: where it starts and where it flies to.

    Attributes:
        start: Start position, ENU m, float64 shape (3,), read-only.
        goal: Goal position, ENU m, float64 shape (3,), read-only.
    """

    start: np.ndarray
    goal: np.ndarray


@dataclass(frozen=True, eq=False)
class ScenarioTest:
    """One start/goal pair of a scenario, or (``vehicles``) one start/goal pair per vehicle.

    Attributes:
        id: Test number, unique within its scenario (the paper's "Test1" is 1).
        start: Start position, ENU m, float64 shape (3,), read-only (the first vehicle's).
        goal: Goal position, ENU m, float64 shape (3,), read-only (the first vehicle's).
        paper_reached: Whether the paper reports the goal as reached; None when it does not say.
        vehicles: The vehicles of a test written with ``vehicles`` (empty for a test written
            with ``start``/``goal``: one vehicle).
    """

    id: int
    start: np.ndarray
    goal: np.ndarray
    paper_reached: bool | None = None
    vehicles: tuple[VehicleTask, ...] = ()

    @property
    def is_swarm(self) -> bool:
        """Whether the test was written with ``vehicles`` (its run is a multi-vehicle row)."""
        return bool(self.vehicles)

    @property
    def tasks(self) -> tuple[VehicleTask, ...]:
        """Every vehicle's start and goal (one entry for a single-vehicle test)."""
        return self.vehicles or (VehicleTask(self.start, self.goal),)


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario file.

    Attributes:
        name: Scenario name (``table_viii``).
        description: Free text.
        altitude_m: z (ENU m) given to 2-D start and goal points.
        method: Planner method name, one of ``METHODS``.
        time_limit_s: Simulated time allowed per test, s.
        obstacles: The packed obstacle set (initial positions of moving obstacles).
        obstacle_specs: The validated obstacle entries, normalised (floats, tuples, defaults
            filled in; read-only mappings), kept so a node can republish them as markers.
        tests: The start/goal tests in file order.
        source: The file the scenario was read from, or None.
        tags: Free labels from the file's ``tags`` (read-only; empty when it has none).
        ground_z_m: Height of the ground plane, ENU m (``DEFAULT_GROUND_Z_M`` unless set).
    """

    name: str
    description: str
    altitude_m: float
    method: str
    time_limit_s: float
    obstacles: ObstacleSet
    obstacle_specs: tuple[Mapping[str, Any], ...]
    tests: tuple[ScenarioTest, ...]
    source: Path | None = None
    tags: Mapping[str, str | int | float | bool] = field(
        default_factory=lambda: MappingProxyType({}))
    ground_z_m: float = DEFAULT_GROUND_Z_M

    def starts_landed(self, start: np.ndarray) -> bool:
        """Whether a vehicle at ``start`` (3,) stands on this scenario's ground."""
        return bool(start[2] <= self.ground_z_m)


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys instead of keeping the last one."""


def _construct_unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep=False):
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f'duplicate key {key!r}', key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


class _Checker:
    """Builds ``ValueError`` messages of the form ``<source>: <path>: <reason>``."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, reason: str) -> ValueError:
        where = f'{path}: ' if path else ''
        return ValueError(f'{self.source}: {where}{reason}')

    def mapping(self, value: Any, path: str, required: Iterable[str],
                optional: Iterable[str] = ()) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(path, f'must be a mapping, got {type(value).__name__}')
        required = tuple(required)
        allowed = set(required) | set(optional)
        for key in value:
            if key not in allowed:
                raise self.fail(_join(path, str(key)),
                                f'unknown key {key!r} (allowed: {", ".join(sorted(allowed))})')
        for key in required:
            if key not in value:
                raise self.fail(_join(path, key), 'missing required key')
        return value

    def number(self, value: Any, path: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f'must be a number, got {type(value).__name__}')
        out = float(value)
        if not math.isfinite(out):
            raise self.fail(path, 'must be finite')
        return out

    def integer(self, value: Any, path: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f'must be an integer, got {type(value).__name__}')
        return int(value)

    def string(self, value: Any, path: str) -> str:
        if not isinstance(value, str):
            raise self.fail(path, f'must be a string, got {type(value).__name__}')
        return value

    def vector(self, value: Any, path: str, lengths: Sequence[int]) -> tuple[float, ...]:
        wanted = ' or '.join(str(n) for n in lengths)
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            raise self.fail(path, f'must be a list of {wanted} numbers')
        if len(value) not in lengths:
            raise self.fail(path, f'must have {wanted} numbers, got {len(value)}')
        return tuple(self.number(v, f'{path}[{i}]') for i, v in enumerate(value))


def _join(path: str, key: str) -> str:
    return f'{path}.{key}' if path else key


def parse_scenario(mapping: Any, source: str | Path = '<string>') -> Scenario:
    """Validate a loaded YAML document and build a ``Scenario``.

    Args:
        mapping: The document (as returned by ``yaml.safe_load``).
        source: Name used in error messages; a ``Path`` is also stored as ``Scenario.source``.

    Raises:
        ValueError: naming the source, the path into the document and the reason.
    """
    chk = _Checker(str(source))
    doc = chk.mapping(mapping, '', _TOP_REQUIRED, _TOP_OPTIONAL)

    name = chk.string(doc['name'], 'name')
    if not name:
        raise chk.fail('name', 'must not be empty')
    description = chk.string(doc.get('description', ''), 'description')
    altitude_m = chk.number(doc['altitude_m'], 'altitude_m')
    method = chk.string(doc['method'], 'method')
    if method not in METHODS:
        raise chk.fail('method', f'unknown method {method!r} (one of: {", ".join(METHODS)})')
    time_limit_s = chk.number(doc['time_limit_s'], 'time_limit_s')
    if time_limit_s <= 0.0:
        raise chk.fail('time_limit_s', f'must be > 0, got {time_limit_s:g}')
    ground_z_m = chk.number(doc.get('ground_z_m', DEFAULT_GROUND_Z_M), 'ground_z_m')

    raw_obstacles = doc['obstacles']
    if isinstance(raw_obstacles, (str, bytes)) or not isinstance(raw_obstacles, Sequence):
        raise chk.fail('obstacles', 'must be a list')
    specs = tuple(_parse_obstacle(chk, entry, f'obstacles[{i}]')
                  for i, entry in enumerate(raw_obstacles))
    obstacles = _pack(chk, specs)

    raw_tests = doc['tests']
    if isinstance(raw_tests, (str, bytes)) or not isinstance(raw_tests, Sequence):
        raise chk.fail('tests', 'must be a list')
    if not raw_tests:
        raise chk.fail('tests', 'must hold at least one test')
    tests = []
    seen_ids: dict[int, int] = {}
    for i, entry in enumerate(raw_tests):
        test = _parse_test(chk, entry, f'tests[{i}]', altitude_m, obstacles, ground_z_m)
        if test.id in seen_ids:
            raise chk.fail(f'tests[{i}].id',
                           f'duplicate test id {test.id} (also tests[{seen_ids[test.id]}])')
        seen_ids[test.id] = i
        tests.append(test)

    tags = _parse_tags(chk, doc.get('tags', {}))

    return Scenario(
        name=name,
        description=description,
        altitude_m=altitude_m,
        method=method,
        time_limit_s=time_limit_s,
        obstacles=obstacles,
        obstacle_specs=specs,
        tests=tuple(tests),
        source=source if isinstance(source, Path) else None,
        tags=tags,
        ground_z_m=ground_z_m,
    )


def _parse_tags(chk: _Checker, raw: Any) -> Mapping[str, str | int | float | bool]:
    if not isinstance(raw, Mapping):
        raise chk.fail('tags', f'must be a mapping, got {type(raw).__name__}')
    tags: dict[str, str | int | float | bool] = {}
    for key, value in raw.items():
        if not isinstance(key, str) or not _NAME_RE.match(key):
            raise chk.fail('tags', f'tag names must be words, got {key!r}')
        if isinstance(value, (bool, int, str)):
            tags[key] = value
        elif isinstance(value, float):
            tags[key] = chk.number(value, _join('tags', key))
        else:
            raise chk.fail(_join('tags', key),
                           f'must be a string, number or boolean, got {type(value).__name__}')
    return MappingProxyType(tags)


def _parse_obstacle(chk: _Checker, entry: Any, path: str) -> Mapping[str, Any]:
    if not isinstance(entry, Mapping):
        raise chk.fail(path, f'must be a mapping, got {type(entry).__name__}')
    if 'type' not in entry:
        raise chk.fail(_join(path, 'type'), 'missing required key')
    kind = chk.string(entry['type'], _join(path, 'type'))
    if kind not in OBSTACLE_TYPES:
        raise chk.fail(_join(path, 'type'),
                       f'unknown obstacle type {kind!r} (one of: {", ".join(OBSTACLE_TYPES)})')
    required, optional = _OBSTACLE_FIELDS[kind]
    chk.mapping(entry, path, ('type',) + required, optional + ('velocity',))
    spec: dict[str, Any] = {'type': kind}

    def at(key: str) -> str:
        return _join(path, key)

    if kind in ('cylinder', 'sphere'):
        spec['center'] = chk.vector(entry['center'], at('center'), (2,) if kind == 'cylinder'
                                    else (3,))
        radius = chk.number(entry['radius'], at('radius'))
        if radius < 0.0:
            raise chk.fail(at('radius'), 'must be finite and >= 0')
        spec['radius'] = radius
    if kind == 'box':
        spec['center'] = chk.vector(entry['center'], at('center'), (3,))
        size = chk.vector(entry['size'], at('size'), (3,))
        if min(size) <= 0.0:
            raise chk.fail(at('size'), 'edge lengths must be > 0')
        spec['size'] = size
        spec['yaw'] = chk.number(entry.get('yaw', 0.0), at('yaw'))
    if kind == 'prism':
        raw = entry['vertices']
        if isinstance(raw, (str, bytes)) or not isinstance(raw, Sequence) or len(raw) < 3:
            raise chk.fail(at('vertices'), 'must be a list of at least 3 [x, y] points')
        spec['vertices'] = tuple(chk.vector(v, f'{at("vertices")}[{i}]', (2,))
                                 for i, v in enumerate(raw))
    if kind in ('cylinder', 'prism'):
        z_min = chk.number(entry['z_min'], at('z_min')) if 'z_min' in entry else -math.inf
        z_max = chk.number(entry['z_max'], at('z_max')) if 'z_max' in entry else math.inf
        if z_max <= z_min:
            raise chk.fail(at('z_max'), f'must be > z_min ({z_min:g}), got {z_max:g}')
        spec['z_min'] = z_min
        spec['z_max'] = z_max
    spec['velocity'] = (chk.vector(entry['velocity'], at('velocity'), (3,))
                        if 'velocity' in entry else (0.0, 0.0, 0.0))

    # The geometry module has the last word (e.g. on self-intersecting polygons).
    try:
        build_obstacle(spec)
    except ValueError as exc:
        raise chk.fail(path, str(exc)) from exc
    return MappingProxyType(spec)


def build_obstacle(spec: Mapping[str, Any]) -> ObstacleSpec:
    """One ``apf_msgs_py.core.obstacles`` spec from a validated, normalised entry."""
    kind = spec['type']
    velocity = spec['velocity']
    if kind == 'cylinder':
        return cylinder(spec['center'], spec['radius'], z_min_m=spec['z_min'],
                        z_max_m=spec['z_max'], velocity=velocity)
    if kind == 'sphere':
        return sphere(spec['center'], spec['radius'], velocity=velocity)
    if kind == 'box':
        return box(spec['center'], spec['size'], yaw_rad=spec['yaw'], velocity=velocity)
    return prism(spec['vertices'], spec['z_min'], spec['z_max'], velocity=velocity)


def _pack(chk: _Checker, specs: Sequence[Mapping[str, Any]]) -> ObstacleSet:
    try:
        return ObstacleSet.of([build_obstacle(spec) for spec in specs])
    except ValueError as exc:
        raise chk.fail('obstacles', str(exc)) from exc


def _parse_points(chk: _Checker, entry: Mapping[str, Any], path: str, altitude_m: float,
                  obstacles: ObstacleSet, ground_z_m: float) -> dict[str, np.ndarray]:
    """The validated ``start`` and ``goal`` of a test or of one of its vehicles."""
    points = {}
    for key in ('start', 'goal'):
        xyz = chk.vector(entry[key], _join(path, key), (2, 3))
        if len(xyz) == 2:
            xyz = (*xyz, altitude_m)
        point = np.array(xyz, dtype=np.float64)
        point.setflags(write=False)
        if point[2] < ground_z_m:
            raise chk.fail(_join(path, key), f'z {point[2]:g} m lies below the ground at '
                           f'ground_z_m={ground_z_m:g} m')
        _check_free(chk, point, _join(path, key), obstacles)
        points[key] = point
    return points


def _parse_test(chk: _Checker, entry: Any, path: str, altitude_m: float,
                obstacles: ObstacleSet, ground_z_m: float) -> ScenarioTest:
    if isinstance(entry, Mapping) and 'vehicles' in entry:
        chk.mapping(entry, path, _SWARM_TEST_REQUIRED, _TEST_OPTIONAL)
    else:
        chk.mapping(entry, path, _TEST_REQUIRED, _TEST_OPTIONAL)
    test_id = chk.integer(entry['id'], _join(path, 'id'))
    vehicles: tuple[VehicleTask, ...] = ()
    if 'vehicles' in entry:
        vehicles = _parse_vehicles(chk, entry['vehicles'], _join(path, 'vehicles'), altitude_m,
                                   obstacles, ground_z_m)
        points = {'start': vehicles[0].start, 'goal': vehicles[0].goal}
    else:
        points = _parse_points(chk, entry, path, altitude_m, obstacles, ground_z_m)
    reached = entry.get('paper_reached')
    if reached is not None and not isinstance(reached, bool):
        raise chk.fail(_join(path, 'paper_reached'),
                       f'must be true, false or null, got {reached!r}')
    return ScenarioTest(id=test_id, start=points['start'], goal=points['goal'],
                        paper_reached=reached, vehicles=vehicles)


def _parse_vehicles(chk: _Checker, raw: Any, path: str, altitude_m: float,
                    obstacles: ObstacleSet, ground_z_m: float) -> tuple[VehicleTask, ...]:
    if isinstance(raw, (str, bytes)) or not isinstance(raw, Sequence):
        raise chk.fail(path, 'must be a list')
    if not raw:
        raise chk.fail(path, 'must hold at least one vehicle')
    out: list[VehicleTask] = []
    for i, entry in enumerate(raw):
        at = f'{path}[{i}]'
        chk.mapping(entry, at, _VEHICLE_KEYS)
        points = _parse_points(chk, entry, at, altitude_m, obstacles, ground_z_m)
        for key in _VEHICLE_KEYS:
            for k, other in enumerate(out):
                gap = float(np.linalg.norm(points[key] - getattr(other, key)))
                if gap <= MIN_VEHICLE_SPACING_M:
                    raise chk.fail(_join(at, key), f'{gap:.3g} m from vehicles[{k}].{key}: '
                                   f'vehicles must lie more than {MIN_VEHICLE_SPACING_M:g} m '
                                   'apart')
        out.append(VehicleTask(points['start'], points['goal']))
    return tuple(out)


def _check_free(chk: _Checker, point: np.ndarray, path: str, obstacles: ObstacleSet) -> None:
    """Reject a point inside or on an obstacle (initial positions of moving obstacles)."""
    k = containing_obstacle(obstacles, point)
    if k >= 0:
        raise chk.fail(path, f'{point.tolist()} is inside or on obstacles[{k}]')


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file.

    Raises:
        OSError: the file cannot be read.
        ValueError: the file is not valid YAML or not a valid scenario (message names the file).
    """
    path = Path(path)
    text = path.read_text(encoding='utf-8')
    try:
        doc = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ValueError(f'{path}: invalid YAML: {exc}') from exc
    return parse_scenario(doc, source=path)


def scenario_dir() -> Path:
    """The folder holding the built-in scenario files.

    The installed ``share/quad_sim/scenarios`` when ``ament_index_python`` finds the package,
    else ``src/quad_sim/scenarios`` in the source tree this module lives in.
    """
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory('quad_sim')) / 'scenarios'
        if installed.is_dir():
            return installed
    except (ImportError, LookupError, OSError, ValueError):  # not installed or no ROS env
        pass
    return Path(__file__).resolve().parents[2] / 'scenarios'


def builtin_names() -> list[str]:
    """Names of the built-in scenarios (file stems in ``scenario_dir()``), sorted."""
    return sorted(p.stem for p in scenario_dir().glob('*.yaml'))


def builtin_scenario(name: str) -> Scenario:
    """Load a built-in scenario by name, e.g. ``'table_viii'`` or ``'demo'``.

    Raises:
        ValueError: no built-in scenario has that name.
    """
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f'name: not a scenario name: {name!r}')
    path = scenario_dir() / f'{name}.yaml'
    if not path.is_file():
        raise ValueError(
            f'name: no built-in scenario {name!r} (available: {", ".join(builtin_names())})')
    return load_scenario(path)


def paper_suite() -> list[Scenario]:
    """The scenarios of the paper's Tables I-VIII, in order."""
    return [builtin_scenario(name) for name in PAPER_TABLES]


def swarm_suite() -> list[Scenario]:
    """The built-in multi-vehicle scenarios (``SWARM_SCENARIOS``), in order."""
    return [builtin_scenario(name) for name in SWARM_SCENARIOS]


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The scenario as a plain document that ``parse_scenario`` accepts (3-D points)."""
    obstacles = []
    for spec in scenario.obstacle_specs:
        entry: dict[str, Any] = {}
        for key, value in spec.items():
            if key in ('z_min', 'z_max') and math.isinf(value):
                continue
            if key == 'velocity' and not any(value):
                continue
            if key == 'vertices':
                value = [list(v) for v in value]
            elif isinstance(value, tuple):
                value = list(value)
            entry[key] = value
        obstacles.append(entry)
    tests = []
    for test in scenario.tests:
        entry = {'id': test.id}
        if test.vehicles:
            entry['vehicles'] = [{'start': v.start.tolist(), 'goal': v.goal.tolist()}
                                 for v in test.vehicles]
        else:
            entry.update(start=test.start.tolist(), goal=test.goal.tolist())
        if test.paper_reached is not None:
            entry['paper_reached'] = test.paper_reached
        tests.append(entry)
    doc: dict[str, Any] = {
        'name': scenario.name,
        'description': scenario.description,
        'altitude_m': scenario.altitude_m,
        'method': scenario.method,
        'time_limit_s': scenario.time_limit_s,
        'obstacles': obstacles,
        'tests': tests,
    }
    if scenario.tags:
        doc['tags'] = dict(scenario.tags)
    if scenario.ground_z_m != DEFAULT_GROUND_Z_M:  # (documents of a default ground unchanged)
        doc['ground_z_m'] = scenario.ground_z_m
    return doc


def scenario_to_yaml(scenario: Scenario) -> str:
    """The scenario as YAML text; ``parse_scenario(yaml.safe_load(text))`` gives it back."""
    return yaml.safe_dump(scenario_to_dict(scenario), sort_keys=False, default_flow_style=None)


def obstacle_geometry(scenario: Scenario) -> list[ObstacleSpec]:
    """The scenario's obstacles as geometry specs, in file order (for publishing as markers)."""
    return [build_obstacle(spec) for spec in scenario.obstacle_specs]
