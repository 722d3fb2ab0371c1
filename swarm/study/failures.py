"""The facts behind the report's failure analysis, computed from the runs just made."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from swarm.rundata.outcome import kept


def slow_observer_pole(h1: float, omega1: float) -> float:
    """Magnitude (1/s) of the slow error pole of the paper's observer (Eq. 24), a root of
    ``s^2 + h1 s + 2 omega1^2``; its real part where the roots are complex."""
    if h1 <= 0:
        raise ValueError(f"h1: must be > 0 1/s, got {h1}")
    return (h1 / 2) * (1 - math.sqrt(max(0.0, 1 - 8 * omega1 * omega1 / (h1 * h1))))


def limit_verdicts(grid: Sequence[tuple[str, str, float]], docs: Sequence[dict]
                   ) -> tuple[dict[str, dict[str, list[tuple[float, bool]]]], float]:
    """Per law and limit, ``(rate in Hz, kept)`` of each run of ``grid`` (``(law, limit,
    rate)`` per document of ``docs``), and the largest bearing error (rad) of a paper's-law
    run lost under a limit (0 if none was)."""
    verdicts: dict[str, dict[str, list[tuple[float, bool]]]] = {}
    worst_phi = 0.0
    for (law, limit, rate), d in zip(grid, docs, strict=True):
        verdicts.setdefault(law, {}).setdefault(limit, []).append((rate, kept(d)))
        if "paper" in law and limit != "none" and not kept(d):
            worst_phi = max(worst_phi, d["links"][0]["max_abs"][1])
    return verdicts, worst_phi


def best_by_median_range(dists: dict[str, list[dict]]) -> str:
    """The label of ``dists`` whose runs have the smallest median tail RMS of ``l - l_d``."""
    return min(dists, key=lambda k: np.median([d["links"][0]["rms_tail"][0]
                                               for d in dists[k]]))
