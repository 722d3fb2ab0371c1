"""How a study makes its runs: on the local pool, each distinct config once, by stage.

A study asks for metrics documents of lists of configs; :class:`Runner` runs them with
:func:`swarm.sim.execute.run_many` and announces each stage, or hands back the documents
of configs it ran ahead (:meth:`Runner.ahead`), so that small tables sharing configs run
together and keep both workers busy.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgspec

from swarm import config as cfg
from swarm.sim.batch import documents
from swarm.sim.execute import run_many


def document(config: cfg.Config) -> dict:
    """One run's metrics document, by whichever engine is faster for it alone (a worker's
    task; top level, so that it pickles)."""
    return documents([config])[0]


class Runner:
    """``runner(configs, label, fn=None)``: the metrics documents of ``configs`` (or
    ``fn(config)`` of each, one task a run), in order.

    Parameters
    ----------
    announce : callable, optional
        Called as ``announce(label, n_runs)`` when a stage's runs begin
        (:class:`swarm.study.stages.Stages`).
    """

    def __init__(self, announce: Callable[[str, int], None] | None = None) -> None:
        self._announce = announce
        self._done: dict[bytes, dict] = {}  # documents made ahead, by config

    def __call__(self, configs: list[cfg.Config], label: str,
                 fn: Callable[[cfg.Config], Any] | None = None) -> list:
        keys = [msgspec.json.encode(c) for c in configs]
        if fn is None and all(k in self._done for k in keys):
            return [self._done[k] for k in keys]
        if self._announce is not None:
            self._announce(label, len(configs))
        return run_many(configs, label=label, fn=fn)

    def ahead(self, configs: list[cfg.Config], label: str) -> None:
        """Run many small tables' configs in one call (few of them share a structure, so
        together they keep both workers busy where each table alone would not), each
        distinct config once, in the order given; later calls for them are answered here."""
        unique = {msgspec.json.encode(c): c for c in configs}
        # One task per run: these runs are few of a kind (mostly run by the reference engine)
        # and their costs differ tenfold, so the workers take them one at a time.
        self._done.update(zip(unique, self(list(unique.values()), label, document),
                              strict=True))


def run_together(run: Callable[[list, str], list], named: dict, label: str) -> dict:
    """Each entry's configs (``name -> list``) run in one call of ``run``, so that runs of
    one structure from all entries share batches, and the pool balances the whole study
    rather than one small cell at a time; the results come back per entry, in order."""
    flat = [c for configs in named.values() for c in configs]
    docs, out, at = run(flat, label), {}, 0
    for name, configs in named.items():
        out[name], at = docs[at:at + len(configs)], at + len(configs)
    return out
