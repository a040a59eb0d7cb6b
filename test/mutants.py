"""The mutation bank: plant one bug at a time in a scratch copy of the tree and run the tests
that name the behaviour (``make mutants``; not part of ``make test``).

Each entry of ``test/mutants.yaml`` is one planted bug::

    - id: sim-timer-ignores-rtf          # unique, kebab-case
      rule: pacing                       # the safety rule it breaks (RULES)
      file: src/quad_sim/quad_sim/node.py
      original: "... / rtf,"             # occurs exactly once in the file
      replacement: "...,"
      tests: [test/test_faults.py::test_a_flight_at_twice_real_time_reaches_its_goal]
      timeout_s: 900                     # optional wall budget of its test run

Contract of a run:

- The scratch tree is a copy of the worktree's files (tracked and untracked, never the ignored
  ``build/``, ``install/``, ``log/``, ``out/``) with its own colcon build (``--symlink-install``
  links point at the copy, by absolute path) and the worktree's virtual environment
  (``APF_VENV``). Every command runs in a clean environment whose Python path and ament prefixes
  are those of the copy only; the run checks, before any mutant, that the copy's packages are
  imported from the copy.
- Before the mutants, the union of their tests runs on the unmutated copy (graph tests last,
  once more if it fails) and must pass: a failing baseline makes every kill meaningless, the
  run stops.
- One mutant at a time: its ``original`` must occur exactly once in the copy's file (else the
  mutant is an ERROR, never counted killed), the replacement is written, and its tests run.
  Exit 1 of pytest (tests failed) kills it; exit 0 is a SURVIVOR; a run over its wall budget
  is killed (TIMEOUT) and said so; any other exit (collection error, no test found) is an
  ERROR. The file's text and time stamp are restored afterwards, whatever
  happened.
- Numba caches: ``scripts/ros_env.sh`` keeps one cache folder per digest of the core sources, so
  a mutant of a core file compiles afresh (never stale machine code); that folder is removed
  after the mutant.
- The report lists every mutant's result and time, the survivors and errors, the wall time of
  the run, and ends with ``K of N mutants killed``. Exit status 0 only when every mutant is
  killed.

``--check`` only checks that every snippet still matches its file (what ``test_mutants.py``
does in the suite); ``--only ID`` runs some mutants; ``--list`` prints the bank.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import yaml

ROOT = Path(__file__).resolve().parents[1]
BANK = ROOT / 'test' / 'mutants.yaml'
DEFAULT_SCRATCH = Path(os.environ.get('TMPDIR', '/tmp')) / f'apf-mutants-{os.getuid()}'
DEFAULT_TIMEOUT_S = 900.0
IGNORED_DIRS = ('build', 'install', 'log', 'out', '.git', '.venv')
RULES = (
    'braking filter', 'ground filter', 'ESC timeout', 'attribution of commands',
    'bounds on every input', 'collision and crash classification', 'progress rule', 'pacing',
    'LiDAR occlusion and range', 'map clearing and decay', 'neighbour shares',
    'right-hand rule', 'Dask record order', 'cache key of generated worlds', 'perception source',
    'tracking', 'soak verdict', 'worker failure', 'refusal log',
)
"""Every rule a mutant may name; the first fourteen are the safety rules each needing one."""
SAFETY_RULES = RULES[:14]
# Environment variables that would lead a command in the copy back to the worktree.
_LEAKING = ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH',
            'NUMBA_CACHE_DIR', 'VIRTUAL_ENV', 'LD_LIBRARY_PATH', 'FASTRTPS_DEFAULT_PROFILES_FILE',
            'PYTEST_ADDOPTS')


@dataclass(frozen=True)
class Mutant:
    """One planted bug of the bank (see the module docstring)."""

    id: str
    rule: str
    file: str
    original: str
    replacement: str
    tests: tuple[str, ...]
    timeout_s: float = DEFAULT_TIMEOUT_S
    note: str = ''

    def matches(self, root: Path) -> int:
        """How many times ``original`` occurs in the file under ``root`` (0: missing file)."""
        path = root / self.file
        return path.read_text(encoding='utf-8').count(self.original) if path.is_file() else 0


def load_bank(path: Path = BANK) -> list[Mutant]:
    """The bank's mutants, checked for shape (ValueError naming the entry)."""
    entries = yaml.safe_load(path.read_text(encoding='utf-8'))
    if not isinstance(entries, list):
        raise ValueError(f'{path}: a list of mutants expected')
    out: list[Mutant] = []
    seen: set[str] = set()
    for i, e in enumerate(entries):
        where = f'{path.name} entry {i} ({e.get("id", "?") if isinstance(e, dict) else e!r})'
        if not isinstance(e, dict):
            raise ValueError(f'{where}: a mapping expected')
        missing = {'id', 'rule', 'file', 'original', 'replacement', 'tests'} - set(e)
        unknown = set(e) - {'id', 'rule', 'file', 'original', 'replacement', 'tests',
                            'timeout_s', 'note'}
        if missing or unknown:
            raise ValueError(f'{where}: missing {sorted(missing)}, unknown {sorted(unknown)}')
        if e['id'] in seen:
            raise ValueError(f'{where}: duplicate id')
        seen.add(e['id'])
        if e['rule'] not in RULES:
            raise ValueError(f'{where}: rule {e["rule"]!r} is none of {RULES}')
        tests = e['tests']
        if not tests or not all(isinstance(t, str) and t.startswith('test/') for t in tests):
            raise ValueError(f'{where}: tests must be a non-empty list of test/... node ids')
        if not e['original'] or e['original'] == e['replacement']:
            raise ValueError(f'{where}: the replacement must differ from a non-empty original')
        out.append(Mutant(id=e['id'], rule=e['rule'], file=e['file'], original=e['original'],
                          replacement=e['replacement'], tests=tuple(tests),
                          timeout_s=float(e.get('timeout_s', DEFAULT_TIMEOUT_S)),
                          note=str(e.get('note', ''))))
    return out


