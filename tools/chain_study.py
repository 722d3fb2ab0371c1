"""Regenerate docs/chain-study.md and docs/figures/chain-*.png from simulator runs made now.

How formation errors grow with depth along the chained triangle strip of
:func:`swarm.sim.formations.triangle_strip` (``r1`` leads, ``r2`` keeps ``l-phi`` to ``r1``,
every later ``r{i}`` keeps ``l-l`` to the two robots before it), with and without link
impairment (latency, bursty loss) and with leader prediction on and off. Every number, table,
figure and claim in the report comes from the runs below; nothing is typed in by hand.

Usage: tools/chain-study [--seeds N] [--workers N] [--quick]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from _pinned import pin  # tools/, the script's own directory

if __name__ == "__main__":
    pin()  # before numpy: the same libm, numpy and BLAS code paths on every x86-64 machine

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402

from swarm import config as cfg  # noqa: E402
from swarm.rundata.metrics import tail_mask, trace_document  # noqa: E402
from swarm.sim import runs  # noqa: E402
from swarm.sim.batch import simulate_batch  # noqa: E402
from swarm.sim.engine import simulate  # noqa: E402
from swarm.sim.execute import run_many  # noqa: E402
from swarm.sim.formations import triangle_strip  # noqa: E402
from swarm.study.stages import Stages  # noqa: E402
from swarm.wire.status import Status, is_episode  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FIGS = DOCS / "figures"

CHAINS = (5, 10)
LATENCIES = (0.0, 0.05, 0.1)  # s, one-way, on every link
LOSSES = (0.0, 0.1, 0.2)  # stationary loss of the Gilbert-Elliott chain
PREDICT = (False, True)
P_BG = 0.2  # bad -> good per sample: mean burst 1 / P_BG = 5 samples
STALE_AFTER = 1.0  # s
RATE, DURATION = 100.0, 60.0  # Hz, s (tail = last 10 s, swarm.rundata.metrics.tail_mask)
FIG_CHAIN = 10  # the chain the figures show
FIG_LATENCY = 0.05  # s, latency of the loss figure


# ---- scenarios and runs -------------------------------------------------------------------


def burst(loss: float) -> cfg.GilbertElliott | None:
    """Gilbert model with mean burst ``1 / P_BG`` samples and stationary loss ``loss``."""
    if loss == 0:
        return None
    return cfg.GilbertElliott(p_gb=P_BG * loss / (1.0 - loss), p_bg=P_BG, loss_good=0.0,
                              loss_bad=1.0)


def link(latency: float, loss: float, predict: bool) -> cfg.Link:
    return cfg.Link(latency=latency, burst=burst(loss), predict=predict, stale_after=STALE_AFTER)


def scenario_config(n: int, latency: float, loss: float, predict: bool, seed: int) -> cfg.Config:
    """``triangle_strip(n)`` at ``RATE``/``DURATION`` with the same link on every follower."""
    c = triangle_strip(n, rate=RATE, duration=DURATION, seed=seed)
    lk = link(latency, loss, predict)
    for r in c.followers():
        c = cfg.with_robot(c, r.id, link=lk)
    return c


def study_batch(configs: Sequence[cfg.Config]) -> list[dict[str, Any]]:
    """The batch engine's traces of ``configs`` (each structure's runs together), each made
    into :func:`record`. A top-level function: the sweep library hands it chunks of runs in
    worker processes."""
    out: list = [None] * len(configs)
    for members in runs.group(configs):
        traces = simulate_batch([configs[i] for i in members], trace=True)
        for i, trace in zip(members, traces, strict=True):
            out[i] = record(configs[i], trace)
    return out


def record(config: cfg.Config, trace) -> dict[str, Any]:
    """One run's per-follower scalar distance-error measures and link record.

    Distance errors only: ``l - l_d`` for the ``l-phi`` follower, the two ``l_i - l_i_d`` for
    the ``l-l`` ones (the larger of the two per measure). Also counted from the trace: braking
    ticks (``stale``), start-up ``waiting`` ticks, ``near-singular`` ticks, saturated ticks,
    the loss the links actually applied and the oldest leader data used.
    """
    index = {r.id: i for i, r in enumerate(config.robots)}
    doc = trace_document(trace)
    robots = []
    for lt, lm in zip(trace.links, doc["links"], strict=True):
        cols = [0] if lt.scheme == "l-phi" else [0, 1]
        finite = np.all(np.isfinite(lt.errors), axis=1)
        t, e = trace.t[finite], lt.errors[finite]
        tail = tail_mask(t, trace.duration)
        if len(t) and not tail.any():
            tail = tail_mask(t, float(t[-1]))
        st = lt.status
        age = lt.age[np.isfinite(lt.age)] if lt.age is not None else np.array([])
        robots.append({
            "id": lt.follower,
            "depth": index[lt.follower],
            "scheme": lt.scheme,
            "rms": max(lm["rms_tail"][j] for j in cols),
            "peak": max(lm["max_abs"][j] for j in cols),
            "peak_tail": float(np.max(np.abs(e[tail][:, cols]))) if tail.any() else math.nan,
            "initial": float(np.max(np.abs(lt.errors[0, cols]))),
            "bearing_rms": lm["rms_tail"][1] if lt.scheme == "l-phi" else None,
            "settle": lm["settle_time"],
            "braking": sum(is_episode(s) for s in st),
            "waiting": sum(s == Status.WAITING for s in st),
            "near_singular": sum(s == Status.NEAR_SINGULAR for s in st),
            "saturated": int(np.sum(lt.saturated)),
            "loss": lt.loss if lt.loss is not None else math.nan,
            "max_age": float(age.max()) if len(age) else math.nan,
        })
    return {"diverged": doc["diverged"], "t_end": float(trace.t[-1]), "robots": robots}


def run_all(configs: Sequence[cfg.Config], workers: int, label: str) -> list[dict[str, Any]]:
    """:func:`study_batch` over ``configs`` in ``workers`` spawned processes, in order.

    Each run returns the per-robot record above, which needs the trace's per-tick statuses,
    ages and link losses that a metrics document does not carry.
    """
    return run_many(configs, workers, label, engine=study_batch)


# ---- aggregation ---------------------------------------------------------------------------


def geo_amp(values: np.ndarray) -> float:
    """Geometric mean of consecutive ratios ``values[k+1] / values[k]``."""
    v = np.asarray(values, dtype=float)
    if len(v) < 2 or np.any(~np.isfinite(v)) or np.any(v <= 0):
        return math.nan
    return float(np.exp(np.mean(np.log(v[1:] / v[:-1]))))


class Scenario:
    """All seeds of one (chain, latency, loss, predict): per-depth arrays of shape (seeds, D)."""

    def __init__(self, key: tuple, runs: list[dict[str, Any]]) -> None:
        self.n, self.latency, self.loss, self.predict = key
        self.runs = runs
        self.depths = np.array([r["depth"] for r in runs[0]["robots"]])

        def arr(name: str) -> np.ndarray:
            return np.array([[r[name] for r in run["robots"]] for run in runs], dtype=float)

        self.rms, self.peak, self.peak_tail = arr("rms"), arr("peak"), arr("peak_tail")
        self.initial = arr("initial")
        self.braking, self.waiting = arr("braking"), arr("waiting")
        self.near_singular, self.saturated = arr("near_singular"), arr("saturated")
        self.loss_real, self.max_age = arr("loss"), arr("max_age")
        self.diverged = sum(run["diverged"] for run in runs)
        self.unsettled = int(sum(r["settle"] is None for run in runs for r in run["robots"]))
        # per seed: amplification over all depth steps, and over the l-l steps only (depth >= 2)
        self.amp = np.array([geo_amp(row) for row in self.rms])
        self.amp_ll = np.array([geo_amp(row[1:]) for row in self.rms])
        self.amp_peak = np.array([geo_amp(row) for row in self.peak])
        self.amp_peak_tail = np.array([geo_amp(row) for row in self.peak_tail])
        self.steps = self.rms[:, 1:] / self.rms[:, :-1]  # (seeds, D - 1) per-step ratios

    @property
    def label(self) -> str:
        return (f"chain {self.n}, {ms(self.latency)}, loss {pct(self.loss)}, "
                f"prediction {'on' if self.predict else 'off'}")

    def med(self, a: np.ndarray) -> np.ndarray:
        return np.median(a, axis=0)


def ms(s: float) -> str:
    return f"{s * 1000:g} ms"


def pct(x: float) -> str:
    return f"{x * 100:g} %"


def fmt(x: float) -> str:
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


# ---- figures ------------------------------------------------------------------------------

COLORS = {0.0: "tab:blue", 0.05: "tab:orange", 0.1: "tab:red"}
LOSS_COLORS = {0.0: "tab:blue", 0.1: "tab:purple", 0.2: "tab:brown"}


def _band(ax, x, a: np.ndarray, color: str, label: str, ls: str = "-") -> None:
    ax.plot(x, np.median(a, axis=0), ls, marker="o", ms=4, color=color, label=label)
    if len(a) > 1 and np.ptp(a, axis=0).max() > 0:
        ax.fill_between(x, np.min(a, axis=0), np.max(a, axis=0), color=color, alpha=0.18, lw=0)


def _depth_axes(ax, depths: np.ndarray, ylabel: str | None) -> None:
    ax.set_yscale("log")
    ax.set_xticks(depths)
    ax.set_xlabel("depth in the chain (r2 = 1, l-phi; deeper = l-l)")
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)


def fig_latency(sc: dict, name: str) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), sharey=True)
    for ax, pred in zip(axes, PREDICT, strict=True):
        for lat in LATENCIES:
            s = sc[(FIG_CHAIN, lat, 0.0, pred)]
            _band(ax, s.depths, s.rms, COLORS[lat], f"latency {ms(lat)}")
        _depth_axes(ax, s.depths, "tail RMS of distance error (m)" if not pred else None)
        ax.set_title(f"prediction {'on' if pred else 'off'}")
        ax.legend(fontsize=8)
    fig.suptitle(f"Chain of {FIG_CHAIN}, no loss: tail RMS (last 10 s) of the distance error "
                 "against depth")
    fig.tight_layout()
    fig.savefig(FIGS / name, dpi=100)
    plt.close(fig)


def fig_loss(sc: dict, name: str, n_seeds: int) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), sharey=True)
    for ax, pred in zip(axes, PREDICT, strict=True):
        for loss in LOSSES:
            s = sc[(FIG_CHAIN, FIG_LATENCY, loss, pred)]
            _band(ax, s.depths, s.rms, LOSS_COLORS[loss], f"bursty loss {pct(loss)}")
        _depth_axes(ax, s.depths, "tail RMS of distance error (m)" if not pred else None)
        ax.set_title(f"prediction {'on' if pred else 'off'}")
        ax.legend(fontsize=8)
    fig.suptitle(f"Chain of {FIG_CHAIN}, latency {ms(FIG_LATENCY)}: tail RMS against depth "
                 f"(line: median, band: min-max over {n_seeds} seeds)")
    fig.tight_layout()
    fig.savefig(FIGS / name, dpi=100)
    plt.close(fig)


def fig_peak(sc: dict, name: str) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharey="row")
    worst = max(LOSSES)
    for col, pred in enumerate(PREDICT):
        for row, (attr, what) in enumerate((("peak", "whole run (incl. start-up)"),
                                            ("peak_tail", "tail (last 10 s)"))):
            ax = axes[row, col]
            for lat in LATENCIES:
                for loss, ls in ((0.0, "-"), (worst, "--")):
                    s = sc[(FIG_CHAIN, lat, loss, pred)]
                    _band(ax, s.depths, getattr(s, attr), COLORS[lat],
                          f"{ms(lat)}, loss {pct(loss)}", ls)
            _depth_axes(ax, s.depths, f"peak |distance error| (m),\n{what}" if col == 0 else None)
            if attr == "peak":  # start-up peaks span less than a decade
                ax.set_yscale("linear")
            ax.set_title(f"prediction {'on' if pred else 'off'}: peak over the {what}",
                         fontsize=10)
            ax.legend(fontsize=7, ncol=2, handlelength=3.5)
    fig.suptitle(f"Chain of {FIG_CHAIN}: peak distance error against depth "
                 f"(solid: no loss, dashed: {pct(worst)} bursty loss, median over seeds)")
    fig.tight_layout()
    fig.savefig(FIGS / name, dpi=100)
    plt.close(fig)


def fig_amp(sc: dict, name: str) -> None:
    grids = {}
    for n in CHAINS:
        for pred in PREDICT:
            grids[(n, pred)] = np.array([[np.median(sc[(n, lat, loss, pred)].amp)
                                          for loss in LOSSES] for lat in LATENCIES])
    vals = np.concatenate([g.ravel() for g in grids.values()])
    lo, top = min(0.9, float(np.nanmin(vals))), max(1.1, float(np.nanmax(vals)))
    norm = TwoSlopeNorm(vcenter=1.0, vmin=lo, vmax=top)
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5), layout="constrained")
    for (n, pred), ax in zip(grids, axes.ravel(), strict=True):
        g = grids[(n, pred)]
        im = ax.imshow(g, cmap="RdBu_r", norm=norm, origin="lower", aspect="auto")
        for (i, j), v in np.ndenumerate(g):
            ax.text(j, i, f"{v:.3f}", ha="center", va="center", fontsize=11,
                    color="white" if v > 1 + 0.6 * (top - 1) or v < 1 - 0.6 * (1 - lo)
                    else "black")
        ax.set_xticks(range(len(LOSSES)), [pct(x) for x in LOSSES])
        ax.set_yticks(range(len(LATENCIES)), [ms(x) for x in LATENCIES])
        ax.set_xlabel("bursty loss (stationary)")
        ax.set_ylabel("latency")
        ax.set_title(f"chain {n} (depths 1-{n - 1}), prediction {'on' if pred else 'off'}",
                     fontsize=10)
    fig.colorbar(im, ax=axes, shrink=0.8, label="amplification per depth (>1: errors grow)")
    fig.suptitle("Per-depth amplification of the tail RMS: geometric mean of depth k+1 / depth k "
                 "(median over seeds)\na ratio between the robots of one scenario; the absolute "
                 "errors are in figures 1-3 and the tables")
    fig.savefig(FIGS / name, dpi=100)
    plt.close(fig)


# ---- report ---------------------------------------------------------------------------------


def depth_table(scs: list[Scenario], attr: str, unit: str) -> list[str]:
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


def ratio_word(x: float, tol: float = 0.005) -> str:
    if x > 1 + tol:
        return f"grow by a factor {x:.3f} per depth"
    if x < 1 - tol:
        return f"shrink by a factor {x:.3f} per depth (grow by {1 / x:.3f} towards the leader)"
    return f"stay about level (factor {x:.3f} per depth)"


def ripple(trace, window: float = 0.5) -> np.ndarray:
    """Per follower: RMS over the tail of the distance error minus its ``window`` s moving
    average (the fast part of the error), the larger of an l-l robot's two; m."""
    k = max(1, int(round(window * RATE)))
    kernel = np.ones(k) / k
    tail = tail_mask(trace.t, trace.duration)
    out = []
    for lt in trace.links:
        cols = [0] if lt.scheme == "l-phi" else [0, 1]
        vals = []
        for j in cols:
            e = lt.errors[:, j]
            fast = e - np.convolve(e, kernel, mode="same")
            ok = tail & (np.arange(len(e)) < len(e) - k)  # keep clear of the edge effect
            vals.append(float(np.sqrt(np.mean(fast[ok] ** 2))))
        out.append(max(vals))
    return np.array(out)


