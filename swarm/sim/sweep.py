"""Sweeps: one config over a grid of values and seeds, in local processes or on a Dask cluster.

A sweep is the product of its axes (:mod:`swarm.sim.grid`) times its seeds (the config's
``seed``, ``seed + 1``, ...): one run per (cell, seed), in that order, the seed varying fastest.
Each run is deterministic in its config, so a sweep's result depends neither on the number of
workers nor on where or in which order runs finish: results are put back in grid order.

The engine
----------
An engine turns a batch of configs into their metrics documents (DESIGN.md section 5), one per
config, in order: ``engine(configs) -> [document, ...]``. The default,
:func:`swarm.sim.batch.documents`, steps the runs of each structure in a chunk together as
arrays; :func:`one_by_one` runs the reference engine on each config instead. An engine must
be a top-level function (it is pickled by name into worker processes). Runs are handed to it
in chunks of consecutive runs (a few per worker, so a chunk is a large batch), so the seeds of
one cell share a chunk.

Cell statistics
---------------
A run *keeps the formation* (:func:`kept`) if it did not diverge and every link settled. A
run's tail RMS is that of its worst link, component by component (:func:`worst_rms_tail`):
``e0`` is the largest distance-error tail RMS over its links (m), ``e1`` the largest second
component (rad for ``l-phi``, m for ``l-l``; a formation with both mixes units there). Medians
and 90th percentiles are over all runs of a cell, diverged ones included (a cell is not made
to look better by leaving out its failures), with numpy's linear interpolation.
"""

from __future__ import annotations

import atexit
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from functools import partial
from multiprocessing import get_context
from typing import Any

import msgspec
import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from swarm import config as cfg
from swarm.sim.batch import documents
from swarm.sim.engine import simulate
from swarm.sim.grid import Axis, Grid, make_grid
from swarm.sim.runs import group
from swarm.sim.metrics import trace_document

Document = dict[str, Any]
Engine = Callable[[Sequence[cfg.Config]], list[Document]]
CONNECT_TIMEOUT = 10.0  # s to reach a Dask scheduler and see a worker


class ClusterError(RuntimeError):
    """A Dask scheduler that cannot be reached, has no worker, or whose workers lack swarm."""


def run_one(config: cfg.Config) -> Document:
    """Simulate one config and return its metrics document."""
    return trace_document(simulate(config))


def one_by_one(configs: Sequence[cfg.Config]) -> list[Document]:
    """The reference engine (:func:`swarm.sim.engine.simulate`) on each config, in order."""
    return [run_one(c) for c in configs]


# ---- the sweep ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plan:
    """A validated sweep: the grid's cells and the seeds each cell runs with."""

    grid: Grid
    seeds: tuple[int, ...]

    @property
    def runs(self) -> list[tuple[int, int]]:
        """``(cell index, seed)`` of every run, in grid order."""
        return [(i, s) for i in range(len(self.grid.cells)) for s in self.seeds]

    def configs(self) -> list[cfg.Config]:
        """The config of every run: its cell's config with its seed (nothing else changes)."""
        return [msgspec.structs.replace(self.grid.configs[i], seed=s) for i, s in self.runs]


def plan(config: cfg.Config, axes: Sequence[Axis], n_seeds: int = 1) -> Plan:
    """The sweep of ``config`` over ``axes`` and ``n_seeds`` seeds, checked before any run.

    Raises :class:`~swarm.sim.grid.GridError` for a path or value the config refuses, and
    ``ValueError`` for ``n_seeds < 1`` or a formation without followers (nothing to measure).
    """
    if n_seeds < 1:
        raise ValueError(f"--seeds: must be >= 1, got {n_seeds}")
    if not config.followers():
        raise ValueError(f"{config.name}: no follower, so no formation error to sweep")
    return Plan(make_grid(config, axes), tuple(config.seed + k for k in range(n_seeds)))


def run_sweep(
    sweep: Plan,
    engine: Engine = documents,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk: int | None = None,
    on_done: Callable[[int], None] | None = None,
) -> Document:
    """Make every run of ``sweep`` with ``engine`` and return the sweep document.

    Parameters
    ----------
    sweep : Plan
        From :func:`plan`.
    engine : callable
        ``configs -> metrics documents`` (see the module's notes).
    workers : int, optional
        Local processes (default: one per core); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``) to run on instead.
    chunk : int, optional
        Runs per task (default: about four tasks per worker).
    on_done : callable, optional
        Called with the number of runs just finished, as chunks finish.

    Returns
    -------
    dict
        ``{"runs": [...], "cells": [...]}`` as DESIGN.md section 5 pins it.
    """
    docs = execute(engine, sweep.configs(), workers, scheduler, chunk, on_done)
    return document(sweep, docs)


def document(sweep: Plan, docs: Sequence[Document]) -> Document:
    """The sweep document of ``sweep``'s runs, given their metrics documents in grid order."""
    cells, n = sweep.grid.cells, len(sweep.seeds)
    runs = [{"params": dict(cells[i]), "seed": s, "metrics": doc}
            for (i, s), doc in zip(sweep.runs, docs, strict=True)]
    return {"runs": runs,
            "cells": [cell(cells[i], docs[i * n:(i + 1) * n]) for i in range(len(cells))]}


