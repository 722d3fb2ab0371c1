"""The reproduction's figures, drawn from the results the study computed (PNG files)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from swarm import config as cfg  # noqa: E402
from swarm.analysis.plots import plot_overview  # noqa: E402
from swarm.rundata.outcome import kept  # noqa: E402
from swarm.sim.engine import simulate  # noqa: E402
from swarm.study.keepmaps import LATENCIES, LOSSES, Maps  # noqa: E402
from swarm.study.likeforlike import OMEGA_LIMITS, Curve  # noqa: E402
from swarm.study.mismatch import MISMATCH, Cell  # noqa: E402


def overview(config: cfg.Config, path: Path, title: str, traces: dict | None = None) -> None:
    """A run of ``config`` simulated and its overview drawn to ``path``; its trace goes into
    ``traces[path.name]`` if given."""
    trace = simulate(config)
    plot_overview(trace, path, title=title)
    if traces is not None:
        traces[path.name] = trace


def rates(results: dict[int, dict[str, list[dict]]], rate_values: tuple[float, ...],
          path: Path) -> None:
    """Settle time against control rate, one panel per experiment, one line per law."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, (exp, by_ctrl) in zip(axes, results.items(), strict=True):
        top = 0.0
        for label, docs in by_ctrl.items():
            st = [d["links"][0]["settle_time"] if kept(d) else np.nan for d in docs]
            top = max([top, *[x for x in st if np.isfinite(x)]])
            (line,) = ax.plot(rate_values, st, "o-", label=label)
            bad = [r for r, d in zip(rate_values, docs, strict=True) if not kept(d)]
            ax.plot(bad, [-0.1] * len(bad), "x", color=line.get_color(), ms=11, mew=2.5)
        ax.set_xscale("log")
        ax.set_xticks(rate_values, [f"{r:g}" for r in rate_values])
        ax.set_xlabel("control rate (Hz)")
        ax.set_title(f"Exp {exp}: settle time (x at the bottom: lost the formation)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("settle time (s)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def montecarlo(dists: dict[str, list[dict]], path: Path) -> None:
    """Box plots of the tail RMS over seeds per combination (diverged runs left out)."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    labels = list(dists)
    for j, (ax, unit) in enumerate(zip(axes, ("m", "rad"), strict=True)):
        data = [
            [d["links"][0]["rms_tail"][j] for d in docs if not d["diverged"]] or [np.nan]
            for docs in dists.values()
        ]
        ax.boxplot(data, orientation="horizontal", showfliers=True)
        ax.set_yticks(range(1, len(labels) + 1), labels, fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel(f"tail RMS of {'l - l_d' if j == 0 else 'phi - phi_d'} ({unit})")
        ax.axvline(0.03 if j == 0 else 0.05, color="r", ls="--", lw=0.8, label="target median")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].invert_yaxis()
    fig.suptitle("Exp 3 at 100 Hz: tail RMS over seeds (diverged runs left out; see the table)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def keep_maps(maps: Maps, controllers: list[str], path: Path) -> None:
    """The keep fraction over latency x loss, one row per controller, prediction off, on."""
    fig, axes = plt.subplots(len(controllers), 2, figsize=(9, 2.6 * len(controllers)),
                             squeeze=False, constrained_layout=True)
    for i, label in enumerate(controllers):
        for j, predict in enumerate((False, True)):
            ax = axes[i][j]
            m = maps[label, predict]
            im = ax.imshow(m, origin="lower", vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
            for (a, b), v in np.ndenumerate(m):
                ax.text(b, a, f"{v:.0%}", ha="center", va="center", fontsize=7)
            ax.set_xticks(range(len(LOSSES)), [f"{p:g}" for p in LOSSES])
            ax.set_yticks(range(len(LATENCIES)), [f"{1000 * x:g}" for x in LATENCIES])
            ax.set_title(f"{label}, prediction {'on' if predict else 'off'}", fontsize=9)
            ax.set_xlabel("loss probability")
            ax.set_ylabel("latency (ms)")
    fig.colorbar(im, ax=axes, shrink=0.6, label="fraction of seeds that keep the formation")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def like_for_like(settle: dict[str, list[float | None]], curves: dict[str, Curve],
                  path: Path) -> None:
    """Settle time against the input limit, and against peak input along each gain sweep."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for label, s in settle.items():
        a.plot(OMEGA_LIMITS, [np.nan if x is None else x for x in s], "o-", label=label)
    a.set_xscale("log")
    a.set_xticks(OMEGA_LIMITS, [f"{w:g}" for w in OMEGA_LIMITS])
    a.minorticks_off()
    a.set_xlabel("omega_max (rad/s)")
    a.set_ylabel("settle time (s)")
    a.set_title("same input limit")
    for label, (peak, st) in curves.items():
        order = np.argsort(peak)
        b.plot(peak[order], st[order], "o-", label=label)
    b.set_xscale("log")
    b.set_yscale("log")
    b.set_xlabel("peak |omega| without limits (rad/s)")
    b.set_ylabel("settle time (s)")
    b.set_title("gain swept: settle time against peak input")
    for ax in (a, b):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mismatch(table: dict[tuple[str, str], Cell], estimators: list[str], path: Path) -> None:
    """Median tail RMS of the formation and of the bearing estimate per plant case."""
    cases = list(MISMATCH)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), constrained_layout=True)
    width = 0.8 / len(estimators)
    for i, est in enumerate(estimators):
        x = np.arange(len(cases)) + i * width
        color = f"C{i}"  # one colour per estimator in both panels
        axes[0].bar(x, [table[est, c][1] for c in cases], width, label=est, color=color)
        if np.isfinite(table[est, "none"][2]):
            axes[1].bar(x, [table[est, c][2] for c in cases], width, label=est, color=color)
    for ax, title in zip(axes, ("formation: median tail RMS of l - l_d (m)",
                                "estimate: median tail RMS of phi_hat - phi (rad)"),
                         strict=True):
        ax.set_xticks(np.arange(len(cases)) + 0.4 - width / 2, cases, rotation=30, ha="right",
                      fontsize=7)
        ax.set_yscale("log")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=8)
        ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)
