"""Figures of a lab run, read from its recording and its analysis.

All times are run times (s since the epoch, the robots' tick times). A follower's status comes
from its recorded telemetry (:mod:`swarm.wire.status`), its true errors from the analysis'
trace (recorded states of both ends, the metrics' tolerances: 0.05 m, 0.05 rad). Where the
recorder lost a robot's data (its session was down), the trace's errors are NaN and count as
out of tolerance, so nothing is called settled that was not seen settled.
"""

from __future__ import annotations

import math

import numpy as np

from swarm.rundata.metrics import settle_time, tolerances
from swarm.wire.status import is_braking, is_episode


def _tel(run, robot: str):
    tel = run.telemetry.get(robot)
    if tel is None or not len(tel):
        raise ValueError(f"no telemetry recorded for {robot}")
    return tel


def _statuses(tel) -> np.ndarray:
    return np.array(tel.statuses, dtype=object)[tel.status]


def first_episode(run, robot: str, after: float) -> tuple[float, str] | None:
    """The first tick at or after ``after`` whose status is a braking episode's (stale, lost,
    contested, fault), with that status; ``None`` if there is none."""
    tel = _tel(run, robot)
    names = _statuses(tel)
    bad = np.array([is_episode(s) for s in names], dtype=bool) & (tel.t >= after)
    if not bad.any():
        return None
    i = int(np.flatnonzero(bad)[0])
    return float(tel.t[i]), str(names[i])


def longest_gap(run, robot: str, start: float, end: float) -> float:
    """The longest time (s) between two consecutive recorded ticks of ``robot`` that overlap
    ``[start, end]``: one period on time, more where its loop was held up (the machine's
    scheduling delay as this robot met it); 0 with fewer than two ticks there."""
    t = _tel(run, robot).t
    i, j = int(np.searchsorted(t, start, side="right")) - 1, int(np.searchsorted(t, end))
    span = t[max(i, 0):min(j + 1, len(t))]
    return float(np.max(np.diff(span))) if len(span) >= 2 else 0.0


def resumed(run, robot: str, after: float) -> float | None:
    """The first tick at or after ``after`` at which ``robot`` no longer brakes (its law runs
    on fresh leader data again), or ``None``."""
    tel = _tel(run, robot)
    names = _statuses(tel)
    ok = ~np.array([is_braking(s) for s in names], dtype=bool) & (tel.t >= after)
    return float(tel.t[np.flatnonzero(ok)[0]]) if ok.any() else None


def tick_after(run, robot: str, after: float) -> dict:
    """The first recorded telemetry message of ``robot`` at or after ``after`` (a dict: ``t``,
    ``status``, ``leader``, ``applied``...); ``ValueError`` if there is none."""
    tel = _tel(run, robot)
    i = int(np.searchsorted(tel.t, after))
    if i >= len(tel):
        raise ValueError(f"no telemetry of {robot} after t = {after:.2f} s")
    return tel[i]


def stopped(run, robot: str, after: float, until: float) -> float | None:
    """The first recorded tick in ``[after, until]`` at which ``robot``'s applied speed is zero
    (it braked to a stop), or ``None``."""
    s = run.states[robot]
    hit = (s.t >= after) & (s.t <= until) & (s.v == 0.0)
    return float(s.t[np.flatnonzero(hit)[0]]) if hit.any() else None


def braking_episodes(reports, follower: str) -> list[tuple[float, float, str]]:
    """``(start, end, label)`` of ``follower``'s braking episodes, from the analysis' link
    reports (``links.json``'s ``stale_episodes``)."""
    for r in reports:
        if r.follower == follower:
            return list(r.episodes)
    raise ValueError(f"no link report for {follower}")


def _link(trace, follower: str):
    for link in trace.links:
        if link.follower == follower:
            return link
    raise ValueError(f"no link of follower {follower} in the trace")


