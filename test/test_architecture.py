"""The layers run one way: every import under ``src/`` and ``scripts/`` points down.

From the floor up (docs/architecture.md):

0. ``apf_msgs_py.core``: shared geometry, the vehicle and state layouts, the progress rule, the
   loop rates (numpy + numba). Imports nothing of the project but itself.
1. ``apf_msgs_py``: the interface contract (names, QoS, frames, conversions, node plumbing).
   Imports only itself.
2. ``apf_planner``, ``quad_controller``, ``quad_sim``: the algorithms and their thin nodes. Each
   imports the contract and itself, never one of the other two. Their ``core`` subpackages import
   only ``apf_msgs_py.core`` and their own core.
3. ``apf_experiments``: what composes them, in rooms that import one way too (``ROOMS``, lowest
   first: a room imports its own modules, the rooms below it and the package's top-level
   modules). ``sim`` and ``worlds`` are cores (they import only cores); only ``graph`` imports
   ROS.
4. ``scripts/``: programs over all of the above.

Every import counts, function-local ones included. ``core`` modules also import no ROS at all.
No module imports another module's private (``_``-prefixed) name.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Iterator
import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = ('apf_msgs_py', 'apf_planner', 'quad_controller', 'quad_sim', 'apf_experiments',
           'apf_view')
ALGORITHMS = ('apf_planner', 'quad_controller', 'quad_sim', 'apf_view')
ROOMS = ('sim', 'worlds', 'runs', 'reports', 'graph', 'perf')
"""The rooms of ``apf_experiments``, lowest first."""
CORE_ROOMS = ('sim', 'worlds')
"""Rooms of ``apf_experiments`` that are cores: numpy and numba only, cores below them."""
ROS_ROOMS = ('graph',)
"""The one room of ``apf_experiments`` that uses ROS."""
FLOOR = ('apf_experiments', 'apf_experiments.plotting')
"""The top-level modules of ``apf_experiments``, which every room may import; the rest is in
rooms."""
ROS_ROOTS = frozenset({'rclpy', 'rcl_interfaces', 'rosidl_runtime_py', 'builtin_interfaces',
                       'std_msgs', 'geometry_msgs', 'nav_msgs', 'sensor_msgs',
                       'visualization_msgs', 'diagnostic_msgs', 'rosgraph_msgs', 'std_srvs',
                       'lifecycle_msgs'})


def imports_of(source: str) -> Iterator[str]:
    """Every absolute module an import statement in ``source`` names (at any depth)."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                raise ValueError(f'relative import of {node.module!r}: write it absolute')
            if node.module:
                yield node.module
                # 'from pkg import module' names the module too.
                for alias in node.names:
                    yield f'{node.module}.{alias.name}'


def _is_under(module: str, package: str) -> bool:
    return module == package or module.startswith(package + '.')


def allowed(importer: str, imported: str) -> bool:
    """Whether module ``importer`` may import ``imported`` (dotted names; ``importer`` is
    ``scripts.NAME`` for a script)."""
    if imported.split('.')[0] not in PROJECT:
        if imported.split('.')[0] not in ROS_ROOTS:
            return True
        return not _is_core(importer) and (importer.split('.')[0] != 'apf_experiments'
                                           or room_of(importer) in ROS_ROOMS)
    if importer.startswith('scripts.'):
        return True
    top = importer.split('.')[0]
    if top == 'apf_experiments':
        if _is_core(importer) and not _is_core(imported):
            return False
        if imported.split('.')[0] != 'apf_experiments':
            return True
        return _room_rank(room_of(imported)) <= _room_rank(room_of(importer))
    if top == 'apf_msgs_py':
        if _is_under(importer, 'apf_msgs_py.core'):
            return _is_under(imported, 'apf_msgs_py.core')
        return _is_under(imported, 'apf_msgs_py')
    if top in ALGORITHMS:
        if _is_core(importer):
            return _is_under(imported, 'apf_msgs_py.core') or _is_under(imported, f'{top}.core')
        return _is_under(imported, 'apf_msgs_py') or _is_under(imported, top)
    raise AssertionError(f'module {importer} is in no layer')


def room_of(module: str) -> str | None:
    """The room of an ``apf_experiments`` module (None: the package's floor, its top-level
    modules)."""
    parts = module.split('.')
    return parts[1] if len(parts) > 2 and parts[1] in ROOMS else None


def _room_rank(room: str | None) -> int:
    return -1 if room is None else ROOMS.index(room)


