"""Chunks of runs in this process or in kept spawned processes, with the runs done reported
while a chunk runs, not only when it ends.

An engine (``engine(configs) -> [result, ...]``) that takes a ``progress`` keyword is handed a
callable to call now and then with the number of the chunk's runs done so far (a float: the
batch engine's runs advance together, so half of a batch of 500 reads 250). In this process
the counts go straight to ``on_done``; from a worker process they go through a queue the
worker inherits at its start (one per pool, so no task carries one), which the parent drains
while it waits for the chunks. Either way ``on_done`` sees whole runs, in increments that add
up to each chunk's size by the time it is done, and no result depends on them.
"""

from __future__ import annotations

import atexit
import inspect
import itertools
import math
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import get_context
from queue import Empty
from typing import Any

__all__ = ["run_local", "takes_progress", "call", "shutdown_pools"]

Engine = Callable[..., list[Any]]
POLL = 0.1  # s between the parent's looks at the progress queue

_POOLS: dict[int, tuple[ProcessPoolExecutor, Any]] = {}
_CALLS = itertools.count()  # tells this call's reports from a cancelled earlier one's
_QUEUE: Any = None  # in a worker: where its reports go


def run_local(engine: Engine, chunks: list[list], workers: int,
              on_done: Callable[[int], None]) -> list[list]:
    """``engine`` on each chunk, in this process (``workers <= 1``) or in ``workers`` kept
    spawned processes; the results in the chunks' order. ``on_done(n)`` is called with the
    runs just done, during the chunks and as they finish."""
    if workers <= 1:
        results = []
        for c in chunks:
            count = _Count(len(c), on_done)
            results.append(call(engine, c, count))
            count.finish()
        return results
    return _in_pool(engine, chunks, workers, on_done)


def takes_progress(engine: Engine) -> bool:
    """Whether ``engine`` takes a ``progress`` keyword (runs done so far)."""
    try:
        return "progress" in inspect.signature(engine).parameters
    except (TypeError, ValueError):  # a builtin without a signature
        return False


def call(engine: Engine, configs: Sequence, progress: Callable[[float], None]) -> list[Any]:
    """``engine(configs)``, with ``progress`` when the engine takes it."""
    if takes_progress(engine):
        return engine(configs, progress=progress)
    return engine(configs)


def shutdown_pools() -> None:
    """Stop the kept worker processes."""
    while _POOLS:
        pool, queue = _POOLS.popitem()[1]
        pool.shutdown(wait=True, cancel_futures=True)
        queue.close()


# ---- the parent's side ----------------------------------------------------------------------


class _Count:
    """One chunk's runs reported so far: whole runs, never past the chunk's size, the rest
    when it finishes."""

    def __init__(self, size: int, on_done: Callable[[int], None]) -> None:
        self.size, self.on_done, self.reported = size, on_done, 0

    def __call__(self, runs: float) -> None:
        n = min(self.size, math.floor(runs)) - self.reported
        if n > 0:
            self.reported += n
            self.on_done(n)

    def finish(self) -> None:
        self(self.size)


def _pool(workers: int) -> tuple[ProcessPoolExecutor, Any]:
    """A pool of ``workers`` spawned processes and their progress queue, kept for the next
    call: spawning imports numpy and swarm afresh, a second or more per call that a study
    making twenty calls would pay twenty times. Shut down at exit, or at once by a failure."""
    if workers not in _POOLS:
        # spawn, not fork: safe even when the parent holds threads (Zenoh, plotting).
        ctx = get_context("spawn")
        queue = ctx.Queue()
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                                   initargs=(queue,))
        _POOLS[workers] = pool, queue
        if len(_POOLS) == 1:
            atexit.register(shutdown_pools)
    return _POOLS[workers]


def _in_pool(engine: Engine, chunks: list[list], workers: int,
             on_done: Callable[[int], None]) -> list[list]:
    pool, queue = _pool(workers)
    tag = next(_CALLS)
    results: list[list] = [[] for _ in chunks]
    counts = [_Count(len(c), on_done) for c in chunks]
    pending = {pool.submit(_run_chunk, engine, c, tag, i): i for i, c in enumerate(chunks)}
    try:
        while pending:
            done, _ = wait(pending, timeout=POLL, return_when=FIRST_COMPLETED)
            _drain(queue, tag, counts, pending.values())
            for fut in done:
                i = pending.pop(fut)
                results[i] = fut.result()
                counts[i].finish()
    except BaseException:  # an error or Ctrl-C: drop what has not started, and the pool
        for fut in pending:
            fut.cancel()
        _POOLS.pop(workers, None)
        pool.shutdown(wait=True, cancel_futures=True)
        queue.close()
        raise
    return results


def _drain(queue: Any, tag: int, counts: list[_Count], running: Any) -> None:
    """Every report waiting in the queue to its chunk's count; a finished chunk's late
    reports and an earlier call's are dropped."""
    live = set(running)
    while True:
        try:
            t, i, runs = queue.get_nowait()
        except Empty:
            return
        if t == tag and i in live:
            counts[i](runs)


# ---- a worker's side ------------------------------------------------------------------------


def _init_worker(queue: Any) -> None:
    global _QUEUE
    _QUEUE = queue
    # A worker must be able to exit with reports still unread (the parent stops draining
    # when a chunk fails): progress may be lost then, never the shutdown.
    queue.cancel_join_thread()


def _run_chunk(engine: Engine, configs: list, tag: int, index: int) -> list[Any]:
    return call(engine, configs, _Reporter(tag, index))


class _Reporter:
    """A chunk's runs done, into the worker's queue each time a whole run more is done: at
    most one report a run, and the batch engine reports at most a hundred times a batch."""

    def __init__(self, tag: int, index: int) -> None:
        self.tag, self.index, self.sent = tag, index, 0

    def __call__(self, runs: float) -> None:
        if math.floor(runs) > self.sent:
            self.sent = math.floor(runs)
            _QUEUE.put((self.tag, self.index, self.sent))
