"""What an experiment flies: rows (a test of a scenario with its method) of the paper suite,
scenario files or seeded random worlds, and how each becomes a :class:`RunRecord`.

Also the paper's own labels of its Tables I-VIII (line colours, figure numbers) and the titles the
reports give methods and models.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from apf_experiments.runs.progress_bar import ProgressBar
from apf_experiments.runs.record import (
    SUITE_PAPER,
    SUITE_RANDOM,
    RunRecord,
    VehicleRun,
    finite_or_none,
    vec3,
)
from apf_experiments.worlds.cache import cached_world
from apf_experiments.worlds.swarm import random_swarm_world
from quad_sim.core.scenario import (
    Scenario,
    ScenarioTest,
    load_scenario,
    paper_suite,
    scenario_to_yaml,
    swarm_suite,
)

SUITES = ('paper', 'random', 'swarm')
"""The built-in suites (``custom`` is a list of scenario files)."""

PAPER_COLOURS: dict[str, tuple[str, ...]] = {
    'table_i': ('Green', 'Blue', 'Red', 'Purple', 'Cyan', 'Yellow'),
    'table_ii': ('Red', 'Yellow', 'Blue', 'Green', 'Purple', 'Cyan'),
    'table_iii': ('Green', 'Purple', 'Blue', 'Yellow', 'Red', 'Cyan'),
    'table_iv': ('Red', 'Yellow', 'Blue', 'Green', 'Purple', 'Cyan'),
    'table_v': ('Green', 'Purple', 'Blue', 'Yellow', 'Red', 'Cyan'),
    'table_vi': ('Yellow', 'Blue', 'Purple', 'Green', 'Red', 'Cyan'),
    'table_vii': ('Yellow', 'Blue', 'Purple', 'Green', 'Red', 'Cyan'),
    'table_viii': ('Yellow', 'Blue', 'Purple', 'Green', 'Red', 'Cyan'),
}
"""Line colours of the paper's Tables I-VIII, by test id (the tables print them beside each
row)."""
PAPER_FIGURES = {
    'table_i': 13, 'table_ii': 14, 'table_iii': 15, 'table_iv': 16,
    'table_v': 17, 'table_vi': 18, 'table_vii': 19, 'table_viii': 20,
}
"""The paper's figure of each table's flights."""
METHOD_TITLES = {
    'khatib': 'Khatib', 'virtual': 'virtual force', 'virtual_printed': 'virtual force (printed)',
    'new': 'New APF', 'robust': 'robust',
}
MODEL_TITLES = {'6dof': '6-DOF', 'point': 'point'}


class UsageError(Exception):
    """A problem with the arguments or a scenario file (a program's exit code 2)."""


def is_random_world(scenario: Scenario) -> bool:
    """Whether ``scenario`` came from the random world generator (its tags say so)."""
    return scenario.tags.get('generator') == 'random'


def table_title(name: str) -> str:
    """``table_iv`` -> ``Table IV``; other names unchanged."""
    head, _, tail = name.partition('_')
    return f'Table {tail.upper()}' if head == 'table' and tail else name


@dataclass(frozen=True)
class Row:
    """One flight to make: a test of a scenario with the method it is flown with."""

    scenario: Scenario
    test: ScenarioTest
    method: str

    @property
    def colour(self) -> str | None:
        """The paper's line colour of this test, if it is one of the paper's tables."""
        colours = PAPER_COLOURS.get(self.scenario.name)
        if colours is None or not 1 <= self.test.id <= len(colours):
            return None
        return colours[self.test.id - 1]

    @property
    def record_suite(self) -> str:
        """The suite of this row's run record: random for a generated world, else paper."""
        return SUITE_RANDOM if is_random_world(self.scenario) else SUITE_PAPER

    def record(self, *, reached: bool, outcome: str, time_to_goal_s: float | None,
               final_distance_m: float | None, path_length_m: float,
               min_clearance_m: float | None, collided: bool, escape_plans: int | None = None,
               final_position: Sequence[float] | None = None,
               ground_impact_m_s: float | None = None, min_separation_m: float | None = None,
               agent_collided: bool | None = None,
               per_vehicle: Sequence[VehicleRun] | None = None) -> RunRecord:
        """The run record of a flight of this row (non-finite numbers become None; a random
        world's run also gets its tags, ``escape_plans`` and ``final_position``; a multi-vehicle
        test's run ``min_separation_m``, ``agent_collided`` and ``per_vehicle``, see
        :mod:`apf_experiments.runs.record`)."""
        extra: dict[str, object] = {}
        if self.record_suite == SUITE_RANDOM:
            tags = self.scenario.tags
            extra = {
                'index': int(tags['index']), 'category': str(tags['category']),
                'density': float(tags['density']), 'moving': bool(tags['moving']),
                'escape_plans': None if escape_plans is None else int(escape_plans),
                'final_position': None if final_position is None else vec3(final_position),
            }
        if self.test.is_swarm:
            extra.update(vehicles=len(self.test.vehicles),
                         min_separation_m=finite_or_none(min_separation_m),
                         agent_collided=bool(agent_collided),
                         per_vehicle=tuple(per_vehicle or ()))
        return RunRecord(
            suite=self.record_suite, scenario=self.scenario.name, test=int(self.test.id),
            method=self.method, start=vec3(self.test.start), goal=vec3(self.test.goal),
            paper_reached=self.test.paper_reached, reached=bool(reached), outcome=str(outcome),
            time_to_goal_s=finite_or_none(time_to_goal_s),
            final_distance_m=finite_or_none(final_distance_m),
            path_length_m=float(path_length_m), min_clearance_m=finite_or_none(min_clearance_m),
            collided=bool(collided), ground_impact_m_s=finite_or_none(ground_impact_m_s),
            **extra)  # type: ignore[arg-type]


def rows_of(scenarios: Sequence[Scenario], method: str | None = None) -> list[Row]:
    """Every test of every scenario, with ``method`` or else the scenario's own."""
    return [Row(s, t, method or s.method) for s in scenarios for t in s.tests]


def load_suite(suite: str | None, *, scenario_files: Sequence[Path] = (), seed: int | None = None,
               count: int | None = None) -> tuple[str, list[Scenario]]:
    """``(suite name, scenarios)``: the paper suite, ``count`` random worlds of ``seed``, or
    (``suite`` None) the scenario files as suite ``custom``; UsageError for an unreadable or
    invalid file."""
    if suite == 'random':
        if seed is None or count is None:
            raise UsageError('the random suite needs a seed and a count')
        return 'random', generate_worlds(seed, count)
    if suite == 'paper':
        return 'paper', list(paper_suite())
    if suite == 'swarm':
        if (seed is None) != (count is None):
            raise UsageError('the swarm suite\'s random worlds need both a seed and a count')
        worlds = generate_swarm_worlds(seed, count) if seed is not None and count else []
        return 'swarm', [*swarm_suite(), *worlds]
    scenarios = []
    for path in scenario_files:
        try:
            scenarios.append(load_scenario(path))
        except (OSError, ValueError) as exc:
            raise UsageError(str(exc)) from exc
    return 'custom', scenarios


def generate_worlds(seed: int, count: int) -> list[Scenario]:
    """Worlds ``0 .. count - 1`` of the random generator (through the world cache,
    :mod:`apf_experiments.worlds.cache`), with a progress bar."""
    bar = ProgressBar(count, 'random worlds ')
    worlds = []
    for k in range(count):
        worlds.append(cached_world(seed, k))
        bar.advance(1, str(worlds[-1].tags['category']))
    bar.close()
    return worlds


def generate_swarm_worlds(seed: int, count: int) -> list[Scenario]:
    """Multi-vehicle worlds ``0 .. count - 1`` of ``seed``, with a progress bar."""
    bar = ProgressBar(count, 'swarm worlds  ')
    worlds = []
    for k in range(count):
        worlds.append(random_swarm_world(seed, k))
        bar.advance(1, f'{len(worlds[-1].tests[0].vehicles)} vehicles')
    bar.close()
    return worlds


def write_world_files(scenarios: Sequence[Scenario], folder: Path) -> list[Scenario]:
    """Each scenario as ``folder/<name>.yaml``, read back (so each has a ``source`` file)."""
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for scenario in scenarios:
        path = folder / f'{scenario.name}.yaml'
        path.write_text(scenario_to_yaml(scenario), encoding='utf-8')
        out.append(load_scenario(path))
    return out
