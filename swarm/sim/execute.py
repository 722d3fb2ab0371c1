"""Running chunks of work: in this process, in kept spawned processes, or on a Dask cluster.

:func:`execute` hands an *engine* (``engine(configs) -> [result, ...]``, one result per config,
in order) chunks of consecutive configs and puts the results back in the configs' order, so
what it returns depends neither on the number of workers nor on where or in which order the
chunks finish. An engine must be a top-level function: it is pickled by name into worker
processes. Sweeps (:func:`swarm.sim.sweep.run_sweep`) and the studies of ``tools/``
(:func:`run_many`, with a progress bar) run through it.

Workers
-------
``workers=1`` runs in this process. More are spawned processes, kept for the next call
(:func:`swarm.sim.workers.shutdown_pools` stops them, and they stop at exit); an engine that takes a
``progress`` keyword (as :func:`swarm.sim.batch.documents` does) reports the runs it has done
while a chunk runs, in either, so a chunk need not be cut small to move a progress bar
(:mod:`swarm.sim.workers`). With a scheduler's address the chunks go to a Dask cluster
instead, once every worker has shown it runs this swarm, and are counted as they finish;
:class:`ClusterError` says when the cluster cannot take the work.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

from swarm import config as cfg
from swarm.sim.batch import documents
from swarm.sim.runs import group
from swarm.sim.workers import run_local

__all__ = [
    "Engine",
    "CONNECT_TIMEOUT",
    "ClusterError",
    "execute",
    "BATCH_MIN",
    "plan_tasks",
    "cost",
    "chunk_size",
    "check_scheduler",
    "run_many",
]

Engine = Callable[[Sequence[cfg.Config]], list[Any]]
CONNECT_TIMEOUT = 10.0  # s to reach a Dask scheduler and see a worker


class ClusterError(RuntimeError):
    """A Dask scheduler that cannot be reached, has no worker, or whose workers lack swarm."""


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

    The runs are chunked by their structure (:func:`plan_tasks`), so that each chunk is a
    batch as large as the balance of the work allows, and the results are put back in the
    configs' order. ``workers=1`` runs in this process; more, in spawned processes.
    ``on_done(n)`` is called with the runs just done: during a chunk, if the engine reports
    them (locally), else as each chunk finishes. Raises :class:`ClusterError` when the Dask
    cluster cannot take the work.
    """
    if scheduler is not None:
        tasks, out = _on_dask(engine, configs, scheduler, chunk, on_done or _ignore)
    else:
        workers = max(1, workers or os.cpu_count() or 1)
        tasks = plan_tasks(configs, workers, chunk)
        out = run_local(engine, [[configs[i] for i in t] for t in tasks],
                        min(workers, len(tasks)), on_done or _ignore)
    results: list[Any] = [None] * len(configs)
    for task, rs in zip(tasks, out, strict=True):
        for i, r in zip(task, rs, strict=True):
            results[i] = r
    return results


BATCH_MIN = 32
DASK_TASKS_PER_SLOT = 4  # on a cluster the bar moves only as chunks finish


def plan_tasks(configs: Sequence[cfg.Config], slots: int, chunk: int | None = None,
               per_slot: int = 1) -> list[list[int]]:
    """The tasks for ``slots`` workers: lists of indices into ``configs``, each of one
    structure (:func:`swarm.sim.runs.group`), largest first.

    A batch's runs cost less the more of them it holds (Exp 3 at 100 Hz with the LQR and an
    EKF, one core: 15.4 s for 1000 runs in batches of 250, 10.1 s in batches of 500, 8.3 s in
    one), so a structure is split no more than the balance of the work needs:

    - with at least two structures per slot, each structure is one task (split only beyond
      a slot's share of all the runs), and the tasks start in the order of their estimated
      cost (:func:`cost`), largest first, so that no large one starts last;
    - with fewer, each structure is spread evenly over the slots: ``per_slot`` tasks of it
      per slot (:func:`chunk_size`), one by default, so that one config with many seeds on
      ``N`` workers is ``N`` batches of equal size. The progress bar moves within a batch
      (:mod:`swarm.sim.workers`), so it needs no smaller ones.

    ``chunk`` fixes the runs per task instead (consecutive runs in structure order); ``None``
    or 0 leaves it to the rules above.
    """
    if chunk is not None and chunk < 0:
        raise ValueError(f"chunk: runs per task must be >= 0, got {chunk}")
    groups = group(configs)
    if chunk:
        order = [i for g in groups for i in g]
        return [order[i:i + chunk] for i in range(0, len(order), chunk)]
    slots = max(1, slots)
    cap = max(BATCH_MIN, math.ceil(len(configs) / slots))
    tasks = []
    for g in groups:
        size = cap if len(groups) >= 2 * slots else chunk_size(len(g), slots, per_slot)
        pieces = math.ceil(len(g) / size)  # of sizes that differ by one run at most
        bounds = [len(g) * k // pieces for k in range(pieces + 1)]
        tasks += [g[a:b] for a, b in zip(bounds, bounds[1:], strict=False)]
    return sorted(tasks, key=lambda t: -len(t) * cost(configs[t[0]]))  # stable


def cost(config: cfg.Config) -> float:
    """A run's cost in the batch engine, roughly, for ordering tasks only (it never changes a
    result): control ticks times a weight per follower, from the per-run costs measured in
    batches of 1000 (Exp 3 at 100 Hz, one core): weight 1 (about 1.5 ms a second of run) for
    the paper's law or IOL, 5 for the LQR (Hewer's iteration), plus 2 for a Luenberger
    observer and 1.5 for an EKF."""
    weight = 0.0
    for r in config.followers():
        weight += 5.0 if isinstance(r.controller, cfg.LQR) else 1.0
        weight += {cfg.Luenberger: 2.0, cfg.EKF: 1.5}.get(type(r.observer), 0.0)
    return config.duration * config.rate * max(weight, 1.0)


def chunk_size(n: int, slots: int, per_slot: int = 1) -> int:
    """Runs per task of a structure of ``n`` runs spread over ``slots`` workers: up to
    ``per_slot`` tasks per worker, but for more than one none much smaller than
    :data:`BATCH_MIN` runs, below which a batch's per-tick cost is mostly numpy's call
    overhead (100 runs of Exp 3 at 1000 Hz for 10 s on two cores: eight chunks of 13 took
    15.5 s, two of 50 took 4.3 s, at load 3). The number of tasks is a multiple of the
    slots, so that none waits on a last small one."""
    slots = max(1, slots)
    tasks = min(max(1, per_slot) * slots, max(slots, n // BATCH_MIN))
    tasks -= tasks % slots
    return max(1, math.ceil(n / tasks))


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
             on_done: Callable[[int], None]) -> tuple[list[list[int]], list[list]]:
    """The tasks (:func:`plan_tasks`, for the cluster's threads) and their results, on Dask."""
    import distributed  # only a sweep on a cluster needs it

    check_scheduler(address)
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"--scheduler {address}: cannot connect: {exc}") from None
    with client:
        tasks = plan_tasks(configs, _check_workers(client, address), chunk,
                           DASK_TASKS_PER_SLOT)
        chunks = [[configs[i] for i in t] for t in tasks]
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
    return tasks, results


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


def _ignore(_: int) -> None:
    pass


# ---- many configs, one function each (swarm.study, tools/chain_study.py) --------------------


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
    from rich.console import Console  # not in the workers, nor in a sweep without a bar
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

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
