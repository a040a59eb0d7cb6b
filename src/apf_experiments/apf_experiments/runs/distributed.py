"""Experiments on Dask: the in-process flights of :mod:`apf_experiments.runs.backends`, in blocks,
on a
local cluster of worker processes or on an existing Dask cluster, with the same run records, in
the same order, as a serial run.

An :class:`Engine` is one of three things, with the same code above it:

- serial (``Engine()``): every block in this process, one after another;
- a local cluster (``Engine(workers=N)``): ``N`` worker processes of one thread each
  (``distributed.LocalCluster``), each flying with ``max(1, cores // N)`` numba threads (set in
  each task: :func:`fly_block_task`);
- an existing cluster (``Engine(scheduler='tcp://host:8786')``, the address that ``dask
  scheduler`` prints), whose workers were started with ``dask worker tcp://host:8786``.

A task is a :class:`FlightBlock`: up to :data:`BLOCK_FLIGHTS` flights (the runner's lane count,
the size at which one ``fly_lanes`` call is most efficient), either worlds ``lo .. hi - 1`` of a
random-generator seed (the worker generates them, through its own world cache) or explicit rows
(scenario objects travel with the task), with the perception to fly them on (``truth``, or
``lidar`` with its sensor spec and map parameters: :class:`apf_experiments.sim.perception.
Perception`). The worker flies them with :func:`apf_experiments.runs.backends.fly_rows` (on the
LiDAR:
``fly_batch_lidar``, whose range noise is seeded per scan, so a flight is the same on any worker)
and sends the run records back as data
(:class:`BlockResult`): nothing is written to or read from a shared file system. A flight's
result does not depend on the flights beside it, nor on the machine (the kernels are
deterministic), so the records of all blocks, put back in block order, are those of the serial
run. Each result carries the worker's :func:`fingerprint` (a hash of the project's source and of
the numpy and numba versions); a worker with other code than the client is refused, not merged.
Dask re-runs the tasks of a worker that dies on the others (``distributed``'s
``allowed-failures``); tasks are pure, so a re-run gives the same records.

The progress bar counts flights as the blocks come back from all workers.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache
import hashlib
import importlib
import logging
import os
from pathlib import Path
import socket
import time
from types import TracebackType
from typing import Any, TypeVar

import numba
import numpy as np

from apf_experiments.runs.backends import ModelRun, fly_rows, run_inprocess
from apf_experiments.runs.progress_bar import ProgressBar
from apf_experiments.runs.record import RunRecord
from apf_experiments.runs.suites import Row, rows_of
from apf_experiments.sim.perception import Perception
from apf_experiments.sim.runner import FlightSetup, Model
from apf_experiments.worlds.cache import cached_world
from apf_msgs_py.core.progress import ProgressRule
from apf_planner.core.params import ApfParams
from quad_sim.core.dynamics import LANES
from quad_sim.core.scenario import Scenario

BLOCK_FLIGHTS = LANES
"""Flights per task: one full block of the loop's lanes, which numba flies on one thread. A task
lasts long against its scheduling and transfer (docs/design.md §10 has the figures), and a run
of many worlds still makes many tasks per worker."""
PROJECT_PACKAGES = ('apf_msgs_py', 'apf_planner', 'quad_controller', 'quad_sim',
                    'apf_experiments')
T = TypeVar('T')


class EngineError(RuntimeError):
    """The cluster cannot give results identical to a serial run (or cannot be reached)."""


@dataclass(frozen=True)
class FlightBlock:
    """One task: worlds ``lo .. hi - 1`` of ``seed`` (generated on the worker), or ``rows``."""

    index: int
    """The block's place in the run: results are put back in this order."""
    model: str
    """``6dof`` or ``point``."""
    method: str | None = None
    """Random worlds: the method every world is flown with (None: the world's own)."""
    apf: tuple[tuple[str, float], ...] = ()
    """Gains that differ from ``ApfParams()``: ``(field name, value)`` pairs."""
    rule: tuple[tuple[str, float], ...] = ()
    """Progress-rule values that differ from ``ProgressRule()``: ``(field name, value)``."""
    seed: int | None = None
    lo: int = 0
    hi: int = 0
    rows: tuple[Row, ...] = ()
    keep_worlds: bool = False
    """Random worlds: send the generated scenarios back with the records."""
    perception: Perception = field(default_factory=Perception)
    """What the flights fly on: ``truth`` (the shapes) or ``lidar`` (its sensor and map)."""

    @property
    def flights(self) -> int:
        return self.hi - self.lo if self.seed is not None else len(self.rows)


