"""Sweeps: one config over a grid of values and seeds, in local processes or on a Dask cluster.

A sweep is the product of its axes (:mod:`swarm.sim.grid`) times its seeds (the config's
``seed``, ``seed + 1``, ...): one run per (cell, seed), in that order, the seed varying fastest.
Each run is deterministic in its config, so a sweep's result depends neither on the number of
workers nor on where or in which order runs finish: results are put back in grid order.

The engine
----------
An engine turns a batch of configs into their metrics documents (docs/design.md section 5), one per
config, in order: ``engine(configs) -> [document, ...]``. The default,
:func:`swarm.sim.batch.documents`, steps the runs of each structure in a chunk together as
arrays; :func:`one_by_one` runs the reference engine on each config instead. An engine must
be a top-level function (it is pickled by name into worker processes). Runs are handed to it
in chunks of consecutive runs (a few per worker, so a chunk is a large batch), so the seeds of
one cell share a chunk; :mod:`swarm.sim.execute` makes the chunks and runs them.

Cell statistics
---------------
A run *keeps the formation* (:func:`swarm.rundata.outcome.kept`) if it did not diverge and every
link settled. A run's tail RMS is that of its worst link, component by component
(:func:`swarm.rundata.outcome.worst_rms_tail`):
``e0`` is the largest distance-error tail RMS over its links (m), ``e1`` the largest second
component (rad for ``l-phi``, m for ``l-l``; a formation with both mixes units there). Medians
and 90th percentiles are over all runs of a cell, diverged ones included (a cell is not made
to look better by leaving out its failures), with numpy's linear interpolation.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np

from swarm import config as cfg
from swarm.rundata.metrics import trace_document
from swarm.rundata.outcome import kept, worst_rms_tail
from swarm.sim.batch import documents
from swarm.sim.engine import simulate

# run_sweep looks execute up here, so a test may replace it here.
from swarm.sim.execute import execute
from swarm.sim.grid import Axis, Grid, make_grid

__all__ = [
    "Engine",
    "run_one",
    "one_by_one",
    "Plan",
    "plan",
    "run_sweep",
    "document",
    "cell",
    "seeds",
    "Distribution",
]

Document = dict[str, Any]
Engine = Callable[[Sequence[cfg.Config]], list[Document]]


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
        ``{"runs": [...], "cells": [...]}`` as docs/design.md section 5 pins it.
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


def cell(params: dict[str, Any], docs: Sequence[Document]) -> Document:
    """A cell's entry of the sweep document: run and keep counts, tail-RMS median and p90."""
    rms = np.array([worst_rms_tail(d) for d in docs], dtype=float)
    return {"params": dict(params), "runs": len(docs), "kept": sum(map(kept, docs)),
            "rms_tail_median": [float(x) for x in np.median(rms, axis=0)],
            "rms_tail_p90": [float(x) for x in np.percentile(rms, 90, axis=0)]}


# ---- many runs of one config (swarm.study) ---------------------------------------------------


def seeds(config: cfg.Config, n: int, **overrides: Any) -> list[cfg.Config]:
    """``n`` copies of ``config`` with seeds ``0 .. n-1`` (and any other overrides)."""
    if "seed" in overrides:
        raise TypeError("seeds(): the seeds are 0 .. n-1; no seed override")
    config = cfg.with_overrides(config, **overrides)  # checked once, not once a seed
    return [cfg.with_overrides(config, seed=s) for s in range(n)]


@dataclass(frozen=True)
class Distribution:
    """Outcome of a sweep for one link: how many runs kept the formation, and tail RMS spread.

    ``kept`` counts runs that did not diverge and whose link settled (docs/design.md tolerances).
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
