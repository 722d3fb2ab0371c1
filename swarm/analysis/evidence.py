"""What the recording itself says it lacks: holes in the robots' ticks and the recorder's
refusals, as notes with counts and times.

- **Holes**: a robot numbers its states and its telemetry by tick (``seq``, from 0, one per
  tick it ran), so a sequence number missing between two recorded ones is a tick the
  recording lacks (lost in the network, at the router or by the recorder); each robot's holes
  are one note per kind, with their count, the ticks lost and when. A robot that restarted
  numbers from 0 again: its ticks are counted run by run, between its restarts
  (:func:`swarm.analysis.contest.restarts`), each restart a note of its own.
- **The recorder's events** (:mod:`swarm.record.sink`): ``rejected`` (refused payloads),
  ``limited`` (payloads beyond their source's budget: a flood) and ``conflict`` (different
  messages under one sequence number, all kept) are throttled to one event a second per
  robot plus a count of the rest (``"<n> more ..."``); their totals per robot and kind, with
  the span of time they cover, are one note each.
- **The followers' own refusals** (:func:`refusal_notes`): the leader states each follower
  refused (implausible, or not continuing the leader's stream) and the times a leader's
  stream came back away from its prediction (probation: the follower braked) or was taken
  again, from their telemetry.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import numpy as np

SHOWN = 8  # holes listed by time in a note; the rest are counted
_MORE = re.compile(r"^(\d+) more ")

WHAT = {
    "rejected": "refused {n:,} messages{of} (payloads that failed the recorder's checks)",
    "limited": "rate-limited {of_}: it sent more than its budget (a flood on its key; {n:,} "
               "messages over it seen and not recorded, more dropped before the recorder saw "
               "them)",
    "conflict": "recorded {n:,} conflicting messages{of}: different messages under one "
                "sequence number (more than one sender under its name), all kept",
}


def hole_notes(run, restarts: Mapping[str, Sequence[float]] | None = None) -> list[str]:
    """One note per robot and kind (states, telemetry) whose recorded ticks have holes;
    ``restarts[robot]``: the run times (s) it started again at, its ticks counted apart."""
    notes = []
    restarts = restarts or {}
    for kind, table in (("states", run.states), ("telemetry", run.telemetry)):
        for rid in sorted(table):
            note = _holes(rid, kind, table[rid].seq, table[rid].t, restarts.get(rid, ()))
            if note:
                notes.append(note)
    return notes


def restart_notes(run, restarts: Mapping[str, Sequence[float]]) -> list[str]:
    """One note per restart: when, and from which number the robot counted again."""
    notes = []
    for rid, times in sorted(restarts.items()):
        s = run.states[rid]
        for t in times:
            before = s.t[s.t < t]
            first = int(s.seq[np.argmin(np.where(s.t >= t, s.t, np.inf))])
            quiet = f" after {t - before.max():.2f} s of silence" if len(before) else ""
            notes.append(f"{rid} restarted at {t:.2f} s{quiet}: from its configured pose, "
                         f"numbering again from {first}; its data before and after are "
                         "judged apart")
    return notes


def _holes(rid: str, kind: str, seq: np.ndarray, t: np.ndarray,
           restarts: Sequence[float] = ()) -> str | None:
    if len(seq) < 2:
        return None
    edges = [-np.inf, *sorted(restarts), np.inf]
    spans, lost, ticks = [], 0, 0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        part = (t >= a) & (t < b)
        found = _gaps(seq[part], t[part])
        if found is not None:
            spans += found[0]
            lost, ticks = lost + found[1], ticks + found[2]
    if not spans:
        return None
    spans.sort()
    widths = [b - a for a, b in spans]
    shown = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in spans[:SHOWN])
    if len(spans) > SHOWN:
        shown += f" and {len(spans) - SHOWN} more"
    return (f"{rid}'s recorded {kind} have {len(spans)} hole{'s' * (len(spans) > 1)}: "
            f"{lost:,} of {ticks:,} ticks missing ({100 * lost / ticks:.2g} %), "
            f"{min(widths):.2f}-{max(widths):.2f} s each, at {shown}")


def _gaps(seq: np.ndarray, t: np.ndarray) -> tuple[list[tuple[float, float]], int, int] | None:
    """The holes of one run of a robot's numbers: their spans (s), ticks lost, ticks."""
    if len(seq) < 2:
        return None
    order = np.argsort(seq, kind="stable")
    s, ts = seq[order], t[order]
    keep = np.r_[True, s[1:] != s[:-1]]  # one per sequence number (conflicts are another note)
    s, ts = s[keep], ts[keep]
    step = np.diff(s)
    at = np.flatnonzero(step > 1)
    if not len(at):
        return [], 0, int(s[-1] - s[0] + 1)
    return ([(float(ts[i]), float(ts[i + 1])) for i in at], int(np.sum(step[at] - 1)),
            int(s[-1] - s[0] + 1))


def event_notes(events: list[dict],
                restarts: Mapping[str, Sequence[float]] | None = None) -> list[str]:
    """One note per robot and kind of the recorder's refusals, rate limits and conflicts;
    the conflicts of a robot that restarted (``restarts[robot]``: when), all from its
    restart on, are its new run reusing its old run's numbers, and said so."""
    restarts = restarts or {}
    totals: dict[tuple[str, str], list] = {}
    for e in events:
        kind = e.get("event")
        if kind not in WHAT:
            continue
        m = _MORE.match(str(e.get("detail", "")))
        n = int(m.group(1)) if m else 1
        entry = totals.setdefault((str(e.get("robot", "")), kind), [0, e["t"], e["t"], set()])
        entry[0] += n
        entry[1], entry[2] = min(entry[1], e["t"]), max(entry[2], e["t"])
        entry[3].add(int(e["t"] // 1))
    notes = []
    for (robot, kind), (n, first, last, seconds) in sorted(totals.items()):
        of = f" of {robot}" if robot else " under no robot of the formation"
        of_ = robot or "senders under no robot of the formation"
        again = restarts.get(robot, ())
        if kind == "conflict" and again and first >= min(again) - 0.1:  # its events' stamps
            text = (f"recorded {n:,} messages of {robot} under sequence numbers its run before "
                    f"its restart at {min(again):.2f} s had used, all kept")
        else:
            text = WHAT[kind].format(n=n, of=of, of_=of_)
        notes.append(f"the recorder {text}, at {first:.2f}-{last:.2f} s "
                     f"({len(seconds)} s with some)")
    return notes


def refusal_notes(reports) -> list[str]:
    """One note per link whose follower refused leader states or put its leader on probation
    (``reports``: :class:`swarm.analysis.links.FollowerReport`)."""
    notes = []
    for r in reports:
        for k in r.links:
            if not (k.rejected or k.probations):
                continue
            said = [f"refused {k.rejected:,} of {k.leader}'s states (implausible, or not "
                    "continuing its stream)"] if k.rejected else []
            if k.probations:
                said.append(f"put {k.leader} on probation {k.probations:,} "
                            f"time{'s' * (k.probations > 1)} (its stream came back away from "
                            f"where it was predicted; {k.follower} braked), and took its "
                            f"stream again {k.resumed:,} time{'s' * (k.resumed != 1)}")
            notes.append(f"{k.follower} {' and '.join(said)}")
    return notes
