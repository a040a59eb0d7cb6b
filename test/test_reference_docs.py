"""The documentation stays true to the code and to itself.

- The generated blocks of ``docs/reference/`` are what ``scripts/gen_reference.py`` makes of the
  code now (regenerated in memory and compared with the files), and every parameter dataclass
  under ``src/`` is among the nodes' tables the reference lists.
- Every relative link of ``README.md`` and ``docs/**/*.md`` resolves to a file (and a ``#part``
  to a heading of it) inside the repository.
- The scenario example of ``docs/reference/scenario.md`` is a valid scenario.
- The stamp of a generated result names the commit and the machine.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
import importlib.util
from pathlib import Path
import re
from types import ModuleType

import pytest
import yaml

from apf_experiments.reports import reference
from apf_experiments.reports.stamp import cpu_model, git_revision, machine_text, stamp_line
from quad_sim.core.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)(?:\s+"[^"]*")?\)')
FENCE = re.compile(r'^(```|~~~).*?^\1', re.DOTALL | re.MULTILINE)
CODE_SPAN = re.compile(r'`[^`\n]*`')


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location('gen_reference_script',
                                                  ROOT / 'scripts' / 'gen_reference.py')
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_generated_reference_is_fresh() -> None:
    script = _script()
    pages = script.pages(ROOT)
    assert set(pages) == {reference.PARAMETERS_PAGE, reference.TOPICS_PAGE}
    assert script.stale(pages) == [], 'run scripts/ros_env.sh python scripts/gen_reference.py'


def test_a_changed_declaration_makes_the_page_stale(tmp_path: Path) -> None:
    """The comparison can fail: a page whose table lost a row differs from the generated one."""
    page = ROOT / reference.PARAMETERS_PAGE
    text = page.read_text(encoding='utf-8')
    row = next(line for line in text.splitlines() if line.startswith('| `apf.max_speed_m_s`'))
    (tmp_path / page.relative_to(ROOT)).parent.mkdir(parents=True)
    (tmp_path / page.relative_to(ROOT)).write_text(text.replace(row + '\n', ''), 'utf-8')
    (tmp_path / reference.TOPICS_PAGE).write_text(
        (ROOT / reference.TOPICS_PAGE).read_text(encoding='utf-8'), 'utf-8')
    script = _script()
    wanted = script.pages(tmp_path)
    assert script.stale(wanted, tmp_path) == [reference.PARAMETERS_PAGE]
    assert wanted[reference.PARAMETERS_PAGE] == text


def _param_classes(path: Path) -> Iterator[str]:
    """Each class of ``path`` with a field made by ``param(...)``, as ``module.Class``."""
    rel = path.relative_to(ROOT / 'src')
    module = '.'.join(rel.parts[1:])[:-3].removesuffix('.__init__')
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.ClassDef) and any(
                isinstance(item, ast.AnnAssign) and isinstance(item.value, ast.Call)
                and isinstance(item.value.func, ast.Name) and item.value.func.id == 'param'
                for item in node.body):
            yield f'{module}.{node.name}'


def test_every_parameter_dataclass_is_in_the_reference() -> None:
    declared = {name for path in sorted((ROOT / 'src').glob('*/*/**/*.py'))
                for name in _param_classes(path)}
    assert len(declared) >= 10  # the walk found them
    listed = {f'{cls.__module__}.{cls.__qualname__}' for node in _script().NODES
              for _, cls in node.table}
    assert declared - listed == set()


def test_splice_refuses_a_missing_or_unknown_block() -> None:
    page = Path('page.md')
    text = 'a\n<!-- BEGIN GENERATED: x -->\nold\n<!-- END GENERATED: x -->\nb\n'
    assert reference.splice(text, {'x': ['new']}, page) == (
        f'a\n<!-- BEGIN GENERATED: x -->\n{reference.NOTICE}\nnew\n'
        '<!-- END GENERATED: x -->\nb\n')
    with pytest.raises(ValueError, match=r"no generated block for \['y'\]"):
        reference.splice(text, {'x': [], 'y': []}, page)
    with pytest.raises(ValueError, match="unknown generated block 'x'"):
        reference.splice(text, {}, page)


def test_every_topic_of_the_names_module_needs_a_role() -> None:
    script = _script()
    topics = [t for t in (*script.GRAPH_TOPICS, *script.OPERATION_TOPICS) if t.name != 'odom']
    with pytest.raises(ValueError, match="not in the graph's topics: \\['odom'\\]"):
        reference.topic_table(topics, script.type_name)


def markdown_files() -> list[Path]:
    return [ROOT / 'README.md', *sorted((ROOT / 'docs').rglob('*.md'))]


def anchors(path: Path) -> set[str]:
    """GitHub's anchors of the headings of ``path``."""
    out = set()
    for line in FENCE.sub('', path.read_text(encoding='utf-8')).splitlines():
        if line.startswith('#'):
            title = line.lstrip('#').strip().lower()
            out.add(re.sub(r'[^\w\- ]', '', title).replace(' ', '-'))
    return out


