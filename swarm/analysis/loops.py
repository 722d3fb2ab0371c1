"""The robots' own loop statistics from their telemetry, and the notes a reader must see.

Every robot publishes telemetry each tick with ``seq`` (its ticks, from 0), ``missed``
(cumulative deadlines missed: periods skipped because a tick started more than one period
late) and ``faults`` (cumulative failed ticks, each one braked the robot). Per robot:

- ``ticks``: last ``seq`` + 1;
- ``missed``: the last ``missed``;
- ``rate_hz``: the mean rate over the recording, ``(seq_last - seq_first) / (t_last -
  t_first)`` (= ``(ticks - 1) / (t_last - t_first)`` when the first tick is recorded).

A robot that restarted (:func:`swarm.analysis.contest.restarts`) is judged on its last
process: from its first tick after the last restart, with the deadlines it missed since (the
slots of the run before that process began are no loop's lateness); ``restarts`` counts them.

A robot **did not keep its rate** (:func:`kept_rate`) when the ticks it lost (its missed
deadlines, or the shortfall of its mean rate, whichever is more) are more than
:data:`MISSED_SHARE` of its slots *and* at least :data:`MISSED_FLOOR_S` worth of ticks: a
loop that keeps 99 % of its deadlines keeps its rate, and so does a short run whose start-up
cost it a few ticks. Either gives a note, as do faults.
"""

from __future__ import annotations

import numpy as np

from swarm.analysis.span import credible

MISSED_SHARE = 0.01  # share of a loop's slots it may miss and still count as keeping its rate
MISSED_FLOOR_S = 0.5  # s worth of ticks it may always miss (start-up, a busy moment)


def kept_rate(loop: dict, rate: float) -> bool:
    """Whether a robot's loop statistics (``ticks``, ``missed``, ``rate_hz``) kept ``rate``
    (Hz); see the module docstring."""
    slots = loop.get("ticks", 0) + loop.get("missed", 0)
    if not slots:
        return True
    shortfall = slots * max(0.0, 1.0 - loop.get("rate_hz", rate) / rate) if rate else 0.0
    lost = max(loop.get("missed", 0), shortfall)
    return lost <= max(MISSED_SHARE * slots, MISSED_FLOOR_S * rate)


def loop_stats(telemetry: dict, robots: list[str], offset: float = 0.0,
               restarts: dict[str, list[float]] | None = None) -> dict[str, dict]:
    """``{robot: {"ticks", "missed", "late", "rate_hz"}}`` for each of ``robots`` with telemetry
    (and ``"restarts"`` for a robot in ``restarts``: the run times it started again at).

    ``late``: ticks that ran but started more than half a period after their slot
    (:class:`swarm.node.clock.Deadlines`), as the robot counted them.

    ``telemetry`` maps robot ids to :class:`~swarm.record.columns.TelemetryLog`; only
    messages whose stamp agrees with their log time, given the recording's clock ``offset``
    (s, :func:`swarm.analysis.span.clock_offset`), count.
    """
    out = {}
    for rid in robots:
        tel = telemetry.get(rid)
        if tel is None or not len(tel):
            continue
        rows = np.flatnonzero(credible(tel.t, tel.log_time, offset))
        again = (restarts or {}).get(rid, [])
        if again:
            rows = rows[tel.t[rows] >= again[-1]]
        if not len(rows):
            continue
        first, last = rows[0], rows[-1]
        span = float(tel.t[last] - tel.t[first])
        ticks = int(tel.seq[last]) + 1
        steps = int(tel.seq[last]) - int(tel.seq[first])
        # A restarted process counts again from 0 (steps < 0): no mean rate to give.
        rate = steps / span if span > 0 and steps > 0 else 0.0
        missed = int(tel.missed[last]) - (int(tel.missed[first]) if again else 0)
        out[rid] = {"ticks": ticks, "missed": missed, "late": int(tel.late[last]),
                    "rate_hz": round(float(rate), 3)}
        if again:
            out[rid]["restarts"] = len(again)
    return out


def loop_notes(loops: dict[str, dict], telemetry: dict, rate: float) -> list[str]:
    """Notes for loops that did not keep ``rate`` (Hz) and for robots that had faults."""
    notes = []
    for rid, s in loops.items():
        slots = s["ticks"] + s["missed"]
        if not kept_rate(s, rate):
            notes.append(f"{rid} ran at {s['rate_hz']:,.0f} Hz of {rate:,.0f} Hz "
                         f"({s['missed']:,} missed ticks, {100 * s['missed'] / slots:.1f} % "
                         f"of its slots): it did not keep its rate")
        faults = int(np.max(telemetry[rid].faults)) if len(telemetry[rid]) else 0
        if faults:
            notes.append(f"{rid} had {faults:,} failed ticks (faults; each one braked the "
                         "robot)")
    return notes
