"""A disk cache of generated random worlds, keyed by the generator's own source (as the Numba
cache is keyed by a kernel's source): world ``k`` of seed ``S`` is generated once per machine and
then read back, far faster than it is generated.

:func:`cached_world` returns exactly what :func:`apf_experiments.worlds.generator.random_world`
returns, the same object down to the last bit and the read-only flags of its arrays: the cache
holds the generated :class:`~quad_sim.core.scenario.Scenario` as a pickle (``cloudpickle``, which
keeps its read-only mappings), one file per world. The key of a world is

- a hash (:func:`generator_key`) of the source text of every module the generator's output
  depends on (:data:`GENERATOR_MODULES`: the generator, its categories and rules, the obstacle
  geometry, the planner's grid search and gains it checks paths with, the scenario parser) plus
  the numpy version (its random streams and distributions) and :data:`CACHE_FORMAT`; editing any
  of them starts a fresh cache, as a new kernel source recompiles;
- the seed, the index, and the generator's :class:`WorldParams` and :class:`ApfParams` (their
  ``repr``), so non-default parameters never share an entry with the defaults.

The folder is ``$APF_WORLD_CACHE_DIR``, else ``$XDG_CACHE_HOME/apf_experiments/worlds``, else
``~/.cache/apf_experiments/worlds``; ``APF_WORLD_CACHE=0`` turns the cache off (every world is
generated). Each machine (each Dask worker) keeps its own: nothing assumes a shared file system,
and a missing, unreadable or foreign entry is simply generated again. Entries are written to a
temporary file and renamed into place, so processes that generate the same world at once never
read half a file. The cache only ever reads files it wrote under the user's own cache folder
(pickles are code: do not point ``APF_WORLD_CACHE_DIR`` at files from elsewhere).
"""

from __future__ import annotations

from functools import lru_cache
import hashlib
import importlib
import os
from pathlib import Path
import pickle
import tempfile

import cloudpickle
import numpy as np

from apf_experiments.worlds.generator import WorldParams, random_world
from apf_planner.core.params import ApfParams
from quad_sim.core.scenario import Scenario

CACHE_FORMAT = 1
"""Bumped when the layout of a cache entry changes."""
GENERATOR_MODULES: tuple[str, ...] = (
    'apf_experiments.worlds.generator',
    'apf_experiments.worlds.categories',
    'apf_experiments.worlds.rules',
    'apf_experiments.worlds.cache',
    'apf_msgs_py.core.obstacles',
    'apf_msgs_py.core.parameters',
    'apf_planner.core.grid',
    'apf_planner.core.params',
    'apf_planner.core.robust',
    'quad_sim.core.scenario',
)
"""The modules whose source the generated worlds depend on (the cache key hashes them all)."""
ENV_DIR = 'APF_WORLD_CACHE_DIR'
ENV_SWITCH = 'APF_WORLD_CACHE'


def cache_enabled() -> bool:
    """False when ``APF_WORLD_CACHE`` is ``0``, ``off``, ``no`` or ``false``."""
    return os.environ.get(ENV_SWITCH, '1').strip().lower() not in ('0', 'off', 'no', 'false')


def cache_root() -> Path:
    """The cache folder (the module docstring says which)."""
    explicit = os.environ.get(ENV_DIR)
    if explicit:
        return Path(explicit)
    base = os.environ.get('XDG_CACHE_HOME') or str(Path.home() / '.cache')
    return Path(base) / 'apf_experiments' / 'worlds'


@lru_cache(maxsize=1)
def generator_key() -> str:
    """Hex digest of the generator's source (every module of ``GENERATOR_MODULES``), the numpy
    version and ``CACHE_FORMAT``."""
    digest = hashlib.sha256(f'format {CACHE_FORMAT}; numpy {np.__version__}\n'.encode())
    for name in GENERATOR_MODULES:
        module = importlib.import_module(name)
        path = module.__file__
        if path is None:
            raise RuntimeError(f'world cache: module {name} has no source file')
        digest.update(name.encode() + b'\0' + Path(path).read_bytes() + b'\0')
    return digest.hexdigest()[:24]


def entry_path(seed: int, index: int, params: WorldParams | None = None,
               apf: ApfParams | None = None) -> Path:
    """Where world ``index`` of ``seed`` (with these generator parameters) is cached."""
    options = hashlib.sha256(repr((params or WorldParams(), apf or ApfParams())).encode())
    return (cache_root() / generator_key() / options.hexdigest()[:16] / f'seed_{int(seed)}'
            / f'{int(index):07d}.pkl')


def cached_world(seed: int, index: int, params: WorldParams | None = None,
                 apf: ApfParams | None = None) -> Scenario:
    """``random_world(seed, index, params, apf)``, read from the cache when it holds it (and
    written to it when not)."""
    if not cache_enabled():
        return random_world(seed, index, params, apf)
    path = entry_path(seed, index, params, apf)
    try:
        scenario = pickle.loads(path.read_bytes())
        if isinstance(scenario, Scenario) and scenario.tags.get('seed') == int(seed) \
                and scenario.tags.get('index') == int(index):
            return scenario
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError,
            TypeError, ValueError):
        pass
    scenario = random_world(seed, index, params, apf)
    _write(path, cloudpickle.dumps(scenario))
    return scenario


def _write(path: Path, data: bytes) -> None:
    """``data`` into ``path`` atomically; a cache that cannot be written is no error."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix='.tmp-', suffix='.pkl')
        try:
            with os.fdopen(fd, 'wb') as out:
                out.write(data)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError:
        pass
