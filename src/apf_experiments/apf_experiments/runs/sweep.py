"""Gain studies: every combination of a spec's planner parameters flown over a suite, on the Dask
engine of :mod:`apf_experiments.runs.distributed` (serial, local or a cluster: the same numbers).

A spec is a YAML mapping (unknown keys are an error)::

    method: robust            # any method (quad_sim.core.scenario.METHODS)
    model: 6dof               # 6dof | point
    suite: random             # random | paper
    seed: 1                   # random suite only
    count: 200                # worlds (random suite only)
    grid:                     # planner ROS parameter names, each with its values
      apf.influence_radius_m: [2.0, 3.0, 4.0]
      apf.robust_safety_radius_m: [0.6, 0.68]
    random:                   # optional: random search beside the grid
      samples: 8              # combinations drawn
      seed: 7                 # their random stream
      ranges:                 # planner ROS parameter names, each with [low, high]
        apf.new_repulsive_gain_m2_s: [0.1, 1.0]

The names are the planner node's ROS parameters that the in-process flights read: ``apf.*``
(:class:`apf_planner.core.params.ApfParams`) and ``progress.*``
(:class:`apf_msgs_py.core.progress.ProgressRule`), as in ``apf_planner/config/apf_planner.yaml``.
A value outside the range its ``param()`` declares is refused with that range, and so is a
combination the dataclass refuses (``apf.min_distance_m`` must stay below
``apf.influence_radius_m``). Every error is one line (:class:`SpecError`).

The combinations are the grid's product (in the order the spec names the parameters and lists
the values, the last parameter varying fastest), then the random samples (each parameter of
``ranges`` uniform in its range, rounded to 6 significant digits, from
``numpy.random.default_rng(seed)``); a parameter a combination does not set keeps its default.
Each combination flies every world (or every paper row) with the spec's method and model; the
worlds are the same for every combination (world ``k`` of ``seed``, generated with the default
gains).

Per combination: ``flights``, ``success_rate``, ``collision_rate``, ``median_time_to_goal_s``
and ``median_path_ratio`` (:func:`apf_experiments.runs.scores.summarize`: medians over the
successful flights, null when there are none) and ``pareto``: whether no other combination has
at least its success rate and at most its median time with one of the two strictly better (a
combination without a success counts as infinitely slow). ``best`` is chosen by :data:`BEST_RULE`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from apf_experiments.runs.distributed import Engine, FlightBlock, random_blocks, row_blocks
from apf_experiments.runs.scores import summarize
from apf_experiments.runs.suites import rows_of
from apf_msgs_py.core.parameters import ParameterValueError, coerce, declarations
from apf_msgs_py.core.progress import ProgressRule
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import METHODS, paper_suite

SPEC_KEYS = ('method', 'model', 'suite', 'seed', 'count', 'grid', 'random')
RANDOM_KEYS = ('samples', 'seed', 'ranges')
MODELS = ('6dof', 'point')
SUITES = ('random', 'paper')
PARAMETER_GROUPS: dict[str, type] = {'apf': ApfParams, 'progress': ProgressRule}
"""The planner node's parameter prefixes that in-process flights read, with their dataclasses
(the node's ``PARAMETERS`` table, ``apf_planner.node``, names the same)."""
BEST_RULE = ('the highest success rate among the combinations without a collision, then the '
             'shortest median time to goal, then the first in spec order (when every '
             'combination collides: the lowest collision rate first)')


class SpecError(ValueError):
    """A spec that cannot be flown; the message is one line naming the key."""


@dataclass(frozen=True)
class SweepSpec:
    method: str
    model: str
    suite: str
    seed: int | None
    count: int | None
    grid: tuple[tuple[str, tuple[float, ...]], ...]
    samples: int = 0
    random_seed: int = 0
    ranges: tuple[tuple[str, tuple[float, float]], ...] = ()

    def to_json(self) -> dict[str, Any]:
        doc: dict[str, Any] = {'method': self.method, 'model': self.model, 'suite': self.suite,
                               'seed': self.seed, 'count': self.count,
                               'grid': {n: list(v) for n, v in self.grid}}
        if self.samples:
            doc['random'] = {'samples': self.samples, 'seed': self.random_seed,
                             'ranges': {n: list(r) for n, r in self.ranges}}
        return doc


def declared(name: str) -> tuple[str, str, Any]:
    """``(group, field, Declaration)`` of planner parameter ``name``; SpecError if no such
    parameter is swept."""
    prefix, _, field = name.partition('.')
    cls = PARAMETER_GROUPS.get(prefix)
    if cls is None or not field:
        raise SpecError(f'{name!r} is not a planner parameter the flights read (sweepable: '
                        + ', '.join(f'{p}.*' for p in PARAMETER_GROUPS) + ')')
    for decl in declarations(cls):
        if decl.field == field:
            return prefix, field, decl
    known = ', '.join(d.full_name(prefix) for d in declarations(cls))
    raise SpecError(f'unknown planner parameter {name!r} (known: {known})')


def check_value(where: str, name: str, value: object) -> float:
    """``value`` as parameter ``name`` takes it; SpecError with the declared range if not."""
    _, _, decl = declared(name)
    try:
        return float(coerce(name, decl.kind, decl.spec, value))
    except ParameterValueError as exc:
        raise SpecError(f'{where}: {exc}') from None


def _int(doc: Mapping[str, Any], key: str, low: int) -> int:
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SpecError(f'{key} must be a whole number >= {low}, got {value!r}')
    return value


def parse_spec(doc: object) -> SweepSpec:
    """The spec of a loaded YAML document (SpecError for anything wrong)."""
    if not isinstance(doc, Mapping):
        raise SpecError('the spec must be a mapping of ' + ', '.join(SPEC_KEYS))
    unknown = [k for k in doc if k not in SPEC_KEYS]
    if unknown:
        raise SpecError(f'unknown spec key {unknown[0]!r} (keys: {", ".join(SPEC_KEYS)})')
    for key in ('method', 'model', 'suite'):
        if key not in doc:
            raise SpecError(f'the spec needs {key!r}')
    method, model, suite = doc['method'], doc['model'], doc['suite']
    if method not in METHODS:
        raise SpecError(f'method must be one of {", ".join(METHODS)}, got {method!r}')
    if model not in MODELS:
        raise SpecError(f'model must be one of {", ".join(MODELS)}, got {model!r}')
    if suite not in SUITES:
        raise SpecError(f'suite must be one of {", ".join(SUITES)}, got {suite!r}')
    seed = count = None
    if suite == 'random':
        for key in ('seed', 'count'):
            if key not in doc:
                raise SpecError(f'suite random needs {key!r}')
        seed, count = _int(doc, 'seed', 0), _int(doc, 'count', 1)
    elif 'seed' in doc or 'count' in doc:
        raise SpecError('seed and count go with suite random')
    grid_doc = doc.get('grid') or {}
    if not isinstance(grid_doc, Mapping):
        raise SpecError('grid must map planner parameter names to lists of values')
    grid = []
    for name, values in grid_doc.items():
        declared(str(name))
        if not isinstance(values, list) or not values:
            raise SpecError(f'grid {name}: give a non-empty list of values, got {values!r}')
        grid.append((str(name), tuple(check_value(f'grid {name}', str(name), v)
                                      for v in values)))
    samples, random_seed, ranges = 0, 0, []
    if 'random' in doc:
        block = doc['random']
        if not isinstance(block, Mapping):
            raise SpecError('random must be a mapping of ' + ', '.join(RANDOM_KEYS))
        extra = [k for k in block if k not in RANDOM_KEYS]
        if extra:
            raise SpecError(f'unknown key random.{extra[0]} (keys: {", ".join(RANDOM_KEYS)})')
        for key in RANDOM_KEYS:
            if key not in block:
                raise SpecError(f'random needs {key!r}')
        samples, random_seed = _int(block, 'samples', 1), _int(block, 'seed', 0)
        if not isinstance(block['ranges'], Mapping) or not block['ranges']:
            raise SpecError('random.ranges must map planner parameter names to [low, high]')
        for name, pair in block['ranges'].items():
            declared(str(name))
            if not isinstance(pair, list) or len(pair) != 2:
                raise SpecError(f'random.ranges {name}: give [low, high], got {pair!r}')
            lo, hi = (check_value(f'random.ranges {name}', str(name), v) for v in pair)
            if not lo < hi:
                raise SpecError(f'random.ranges {name}: low must be below high, got {pair!r}')
            ranges.append((str(name), (lo, hi)))
    if not grid and not samples:
        raise SpecError('the spec needs a grid or a random block')
    spec = SweepSpec(method=method, model=model, suite=suite, seed=seed, count=count,
                     grid=tuple(grid), samples=samples, random_seed=random_seed,
                     ranges=tuple(ranges))
    for params in combinations(spec):
        split(params)  # every combination must make valid gains
    return spec


def load_spec(path: Path) -> SweepSpec:
    try:
        doc = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as exc:
        raise SpecError(f'{path}: {" ".join(str(exc).split())}') from None
    return parse_spec(doc)


def combinations(spec: SweepSpec) -> list[dict[str, float]]:
    """The grid's product, then the random samples (see the module docstring)."""
    out: list[dict[str, float]] = []
    if spec.grid:
        names = [n for n, _ in spec.grid]
        for values in itertools.product(*(v for _, v in spec.grid)):
            out.append(dict(zip(names, values, strict=True)))
    if spec.samples:
        rng = np.random.default_rng(spec.random_seed)
        for _ in range(spec.samples):
            out.append({name: float(f'{rng.uniform(lo, hi):.6g}')
                        for name, (lo, hi) in spec.ranges})
    return out


def split(params: Mapping[str, float]) -> tuple[tuple[tuple[str, float], ...],
                                                 tuple[tuple[str, float], ...]]:
    """``(apf overrides, progress overrides)`` of a combination; SpecError if the gains it makes
    are refused as a whole."""
    groups: dict[str, list[tuple[str, float]]] = {p: [] for p in PARAMETER_GROUPS}
    for name, value in params.items():
        prefix, field, _ = declared(name)
        groups[prefix].append((field, value))
    for prefix, cls in PARAMETER_GROUPS.items():
        try:
            cls(**dict(groups[prefix]))
        except ValueError as exc:
            shown = ', '.join(f'{n}={v:g}' for n, v in params.items())
            raise SpecError(f'combination {shown}: {exc}') from None
    return tuple(groups['apf']), tuple(groups['progress'])


def blocks(spec: SweepSpec) -> tuple[list[dict[str, float]], list[list[FlightBlock]]]:
    """The combinations and, for each, its blocks (indices distinct across all of them)."""
    combos = combinations(spec)
    out: list[list[FlightBlock]] = []
    rows = rows_of(paper_suite(), spec.method) if spec.suite == 'paper' else []
    index = 0
    for params in combos:
        apf, rule = split(params)
        if spec.suite == 'random':
            assert spec.seed is not None and spec.count is not None
            these = random_blocks(spec.seed, spec.count, spec.model, spec.method, apf=apf,
                                  rule=rule, first_index=index)
        else:
            these = row_blocks(rows, spec.model, apf=apf, rule=rule, first_index=index)
        out.append(these)
        index += len(these)
    return combos, out


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def run_sweep(spec: SweepSpec, engine: Engine) -> dict[str, Any]:
    """Fly every combination on ``engine``; the result document (see the module docstring)."""
    combos, per_combo = blocks(spec)
    flat = [b for these in per_combo for b in these]
    results = {r.index: r for r in engine.run(flat, f'sweep {len(combos)} combinations')}
    entries = []
    for params, these in zip(combos, per_combo, strict=True):
        runs = [run for b in these for run in results[b.index].runs]
        summary = summarize(r.as_mapping() for r in runs)
        entries.append({
            'params': dict(params), 'flights': summary.flights,
            'success_rate': _finite(summary.success_rate),
            'collision_rate': _finite(summary.collision_rate),
            'median_time_to_goal_s': _finite(summary.median_time_to_goal_s),
            'median_path_ratio': _finite(summary.median_path_ratio),
            'pareto': False,
        })
    for entry, front in zip(entries, pareto_front(entries), strict=True):
        entry['pareto'] = front
    best = best_index(entries)
    return {'spec': spec.to_json(), 'combinations': entries,
            'best': {'index': best, **entries[best]}, 'best_rule': BEST_RULE}


def _time(entry: Mapping[str, Any]) -> float:
    t = entry['median_time_to_goal_s']
    return math.inf if t is None else float(t)


def _success(entry: Mapping[str, Any]) -> float:
    s = entry['success_rate']
    return 0.0 if s is None else float(s)


def pareto_front(entries: Sequence[Mapping[str, Any]]) -> list[bool]:
    """Whether each entry is on the front of success (higher) against median time (lower)."""
    out = []
    for e in entries:
        dominated = any(_success(o) >= _success(e) and _time(o) <= _time(e)
                        and (_success(o) > _success(e) or _time(o) < _time(e))
                        for o in entries)
        out.append(not dominated)
    return out


def best_index(entries: Sequence[Mapping[str, Any]]) -> int:
    """The index of the combination :data:`BEST_RULE` chooses."""
    def key(k: int) -> tuple[float, float, float, int]:
        e = entries[k]
        collisions = e['collision_rate'] or 0.0
        return (collisions, -_success(e), _time(e), k)

    return min(range(len(entries)), key=key)


def write_json(path: Path, doc: Mapping[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2) + '\n', encoding='utf-8')


def _num(value: float | None, fmt: str) -> str:
    return '-' if value is None else format(value, fmt)


def markdown(doc: Mapping[str, Any]) -> str:
    """The result document as a Markdown table (one row per combination)."""
    spec = doc['spec']
    entries = doc['combinations']
    names = list(dict.fromkeys(n for e in entries for n in e['params']))
    suite = (f'{spec["count"]} random worlds of seed {spec["seed"]}' if spec['suite'] == 'random'
             else 'the paper suite (48 rows)')
    lines = [f'# Gain sweep: {spec["method"]}, {spec["model"]}, {suite}', '',
             f'{len(entries)} combinations; best: #{doc["best"]["index"]}, by the rule: '
             f'{doc["best_rule"]}. Pareto: on the front of success against median time to '
             'goal.', '',
             '| # | ' + ' | '.join(f'`{n}`' for n in names)
             + ' | flights | success | collisions | median time to goal s | median path ratio '
             '| pareto |',
             '|---|' + '---|' * len(names) + '---|---|---|---|---|---|']
    for k, e in enumerate(entries):
        mark = ' (best)' if k == doc['best']['index'] else ''
        values = ' | '.join(format(e['params'][n], 'g') if n in e['params'] else 'default'
                            for n in names)
        lines.append(f'| {k}{mark} | {values} | {e["flights"]} | '
                     f'{_num(e["success_rate"], ".1%")} | {_num(e["collision_rate"], ".1%")} | '
                     f'{_num(e["median_time_to_goal_s"], ".2f")} | '
                     f'{_num(e["median_path_ratio"], ".3f")} | '
                     f'{"yes" if e["pareto"] else ""} |')
    return '\n'.join(lines) + '\n'


def plot(path: Path, doc: Mapping[str, Any]) -> None:
    """Success against median time to goal, the front joined and the best combination ringed."""
    from apf_experiments.plotting import pyplot

    plt = pyplot()
    entries = doc['combinations']
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    pts = [(k, _time(e), _success(e)) for k, e in enumerate(entries) if math.isfinite(_time(e))]
    ax.scatter([t for _, t, _ in pts], [100 * s for _, _, s in pts], color='tab:blue',
               label='combination')
    front = sorted((t, s) for k, t, s in pts if entries[k]['pareto'])
    if front:
        ax.plot([t for t, _ in front], [100 * s for _, s in front], '-o', color='tab:red',
                label='Pareto front')
    best = doc['best']
    if best['median_time_to_goal_s'] is not None:
        ax.scatter([best['median_time_to_goal_s']], [100 * _success(best)], s=200,
                   facecolors='none', edgecolors='black', label=f'best (#{best["index"]})')
    for k, t, s in pts:
        ax.annotate(str(k), (t, 100 * s), textcoords='offset points', xytext=(4, 4),
                    fontsize=7)
    ax.set_xlabel('median time to goal, s (successful flights)')
    ax.set_ylabel('success rate, %')
    spec = doc['spec']
    ax.set_title(f'sweep: {spec["method"]}, {spec["model"]}, {spec["suite"]} suite')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches='tight')
    plt.close(fig)
