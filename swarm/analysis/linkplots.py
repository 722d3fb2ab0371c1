"""Plots of the data path (delivery-delay histograms and loss over time, per link) and of the
filters' NIS."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _finish(fig, ax, path: Path, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_delays(reports, path: Path) -> None:
    """Histogram of leader-sample delivery delays (ms) for every link, with network latency."""
    links = [k for r in reports for k in r.links]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    hi = max([np.percentile(k.delays, 99.5) for k in links if len(k.delays)] + [1e-3])
    bins = np.linspace(0, 1000 * hi * 1.05, 60)
    # bins is an array: matplotlib takes one, though its stub asks for a Sequence[float].
    for k in links:
        if len(k.delays):
            ax.hist(1000 * k.delays, bins=bins, histtype="step", lw=1.3,  # type: ignore[arg-type]
                    label=f"{k.leader} -> {k.follower}: delivery "
                          f"(p50 {1000 * np.median(k.delays):.1f} ms)")
    for k in links[:1]:
        if len(k.latencies):
            ax.hist(1000 * k.latencies, bins=bins, histtype="stepfilled", alpha=0.25,  # type: ignore[arg-type]
                    label=f"{k.leader} -> {k.follower}: network latency "
                          f"(p50 {1000 * np.median(k.latencies):.2f} ms)")
    _finish(fig, ax, path, "delay (ms): tick time minus leader stamp, at first use", "samples",
            "leader data delay per link")


def plot_loss(reports, path: Path) -> None:
    """Share of leader samples that never reached the follower, per second, per link."""
    fig, ax = plt.subplots(figsize=(8, 4))
    for r in reports:
        for k in r.links:
            if len(k.loss_t):
                ax.step(k.loss_t, 100 * k.loss_rate, where="post", lw=1.1,
                        label=f"{k.leader} -> {k.follower} ({100 * k.loss:.1f} % overall)")
        for a, b, _ in r.episodes:
            ax.axvspan(a, b, color="r", alpha=0.1, lw=0)
    _finish(fig, ax, path, "t (s)", "lost leader samples (%)",
            "loss of leader data over time (shaded: stale or lost leader)")


def plot_nis(reports, path: Path) -> None:
    """Each EKF follower's NIS over time: samples, 1 s running mean, chi-square 95 % bound."""
    from swarm.analysis.consistency import CHI2_1_95

    fig, ax = plt.subplots(figsize=(8, 4))
    for r in reports:
        c = r.consistency
        if c is None or not len(c.t):
            continue
        ax.plot(c.t, c.nis, ".", ms=1.5, alpha=0.25)
        dt = float(np.median(np.diff(c.t))) if len(c.t) > 1 else 1.0
        w = max(1, min(len(c.nis), round(1.0 / dt))) if dt > 0 else 1
        mean = np.convolve(c.nis, np.ones(w) / w, mode="valid")
        ax.plot(c.t[w - 1:], mean, lw=1.4,
                label=f"{r.follower}: 1 s mean (after {c.start:.3g} s: {c.mean_nis:.2f}, "
                      f"{c.verdict})")
        ax.axvspan(float(c.t[0]), c.start, color="0.5", alpha=0.08, lw=0)  # start-up, left out
    ax.axhline(CHI2_1_95, color="k", ls="--", lw=1, label=f"chi-square(1) 95 % ({CHI2_1_95})")
    ax.axhline(1.0, color="k", ls=":", lw=1, label="consistent mean (1)")
    ax.set_ylim(0, 3 * CHI2_1_95)
    _finish(fig, ax, path, "t (s)", "NIS", "filter consistency: normalized innovation squared")