def settled(trace, follower: str, start: float = 0.0, end: float = math.inf) -> float | None:
    """When ``follower``'s true errors entered tolerance for good within ``[start, end)``:
    the earliest tick of that window after which every tick of it is within 0.05 m (and
    0.05 rad); ``None`` if its last tick is outside (or missing). With the whole run as the
    window this is the metrics document's ``settle_time``."""
    link = _link(trace, follower)
    window = (trace.t >= start - 1e-9) & (trace.t < end)
    return settle_time(trace.t[window], link.errors[window], tolerances(link.scheme))


def within(trace, follower: str, start: float, end: float) -> bool:
    """Whether ``follower``'s true errors stay within tolerance at every tick of
    ``[start, end)`` (missing data counts as outside)."""
    link = _link(trace, follower)
    window = (trace.t >= start - 1e-9) & (trace.t < end)
    err = np.abs(link.errors[window])
    return bool(window.any() and np.all(err <= tolerances(link.scheme)))


def max_error(trace, follower: str, start: float, end: float) -> list[float | None]:
    """The largest absolute true errors of ``follower`` over ``[start, end)``, per component;
    missing data is skipped (``None`` where there is none)."""
    link = _link(trace, follower)
    window = (trace.t >= start - 1e-9) & (trace.t < end)
    out: list[float | None] = []
    for col in np.abs(link.errors[window]).T:
        seen = col[np.isfinite(col)]
        out.append(float(seen.max()) if len(seen) else None)
    return out


def alive_events(run, robot: str) -> list[tuple[float, str]]:
    """``(t, "alive" | "gone")`` liveliness changes of ``robot`` that the recorder saw during
    the run (``t`` within the run: those before the epoch are stamped otherwise)."""
    return [(float(e["t"]), e["event"]) for e in run.events
            if e.get("robot") == robot and e.get("event") in ("alive", "gone")
            and 0.0 <= float(e["t"]) < 1e6]


def loss_between(report, leader: str, start: float, end: float = math.inf) -> float:
    """Share of ``leader``'s samples lost on the way to the report's follower, over the
    one-second bins (by send stamp) that lie wholly within ``[start, end)``."""
    for k in report.links:
        if k.leader == leader:
            bins = (k.loss_t >= start) & (k.loss_t + 1.0 <= end)
            rates = k.loss_rate[bins]
            return float(np.nanmean(rates)) if np.isfinite(rates).any() else math.nan
    raise ValueError(f"{report.follower} has no link from {leader}")


def across_gap(run, robot: str, t: float) -> dict[str, float] | None:
    """What ``robot`` did during the longest silence of its recorded states that ends after
    run time ``t`` (the recorder did not hear from it): the states either side (``t0``,
    ``t1`` in s), its speed before (``v0``, m/s) and how far it got (``travel``, m, straight
    line); ``None`` if no state follows ``t``."""
    s = run.states[robot]
    i0 = max(int(np.searchsorted(s.t, t, side="right")) - 1, 0)
    if i0 + 1 >= len(s.t):
        return None
    i = i0 + int(np.argmax(np.diff(s.t[i0:])))
    return {"t0": float(s.t[i]), "t1": float(s.t[i + 1]), "v0": float(s.v[i]),
            "travel": float(np.hypot(s.x[i + 1] - s.x[i], s.y[i + 1] - s.y[i]))}


def gaps(run, robot: str, longer: float = 0.05) -> list[tuple[float, float]]:
    """Stretches (start, end) of run time with no recorded state of ``robot`` for more than
    ``longer`` s: what the recorder did not receive."""
    t = run.states[robot].t
    d = np.diff(t)
    return [(float(t[i]), float(t[i + 1])) for i in np.flatnonzero(d > longer)]


def states_in(path) -> dict[str, int]:
    """States and telemetry messages per robot in the recording at ``path``
    (``"<robot>/state"``, ``"<robot>/telemetry"``): what a recorder heard at all."""
    from swarm.record.reader import read_run

    run = read_run(path)
    heard = {f"{r}/state": len(s.t) for r, s in run.states.items()}
    heard |= {f"{r}/telemetry": len(t) for r, t in run.telemetry.items()}
    return heard