@dataclass(frozen=True)
class BlockResult:
    """What a worker sends back for a :class:`FlightBlock`: data only."""

    index: int
    runs: tuple[RunRecord, ...]
    final_positions: tuple[np.ndarray | None, ...]
    worlds: tuple[Scenario, ...]
    """The generated worlds when the block asked for them, else empty."""
    fingerprint: str
    worker: str
    """``host:pid`` of the process that flew the block."""
    generate_s: float
    """Wall time the worker spent getting the block's worlds, s."""
    fly_s: float
    """Wall time the worker spent flying, s."""
    cpu_s: float = 0.0
    """CPU time of the worker's process during the block (generation and flights), s: what
    the block costs whatever else the machine runs."""


@lru_cache(maxsize=1)
def fingerprint() -> str:
    """A hash of every Python source file of the project's packages (as this process imports
    them) and of the numpy and numba versions: equal on two machines that fly alike."""
    digest = hashlib.sha256(f'numpy {np.__version__} numba {numba.__version__}\n'.encode())
    for name in PROJECT_PACKAGES:
        module = importlib.import_module(name)
        if module.__file__ is None:
            raise EngineError(f'package {name} has no source folder')
        folder = Path(module.__file__).parent
        for path in sorted(folder.rglob('*.py')):
            if '__pycache__' not in path.parts:
                digest.update(str(path.relative_to(folder)).encode())
                digest.update(b'\0' + path.read_bytes() + b'\0')
    return digest.hexdigest()[:16]


def overridden(base: T, overrides: Iterable[tuple[str, float]]) -> T:
    """The dataclass ``base`` with ``overrides`` ((field name, value) pairs) applied."""
    changes = dict(overrides)
    unknown = sorted(set(changes) - {f.name for f in fields(base)})  # type: ignore[arg-type]
    if unknown:
        raise ValueError(f'unknown {type(base).__name__} field(s): {", ".join(unknown)}')
    return replace(base, **changes) if changes else base  # type: ignore[type-var]


def fly_block_task(block: FlightBlock, numba_threads: int | None = None) -> BlockResult:
    """Fly one block (this runs on a worker; also in process for a serial engine), on at most
    ``numba_threads`` numba threads (None: numba's own number, all cores unless
    ``NUMBA_NUM_THREADS`` says less). The count is set here, in the thread that flies, rather
    than through the worker's environment: numba reads ``NUMBA_NUM_THREADS`` when it is first
    imported, which in a spawned worker can be before the Nanny sets the worker's variables."""
    if numba_threads is not None:
        numba.set_num_threads(max(1, min(numba_threads, numba.config.NUMBA_NUM_THREADS)))
    c0 = time.process_time()
    t0 = time.perf_counter()
    worlds: list[Scenario] = []
    if block.seed is not None:
        worlds = [cached_world(block.seed, k) for k in range(block.lo, block.hi)]
        rows = rows_of(worlds, block.method)
    else:
        rows = list(block.rows)
    t1 = time.perf_counter()
    if any(r.test.is_swarm for r in rows):  # multi-vehicle rows: the swarm runner's loop
        if block.apf or block.rule:
            raise ValueError('gain overrides are not applied to multi-vehicle rows')
        mixed = run_inprocess(rows, block.model, perception=block.perception)
        runs, finals = list(mixed.runs), list(mixed.final_positions)
    else:
        setup = FlightSetup(model=Model(block.model), record_every_s=0.0,
                            apf=overridden(ApfParams(), block.apf),
                            rule=overridden(ProgressRule(), block.rule))
        runs, finals = fly_rows(rows, setup, block.perception) if rows else ([], [])
    return BlockResult(
        index=block.index, runs=tuple(runs), final_positions=tuple(finals),
        worlds=tuple(worlds) if block.keep_worlds else (), fingerprint=fingerprint(),
        worker=f'{socket.gethostname()}:{os.getpid()}', generate_s=t1 - t0,
        fly_s=time.perf_counter() - t1, cpu_s=time.process_time() - c0)


