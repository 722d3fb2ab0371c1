"""What the data path did to each follower: delays, losses, staleness, saturation.

Computed from a recording's follower telemetry (:class:`swarm.net.messages.Telemetry`, as
dicts) and the leaders' recorded states:

- **delivery delay** of leader samples: the age (tick time minus stamp) of each sample at the
  first follower tick whose newest sample it is, so it includes injected latency and jitter
  and the tick phase (samples overtaken by newer ones before a tick are not in it);
  **network latency**: receive time minus stamp of the same samples;
- **loss**: the share of the leader's recorded states that never reached the follower's loop
  (lost in the network or by the injected impairment), overall and per second, from the
  follower's own count of delivered samples;
- **staleness episodes**: intervals where the follower reported ``stale:`` or ``lost:``;
- **saturation time**: how long the follower's inputs were limited.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class LeaderLinkReport:
    """One directed link ``leader -> follower``."""

    follower: str
    leader: str
    sent: int  # leader states recorded while the follower ran
    delivered: int  # leader samples handed to the follower's loop
    dropped: int  # lost by the injected impairment (follower's own count)
    rejected: int  # refused by validation (follower's own count)
    delays: np.ndarray  # s, one per delivered sample
    latencies: np.ndarray  # s, one per delivered sample
    loss_t: np.ndarray  # s, bin starts
    loss_rate: np.ndarray  # share lost per bin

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
            "rejected": self.rejected,
            "delay_p50": q(self.delays, 50), "delay_p99": q(self.delays, 99),
            "latency_p50": q(self.latencies, 50), "latency_p99": q(self.latencies, 99),
        }


@dataclass
class FollowerReport:
    """One follower: its links, staleness episodes and input saturation."""

    follower: str
    links: list[LeaderLinkReport]
    episodes: list[tuple[float, float, str]] = field(default_factory=list)  # start, end, why
    saturated_s: float = 0.0
    duration_s: float = 0.0

    def summary(self) -> dict:
        return {
            "follower": self.follower,
            "links": [k.summary() for k in self.links],
            "stale_episodes": [{"start": a, "end": b, "status": s} for a, b, s in self.episodes],
            "saturated_s": self.saturated_s,
            "saturated_share": self.saturated_s / self.duration_s if self.duration_s else 0.0,
        }


def _episodes(t: np.ndarray, status: list[str], dt: float) -> list[tuple[float, float, str]]:
    out, start, why = [], None, ""
    for ti, s in zip(t, status, strict=True):
        bad = s.startswith(("stale:", "lost:"))
        if bad and start is None:
            start, why = ti, s
        elif not bad and start is not None:
            out.append((float(start), float(ti), why))
            start = None
    if start is not None:
        out.append((float(start), float(t[-1] + dt), why))
    return out


def follower_report(run, follower: str, leaders: list[str], dt: float,
                    bin_s: float = 1.0) -> FollowerReport:
    """Link statistics of ``follower`` from the recording ``run``."""
    tel = run.telemetry.get(follower, [])
    t = np.array([m["t"] for m in tel], dtype=float)
    report = FollowerReport(follower, [])
    if not len(t):
        for lid in leaders:
            report.links.append(LeaderLinkReport(follower, lid, 0, 0, 0, 0, np.empty(0),
                                                 np.empty(0), np.empty(0), np.empty(0)))
        return report
    report.duration_s = float(t[-1] - t[0] + dt)
    report.saturated_s = float(sum(bool(m["saturated"]) for m in tel) * dt)
    report.episodes = _episodes(t, [m["status"] for m in tel], dt)
    edges = np.arange(t[0], t[-1] + bin_s, bin_s)
    for lid in leaders:
        delays, lats, got_t, got_n = [], [], [], []
        last = None
        for m in tel:
            s = m["links"].get(lid)
            if s is None:
                continue
            got_t.append(m["t"])
            got_n.append(s.get("delivered", 0))
            if s.get("seq") is None or s["seq"] == last:
                continue
            last = s["seq"]
            delays.append(s["age"])
            lats.append(s["latency"])
        final = tel[-1]["links"].get(lid, {})
        lt = run.states[lid].t if lid in run.states else np.empty(0)
        in_window = (lt >= t[0]) & (lt <= t[-1])
        sent = int(np.count_nonzero(in_window))
        delivered = int(final.get("delivered", 0))
        rate = np.full(max(len(edges) - 1, 0), np.nan)
        if len(edges) > 1 and got_t:
            # Per bin: samples handed to the loop (growth of its counter) against samples sent.
            sent_h = np.histogram(lt[in_window], edges)[0]
            at_edges = np.interp(edges, got_t, got_n)
            got_h = np.diff(at_edges)
            ok = sent_h > 0
            rate[ok] = np.clip(1.0 - got_h[ok] / sent_h[ok], 0.0, 1.0)
        report.links.append(LeaderLinkReport(
            follower, lid, sent, min(delivered, sent) if sent else delivered,
            int(final.get("dropped", 0)), int(final.get("rejected", 0)),
            np.array(delays, dtype=float), np.array(lats, dtype=float),
            edges[:-1], rate,
        ))
    return report