def findings(sc: dict[tuple, Scenario], n_seeds: int, fast: dict[tuple, np.ndarray]) -> list[str]:
    """The 'what the figures show' text; every claim is computed from the scenarios."""
    N = FIG_CHAIN
    L: list[str] = []
    w = L.append
    deep = N - 1
    hi, worst_loss = max(LATENCIES), max(LOSSES)

    def med(a) -> float:
        return float(np.median(a))

    def at(lat, loss, pred, n=N) -> Scenario:
        return sc[(n, lat, loss, pred)]

    def onoff(pred: bool) -> str:
        return "on" if pred else "off"

    # -- ideal links
    base = at(0.0, 0.0, False)
    r = np.median(base.rms, axis=0)
    w(f"- **No impairment.** With ideal links (0 ms, no loss) the chain of {N} has tail RMS "
      f"{fmt(r[0])} m at depth 1 and {fmt(r[-1])} m at depth {deep}: errors "
      f"{ratio_word(med(base.amp))}. That is the IOL law's tracking error against a leader that "
      "keeps turning, with no impairment and no noise: the floor the other scenarios add to. "
      f"The robots tick phased as in `swarm launch` (a follower {1e3 * cfg.PHASE_STEP:g} ms after "
      "its leaders within the period, `phase_step`), so even an ideal link delivers data that "
      "old; with `phase_step = 0` every follower would act on its leaders' state of the same "
      "instant.")
    if np.array_equal(at(0.0, 0.0, False).rms, at(0.0, 0.0, True).rms):
        w("  With zero latency and no loss every sample is this tick's, prediction has nothing to "
          "bridge, and the runs with prediction on and off are identical.")

    # -- latency, no loss (figure 1)
    for pred in PREDICT:
        parts = []
        for lat in LATENCIES[1:]:
            s = at(lat, 0.0, pred)
            rr = np.median(s.rms, axis=0)
            parts.append(f"at {ms(lat)} the tail RMS goes from {fmt(rr[0])} m (depth 1) to "
                         f"{fmt(rr[-1])} m (depth {deep}), errors {ratio_word(med(s.amp))}")
        w(f"- **Latency, no loss, prediction {onoff(pred)}** (figure 1): " + "; ".join(parts) + ".")
    lat_lin = [med(at(lat, 0.0, False).rms[:, 0]) for lat in LATENCIES[1:]]
    per_s = [v / lat for v, lat in zip(lat_lin, LATENCIES[1:], strict=True)]
    prop = max(per_s) / min(per_s) < 1.15
    w(f"  Without prediction the error is {'roughly' if prop else 'not'} proportional to the "
      "latency: depth 1 has "
      + ", ".join(f"{fmt(v)} m at {ms(lat)}" for v, lat in zip(lat_lin, LATENCIES[1:], strict=True))
      + f" ({fmt(lat_lin[-1] / LATENCIES[-1])} m per second of latency at {ms(hi)}, "
      f"{fmt(lat_lin[0] / LATENCIES[1])} at {ms(LATENCIES[1])}).")

    # -- where the growth happens
    s = at(hi, 0.0, False)
    steps = np.median(s.steps, axis=0)
    k_max = int(np.argmax(steps))
    w(f"- **Where the growth happens.** The per-step ratios are far from uniform: for "
      f"{s.label} the largest step is depth {k_max + 1} -> {k_max + 2} (x{steps[k_max]:.2f}), "
      f"the smallest x{np.min(steps):.2f}, and {int(np.sum(steps < 1))} of {len(steps)} steps "
      f"are below 1. Over the `l-l` depths alone (2 to {deep}) the factor is "
      f"{med(s.amp_ll):.3f}, against {med(s.amp):.3f} over all depths, so "
      + ("much of the growth is the step from the `l-phi` robot to the first `l-l` robot."
         if steps[0] > max(steps[1:]) else "the growth is spread along the `l-l` part.")
      + " The geometric mean over all steps equals `(e_deepest / e_1)^(1 / (depths - 1))`: it "
      "summarises end-to-end growth, not any single step.")

    # -- prediction
    impaired = [(lat, loss) for lat in LATENCIES[1:] for loss in LOSSES]
    better_all = [(lat, loss) for lat, loss in impaired
                  if np.all(np.median(at(lat, loss, False).rms, axis=0)
                            > np.median(at(lat, loss, True).rms, axis=0))]
    off, on = at(hi, 0.0, False), at(hi, 0.0, True)
    gain = np.median(off.rms, axis=0) / np.median(on.rms, axis=0)
    w(f"- **What prediction buys.** With latency, prediction lowers the median tail RMS at every "
      f"depth in {len(better_all)} of {len(impaired)} scenarios (latency > 0, any loss). At "
      f"{ms(hi)} without loss it lowers it {gain[0]:.0f}-fold at depth 1 and {gain[-1]:.0f}-fold "
      f"at depth {deep} ({fmt(med(off.rms[:, -1]))} -> {fmt(med(on.rms[:, -1]))} m). "
      + ("Because it removes much more of the error near the head than at the tail, the "
         f"*relative* growth per depth is steeper with prediction ({med(on.amp):.3f} against "
         f"{med(off.amp):.3f} without), although every robot is better off: a factor per "
         "depth compares robots with each other, not scenarios." if med(on.amp) > med(off.amp)
         and gain[0] > gain[-1] else
         f"The per-depth factor is {med(on.amp):.3f} with prediction and {med(off.amp):.3f} "
         "without.")
      + " Prediction holds each leader's reported inputs over the sample's age; that is exact "
      "only while those inputs stay constant. The leader `r1` follows a smooth profile, while "
      "each follower's inputs also carry its own corrections, which is consistent with the "
      "prediction residual growing down the chain.")
    g_loss = (med(at(hi, worst_loss, False).rms[:, -1])
              / med(at(hi, worst_loss, True).rms[:, -1]))
    w(f"  With {pct(worst_loss)} bursty loss on top of {ms(hi)} its benefit at depth {deep} "
      f"{'shrinks' if g_loss < gain[-1] else 'changes'} from {gain[-1]:.1f}-fold to "
      f"{g_loss:.1f}-fold; during a burst the prediction horizon is the burst's length plus "
      "the latency, and the held inputs are wrong for longer.")

    # -- loss at fixed latency (figure 2)
    parts = []
    for pred in PREDICT:
        sub = [f"{fmt(med(at(FIG_LATENCY, loss, pred).rms[:, -1]))} m at {pct(loss)}"
               for loss in LOSSES]
        f0 = med(at(FIG_LATENCY, 0.0, pred).amp)
        f2 = med(at(FIG_LATENCY, worst_loss, pred).amp)
        parts.append(f"prediction {onoff(pred)}: depth-{deep} tail RMS {', '.join(sub)}; "
                     f"per-depth factor {f0:.3f} without loss and {f2:.3f} with "
                     f"{pct(worst_loss)}")
    trend = []
    for pred in PREDICT:
        m = [med(at(FIG_LATENCY, loss, pred).rms[:, -1]) for loss in LOSSES]
        s_hi = at(FIG_LATENCY, worst_loss, pred).rms[:, -1]
        if np.all(np.diff(m) > 0):
            trend.append(f"with prediction {onoff(pred)} it rises with every step of loss")
        else:
            trend.append(f"with prediction {onoff(pred)} it does not rise at every step (at "
                         f"{pct(worst_loss)} the seeds range from {fmt(float(np.min(s_hi)))} to "
                         f"{fmt(float(np.max(s_hi)))} m)")
    w(f"- **Bursty loss at {ms(FIG_LATENCY)}** (figure 2), medians over {n_seeds} seeds: "
      + "; ".join(parts) + ". For the deepest robot, " + "; ".join(trend) + ". A lost sample "
      "means acting on older data: loss adds a random extra delay on top of the latency.")
    lossy = [k for k in sc if k[0] == N and k[2] > 0]
    kspread = max(lossy, key=lambda k: np.max(sc[k].rms[:, -1]) / np.min(sc[k].rms[:, -1]))
    spread = float(np.max(sc[kspread].rms[:, -1]) / np.min(sc[kspread].rms[:, -1]))
    flat = max(float(np.max(np.ptp(sc[k].rms, axis=0))) for k in sc if k[2] == 0)
    w(f"  Seeds drive only the loss draws (no sensor noise, no jitter). Across seeds the "
      f"deepest robot's tail RMS varies by up to a factor {spread:.2f} ({sc[kspread].label}); "
      + ("without loss all seeds give identical runs."
         if flat == 0 else f"without loss the largest spread is {flat:.2g} m."))

    # -- peaks, transients and excursions (figures 3 and 5)
    p = at(0.0, 0.0, False)
    pk = np.median(p.peak, axis=0)
    init = float(np.median(p.initial[:, -1]))
    w(f"- **Peaks** (figure 3). Over the whole run the peak is mostly the start-up: followers "
      f"start 0.3 m off their slots, which is an initial distance error of {fmt(init)} m for "
      f"the deeper `l-l` robots. With ideal links the whole-run peak is {fmt(pk[0])} m at depth "
      f"1 and {fmt(pk[-1])} m at depth {deep}: the start-up transient does not grow down the "
      f"chain (factor {med(p.amp_peak):.3f} per depth).")
    over = [s for k, s in sc.items() if k[0] == N
            and med(s.peak[:, -1]) > 1.1 * med(s.initial[:, -1])]
    if over:
        big = max(over, key=lambda s: med(s.peak[:, -1]))
        n_pred = sum(s.predict for s in over)
        w(f"  In {len(over)} of {len(LATENCIES) * len(LOSSES) * len(PREDICT)} scenarios, "
          f"{n_pred} of them with prediction, the deepest robot overshoots its start-up error "
          f"by more than 10 % (largest: {fmt(med(big.peak[:, -1]))} m, {big.label}): "
          + ", ".join(f"{ms(s.latency)}/{pct(s.loss)}/prediction {onoff(s.predict)}"
                      for s in over)
          + f". In {sum(int(np.argmax(np.median(s.peak, axis=0))) == deep - 1 for s in over)} "
          "of them the deepest robot has the largest whole-run peak of the chain. This is "
          "consistent with the start-up (figure 5): the leaders' inputs change fast while "
          "they converge, so holding them over the sample's age overshoots, and each robot "
          "adds its own overshoot to what it inherits.")
    else:
        w("  In no scenario does the deepest robot overshoot its start-up error by more than "
          "10 %.")
    parts = []
    for lat in LATENCIES[1:]:
        for pr in PREDICT:
            q = at(lat, 0.0, pr)
            parts.append(f"{ms(lat)}, prediction {onoff(pr)}: {fmt(med(q.peak_tail[:, 0]))} -> "
                         f"{fmt(med(q.peak_tail[:, -1]))} m (x{med(q.amp_peak_tail):.3f}/depth)")
    w("  Over the tail the peak reflects the impairment; without loss, depth 1 -> depth "
      f"{deep}: " + "; ".join(parts) + ".")
    q = at(hi, worst_loss, True)
    crest = np.median(q.peak_tail / q.rms, axis=0)
    q0 = at(hi, worst_loss, False)
    crest0 = np.median(q0.peak_tail / q0.rms, axis=0)
    w(f"  With {ms(hi)} and {pct(worst_loss)} loss the tail peak of the deepest robot is "
      f"{crest[-1]:.1f} times its tail RMS with prediction ({fmt(med(q.peak_tail[:, -1]))} m) "
      f"and {crest0[-1]:.1f} times without ({fmt(med(q0.peak_tail[:, -1]))} m); at depth 1 "
      f"the ratios are {crest[0]:.1f} and {crest0[0]:.1f}. "
      + ("With prediction the deep robots' errors come in intermittent excursions after "
         "bursts rather than as a steady lag (figure 5)." if crest[-1] > 1.5 * crest0[-1]
         else ""))

    if fast:
        w("  Figure 5 shows seed 0 at " + ms(hi) + ". The fast part of the error (its deviation "
          "from a 0.5 s moving average, RMS over the tail) goes from depth 1 to depth "
          f"{deep}: " + "; ".join(
              f"{fmt(v[0])} -> {fmt(v[-1])} m (loss {pct(k[2])}, prediction {onoff(k[3])})"
              for k, v in fast.items())
          + ". " + ("Without loss it stays small next to the tail RMS at every depth, so the "
                    "growth there is a slow lag, not an oscillation."
                    if all(np.all(v / np.median(sc[k].rms, axis=0) < 0.5)
                           for k, v in fast.items() if k[2] == 0)
                    else "Without loss, it reaches at least half the tail RMS at some depth: "
                    "part of the deep robots' error is a fast ripple."))

    # -- amplification over the grid (figure 4)
    chain_sc = [s for k, s in sc.items() if k[0] == N]
    worst = max(chain_sc, key=lambda s: med(s.amp))
    best = min(chain_sc, key=lambda s: med(s.amp))
    above = [s for s in chain_sc if med(s.amp) > 1.005]
    w(f"- **Amplification over the grid** (figure 4). For the chain of {N} the per-depth factor "
      f"ranges from {med(best.amp):.3f} ({best.label}) to {med(worst.amp):.3f} "
      f"({worst.label}); {len(above)} of {len(chain_sc)} scenarios have a factor above 1.005, "
      f"{sum(s.predict for s in above)} of them with prediction. The largest compounds to "
      f"x{med(worst.amp) ** (deep - 1):.0f} from depth 1 to {deep}, but from a small start: "
      f"{fmt(med(worst.rms[:, 0]))} -> {fmt(med(worst.rms[:, -1]))} m. In absolute terms the "
      "largest deepest-robot tail RMS is "
      + (lambda s: f"{fmt(med(s.rms[:, -1]))} m ({s.label}).")(
          max(chain_sc, key=lambda s: med(s.rms[:, -1]))))
    amp5 = {pred: [med(sc[(5, lat, loss, pred)].amp) for lat in LATENCIES for loss in LOSSES]
            for pred in PREDICT}
    amp10 = {pred: [med(at(lat, loss, pred).amp) for lat in LATENCIES for loss in LOSSES]
             for pred in PREDICT}
    w("  The chain of 5 averages over depths 1-4 only, where the `l-phi` -> `l-l` step weighs "
      "more: its factors run from "
      f"{min(min(v) for v in amp5.values()):.3f} to {max(max(v) for v in amp5.values()):.3f} "
      f"(chain 10: {min(min(v) for v in amp10.values()):.3f} to "
      f"{max(max(v) for v in amp10.values()):.3f}).")

    # -- chain 5 vs chain 10 prefix
    diffs = []
    for k, s5 in sc.items():
        if k[0] == 5 and (10,) + k[1:] in sc:
            s10 = sc[(10,) + k[1:]]
            m = s5.rms.shape[1]
            diffs += [float(np.max(np.abs(s5.rms - s10.rms[:, :m]))),
                      float(np.max(np.abs(s5.peak - s10.peak[:, :m])))]
    if diffs and max(diffs) == 0:
        w("- **Chain 5 is the head of chain 10.** In every scenario and seed the chain of 5 "
          "gives exactly the numbers of the first four followers of the chain of 10: data flow "
          "only down the chain (no robot reacts to the ones behind it) and each link's random "
          "stream is seeded by the robots' indices, so robots added at the tail change nothing "
          "ahead of them.")
    elif diffs:
        w(f"- **Chain 5 against the head of chain 10.** The chain of 5 differs from the first "
          f"four followers of the chain of 10 by up to {max(diffs):.2g} m (tail RMS or peak).")

    # -- braking, divergence
    brakes = [s for s in sc.values() if s.braking.sum() > 0]
    div = [s for s in sc.values() if s.diverged]
    age = max(float(np.nanmax(s.max_age)) for s in sc.values())
    w(f"- **Braking and divergence.** With `stale_after = {STALE_AFTER:g} s` "
      + (f"{len(brakes)} scenarios brake at some tick ({', '.join(s.label for s in brakes)})"
         if brakes else "no follower ever braked")
      + f"; the oldest leader data any follower acted on was {age:.2f} s old. "
      + (f"{len(div)} scenarios have diverged runs: {', '.join(s.label for s in div)}."
         if div else "No run diverged.")
      + (f" With the default `stale_after = {cfg.Link().stale_after:g} s` data that old would "
         "have made followers brake during the longest bursts, which this study leaves out."
         if age > cfg.Link().stale_after else ""))
    return L