def kept(doc: Document) -> bool:
    """Whether a run kept the formation: it did not diverge and every link settled."""
    return not doc["diverged"] and all(k["settle_time"] is not None for k in doc["links"])


def worst_rms_tail(doc: Document) -> list[float]:
    """The run's tail RMS ``[e0, e1]``: the largest of its links', component by component."""
    return [max(k["rms_tail"][j] for k in doc["links"]) for j in (0, 1)]


def cell(params: dict[str, Any], docs: Sequence[Document]) -> Document:
    """A cell's entry of the sweep document: run and keep counts, tail-RMS median and p90."""
    rms = np.array([worst_rms_tail(d) for d in docs], dtype=float)
    return {"params": dict(params), "runs": len(docs), "kept": sum(map(kept, docs)),
            "rms_tail_median": [float(x) for x in np.median(rms, axis=0)],
            "rms_tail_p90": [float(x) for x in np.percentile(rms, 90, axis=0)]}


# ---- running batches ------------------------------------------------------------------------


def execute(
    engine: Engine,
    configs: Sequence[cfg.Config],
    workers: int | None = None,
    scheduler: str | None = None,
    chunk: int | None = None,
    on_done: Callable[[int], None] | None = None,
) -> list[Any]:
    """``engine`` over ``configs`` in chunks, locally or on Dask; results in the configs' order.

    The runs are chunked in order of their structure (:func:`swarm.sim.runs.group`), so that a
    chunk holds as few structures as it can and each is a large batch for the batch engine;
    the results are put back in the configs' order. ``workers=1`` runs in this process; more,
    in spawned processes. Raises :class:`ClusterError` when the Dask cluster cannot take the
    work.
    """
    order = [i for members in group(configs) for i in members]
    configs = [configs[i] for i in order]
    if scheduler is not None:
        out = _on_dask(engine, configs, scheduler, chunk, on_done or _ignore)
    else:
        workers = max(1, workers or os.cpu_count() or 1)
        size = chunk or chunk_size(len(configs), workers)
        chunks = [list(configs[i:i + size]) for i in range(0, len(configs), size)]
        out = _flat(_local(engine, chunks, min(workers, len(chunks)), on_done or _ignore))
    results: list[Any] = [None] * len(out)
    for i, r in zip(order, out, strict=True):
        results[i] = r
    return results


TASKS_PER_SLOT = 4


def chunk_size(n: int, slots: int) -> int:
    """Runs per task: about four tasks per worker, enough to balance uneven runs and to move
    the progress bar, few enough that each chunk is a batch large enough for arrays to pay."""
    return max(1, math.ceil(n / (TASKS_PER_SLOT * max(1, slots))))


_POOLS: dict[int, ProcessPoolExecutor] = {}