# --- the scratch copy ------------------------------------------------------------------------

def _tree_files(root: Path) -> list[str]:
    """The worktree's files: tracked and untracked, not ignored (git), else a walk."""
    try:
        listed = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard', '-z'],
                                cwd=root, capture_output=True, check=True).stdout
        return [f for f in listed.decode().split('\0') if f and (root / f).is_file()]
    except (OSError, subprocess.CalledProcessError):
        files = []
        for path in root.rglob('*'):
            rel = path.relative_to(root)
            if path.is_file() and rel.parts[0] not in IGNORED_DIRS and \
                    '__pycache__' not in rel.parts:
                files.append(str(rel))
        return files


def clean_env(scratch: Path, venv: Path) -> dict[str, str]:
    """The environment of a command in the copy: nothing of the worktree's install on any
    path; ``scripts/ros_env.sh`` of the copy sets the rest."""
    # (The ROS wheels set the library path once per process tree and mark it done: the mark
    # goes with the path, so that the copy's processes set it again.)
    env = {k: v for k, v in os.environ.items()
           if k not in _LEAKING and not k.startswith('_ROS_WHEELS')}
    origin = str(ROOT)
    env['PATH'] = os.pathsep.join(p for p in env.get('PATH', '').split(os.pathsep)
                                  if not p.startswith(origin) and 'ament' not in p)
    env['APF_VENV'] = str(venv)
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    return env


def make_scratch(scratch: Path, log: Path) -> dict[str, str]:
    """Copy the tree into ``scratch/tree`` (afresh), build it there, check its imports; returns
    the clean environment of its commands."""
    tree = scratch / 'tree'
    cache = tree / 'build' / 'numba_cache'
    kept = scratch / 'numba_cache'
    if cache.is_dir():            # the baseline's compiled kernels outlive a new copy
        shutil.rmtree(kept, ignore_errors=True)
        cache.rename(kept)
    shutil.rmtree(tree, ignore_errors=True)
    for rel in _tree_files(ROOT):
        dest = tree / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dest)
    if kept.is_dir():
        (tree / 'build').mkdir(parents=True, exist_ok=True)
        kept.rename(cache)
    venv = (ROOT / '.venv').resolve()
    env = clean_env(tree, venv)
    with log.open('a') as out:
        subprocess.run([str(tree / 'scripts' / 'ros_env.sh'), 'colcon', 'build',
                        '--symlink-install', '--event-handlers', 'console_direct-'],
                       cwd=tree, env=env, stdout=out, stderr=subprocess.STDOUT, check=True)
    probe = subprocess.run(
        [str(tree / 'scripts' / 'ros_env.sh'), 'python', '-c',
         'import os, apf_msgs_py, apf_planner, quad_sim, quad_controller, apf_experiments as e; '
         'print("\\n".join(os.path.realpath(m.__file__) for m in '
         '(apf_msgs_py, apf_planner, quad_sim, quad_controller, e)))'],
        cwd=tree, env=env, capture_output=True, text=True, check=True)
    for path in probe.stdout.split():
        if not Path(path).is_relative_to(tree.resolve()):
            raise RuntimeError(f'the copy imports {path}, outside {tree}: its build links '
                               'point elsewhere')
    return env