def _is_core(module: str) -> bool:
    parts = module.split('.')
    if len(parts) < 2 or parts[0] not in PROJECT:
        return False
    if parts[0] == 'apf_experiments':
        return parts[1] in CORE_ROOMS
    return parts[1] == 'core'


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT)
    if rel.parts[0] == 'scripts':
        return 'scripts.' + path.stem
    # src/<package>/<package>/... -> <package>....
    parts = list(rel.parts[2:])
    parts[-1] = parts[-1][:-3]
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def project_sources() -> list[Path]:
    files = sorted((ROOT / 'src').glob('*/*/**/*.py')) + sorted((ROOT / 'scripts').glob('*.py'))
    return [f for f in files if 'setup.py' != f.name and f.parent.name != 'test']


def violations(files: Iterable[Path]) -> list[str]:
    found = []
    for path in files:
        importer = module_name(path)
        for imported in imports_of(path.read_text()):
            if not allowed(importer, imported):
                found.append(f'{path.relative_to(ROOT)}: {importer} imports {imported}')
    return sorted(set(found))


def private_uses(source: str, importer: str) -> Iterator[str]:
    """Each private (``_``-prefixed, not dunder) name of another project module that
    ``source`` imports or reads as ``module._name``."""
    def private(name: str) -> bool:
        return name.startswith('_') and not name.startswith('__')

    modules = {}
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split('.')[0] in PROJECT:
                    modules[alias.asname or alias.name] = alias.name
        elif isinstance(node, ast.ImportFrom) and node.module \
                and node.module.split('.')[0] in PROJECT and node.module != importer:
            for alias in node.names:
                if private(alias.name):
                    yield f'{node.module}.{alias.name}'
                else:
                    modules[alias.asname or alias.name] = f'{node.module}.{alias.name}'
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and private(node.attr) \
                and isinstance(node.value, ast.Name) and node.value.id in modules \
                and modules[node.value.id] != importer:
            yield f'{modules[node.value.id]}.{node.attr}'


def test_no_module_uses_another_modules_private_names() -> None:
    found = sorted({f'{path.relative_to(ROOT)}: {name}' for path in project_sources()
                    for name in private_uses(path.read_text(), module_name(path))})
    assert found == []


def test_private_uses_sees_both_forms() -> None:
    source = ('from apf_experiments.sim.runner import _goal, fly\n'
              'from apf_experiments.graph import launcher\n'
              'launcher._dead()\nfly._x\n')
    assert set(private_uses(source, 'scripts.x')) == {
        'apf_experiments.sim.runner._goal', 'apf_experiments.graph.launcher._dead',
        'apf_experiments.sim.runner.fly._x'}
    assert list(private_uses('from a.b import _c\n', 'scripts.x')) == []


def test_every_module_of_apf_experiments_is_in_a_room() -> None:
    modules = [module_name(f) for f in project_sources()
               if module_name(f).startswith('apf_experiments')]
    assert len(modules) > 30
    assert [m for m in modules if room_of(m) is None and m not in FLOOR
            and m.split('.')[-1] not in ROOMS] == []