def _pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes, kept for the next call: spawning imports
    numpy and swarm afresh, a second or more per call that a study making twenty calls would
    pay twenty times. Shut down at exit, or at once by a failure."""
    pool = _POOLS.get(workers)
    if pool is None:
        # spawn, not fork: safe even when the parent holds threads (Zenoh, plotting).
        pool = _POOLS[workers] = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))
        if len(_POOLS) == 1:
            atexit.register(shutdown_pools)
    return pool


def shutdown_pools() -> None:
    """Stop the kept worker processes."""
    while _POOLS:
        _POOLS.popitem()[1].shutdown(wait=True, cancel_futures=True)


def _local(engine: Engine, chunks: list[list], workers: int,
           on_done: Callable[[int], None]) -> list[list]:
    results: list[list] = [[] for _ in chunks]
    if workers <= 1:
        for i, c in enumerate(chunks):
            results[i] = engine(c)
            on_done(len(c))
        return results
    pool = _pool(workers)
    pending = {pool.submit(engine, c): i for i, c in enumerate(chunks)}
    try:
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                i = pending.pop(fut)
                results[i] = fut.result()
                on_done(len(chunks[i]))
    except BaseException:  # an error or Ctrl-C: drop what has not started, and the pool
        for fut in pending:
            fut.cancel()
        _POOLS.pop(workers, None)
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    return results


def check_scheduler(address: str) -> None:
    """Raise ``ValueError`` naming ``address`` unless it reads as a Dask scheduler's address
    (``tcp://HOST:PORT``, ``tls://...``, or ``HOST:PORT``); imports Dask."""
    from distributed.comm import parse_address, parse_host_port
    from distributed.comm.registry import get_backend

    try:
        scheme, location = parse_address(address)
        get_backend(scheme)
        if scheme != "inproc":
            parse_host_port(location)
    except ValueError as exc:
        raise ValueError(f"--scheduler {address}: not a scheduler address ({exc})") from None


def _on_dask(engine: Engine, configs: Sequence[cfg.Config], address: str, chunk: int | None,
             on_done: Callable[[int], None]) -> list[Any]:
    import distributed  # only a sweep on a cluster needs it

    check_scheduler(address)
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"--scheduler {address}: cannot connect: {exc}") from None
    with client:
        slots = _check_workers(client, address)
        size = chunk or chunk_size(len(configs), slots)
        chunks = [list(configs[i:i + size]) for i in range(0, len(configs), size)]
        futures = client.map(engine, chunks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[list] = [[] for _ in chunks]
        try:
            for fut in distributed.as_completed(futures, loop=client.loop):
                i = index[fut.key]
                results[i] = fut.result()
                on_done(len(chunks[i]))
        except distributed.KilledWorker as exc:
            raise ClusterError(f"--scheduler {address}: a worker died running a chunk: {exc}"
                               ) from None
    return _flat(results)


def _check_workers(client: Any, address: str) -> int:
    """The cluster's worker threads, once every worker has shown it imports our swarm."""
    import swarm

    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
    except TimeoutError:
        raise ClusterError(f"--scheduler {address}: no worker joined within "
                           f"{CONNECT_TIMEOUT:g} s") from None
    try:  # a lambda travels by value, so it needs no swarm on the worker to arrive there
        versions = client.run(lambda: __import__("swarm").__version__)
    except ImportError as exc:
        raise ClusterError(f"--scheduler {address}: a worker cannot import swarm ({exc}); "
                           "install this checkout on every worker") from None
    other = {w: v for w, v in versions.items() if v != swarm.__version__}
    if other:
        raise ClusterError(f"--scheduler {address}: workers run another swarm: {other} "
                           f"(here {swarm.__version__})")
    return sum(client.nthreads().values())


def _flat(chunks: Iterable[list]) -> list[Any]:
    return [r for c in chunks for r in c]


def _ignore(_: int) -> None:
    pass


# ---- many configs, one function each (tools/reproduce.py, tools/chain_study.py) ---------------


def run_many(
    configs: Sequence[cfg.Config],
    workers: int | None = None,
    label: str = "sweep",
    progress: bool = True,
    fn: Callable[[cfg.Config], Any] | None = None,
    engine: Callable[[Sequence[cfg.Config]], list[Any]] = documents,
) -> list[Any]:
    """``engine(chunk)`` over ``configs`` (or ``fn(config)`` of each), results in order, in up
    to ``workers`` processes, with a progress bar (runs, runs per second, time left) on
    stderr.

    By default the runs go through the batch engine (:func:`swarm.sim.batch.documents`: their
    metrics documents) in a few large chunks per worker; another ``engine`` (configs -> one
    result each) may return anything. A ``fn`` (any top-level, picklable function of a config)
    is called run by run instead. Call from under ``if __name__ == "__main__":`` (spawned
    workers).
    """
    with Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
        disable=not progress,
    ) as bar:
        task = bar.add_task(label, total=len(configs), rate="")
        t0 = time.perf_counter()

        def done(n: int) -> None:
            bar.advance(task, n)
            runs = bar.tasks[0].completed
            bar.update(task, rate=f"{runs / max(time.perf_counter() - t0, 1e-9):.1f} runs/s")

        if fn is None:
            return execute(engine, configs, workers, on_done=done)
        return execute(partial(_each, fn), configs, workers, chunk=1, on_done=done)


def _each(fn: Callable[[cfg.Config], Any], configs: Sequence[cfg.Config]) -> list[Any]:
    return [fn(c) for c in configs]


def seeds(config: cfg.Config, n: int, **overrides: Any) -> list[cfg.Config]:
    """``n`` copies of ``config`` with seeds ``0 .. n-1`` (and any other overrides)."""
    return [cfg.with_overrides(config, seed=s, **overrides) for s in range(n)]


@dataclass(frozen=True)
class Distribution:
    """Outcome of a sweep for one link: how many runs kept the formation, and tail RMS spread.

    ``kept`` counts runs that did not diverge and whose link settled (DESIGN.md tolerances).
    RMS statistics are over all runs (m, and rad or m by scheme).
    """

    runs: int
    kept: int
    diverged: int
    rms_median: tuple[float, float]
    rms_p90: tuple[float, float]
    rms_max: tuple[float, float]
    settle_median: float | None

    @staticmethod
    def of(docs: Iterable[dict[str, Any]], follower: str) -> Distribution:
        rows, settles, kept, diverged, n = [], [], 0, 0, 0
        for doc in docs:
            n += 1
            link = next(k for k in doc["links"] if k["follower"] == follower)
            rows.append(link["rms_tail"])
            diverged += doc["diverged"]
            if not doc["diverged"] and link["settle_time"] is not None:
                kept += 1
                settles.append(link["settle_time"])
        r = np.array(rows, dtype=float)

        def pair(a: np.ndarray) -> tuple[float, float]:
            return float(a[0]), float(a[1])

        return Distribution(
            n,
            kept,
            diverged,
            pair(np.median(r, axis=0)),
            pair(np.percentile(r, 90, axis=0)),
            pair(np.max(r, axis=0)),
            float(np.median(settles)) if settles else None,
        )