def fig_timeseries(traces: dict[tuple, Any], name: str) -> None:
    keys = list(traces)
    fig, axes = plt.subplots(len(keys), 1, figsize=(11, 3.0 * len(keys)), sharex=True,
                             sharey=True)
    cmap = plt.get_cmap("viridis")
    for ax, key in zip(np.atleast_1d(axes), keys, strict=True):
        tr = traces[key]
        shown = [lt for lt in tr.links if (int(lt.follower[1:]) - 1) % 2 == 1]
        for j, lt in enumerate(shown):
            cols = [0] if lt.scheme == "l-phi" else [0, 1]
            e = np.max(np.abs(lt.errors[:, cols]), axis=1)
            ax.plot(tr.t, e, lw=0.8, color=cmap(j / max(1, len(shown) - 1)),
                    label=f"depth {int(lt.follower[1:]) - 1} ({lt.follower})")
        ax.set_yscale("log")
        ax.set_ylim(1e-4, 1.0)
        ax.set_ylabel("|distance error| (m)")
        n, lat, loss, pred = key
        ax.set_title(f"chain {n}, {ms(lat)}, loss {pct(loss)}, prediction "
                     f"{'on' if pred else 'off'}, seed 0", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=5, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("time (s)")
    fig.suptitle("Distance error over time at odd depths (l-l: the larger of its two errors)")
    fig.tight_layout()
    fig.savefig(FIGS / name, dpi=100)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5, help="seeds per scenario (default 5)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--quick", action="store_true", help="2 seeds, for a smoke run")
    ap.add_argument("--raw", type=Path, help=argparse.SUPPRESS)  # dev: cache of run results
    args = ap.parse_args()
    n_seeds = 2 if args.quick else args.seeds
    stage = Stages("tools/chain-study", "docs/chain-study.md and docs/figures/chain-*.png "
                   "(tracked files: `git diff` shows what changed, `git checkout -- docs` "
                   "undoes it)",
                   "about 1 min with 2 workers (--quick: 2 seeds a scenario)")
    FIGS.mkdir(parents=True, exist_ok=True)

    # one run timed alone, to say what a run costs here
    stage("one 10-robot run timed alone", 1)
    t1 = time.time()
    simulate(scenario_config(max(CHAINS), max(LATENCIES), max(LOSSES), False, 0))
    t_single = time.time() - t1

    keys = list(itertools.product(CHAINS, LATENCIES, LOSSES, PREDICT))
    jobs = [(k, s) for k in keys for s in range(n_seeds)]
    configs = [scenario_config(*k, seed=s) for k, s in jobs]
    t2 = time.time()
    loaded = args.raw is not None and args.raw.exists()
    if loaded:  # development only: reuse earlier results
        results = json.loads(args.raw.read_text())
        print(f"results loaded from {args.raw} (not run now)", file=sys.stderr)
    else:
        stage(f"the scenarios on {args.workers} worker(s)", len(configs))
        results = run_all(configs, args.workers, f"chain study ({len(configs)} runs)")
        if args.raw is not None:
            args.raw.write_text(json.dumps(results))
    t_runs = time.time() - t2
    by_key: dict[tuple, list] = {k: [] for k in keys}
    for (k, _), res in zip(jobs, results, strict=True):
        by_key[k].append(res)
    sc = {k: Scenario(k, v) for k, v in by_key.items()}

    fig_latency(sc, "chain-rms-latency.png")
    fig_loss(sc, "chain-rms-loss.png", n_seeds)
    fig_peak(sc, "chain-peak.png")
    fig_amp(sc, "chain-amplification.png")
    ts_keys = [(FIG_CHAIN, max(LATENCIES), 0.0, False), (FIG_CHAIN, max(LATENCIES), 0.0, True),
               (FIG_CHAIN, max(LATENCIES), max(LOSSES), True)]
    stage("time series for the figures", len(ts_keys))
    ts = {k: simulate(scenario_config(*k, seed=0)) for k in ts_keys}
    fig_timeseries(ts, "chain-timeseries.png")
    fast = {k: ripple(tr) for k, tr in ts.items()}

    out: list[str] = []
    w = out.append
    c0 = triangle_strip(max(CHAINS))
    r2, r3 = c0.robot("r2"), c0.robot("r3")
    w("# Chain study: how formation errors grow with depth\n")
    w("Generated by `tools/chain-study` from simulator runs made when it ran; do not edit by "
      "hand. Every number, table, figure and sentence below comes from those runs.\n")
    w("## What was run\n")
    w(f"- **Formation**: `swarm.sim.formations.triangle_strip(n)` for n = "
      f"{' and '.join(map(str, CHAINS))}: `r1` leads (`v = {c0.robot('r1').leader.v}` m/s, "
      f"`omega = {c0.robot('r1').leader.omega}` rad/s); `r2` keeps `l-phi` to `r1` "
      f"(`l = {r2.follow.l:g} m`, `phi = -2pi/3`); each later `r{{i}}` keeps `l-l` distances "
      f"`{r3.follow.l[0]:g} m` to `r{{i-2}}` and `r{{i-1}}` (equilateral triangles). Every "
      f"follower: IOL `k = {r3.controller.k}`, limits `v_max = {r3.limits.v_max:g} m/s`, "
      f"`omega_max = {r3.limits.omega_max:g} rad/s`, offset `d = {c0.d:g} m`; followers start "
      f"0.3 m off their slots. {RATE:g} Hz, {DURATION:g} s, tail = last 10 s.")
    w("- **Depth** of `r{i}` is `i - 1` (`r2` depth 1, the `l-phi` robot; `r3` onwards `l-l`).")
    w("- **Links**: the same `[robots.link]` on every follower, applied by the batch "
      "simulator (`swarm.sim.batch`: each structure's seeds stepped together) with the "
      "robot processes' impairment rules and random streams, on simulated time: "
      f"latency in {{{', '.join(ms(x) for x in LATENCIES)}}} (no jitter); loss in "
      f"{{{', '.join(pct(x) for x in LOSSES)}}} as a Gilbert model (`loss_good = 0`, "
      f"`loss_bad = 1`) with `p_bg = {P_BG:g}` (mean burst {1 / P_BG:g} samples = "
      f"{1000 / P_BG / RATE:g} ms) and `p_gb = p_bg L / (1 - L)` so the stationary loss is `L` ("
      + ", ".join(f"`p_gb = {burst(x).p_gb:.4g}` for {pct(x)}" for x in LOSSES if x > 0)
      + f"); prediction (`predict`) off and on; `stale_after = {STALE_AFTER:g} s`, so that only "
      "a burst longer than a second would make a follower brake (the default is "
      f"{cfg.Link().stale_after:g} s).")
    w(f"- **Seeds**: {n_seeds} per scenario (seeds 0-{n_seeds - 1}); they drive only the loss "
      f"draws. {len(keys)} scenarios, {len(configs)} runs.")
    w("- **Error measure**: distance errors only, since `r2`'s bearing error is in radians and "
      "cannot be compared with metres. Per robot: the tail RMS of `l - l_d` for `r2`, and for "
      "an `l-l` robot the larger of the tail RMS of its two distance errors; likewise the peak "
      "`|error|`, over the whole run (start-up transient included) and over the tail.")
    w("- **Amplification** from depth k to k+1: the ratio of depth k+1's value to depth k's. "
      "The per-depth amplification factor of a run is the geometric mean of these ratios over "
      "all steps (1 -> 2 up to the deepest); the tables report its median over seeds and the "
      "range. The factor over the `l-l` steps only (depth 2 onwards) is given too, since depth "
      "1 runs a different law.\n")

    w("## What the figures show\n")
    out.extend(findings(sc, n_seeds, fast))
    w("")
    w("## Figures\n")
    captions = [
        ("chain-rms-latency.png",
         f"tail RMS against depth per latency, chain {FIG_CHAIN}, no loss"),
        ("chain-rms-loss.png", f"tail RMS against depth per loss, chain {FIG_CHAIN}, "
                               f"{ms(FIG_LATENCY)}"),
        ("chain-peak.png", f"peak error against depth, whole run and tail, chain {FIG_CHAIN}"),
        ("chain-amplification.png", "per-depth amplification over latency and loss"),
        ("chain-timeseries.png", f"distance error over time, chain {FIG_CHAIN}, "
                                 f"{ms(max(LATENCIES))}, seed 0"),
    ]
    for i, (fname, cap) in enumerate(captions, 1):
        w(f"**Figure {i}**: {cap}.\n")
        w(f"![Figure {i}: {cap}](figures/{fname})\n")
    w("## Tables\n")
    for n in CHAINS:
        scs = [sc[(n, lat, loss, pred)] for lat in LATENCIES for loss in LOSSES for pred in PREDICT]
        w(f"### Chain of {n}: tail RMS of the distance error per depth (m)\n")
        out.extend(depth_table(scs, "rms", "m"))
        w(f"### Chain of {n}: peak |distance error| per depth, whole run (m)\n")
        out.extend(depth_table(scs, "peak", "m"))
        w(f"### Chain of {n}: peak |distance error| per depth, tail (m)\n")
        out.extend(depth_table(scs, "peak_tail", "m"))
    b = sc[(max(CHAINS), 0.0, 0.0, False)]
    w(f"For reference, `r2`'s bearing error (not in the tables above) has tail RMS "
      f"{fmt(b.runs[0]['robots'][0]['bearing_rms'])} rad with ideal links.\n")
    w("### Links, braking and divergence\n")
    out.extend(link_table([sc[k] for k in keys]))

    w("## Limitations\n")
    w("- Simulated links: latency is constant (no jitter), losses follow a Gilbert model with "
      "one burst length; a real network's delays and losses are neither. The same impairment "
      "is on every link, and the losses of different links are independent.")
    w("- Only the chain config's IOL gains (`k = (1.5, 1.5)`) and limits were tried; other gains "
      "trade tracking lag against sensitivity to delayed data differently, and the factors here "
      "are not a property of `l-l` chains in general.")
    w("- One leader manoeuvre (a slow sinusoidal turn at constant speed) and one start-up "
      "offset; the whole-run peaks are those of this start, the tail values of this manoeuvre.")
    w("- Distance errors only: `r2`'s bearing error and the robots' positions relative to their "
      "slots are not analysed. Followers measure their own poses exactly (no sensor noise), so "
      "the seeds only change which samples are lost.")
    w("- Amplification is a geometric mean over a handful of depths; at 5 robots (4 depths) it "
      "rests on 3 steps, and at the ideal link the floor is the law's tracking error, not an "
      "impairment effect. Only chains up to depth 9 were run; whether a factor above 1 keeps "
      "compounding in longer chains, or the growth levels off, is not tested here.\n")
    w("---\n")
    if loaded:
        w(f"**Results loaded from `{args.raw}`, not run now: development output.**\n")
    # Times go to stderr, not into the tracked report, which would change with the load.
    w(f"Regenerate with `tools/chain-study` (`--seeds N`, `--workers N`, `--quick`; it prints "
      f"how long its {len(configs)} runs took, and one {max(CHAINS)}-robot {DURATION:g} s run "
      "alone on the reference engine). It runs with the code paths of `tools/_pinned.py`, as "
      "`tools/reproduce` does (docs/reproduction.md, \"Platforms: what is exact\").\n")
    (DOCS / "chain-study.md").write_text("\n".join(out))
    stage.done(f"{DOCS / 'chain-study.md'} and 5 figures (docs/figures/chain-*.png); "
               f"{len(configs)} runs in {t_runs:.0f} s with {args.workers} worker(s); one "
               f"{max(CHAINS)}-robot run alone {t_single:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
