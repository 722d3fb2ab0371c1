"""The chain study's tables in Markdown, and its number formats."""

from __future__ import annotations

import numpy as np

from swarm.study.chain import Scenario, ms, pct


def fmt(x: float) -> str:
    """``x`` to two significant digits below 1e-3, four decimals below 1, else three
    significant digits; ``-`` if not finite."""
    if not np.isfinite(x):
        return "-"
    return f"{x:.2g}" if abs(x) < 1e-3 else f"{x:.4f}" if abs(x) < 1 else f"{x:.3g}"


def famp(a: np.ndarray) -> str:
    """Median of per-seed factors, with the range when seeds differ."""
    a = a[np.isfinite(a)]
    if not len(a):
        return "-"
    lo, mid, hi = np.min(a), np.median(a), np.max(a)
    return f"{mid:.3f}" if hi - lo < 5e-4 else f"{mid:.3f} [{lo:.3f}, {hi:.3f}]"


def depth_table(scs: list[Scenario], attr: str, unit: str) -> list[str]:
    """Per scenario, the median over seeds of ``attr`` at each depth and its amplification."""
    d = scs[0].depths
    out = ["| latency | loss | prediction | " + " | ".join(f"d{k}" for k in d)
           + " | amplification / depth | l-l only (d2+) |",
           "|---|---|---|" + "---|" * len(d) + "---|---|"]
    for s in scs:
        a = getattr(s, attr)
        amp = {"rms": (s.amp, s.amp_ll), "peak": (s.amp_peak, None),
               "peak_tail": (s.amp_peak_tail, None)}[attr]
        ll = "-" if amp[1] is None else famp(amp[1])
        out.append(f"| {ms(s.latency)} | {pct(s.loss)} | {'on' if s.predict else 'off'} | "
                   + " | ".join(fmt(x) for x in np.median(a, axis=0))
                   + f" | {famp(amp[0])} | {ll} |")
    out.append(f"\nValues in {unit}, median over seeds; amplification: median over seeds of the "
               "per-seed geometric mean, [min, max] over seeds when they differ.\n")
    return out


def link_table(scs: list[Scenario]) -> list[str]:
    """Per scenario, what its links did: applied loss, data age, braking, divergence."""
    out = ["| chain | latency | loss | prediction | applied loss (min-max over links) "
           "| oldest leader data used (s) | braking ticks | near-singular ticks "
           "| saturated ticks | diverged runs | unsettled links |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in scs:
        lr = s.loss_real
        out.append(
            f"| {s.n} | {ms(s.latency)} | {pct(s.loss)} | {'on' if s.predict else 'off'} | "
            f"{pct(round(float(np.min(lr)), 3))} - {pct(round(float(np.max(lr)), 3))} | "
            f"{np.max(s.max_age):.2f} | {int(s.braking.sum())} | {int(s.near_singular.sum())} | "
            f"{int(s.saturated.sum())} | {s.diverged}/{len(s.runs)} | {s.unsettled} |")
    out.append("\nCounts are totals over all followers and seeds of the scenario; 'oldest leader "
               "data used' is the largest age of the newest delivered leader sample at any tick "
               "(latency plus the longest loss burst), over all followers and seeds. Start-up "
               "ticks before the first sample arrives ('waiting') are not counted as braking. "
               "'Unsettled' counts follower links (seeds included) that do not stay within 0.05 "
               "m / 0.05 rad to the end (docs/design.md tolerances; mostly a matter of the "
               "impairment noise floor, see the tail RMS).\n")
    return out
