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


def recorded_end(run) -> float:
    """The latest credible state stamp (s) over every robot of ``run`` (``-inf`` if none)."""
    stamps = [s.t for s in run.states.values() if len(s.t)]
    if not stamps:
        return float("-inf")
    t = np.concatenate(stamps)
    log = np.concatenate([s.log_time for s in run.states.values() if len(s.t)]) / 1e9
    offset = log - t
    ok = np.abs(offset - np.median(offset)) <= AGREE_S
    return float(np.max(t[ok])) if ok.any() else float(np.max(t))