# --- running ---------------------------------------------------------------------------------

@dataclass
class Outcome:
    """What one mutant (or the baseline) came to."""

    mutant: Mutant | None
    result: str          # KILLED, TIMEOUT (killed), SURVIVED, ERROR
    seconds: float
    detail: str = ''
    output: str = field(default='', repr=False)

    @property
    def killed(self) -> bool:
        return self.result in ('KILLED', 'TIMEOUT')


def run_pytest(tree: Path, env: dict[str, str], tests: tuple[str, ...],
               timeout_s: float) -> tuple[int | None, str]:
    """pytest on ``tests`` in the copy: (exit code or None on timeout, its output). The run is
    a process group of its own, killed whole on timeout."""
    cmd = [str(tree / 'scripts' / 'ros_env.sh'), 'python', '-m', 'pytest', '-x', '-q',
           '-p', 'no:cacheprovider', '--no-header', *tests]
    proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
        return proc.returncode, out
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        return None, out


def _core_digest(tree: Path) -> str:
    """The numba cache folder name scripts/ros_env.sh derives (cksum of every core source)."""
    return subprocess.run(['bash', '-c', 'cat "$0"/src/*/*/core/*.py 2>/dev/null | cksum',
                           str(tree)], capture_output=True, check=True,
                          text=True).stdout.split()[0]


