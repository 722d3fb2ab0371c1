"""Monte-Carlo sweeps: one config over many seeds (or variants), in parallel processes.

Each run is independent and deterministic in its seed, so a sweep's result does not depend on
the number of workers or the order in which runs finish.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from swarm import config as cfg
from swarm.sim.engine import simulate
from swarm.sim.metrics import trace_document


def run_one(config: cfg.Config) -> dict[str, Any]:
    """Simulate one config and return its metrics document."""
    return trace_document(simulate(config))


def run_many(
    configs: Sequence[cfg.Config],
    workers: int | None = None,
    label: str = "sweep",
    progress: bool = True,
    fn: Callable[[cfg.Config], Any] = run_one,
) -> list[Any]:
    """``fn(config)`` for each of ``configs``, in order, in up to ``workers`` processes.

    ``fn`` defaults to the metrics document of the run; any top-level (picklable) function of
    a config will do. Call from under ``if __name__ == "__main__":`` (spawned workers).
    """
    workers = max(1, min(workers or os.cpu_count() or 1, len(configs)))
    results: list[dict[str, Any] | None] = [None] * len(configs)
    with Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
        disable=not progress,
    ) as bar:
        task = bar.add_task(label, total=len(configs))
        if workers == 1:
            for i, c in enumerate(configs):
                results[i] = fn(c)
                bar.advance(task)
        else:
            # spawn, not fork: safe even when the parent holds threads (Zenoh, plotting).
            with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
                futures = {pool.submit(fn, c): i for i, c in enumerate(configs)}

                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    bar.advance(task)
    return [r for r in results if r is not None]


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