def random_blocks(seed: int, count: int, model: str, method: str | None = None, *,
                  apf: Sequence[tuple[str, float]] = (), rule: Sequence[tuple[str, float]] = (),
                  size: int = BLOCK_FLIGHTS, keep_worlds: bool = False,
                  first_index: int = 0, perception: Perception | None = None
                  ) -> list[FlightBlock]:
    """Worlds ``0 .. count - 1`` of ``seed`` in blocks of ``size`` (on ``perception``, default
    ``truth``)."""
    perception = perception or Perception()
    return [FlightBlock(index=first_index + i, model=model, method=method, apf=tuple(apf),
                        rule=tuple(rule), seed=seed, lo=lo, hi=min(count, lo + size),
                        keep_worlds=keep_worlds, perception=perception)
            for i, lo in enumerate(range(0, count, size))]


def row_blocks(rows: Sequence[Row], model: str, *, apf: Sequence[tuple[str, float]] = (),
               rule: Sequence[tuple[str, float]] = (), size: int = BLOCK_FLIGHTS,
               first_index: int = 0, perception: Perception | None = None
               ) -> list[FlightBlock]:
    """``rows`` in blocks of ``size`` (the scenarios travel with the tasks), on ``perception``
    (default ``truth``)."""
    perception = perception or Perception()
    return [FlightBlock(index=first_index + i, model=model, apf=tuple(apf), rule=tuple(rule),
                        rows=tuple(rows[lo:lo + size]), perception=perception)
            for i, lo in enumerate(range(0, len(rows), size))]


@dataclass
class EngineStats:
    """What the last :meth:`Engine.run` cost."""

    blocks: int = 0
    flights: int = 0
    wall_s: float = 0.0
    generate_s: float = 0.0
    """Sum over the blocks of the workers' world generation time, s."""
    fly_s: float = 0.0
    """Sum over the blocks of the workers' flying time, s."""
    cpu_s: float = 0.0
    """Sum over the blocks of the workers' CPU time, s."""
    workers: dict[str, int] | None = None
    """Blocks flown per worker (``host:pid``)."""


SCHEDULER_CONNECT_TIMEOUT_S = 20.0
"""How long :class:`Engine` tries to reach an existing scheduler before it gives up, s."""


