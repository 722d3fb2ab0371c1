"""What the data path did to each follower: delays, losses, staleness, saturation.

Computed from a recording's follower telemetry (:class:`swarm.record.columns.TelemetryLog`:
the follower's :class:`swarm.wire.messages.Telemetry` as arrays) and the leaders' recorded
states:

- **delivery delay** of leader samples: the age of the leader's data at use, i.e. the age
  (tick time minus stamp) of each sample at the first follower tick whose newest sample it
  is (samples overtaken by newer ones before a tick are not in it); ``delay_p50`` and
  ``delay_p99`` in ``links.json`` (docs/design.md section 5). Its three parts, per sample:
  **network latency** (arrival minus stamp, the arrival being the router's stamp of the
  sample: the publication and the hop to the router), **queueing** (the injected impairment
  delay: release from the impairment queue minus arrival) and **phase** (the follower's tick
  minus the release: the hop from the router and the wait for the tick; with phased ticks
  about the phase step on an ideal link, a period more where the sample missed the tick it
  was meant for).
  Recordings from before the parts were reported have no queueing or phase (``None``);
- **loss**: the share of the leader's recorded states that never reached the follower's loop
  (lost in the network or by the injected impairment), overall and per second, from the
  follower's own count of delivered samples. Per second, each delivered sample counts in the
  bin of its *send* stamp (see :func:`loss_over_time`), so a sample sent at the end of one
  second and used at the start of the next is not lost in either;
- **staleness episodes**: intervals where the follower braked for want of trustworthy leader
  data (``stale``, ``lost``, ``contested``) or because its tick failed (``fault``), each with
  the label of its first tick (``"stale:r1"``: :func:`swarm.wire.status.label`);
- **saturation time**: how long the follower's inputs were limited;
- **filter consistency** of an EKF follower (its NIS), set by the analysis
  (:mod:`swarm.analysis.consistency`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm.analysis.consistency import FilterConsistency
from swarm.wire.status import is_episode, label

MAX_BINS = 1_000_000  # loss-over-time bins; a longer span (hostile times) gets wider bins


@dataclass
class LeaderLinkReport:
    """One directed link ``leader -> follower``."""

    follower: str
    leader: str
    sent: int  # leader states recorded while the follower ran
    delivered: int  # leader samples handed to the follower's loop
    dropped: int  # lost by the injected impairment (follower's own count)
    rejected: int  # refused by validation (follower's own count)
    delays: np.ndarray  # s, one per delivered sample: the age at use
    latencies: np.ndarray  # s, one per delivered sample: its network part
    loss_t: np.ndarray  # s, bin starts
    loss_rate: np.ndarray  # share lost per bin
    queueing: np.ndarray = field(default_factory=lambda: np.empty(0))  # s, injected delay part
    phase: np.ndarray = field(default_factory=lambda: np.empty(0))  # s, tick phase part
    probations: int = 0  # the leader's stream came back away from its prediction (braked)
    resumed: int = 0  # streams taken after probation

    @property
    def loss(self) -> float:
        """Share of the leader's samples that never reached the follower's loop."""
        return 1.0 - self.delivered / self.sent if self.sent else 0.0

    def summary(self) -> dict:
        def q(a: np.ndarray, p: float) -> float | None:
            return float(np.percentile(a, p)) if len(a) else None

        return {
            "follower": self.follower, "leader": self.leader, "sent": self.sent,
            "delivered": self.delivered, "loss": self.loss, "dropped": self.dropped,
            "rejected": self.rejected, "probations": self.probations, "resumed": self.resumed,
            "delay_p50": q(self.delays, 50), "delay_p99": q(self.delays, 99),
            "latency_p50": q(self.latencies, 50), "latency_p99": q(self.latencies, 99),
            "queueing_p50": q(self.queueing, 50), "queueing_p99": q(self.queueing, 99),
            "phase_p50": q(self.phase, 50), "phase_p99": q(self.phase, 99),
        }


@dataclass
class FollowerReport:
    """One follower: its links, staleness episodes and input saturation."""

    follower: str
    links: list[LeaderLinkReport]
    episodes: list[tuple[float, float, str]] = field(default_factory=list)  # start, end, why
    saturated_s: float = 0.0
    duration_s: float = 0.0
    consistency: FilterConsistency | None = None  # an EKF follower's NIS statistics

    def summary(self) -> dict:
        return {
            "follower": self.follower,
            "links": [k.summary() for k in self.links],
            "stale_episodes": [{"start": a, "end": b, "status": s} for a, b, s in self.episodes],
            "saturated_s": self.saturated_s,
            "saturated_share": self.saturated_s / self.duration_s if self.duration_s else 0.0,
            "nis": None if self.consistency is None else self.consistency.summary(),
        }


def _episodes(tel, dt: float) -> list[tuple[float, float, str]]:
    """``(start, end, label)`` of each run of ticks of ``tel`` (a
    :class:`~swarm.record.columns.TelemetryLog`) whose status is an episode's
    (:func:`swarm.wire.status.is_episode`); times in s."""
    t, codes, names = tel.t, tel.status, tel.statuses
    if not len(t):
        return []
    bad = np.array([is_episode(s) for s in names], dtype=bool)[codes]
    edge = np.diff(bad.astype(np.int8), prepend=0, append=0)
    starts, ends = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1)
    out = []
    for a, b in zip(starts, ends, strict=True):
        end = t[b] if b < len(t) else t[-1] + dt  # still stale or lost at the last tick
        who = int(tel.leader[a])
        out.append((float(t[a]), float(end),
                    label(names[codes[a]], tel.leaders[who] if who >= 0 else None)))
    return out


def _known(a: np.ndarray) -> np.ndarray:
    """``a`` without its NaN entries (parts missing from older telemetry)."""
    return np.array(a[~np.isnan(a)], dtype=float)


def _empty_link(follower: str, leader: str) -> LeaderLinkReport:
    return LeaderLinkReport(follower, leader, 0, 0, 0, 0, np.empty(0), np.empty(0),
                            np.empty(0), np.empty(0))


def _sent(states, window: np.ndarray, restarts: Sequence[float]) -> int:
    """Distinct sequence numbers in ``window``, counted apart in each run between restarts."""
    run_of = np.searchsorted(np.sort(np.asarray(restarts, dtype=float)), states.t, side="right")
    pairs = np.column_stack([run_of[window], states.seq[window]])
    return int(len(np.unique(pairs, axis=0))) if len(pairs) else 0


def follower_report(run, follower: str, leaders: list[str], dt: float,
                    bin_s: float = 1.0,
                    restarts: Mapping[str, Sequence[float]] | None = None) -> FollowerReport:
    """Link statistics of ``follower`` from the recording ``run`` (``dt``, ``bin_s`` in s;
    ``restarts[leader]``: the run times a leader started again at, numbering from 0)."""
    restarts = restarts or {}
    tel = run.telemetry.get(follower)
    report = FollowerReport(follower, [])
    if tel is None or not len(tel):
        report.links = [_empty_link(follower, lid) for lid in leaders]
        return report
    t = tel.t
    report.duration_s = float(t[-1] - t[0] + dt)
    report.saturated_s = float(int(np.count_nonzero(tel.saturated)) * dt)
    report.episodes = _episodes(tel, dt)
    bin_s = max(bin_s, float(t[-1] - t[0]) / MAX_BINS)
    edges = np.arange(t[0], t[-1] + bin_s, bin_s)
    last_row = len(tel) - 1
    for lid in leaders:
        link = tel.links.get(lid)
        if link is None or not len(link.rows):
            delays = lats = queueing = phase = np.empty(0)
            final = (0, 0, 0)
            trust = (0, 0)
        else:
            # A delivery is a tick whose newest sample (its sequence number) changed.
            has = link.seq >= 0
            seqs = link.seq[has]
            new = np.ones(len(seqs), dtype=bool)
            new[1:] = seqs[1:] != seqs[:-1]
            delays, lats = link.age[has][new], link.latency[has][new]
            queueing, phase = (_known(a[has][new]) for a in (link.queueing, link.phase))
            k = len(link.rows) - 1
            final = ((int(link.delivered[k]), int(link.dropped[k]), int(link.rejected[k]))
                     if link.rows[k] == last_row else (0, 0, 0))
            trust = (int(link.probations[k]), int(link.resumed[k]))
        lt = run.states[lid].t if lid in run.states else np.empty(0)
        in_window = (lt >= t[0]) & (lt <= t[-1])
        # States sent: one per sequence number of each run between restarts (a second
        # sender's claims are not the robot's).
        sent = _sent(run.states[lid], in_window, restarts.get(lid, ())) if len(lt) else 0
        delivered = final[0]
        rate = np.full(max(len(edges) - 1, 0), np.nan)
        if len(edges) > 1 and link is not None and len(link.rows):
            slack = (float(np.percentile(delays, 99)) if len(delays) else 0.0) + dt
            rate = loss_over_time(edges, np.sort(lt), t[link.rows], link, float(t[-1]), slack)
        report.links.append(LeaderLinkReport(
            follower, lid, sent, min(delivered, sent) if sent else delivered,
            final[1], final[2], np.array(delays, dtype=float), np.array(lats, dtype=float),
            edges[:-1], rate, queueing, phase, *trust,
        ))
    return report


def loss_over_time(edges: np.ndarray, lt: np.ndarray, tick_t: np.ndarray, link,
                   t_last: float, slack: float) -> np.ndarray:
    """Share of the leader's samples lost, per bin ``[edges[i], edges[i+1])`` of send stamp.

    Parameters
    ----------
    edges : ndarray
        Bin edges (s, run time), increasing.
    lt : ndarray
        Send stamps (s) of every recorded leader state, sorted.
    tick_t : ndarray
        Follower tick times (s) of the telemetry rows of ``link``.
    link : swarm.record.columns.LinkLog
        The follower's statistics of this leader's link (``delivered`` counter, ``age`` and
        ``seq`` of the newest sample used).
    t_last : float
        The follower's last tick (s).
    slack : float
        Samples stamped later than ``t_last - slack`` (s) and not yet used are in flight, not
        lost: they count neither as sent nor as lost.

    Returns
    -------
    ndarray
        Per bin, ``1 - used / sent`` clipped to ``[0, 1]``; NaN where nothing was sent.

    Notes
    -----
    The follower reports, each tick, its cumulative count of used samples and the newest one's
    stamp (tick time minus its age). Between two ticks whose newest stamps are ``s0 < s1``,
    the samples used (growth of the count) are spread evenly over the leader states stamped
    in ``(s0, s1]``, so on a lossless link every state counts exactly once, whatever the tick
    phase. The samples used by the first tick are its newest ones: the leader's earlier
    states were sent before the follower listened.
    """
    rate = np.full(len(edges) - 1, np.nan)
    has = (link.seq >= 0) & np.isfinite(link.age)
    stamps = (tick_t - link.age)[has]
    used = link.delivered[has].astype(float)
    if len(stamps):
        # Keep the ticks whose newest stamp moved forward; a count that grew meanwhile (a
        # late, overtaken sample) is carried into the next kept tick by the cumulative count.
        keep = np.ones(len(stamps), dtype=bool)
        keep[1:] = stamps[1:] > np.maximum.accumulate(stamps)[:-1]
        stamps, used = stamps[keep], used[keep]
    weight = np.zeros(len(lt))
    idx = np.searchsorted(stamps, lt - 1e-9, side="left")  # interval (s[i-1], s[i]]
    if len(stamps):
        n = np.diff(used, prepend=0.0)
        per = np.bincount(idx, minlength=len(stamps) + 1)
        inside = idx < len(stamps)
        weight[inside] = n[idx[inside]] / per[idx[inside]]
        first = np.flatnonzero(idx == 0)  # the first tick used the newest n[0] of them
        weight[first] = 0.0
        weight[first[max(len(first) - int(n[0]), 0):]] = 1.0
    flying = (lt > t_last - slack) & (idx == len(stamps))  # not used yet, maybe in flight
    window = (lt >= edges[0]) & (lt <= t_last) & ~flying
    sent = np.histogram(lt[window], edges)[0]
    got = np.histogram(lt[window], edges, weights=weight[window])[0]
    ok = sent > 0
    rate[ok] = np.clip(1.0 - got[ok] / sent[ok], 0.0, 1.0)
    return rate
