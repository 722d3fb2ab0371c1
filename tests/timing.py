"""Real-time expectations that hold on a busy machine.

A robot's loop keeps its deadlines when the machine lets it run; on a busy laptop it is held
up now and then. A test that asks what the software does therefore judges each tick by what
the machine let happen around it, as the recording shows, instead of a figure tuned to an idle
machine.
"""

from __future__ import annotations

import numpy as np


def same_period_ages(tick_t: np.ndarray, age: np.ndarray, leader_sent: np.ndarray, dt: float,
                     margin: float = 0.001) -> tuple[np.ndarray, float]:
    """The ages of leader data a follower used at the ticks where it could have used its
    leader's state of the same period, and the share of its ticks that could.

    Parameters
    ----------
    tick_t : ndarray
        The follower's tick times (run time, s), with ``age`` the age (s) of the leader data it
        used at each (NaN before its first sample).
    leader_sent : ndarray
        When the leader sent each of its states (run time, s).
    dt : float
        The control period (s). Phase offsets are less than half of it.
    margin : float
        How long (s) before a tick a state must have been sent to count as there in time: the
        hop through the router, with room for a busy machine.

    Returns
    -------
    (ndarray, float)
        The ages at the ticks whose leader had sent, between ``dt / 2`` and ``margin`` before
        the tick, a state (of this period, then); and the share of ticks with such a state. A
        follower that uses the same period's data has all those ages under ``dt / 2``; where
        the leader was late, the machine decided, not the follower.
    """
    sent = np.sort(np.asarray(leader_sent, dtype=float))
    ok = np.isfinite(age)
    tick_t, age = np.asarray(tick_t, dtype=float)[ok], np.asarray(age, dtype=float)[ok]
    i = np.searchsorted(sent, tick_t - margin, side="right") - 1
    newest = np.where(i >= 0, sent[np.maximum(i, 0)], -np.inf)
    could = tick_t - newest < dt / 2
    return age[could], float(np.mean(could)) if len(could) else 0.0