def broken_links(path: Path, root: Path = ROOT) -> Iterator[str]:
    """Each relative link of ``path`` that leaves ``root`` or names no file (or no heading)."""
    text = CODE_SPAN.sub('', FENCE.sub('', path.read_text(encoding='utf-8')))
    for target in LINK.findall(text):
        if re.match(r'[a-z][a-z0-9+.-]*:', target):  # https:, mailto:
            continue
        file, _, part = target.partition('#')
        dest = (path.parent / file).resolve() if file else path
        if not dest.is_relative_to(root):
            yield f'{target} (outside the repository)'
        elif not dest.exists():
            yield f'{target} (no such file)'
        elif part and dest.suffix == '.md' and part not in anchors(dest):
            yield f'{target} (no such heading)'


def test_every_relative_link_resolves() -> None:
    files = markdown_files()
    assert len(files) > 10
    found = [f'{p.relative_to(ROOT)}: {b}' for p in files for b in broken_links(p)]
    assert found == []


def test_the_link_check_sees_broken_links(tmp_path: Path) -> None:
    fake = tmp_path / 'page.md'
    fake.write_text('# Title\n[a](nope.md) [b](#title) [c](#none) [d](https://x.org/y) '
                    '`[e](inside-code.md)` [f](../../../outside)\n', encoding='utf-8')
    assert sorted(broken_links(fake, tmp_path)) == ['#none (no such heading)',
                                          '../../../outside (outside the repository)',
                                          'nope.md (no such file)']


def test_the_scenario_example_is_a_valid_scenario() -> None:
    text = (ROOT / 'docs' / 'reference' / 'scenario.md').read_text(encoding='utf-8')
    block = re.search(r'```yaml\n(.*?)```', text, re.DOTALL)
    assert block is not None
    scenario = parse_scenario(yaml.safe_load(block.group(1)), 'scenario.md')
    assert scenario.name == 'table_viii' and len(scenario.tests) == 2


def test_the_stamp_names_the_commit_and_the_machine(tmp_path: Path) -> None:
    cpuinfo = tmp_path / 'cpuinfo'
    cpuinfo.write_text('processor\t: 0\nmodel name\t: Test CPU 9000\n', encoding='utf-8')
    assert cpu_model(cpuinfo) == 'Test CPU 9000'
    assert cpu_model(tmp_path / 'missing')  # the platform's word, or 'unknown CPU'
    line = stamp_line('`abc1234`', cpuinfo)
    assert line.startswith('Code `abc1234`, measured on Test CPU 9000, ')
    assert ' core' in machine_text(cpuinfo)


def test_the_revision_is_the_checkout_s_whatever_the_outputs(tmp_path: Path) -> None:
    """A report written outside the repository (a test's folder) still names the commit."""
    for outputs in ([], [tmp_path / 'report.md'], [ROOT / 'docs' / 'results' / 'benchmark.md']):
        assert git_revision(ROOT, outputs).startswith('`'), outputs
    assert git_revision(tmp_path, []) == 'unknown (not a git checkout)'
