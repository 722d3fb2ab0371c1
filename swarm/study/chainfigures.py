"""The chain study's figures (PNG files), drawn from its scenarios and time series."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402

from swarm.study.chain import (  # noqa: E402
    CHAINS,
    FIG_CHAIN,
    FIG_LATENCY,
    LATENCIES,
    LOSSES,
    PREDICT,
    ms,
    pct,
)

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


def fig_latency(sc: dict, path: Path) -> None:
    """Figure 1: tail RMS against depth per latency, no loss, prediction off and on."""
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
    fig.savefig(path, dpi=100)
    plt.close(fig)


def fig_loss(sc: dict, path: Path, n_seeds: int) -> None:
    """Figure 2: tail RMS against depth per bursty loss at :data:`FIG_LATENCY`."""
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
    fig.savefig(path, dpi=100)
    plt.close(fig)


def fig_peak(sc: dict, path: Path) -> None:
    """Figure 3: peak error against depth, over the whole run and over the tail."""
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
    fig.savefig(path, dpi=100)
    plt.close(fig)


def fig_amp(sc: dict, path: Path) -> None:
    """Figure 4: the per-depth amplification over latency x loss, per chain and prediction."""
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
    fig.savefig(path, dpi=100)
    plt.close(fig)


def fig_timeseries(traces: dict[tuple, Any], path: Path) -> None:
    """Figure 5: the distance error over time at odd depths, one run per key."""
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
    fig.savefig(path, dpi=100)
    plt.close(fig)