def runtime_imports(source: str) -> set[str]:
    """The absolute modules ``source`` imports when it runs: every import but those under
    ``if TYPE_CHECKING:`` (annotations only)."""
    tree = ast.parse(source)
    typing_only = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) \
                and node.test.id == 'TYPE_CHECKING':
            typing_only |= {id(n) for stmt in node.body for n in ast.walk(stmt)}
    found = set()
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            found |= {f'{node.module}.{alias.name}' for alias in node.names}
    return found


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every cycle of module ``graph`` (module -> the project modules it imports), each once,
    as the modules along it."""
    cycles, state = [], {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                cycles.append(path[path.index(n):] + [n])
            elif n not in state:
                visit(n, path + [n])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return cycles


def test_no_import_cycle() -> None:
    files = project_sources()
    modules = {module_name(f): f for f in files}
    graph = {m: {i for i in runtime_imports(f.read_text()) if i in modules and i != m}
             for m, f in modules.items()}
    assert import_cycles(graph) == []
    assert import_cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == [['a', 'b', 'c', 'a']]
    source = 'from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import x.y\nimport z\n'
    assert runtime_imports(source) == {'typing', 'typing.TYPE_CHECKING', 'z'}


def test_every_import_points_down() -> None:
    files = project_sources()
    assert len(files) > 40  # the walk found the tree
    assert violations(files) == []


@pytest.mark.parametrize(('importer', 'imported'), [
    ('apf_msgs_py.core.obstacles', 'apf_msgs_py.conversions'),   # floor -> contract
    ('apf_msgs_py.conversions', 'apf_planner.core.fields'),     # contract -> planner
    ('apf_planner.node', 'quad_controller.core.params'),        # planner -> controller
    ('quad_sim.node', 'apf_planner.core.grid'),                 # simulator -> planner
    ('quad_sim.core.dynamics', 'quad_controller.core.mixer'),   # sideways, in the cores
    ('quad_controller.core.controller', 'apf_msgs_py.conversions'),  # core -> node layer
    ('apf_planner.core.fields', 'apf_experiments.sim.runner'),  # up to the top
    ('apf_msgs_py.launching', 'apf_planner.node'),              # the old cycle
    ('apf_experiments.sim.runner', 'apf_planner.node'),        # top core -> a node
    ('quad_sim.core.scenario', 'rclpy'),                        # a core importing ROS
    ('apf_planner.core.robust', 'visualization_msgs.msg'),
    ('apf_experiments.sim.runner', 'apf_experiments.runs.record'),   # room -> a higher room
    ('apf_experiments.reports.paper', 'apf_experiments.graph.launcher'),
    ('apf_experiments.runs.backends', 'rclpy'),                 # ROS outside the graph room
    ('apf_experiments.worlds.rules', 'apf_msgs_py.launching'),  # a core room -> a node layer
    ('apf_view.node', 'apf_planner.viz'),                       # the view reads topics only
    ('apf_view.core.scene', 'apf_msgs_py.names'),               # its core: cores only
])
def test_the_checker_refuses_an_upward_or_sideways_edge(importer: str, imported: str) -> None:
    assert not allowed(importer, imported)


@pytest.mark.parametrize(('importer', 'imported'), [
    ('apf_planner.core.fields', 'apf_msgs_py.core.obstacles'),
    ('apf_planner.node', 'apf_msgs_py.hot_path'),
    ('quad_sim.node', 'quad_sim.core.dynamics'),
    ('apf_experiments.sim.runner', 'quad_controller.core.controller'),
    ('apf_experiments.graph.flight_monitor', 'apf_planner.obstacle_registry'),
    ('scripts.launch', 'quad_sim.node'),
    ('apf_msgs_py.core.progress', 'numba'),
    ('apf_experiments.graph.launcher', 'apf_experiments.reports.topview'),
    ('apf_experiments.runs.sweep', 'apf_experiments.plotting'),
    ('apf_experiments.runs.backends', 'apf_msgs_py.launching'),
    ('apf_experiments.graph.hostile', 'rclpy'),
    ('apf_view.node', 'apf_msgs_py.hot_path'),
    ('apf_view.core.scene', 'apf_msgs_py.core.obstacles'),
])
def test_the_checker_accepts_a_downward_edge(importer: str, imported: str) -> None:
    assert allowed(importer, imported)


def test_imports_of_sees_function_local_imports() -> None:
    source = 'def f():\n    from apf_planner.core import fields\n    import quad_sim.node\n'
    assert set(imports_of(source)) >= {'apf_planner.core', 'apf_planner.core.fields',
                                       'quad_sim.node'}


def _declared_dependencies(package: str) -> set[str]:
    root = ET.parse(ROOT / 'src' / package / 'package.xml').getroot()
    return {e.text or '' for e in root if e.tag.endswith('depend')} & set(PROJECT)


@pytest.mark.parametrize('package', PROJECT)
def test_package_xml_declares_the_project_packages_it_imports(package: str) -> None:
    used = set()
    for path in (ROOT / 'src' / package / package).glob('**/*.py'):
        used |= {m.split('.')[0] for m in imports_of(path.read_text())} & set(PROJECT)
    used.discard(package)
    assert used == _declared_dependencies(package)


def test_importing_every_core_loads_no_ros() -> None:
    # The static check above sees each import; this one sees what importing really loads.
    cores = sorted(module_name(f) for f in project_sources() if _is_core(module_name(f)))
    assert len(cores) >= 15
    code = ('import importlib, sys\n'
            f'for name in {cores!r}:\n'
            '    importlib.import_module(name)\n'
            "ros = ('rclpy', 'rcl', 'rosidl')\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ros)\n"
            'assert not bad, bad\n')
    paths = os.pathsep.join(str(ROOT / 'src' / p) for p in PROJECT)
    env = dict(os.environ, PYTHONPATH=paths)
    result = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                            text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr
