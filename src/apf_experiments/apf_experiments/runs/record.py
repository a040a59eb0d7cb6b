"""The run record: what one flight of an experiment left behind, as it is written to JSON.

``scripts/experiments.py`` writes one model's runs as::

    {"suite": str, "backend": str, "model": str, "runs": [RUN, ...]}

and the random suite adds ``"seed": int, "count": int`` after ``runs``. Each ``RUN`` is a
:class:`RunRecord` in :data:`PAPER_KEYS` order; a random world's run adds :data:`RANDOM_KEYS`
after them; every run ends with :data:`CRASH_KEYS` (``ground_impact_m_s``: the vertical speed,
m/s, of the ground impact that crashed the flight, null when it did not crash on the ground).
Documents written before that key are read as runs without a crash.

A multi-vehicle run (a test with ``vehicles``) carries the same keys for the flight as a whole
(``reached``: every vehicle reached; ``outcome``: REACHED only if every vehicle reached with no
collision of either kind, COLLIDED for an obstacle or an agent collision; ``collided``: some
vehicle came within its radius of an obstacle; ``time_to_goal_s``: the last arrival;
``final_distance_m``: the farthest from its goal; ``path_length_m``: all the vehicles' paths
together; ``min_clearance_m``: the lowest over the vehicles; ``start``, ``goal`` and a random
world's ``final_position``: the first vehicle's; ``escape_plans``: all vehicles' together;
``ground_impact_m_s``: the hardest impact), then :data:`SWARM_KEYS` before
``ground_impact_m_s``: ``vehicles`` (N), ``min_separation_m`` (the closest centre-to-centre
distance of any pair at any time, m), ``agent_collided`` (``min_separation_m`` below twice the
vehicle radius) and ``per_vehicle``, a list of N objects with :data:`VEHICLE_KEYS`.
``outcome`` is an :class:`apf_msgs_py.core.progress.Outcome` value, or
:data:`ERROR` when a ROS graph could not fly the test. ``min_clearance_m`` is null only in a
world without obstacles (where it is infinite), ``final_distance_m`` only after an ERROR.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
from types import MappingProxyType
from typing import Any

from apf_msgs_py.core.progress import Outcome

SUITE_PAPER = 'paper'
"""Record suite of a test of the paper's tables or of a scenario file: :data:`PAPER_KEYS`."""
SUITE_RANDOM = 'random'
"""Record suite of a random world's test: :data:`PAPER_KEYS` then :data:`RANDOM_KEYS`."""
RECORD_SUITES = (SUITE_PAPER, SUITE_RANDOM)

ERROR = 'ERROR'
"""The outcome of a test that a ROS graph could not fly."""
OUTCOME_NAMES = (*(o.value for o in Outcome), ERROR)

PAPER_KEYS = ('scenario', 'test', 'method', 'start', 'goal', 'paper_reached', 'reached',
              'outcome', 'time_to_goal_s', 'final_distance_m', 'path_length_m',
              'min_clearance_m', 'collided')
RANDOM_KEYS = ('index', 'category', 'density', 'moving', 'escape_plans', 'final_position')
CRASH_KEYS = ('ground_impact_m_s',)
"""Keys after all the others in every run (added with the ground; optional when reading)."""
SWARM_KEYS = ('vehicles', 'min_separation_m', 'agent_collided', 'per_vehicle')
"""Keys of a multi-vehicle run, after the paper (and random) keys, before :data:`CRASH_KEYS`."""
VEHICLE_KEYS = ('reached', 'outcome', 'time_to_goal_s', 'path_length_m', 'min_clearance_m')
"""Keys of each entry of a multi-vehicle run's ``per_vehicle``."""
SUITE_SWARM = 'swarm'
"""The suite of ``experiments.py --suite swarm`` documents (its runs are paper-suite or
random-suite records with :data:`SWARM_KEYS`)."""

Vec3 = tuple[float, float, float]


def finite_or_none(value: float | None) -> float | None:
    """``value`` as a float, None for None, NaN or an infinity (JSON has no infinity)."""
    return None if value is None or not math.isfinite(value) else float(value)