class Engine:
    """Where blocks of flights run: serial, a local Dask cluster or an existing one (see the
    module docstring). Use it as a context manager; it closes what it started.
    ``connect_timeout_s``: how long to try to reach an existing scheduler."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 numba_threads: int | None = None,
                 connect_timeout_s: float = SCHEDULER_CONNECT_TIMEOUT_S):
        if workers is not None and scheduler is not None:
            raise ValueError('give workers (a local cluster) or scheduler (an existing one), '
                             'not both')
        if workers is not None and workers < 1:
            raise ValueError(f'workers must be >= 1, got {workers}')
        self.workers = workers
        self.scheduler = scheduler
        self.connect_timeout_s = connect_timeout_s
        cores = os.cpu_count() or 1
        self.numba_threads = numba_threads or (max(1, cores // workers) if workers else None)
        self.stats = EngineStats()
        self._cluster: Any = None
        self._client: Any = None

    @property
    def serial(self) -> bool:
        return self.workers is None and self.scheduler is None

    def describe(self) -> str:
        if self.serial:
            return 'serial (in process)'
        if self.workers is not None:
            return (f'local Dask cluster of {self.workers} worker process(es), '
                    f'{self.numba_threads} numba thread(s) each')
        workers = len(self._client.scheduler_info().get('workers', {})) if self._client else 0
        return f'Dask cluster at {self.scheduler} ({workers} worker(s))'

    def __enter__(self) -> Engine:
        if self.serial:
            return self
        from distributed import Client, LocalCluster

        if self.workers is not None:
            self._cluster = LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True,
                dashboard_address=':0', silence_logs=logging.ERROR)
            self._client = Client(self._cluster)
        else:
            try:
                self._client = Client(self.scheduler, timeout=f'{self.connect_timeout_s:g}s')
            except (OSError, TimeoutError, ValueError) as exc:
                raise EngineError(f'cannot reach the Dask scheduler at {self.scheduler!r}: '
                                  f'{exc}') from exc
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def warm_up(self, model: str = '6dof') -> None:
        """Fly one flight in every worker process (serial: in this one), so that numba's
        compiled kernels are loaded (or compiled) before anything is timed."""
        block = random_blocks(0, 1, model)[0]
        if self._client is None:
            fly_block_task(block)
        else:
            self._client.run(fly_block_task, block, self.numba_threads)

    def run(self, blocks: Sequence[FlightBlock], label: str) -> list[BlockResult]:
        """Every block, results in block order (``index``); a bar counts the flights."""
        order = {b.index: k for k, b in enumerate(blocks)}
        if len(order) != len(blocks):
            raise ValueError('block indices must be distinct')
        total = sum(b.flights for b in blocks)
        bar = ProgressBar(total, label)
        results: list[BlockResult | None] = [None] * len(blocks)
        t0 = time.perf_counter()
        for res in self._results(blocks):
            results[order[res.index]] = res
            bar.advance(len(res.runs), f'block {res.index} ({res.worker})')
        bar.close()
        done = [r for r in results if r is not None]
        if len(done) != len(blocks):
            raise EngineError(f'{len(blocks) - len(done)} block(s) came back without a result')
        mine = fingerprint()
        for r in done:
            if r.fingerprint != mine:
                raise EngineError(
                    f'worker {r.worker} runs other project code or libraries than this client '
                    f'(fingerprint {r.fingerprint}, here {mine}): install the same commit, '
                    'numpy and numba on every worker')
        counts: dict[str, int] = {}
        for r in done:
            counts[r.worker] = counts.get(r.worker, 0) + 1
        self.stats = EngineStats(blocks=len(done), flights=sum(len(r.runs) for r in done),
                                 wall_s=time.perf_counter() - t0,
                                 generate_s=sum(r.generate_s for r in done),
                                 fly_s=sum(r.fly_s for r in done),
                                 cpu_s=sum(r.cpu_s for r in done), workers=counts)
        return done

    def _results(self, blocks: Sequence[FlightBlock]) -> Iterable[BlockResult]:
        if self._client is None:
            for block in blocks:
                yield fly_block_task(block)
            return
        from distributed import as_completed

        futures = [self._client.submit(fly_block_task, b, self.numba_threads, pure=False)
                   for b in blocks]
        try:
            for future in as_completed(futures):
                yield future.result()
        finally:
            for future in futures:
                future.cancel()


def records_of(results: Sequence[BlockResult]) -> tuple[list[RunRecord],
                                                        list[np.ndarray | None]]:
    """The run records and final positions of ``results``, in their order."""
    runs = [r for res in results for r in res.runs]
    finals = [p for res in results for p in res.final_positions]
    return runs, finals


def _label(model: str, perception: Perception) -> str:
    return f'dask {model:5s}{" lidar" if perception.mode == "lidar" else ""}'


def run_random(engine: Engine, seed: int, count: int, model: str, method: str | None = None,
               *, keep_worlds: bool = False, perception: Perception | None = None
               ) -> tuple[ModelRun, list[Scenario]]:
    """Worlds ``0 .. count - 1`` of ``seed``, generated and flown on ``engine`` (on
    ``perception``, default ``truth``): the :class:`ModelRun` of ``backends.run_inprocess`` over
    the same rows (and the worlds, when ``keep_worlds``)."""
    perception = perception or Perception()
    t0 = time.perf_counter()
    results = engine.run(random_blocks(seed, count, model, method, keep_worlds=keep_worlds,
                                       perception=perception), _label(model, perception))
    runs, finals = records_of(results)
    worlds = [w for res in results for w in res.worlds]
    return ModelRun('inprocess', model, runs, time.perf_counter() - t0, finals,
                    perception.mode), worlds


def run_rows(engine: Engine, rows: Sequence[Row], model: str,
             perception: Perception | None = None) -> ModelRun:
    """``rows`` flown on ``engine`` (on ``perception``, default ``truth``): the
    :class:`ModelRun` of ``backends.run_inprocess``."""
    perception = perception or Perception()
    t0 = time.perf_counter()
    runs, finals = records_of(engine.run(row_blocks(rows, model, perception=perception),
                                         _label(model, perception)))
    return ModelRun('inprocess', model, runs, time.perf_counter() - t0, finals,
                    perception.mode)
