"""Per-run random streams drawn in blocks, consumed as each run's robot would consume them.

A follower's range noise comes from its own generator, ``default_rng([seed, index])``
(:func:`swarm.agent.brain.build_follower`), one standard normal per measured range, and only at
ticks where its brain runs. Over a batch each run keeps its own generator; the draws are taken
a block at a time (``standard_normal(n)`` gives the same numbers as ``n`` single draws) and
handed out run by run, so each run sees exactly the sequence it would see alone.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["plant_seed", "NormalStreams"]

BLOCK = 512  # draws per run fetched at once
PLANT_TAG = 0x9A47
"""Last word of a robot's plant-noise seed, ``[seed, robot_index, PLANT_TAG]``: apart from
its sensor's ``[seed, robot_index]`` (:class:`swarm.config.Plant`)."""


def plant_seed(seed: int, index: int) -> list[int]:
    """The seed of robot ``index``'s plant noise in a run seeded ``seed``."""
    return [seed, index, PLANT_TAG]


class NormalStreams:
    """Standard normals from one generator per run.

    Parameters
    ----------
    seeds : sequence of sequences of int
        Each run's generator seed (``[seed, robot_index]``).
    """

    def __init__(self, seeds: Sequence[Sequence[int]]) -> None:
        self.rngs = [np.random.default_rng(list(s)) for s in seeds]
        n = len(self.rngs)
        self.buf = np.empty((n, BLOCK))
        self.pos = np.full(n, BLOCK)  # every run empty: filled on first use
        self._cols = np.arange(n)

    def draw(self, take: np.ndarray) -> np.ndarray | float:
        """The next normal of every run where ``take`` (a bool array over runs); 0 elsewhere,
        and those runs' streams do not advance (``0.0`` itself when no run takes one)."""
        if not take.any():
            return 0.0
        empty = take & (self.pos >= BLOCK)
        for r in np.flatnonzero(empty):
            self.buf[r] = self.rngs[r].standard_normal(BLOCK)
            self.pos[r] = 0
        out = np.where(take, self.buf[self._cols, np.minimum(self.pos, BLOCK - 1)], 0.0)
        self.pos += take
        return out
