"""How long a recording actually ran: its robots' last credible state.

A state's stamp ``t`` (run time, s) and the time it was recorded (log time, ns) move
together: the log time is the stamp plus a constant offset (the run's epoch; 0 for a
simulated recording) plus the transport delay. A state whose stamp disagrees with its log
time by more than :data:`AGREE_S` beyond the recording's typical offset (a hostile or
corrupted stamp, such as ``t = 9e9``) does not count, so it cannot stretch the analysed span.
"""

from __future__ import annotations

import numpy as np

AGREE_S = 2.0  # s: clock offsets between machines and recorder delays stay well inside this


def clock_offset(run) -> float:
    """The recording's typical log time minus stamp (s), over every robot's states."""
    rows = [s for s in run.states.values() if len(s.t)]
    if not rows:
        return 0.0
    return float(np.median(np.concatenate([s.log_time / 1e9 - s.t for s in rows])))


def credible(t: np.ndarray, log_time: np.ndarray, offset: float) -> np.ndarray:
    """Mask of stamps ``t`` (s) that agree with their log times (ns) given ``offset`` (s)."""
    return np.abs(log_time / 1e9 - t - offset) <= AGREE_S


def recorded_end(run) -> float:
    """The latest credible state stamp (s) over every robot of ``run`` (``-inf`` if none)."""
    rows = [s for s in run.states.values() if len(s.t)]
    if not rows:
        return float("-inf")
    offset = clock_offset(run)
    ends = [s.t[ok].max() for s in rows if (ok := credible(s.t, s.log_time, offset)).any()]
    return float(max(ends)) if ends else float(max(s.t.max() for s in rows))