def run_mutant(m: Mutant, tree: Path, env: dict[str, str]) -> Outcome:
    """Plant ``m`` in the copy, run its tests, restore the file (see the module docstring)."""
    target = tree / m.file
    if not target.is_file():
        return Outcome(m, 'ERROR', 0.0, f'no file {m.file}')
    pristine = target.read_text(encoding='utf-8')
    stat = target.stat()
    t0 = time.monotonic()
    count = pristine.count(m.original)
    if count != 1:
        return Outcome(m, 'ERROR', 0.0, f'original snippet found {count} times in {m.file}')
    baseline_digest = _core_digest(tree)
    try:
        target.write_text(pristine.replace(m.original, m.replacement), encoding='utf-8')
        mutant_digest = _core_digest(tree)
        rc, out = run_pytest(tree, env, m.tests, m.timeout_s)
    finally:
        target.write_text(pristine, encoding='utf-8')
        os.utime(target, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # numba's cache checks it
    if mutant_digest != baseline_digest:
        shutil.rmtree(tree / 'build' / 'numba_cache' / mutant_digest, ignore_errors=True)
    seconds = time.monotonic() - t0
    last = out.strip().splitlines()[-1] if out.strip() else ''
    if rc is None:
        return Outcome(m, 'TIMEOUT', seconds, f'over {m.timeout_s:g} s', out)
    if rc == 1:
        return Outcome(m, 'KILLED', seconds, last, out)
    if rc == 0:
        return Outcome(m, 'SURVIVED', seconds, last, out)
    return Outcome(m, 'ERROR', seconds, f'pytest exit {rc}: {last}', out)


def _flies_graphs(test_file: Path) -> bool:
    """Whether a test file starts node processes (a harness, the launcher, the soak)."""
    text = test_file.read_text(encoding='utf-8') if test_file.is_file() else ''
    return any(w in text for w in ('harness', 'Launch(', 'SOAK', 'Engine('))


def check_bank(bank: list[Mutant], root: Path = ROOT) -> list[str]:
    """Problems of the bank against the tree at ``root``: snippets that do not occur exactly
    once, tests whose file or function is missing."""
    problems = []
    for m in bank:
        n = m.matches(root)
        if n != 1:
            problems.append(f'{m.id}: original snippet found {n} times in {m.file}')
        for t in m.tests:
            path, _, name = t.partition('::')
            src = root / path
            if not src.is_file():
                problems.append(f'{m.id}: no test file {path}')
                continue
            func = name.split('::')[-1].split('[')[0]
            if func and f'def {func}(' not in src.read_text(encoding='utf-8'):
                problems.append(f'{m.id}: no test {func} in {path}')
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--bank', type=Path, default=BANK)
    ap.add_argument('--scratch', type=Path, default=DEFAULT_SCRATCH,
                    help='folder of the scratch copy (default %(default)s)')
    ap.add_argument('--only', nargs='+', metavar='ID', help='run these mutants only')
    ap.add_argument('--check', action='store_true', help='only check the snippets')
    ap.add_argument('--list', action='store_true', help='print the bank')
    ap.add_argument('--no-baseline', action='store_true',
                    help='skip the unmutated run of the tests (their passing is then assumed)')
    args = ap.parse_args(argv)
    bank = load_bank(args.bank)
    if args.list:
        for m in bank:
            print(f'{m.id:44s} {m.rule:36s} {m.file}')
        return 0
    problems = check_bank(bank)
    if args.check:
        print('\n'.join(problems) or f'{len(bank)} mutants: every snippet matches')
        return 1 if problems else 0
    if args.only:
        unknown = set(args.only) - {m.id for m in bank}
        if unknown:
            ap.error(f'no such mutant(s): {sorted(unknown)}')
        bank = [m for m in bank if m.id in args.only]
    t_start = time.monotonic()
    args.scratch.mkdir(parents=True, exist_ok=True)
    log = args.scratch / 'mutants.log'
    log.write_text('')
    print(f'scratch copy in {args.scratch / "tree"} (log {log})', flush=True)
    env = make_scratch(args.scratch, log)
    tree = args.scratch / 'tree'
    if not args.no_baseline:
        # Tests that fly graphs last: the others first compile the copy's kernels, which the
        # nodes then load instead of compiling them while the harness waits for them. A graph
        # that missed its connection budget on a loaded machine gets one second run.
        tests = sorted(dict.fromkeys(t for m in bank for t in m.tests),
                       key=lambda t: _flies_graphs(tree / t.partition('::')[0]))
        t0 = time.monotonic()
        for attempt in ('baseline', 'baseline (again)'):
            rc, out = run_pytest(tree, env, tuple(tests), DEFAULT_TIMEOUT_S * 4)
            with log.open('a') as f:
                f.write(f'=== {attempt}\n{out}\n')
            if rc == 0:
                break
        took = time.monotonic() - t0
        if rc != 0:
            print(f'baseline: the unmutated tests fail (exit {rc}, {took:.0f} s); see {log}')
            print(out[-3000:])
            return 2
        print(f'baseline: {len(tests)} test ids pass unmutated ({took:.0f} s)', flush=True)
    outcomes: list[Outcome] = []
    for i, m in enumerate(bank, 1):
        o = run_mutant(m, tree, env)
        outcomes.append(o)
        with log.open('a') as f:
            f.write(f'=== {m.id}: {o.result}\n{o.output}\n')
        print(f'[{i:2d}/{len(bank)}] {o.result:8s} {o.seconds:6.0f} s  {m.id}  ({m.rule})'
              f'{"  " + o.detail if o.result != "KILLED" else ""}', flush=True)
    wall = time.monotonic() - t_start
    killed = sum(o.killed for o in outcomes)
    survivors = [o for o in outcomes if o.result == 'SURVIVED']
    errors = [o for o in outcomes if o.result == 'ERROR']
    print()
    for title, group in (('survived', survivors), ('errors', errors)):
        if group:
            print(f'{title}: ' + ', '.join(o.mutant.id for o in group if o.mutant))
    print(f'took {wall:.0f} s ({wall / 60:.1f} min) wall')
    print(f'{killed} of {len(outcomes)} mutants killed')
    return 0 if killed == len(outcomes) else 1


if __name__ == '__main__':
    sys.exit(main())