def vec3(values: Sequence[float]) -> Vec3:
    """Three floats as a tuple (ValueError for any other length)."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


@dataclass(frozen=True)
class VehicleRun:
    """One vehicle of a multi-vehicle run (SI units)."""

    reached: bool
    outcome: str
    """Its own outcome (an ``Outcome`` value; COLLIDED for obstacles only)."""
    time_to_goal_s: float | None
    path_length_m: float
    min_clearance_m: float | None

    def to_json(self) -> dict[str, Any]:
        return {'reached': self.reached, 'outcome': self.outcome,
                'time_to_goal_s': self.time_to_goal_s, 'path_length_m': self.path_length_m,
                'min_clearance_m': self.min_clearance_m}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> VehicleRun:
        if tuple(data) != VEHICLE_KEYS:
            raise ValueError(f'a per_vehicle entry has the keys {list(VEHICLE_KEYS)}, got '
                             f'{list(data)}')
        return cls(reached=bool(data['reached']), outcome=str(data['outcome']),
                   time_to_goal_s=finite_or_none(data['time_to_goal_s']),
                   path_length_m=float(data['path_length_m']),
                   min_clearance_m=finite_or_none(data['min_clearance_m']))


@dataclass(frozen=True)
class RunRecord:
    """One flight of a test (SI units; positions in the world ENU frame, m)."""

    suite: str
    """:data:`SUITE_PAPER` or :data:`SUITE_RANDOM`: which keys the JSON carries."""
    scenario: str
    test: int
    method: str
    start: Vec3
    goal: Vec3
    paper_reached: bool | None
    reached: bool
    outcome: str
    """An ``Outcome`` value or :data:`ERROR`."""
    time_to_goal_s: float | None
    final_distance_m: float | None
    path_length_m: float
    min_clearance_m: float | None
    collided: bool
    index: int | None = None
    """Random suite: the world's index in its seed's sequence."""
    category: str | None = None
    """Random suite: the world's category (``apf_experiments.worlds.generator.CATEGORIES``)."""
    density: float | None = None
    """Random suite: the fraction of the world volume inside obstacles."""
    moving: bool | None = None
    """Random suite: whether the world has moving obstacles."""
    escape_plans: int | None = None
    """Random suite: the robust method's grid searches (0 for the other methods; None when the
    ROS graph does not say)."""
    final_position: Vec3 | None = None
    """Random suite: where the flight ended (None after an ERROR)."""
    ground_impact_m_s: float | None = None
    """Vertical speed of the ground impact that crashed the flight, m/s; None when it did not
    crash on the ground (a CRASHED run with None left the physical states instead)."""
    vehicles: int | None = None
    """Multi-vehicle run: the number of vehicles (None: a single-vehicle run, no
    :data:`SWARM_KEYS`)."""
    min_separation_m: float | None = None
    """Multi-vehicle run: closest centre-to-centre distance of any pair at any time, m."""
    agent_collided: bool | None = None
    """Multi-vehicle run: ``min_separation_m`` below twice the vehicle radius."""
    per_vehicle: tuple[VehicleRun, ...] | None = None
    """Multi-vehicle run: each vehicle's own figures, in the test's order."""
    _mapping: Mapping[str, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.suite not in RECORD_SUITES:
            raise ValueError(f'run record suite must be one of {RECORD_SUITES}, got '
                             f'{self.suite!r}')
        if self.outcome not in OUTCOME_NAMES:
            raise ValueError(f'run record outcome must be one of {OUTCOME_NAMES}, got '
                             f'{self.outcome!r}')
        if self.suite == SUITE_RANDOM and (self.index is None or self.category is None
                                           or self.density is None or self.moving is None):
            raise ValueError('a random-suite run record needs index, category, density and '
                             'moving')
        if self.vehicles is not None and (self.agent_collided is None
                                          or self.per_vehicle is None
                                          or len(self.per_vehicle) != self.vehicles):
            raise ValueError('a multi-vehicle run record needs agent_collided and one '
                             'per_vehicle entry per vehicle')
        object.__setattr__(self, '_mapping', MappingProxyType(self.to_json()))

    @property
    def is_swarm(self) -> bool:
        """A multi-vehicle run (it carries :data:`SWARM_KEYS`)."""
        return self.vehicles is not None

    @property
    def succeeded(self) -> bool:
        """Reached the goal without a collision (the outcome is ``Outcome.REACHED``)."""
        return self.outcome == Outcome.REACHED.value

    def as_mapping(self) -> Mapping[str, Any]:
        """A read-only view of :meth:`to_json` (for the figures of
        ``apf_experiments.runs.scores``, which read records as mappings)."""
        return self._mapping

    def to_json(self) -> dict[str, Any]:
        """The JSON object of this run, keys in the schema's order."""
        doc: dict[str, Any] = {
            'scenario': self.scenario,
            'test': self.test,
            'method': self.method,
            'start': list(self.start),
            'goal': list(self.goal),
            'paper_reached': self.paper_reached,
            'reached': self.reached,
            'outcome': self.outcome,
            'time_to_goal_s': self.time_to_goal_s,
            'final_distance_m': self.final_distance_m,
            'path_length_m': self.path_length_m,
            'min_clearance_m': self.min_clearance_m,
            'collided': self.collided,
        }
        if self.suite == SUITE_RANDOM:
            doc.update({
                'index': self.index,
                'category': self.category,
                'density': self.density,
                'moving': self.moving,
                'escape_plans': self.escape_plans,
                'final_position': None if self.final_position is None
                else list(self.final_position),
            })
        if self.vehicles is not None:
            doc.update({
                'vehicles': self.vehicles,
                'min_separation_m': self.min_separation_m,
                'agent_collided': self.agent_collided,
                'per_vehicle': [v.to_json() for v in self.per_vehicle or ()],
            })
        doc['ground_impact_m_s'] = self.ground_impact_m_s
        return doc

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RunRecord:
        """The record of a JSON run object; its keys say its suite (ValueError for any other
        key set)."""
        keys = tuple(data)
        if keys[-len(CRASH_KEYS):] == CRASH_KEYS:
            keys = keys[:-len(CRASH_KEYS)]
        swarm: dict[str, Any] = {}
        if keys[-len(SWARM_KEYS):] == SWARM_KEYS:
            keys = keys[:-len(SWARM_KEYS)]
            swarm = {'vehicles': int(data['vehicles']),
                     'min_separation_m': finite_or_none(data['min_separation_m']),
                     'agent_collided': bool(data['agent_collided']),
                     'per_vehicle': tuple(VehicleRun.from_json(v)
                                          for v in data['per_vehicle'])}
        if keys == PAPER_KEYS:
            suite = SUITE_PAPER
        elif keys == PAPER_KEYS + RANDOM_KEYS:
            suite = SUITE_RANDOM
        else:
            raise ValueError(f'a run has the keys {list(PAPER_KEYS)}, with a random world\'s '
                             f'{list(RANDOM_KEYS)} after them, a multi-vehicle run\'s '
                             f'{list(SWARM_KEYS)} after those, then {list(CRASH_KEYS)}; got '
                             f'{list(data)}')
        extra: dict[str, Any] = {}
        if suite == SUITE_RANDOM:
            final = data['final_position']
            extra = {'index': int(data['index']), 'category': str(data['category']),
                     'density': float(data['density']), 'moving': bool(data['moving']),
                     'escape_plans': None if data['escape_plans'] is None
                     else int(data['escape_plans']),
                     'final_position': None if final is None else vec3(final)}
        return cls(
            suite=suite, scenario=str(data['scenario']), test=int(data['test']),
            method=str(data['method']), start=vec3(data['start']), goal=vec3(data['goal']),
            paper_reached=None if data['paper_reached'] is None else bool(data['paper_reached']),
            reached=bool(data['reached']), outcome=str(data['outcome']),
            time_to_goal_s=finite_or_none(data['time_to_goal_s']),
            final_distance_m=finite_or_none(data['final_distance_m']),
            path_length_m=float(data['path_length_m']),
            min_clearance_m=finite_or_none(data['min_clearance_m']),
            collided=bool(data['collided']),
            ground_impact_m_s=finite_or_none(data.get('ground_impact_m_s')), **extra, **swarm)


@dataclass(frozen=True)
class RunsDocument:
    """One model's runs on one backend, as the JSON file holds them."""

    suite: str
    """The suite flown: ``paper``, ``random``, ``swarm`` or ``custom`` (scenario files)."""
    backend: str
    model: str
    runs: tuple[RunRecord, ...]
    seed: int | None = None
    """Random suite (and swarm suite with random worlds): the generator seed."""
    count: int | None = None
    """Random suite (and swarm suite with random worlds): the number of worlds."""
    perception: str = 'truth'
    """What the planner flew on: ``truth`` (the shapes) or ``lidar`` (the simulated sensor and
    the local map, :mod:`apf_experiments.sim.perception`)."""

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {'suite': self.suite, 'backend': self.backend,
                               'model': self.model, 'runs': [r.to_json() for r in self.runs]}
        if self.suite == SUITE_RANDOM or (self.suite == SUITE_SWARM and self.seed is not None):
            doc.update(seed=self.seed, count=self.count)
        doc['perception'] = self.perception
        return doc

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> RunsDocument:
        """ValueError (or KeyError, TypeError) for a document that is not runs JSON."""
        runs = tuple(RunRecord.from_json(r) for r in data['runs'])
        return cls(suite=str(data['suite']), backend=str(data['backend']),
                   model=str(data['model']), runs=runs, seed=data.get('seed'),
                   count=data.get('count'), perception=str(data.get('perception', 'truth')))

    def write(self, path: Path) -> None:
        """The document as JSON (one space indent, no NaN), parent folders made."""
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_json(), indent=1, allow_nan=False) + '\n',
                        encoding='utf-8')

    @classmethod
    def read(cls, path: Path) -> RunsDocument:
        """OSError for an unreadable file, ValueError for one that is not runs JSON."""
        try:
            return cls.from_json(json.loads(path.read_text(encoding='utf-8')))
        except (KeyError, TypeError) as exc:
            raise ValueError(f'not a runs document: {exc}') from exc
