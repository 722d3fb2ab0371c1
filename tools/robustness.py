"""The studies the batch engine makes affordable, for docs/reproduction.md (tools/reproduce).

- :func:`keep_maps`: the fraction of seeds that keep the formation over link latency x i.i.d.
  loss, for each controller, with and without leader prediction.
- :func:`like_for_like`: the paper's law, IOL and the discrete LQR compared where their inputs
  are comparable: under the same input limits, and along each law's gain at equal peak input.

Each returns the report's Markdown lines and writes its figure; every number comes from runs
made when it is called. ``python tools/robustness.py --smoke [--out DIR]`` runs the three on
tiny sizes (one seed a cell, a tenth of each duration, 100 Hz, two gains a law) in this process
and prints their Markdown: a check that they run (tools/reproduce runs them in full).
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from _background import now  # tools/, the scripts' own directory

from swarm import config as cfg
from swarm.rundata import outcome
from swarm.rundata.metrics import trace_document
from swarm.sim import sweep
from swarm.sim.batch import documents
from swarm.sim.engine import simulate
from swarm.sim.grid import Axis

LATENCIES = (0.0, 0.025, 0.05, 0.1, 0.15, 0.2)  # s, one way
LOSSES = (0.0, 0.1, 0.2, 0.3, 0.5)  # i.i.d. per sample
OMEGA_LIMITS = (5.0, 10.0, 20.0, 40.0, 80.0)  # rad/s


def run_together(run: Callable[[list, str], list], named: dict, label: str) -> dict:
    """Each entry's configs (``name -> list``) run in one call of ``run``, so that runs of
    one structure from all entries share batches, and the pool balances the whole study
    rather than one small cell at a time; the results come back per entry, in order."""
    flat = [c for configs in named.values() for c in configs]
    docs, out, at = run(flat, label), {}, 0
    for name, configs in named.items():
        out[name], at = docs[at:at + len(configs)], at + len(configs)
    return out


def keep_maps(base: cfg.Config, controllers: dict[str, cfg.Controller], n_seeds: int,
              run: Callable[[list, str], list], figure: Path,
              draw: Callable[..., None] = now) -> list[str]:
    """Keep fraction over latency x loss per controller, prediction off and on; the figure
    by ``draw(fn, *args)`` (at once by default; :class:`_background.Drawer` on a thread)."""
    axes = [Axis("robots.r2.link.latency", LATENCIES), Axis("robots.r2.link.loss", LOSSES)]
    plans = {(label, predict): sweep.plan(cfg.with_robot(base, "r2", controller=ctrl,
                                                         link=cfg.Link(predict=predict)),
                                          axes, n_seeds)
             for label, ctrl in controllers.items() for predict in (False, True)}
    docs = run_together(run, {key: plan.configs() for key, plan in plans.items()},
                        f"keep maps: {len(controllers)} controllers, prediction off and on")
    maps: dict[tuple[str, bool], np.ndarray] = {}
    for key, plan in plans.items():
        cells = sweep.document(plan, docs[key])["cells"]
        kept = np.array([x["kept"] / x["runs"] for x in cells])
        maps[key] = kept.reshape(len(LATENCIES), len(LOSSES))
    draw(_map_figure, maps, controllers, figure)
    out = [f"![keep probability over latency and loss](figures/{figure.name})\n",
           "| controller | prediction | every seed kept at every latency up to (no loss) | "
           "every seed kept at every loss up to (50 ms) | cells with every seed kept |",
           "|---|---|---|---|---|"]
    j50 = LATENCIES.index(0.05)
    for (label, predict), m in maps.items():
        lat = _reach(LATENCIES, m[:, 0] == 1.0)
        loss = _reach(LOSSES, m[j50] == 1.0)
        out.append(f"| {label} | {'on' if predict else 'off'} | "
                   f"{'none' if lat is None else f'{1000 * lat:g} ms'} | "
                   f"{'none' if loss is None else f'{loss:g}'} | "
                   f"{int((m == 1.0).sum())} of {m.size} |")
    out.append("")
    return out


def _reach(values, ok) -> float | None:
    """The largest value up to which every value is ``ok`` (``None`` if the first is not)."""
    last = None
    for value, good in zip(values, ok, strict=True):
        if not good:
            break
        last = value
    return last


def _map_figure(maps, controllers, path: Path) -> None:
    rows = list(controllers)
    fig, axes = plt.subplots(len(rows), 2, figsize=(9, 2.6 * len(rows)), squeeze=False,
                             constrained_layout=True)
    for i, label in enumerate(rows):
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


def like_for_like(base: cfg.Config, controllers: dict[str, cfg.Controller],
                  gains: dict[str, list[cfg.Controller]], run: Callable[..., list],
                  figure: Path, draw: Callable[..., None] = now) -> list[str]:
    """The laws under the same input limits, and settle time against peak input.

    ``run(configs, label, fn)`` returns ``fn(config)`` of each config, in order."""
    out = ["**Under the same input limits** (`omega_max` as given, `v_max` unbounded, "
           "curvature-preserving saturation):\n",
           "| controller | " + " | ".join(f"w <= {w:g} rad/s" for w in OMEGA_LIMITS) + " |",
           "|---|" + "---|" * len(OMEGA_LIMITS)]
    limited = {label: [cfg.with_robot(base, "r2", controller=c,
                                      limits=cfg.Limits(omega_max=w)) for w in OMEGA_LIMITS]
               for label, c in controllers.items()}
    swept = {label: [cfg.with_robot(base, "r2", controller=c) for c in ctrls]
             for label, ctrls in gains.items()}
    # One task per run: these runs are few of a kind (the reference engine's), and a law's
    # gain sweep run in the parent would leave the workers idle meanwhile.
    every = [c for cs in (*limited.values(), *swept.values()) for c in cs]
    done = iter(run(every, "like for like: input limits and gain sweeps", peak_and_document))
    settle: dict[str, list] = {}
    for label, configs in limited.items():
        docs = [next(done)[1] for _ in configs]
        settle[label] = [None if d["diverged"] else d["links"][0]["settle_time"] for d in docs]
        out.append(f"| {label} | " + " | ".join(
            "diverged" if d["diverged"] else
            ("not settled" if s is None else f"{s:.2f} s") for d, s in
            zip(docs, settle[label], strict=True)) + " |")
    out.append("")
    curves = {}
    for label, configs in swept.items():
        results = [next(done) for _ in configs]
        settles = [doc["links"][0]["settle_time"] for _, doc in results]
        curves[label] = (np.array([peak for peak, _ in results]),
                         np.array([np.nan if s is None else s for s in settles]))
    draw(_like_figure, settle, curves, figure)
    out.append(f"![settle time against input limit and peak input](figures/{figure.name})\n")
    out.append("**At equal peak input** (each law's gain swept without limits; settle time "
               "read off each law's curve at the same peak `|omega|`, linear interpolation "
               "between swept gains):\n")
    peaks_common = _common_peaks(curves)
    out.append("| peak abs(omega) (rad/s) | " + " | ".join(curves) + " | fastest |")
    out.append("|---|" + "---|" * (len(curves) + 1))
    for p in peaks_common:
        at = {label: _at_peak(peak, st, p) for label, (peak, st) in curves.items()}
        best = min((v, k) for k, v in at.items() if v is not None)[1] if any(
            v is not None for v in at.values()) else "-"
        out.append(f"| {p:.0f} | " + " | ".join(
            "out of range" if v is None else f"{v:.2f} s" for v in at.values())
            + f" | {best.split(',')[0]} |")
    out.append("")
    fixed = {label: s[-1] for label, s in settle.items()}
    tight = {label: s[0] for label, s in settle.items()}
    out.append(_finding(tight, fixed, curves, peaks_common))
    return out


def peak_and_document(config: cfg.Config) -> tuple[float, dict]:
    """The follower ``r2``'s peak ``|omega|`` (rad/s) in a run of ``config``, and the run's
    metrics document (the reference engine: one run of a kind)."""
    trace = simulate(config)
    return float(np.max(np.abs(trace.inputs["r2"][:, 1]))), trace_document(trace)


def _at_peak(peak: np.ndarray, st: np.ndarray, p: float) -> float | None:
    """Settle time at peak input ``p`` along one law's gain sweep (linear interpolation)."""
    order = np.argsort(peak)
    ok = np.isfinite(st[order])
    x, y = peak[order][ok], st[order][ok]
    return float(np.interp(p, x, y)) if len(x) and x[0] <= p <= x[-1] else None


def _finding(tight: dict, loose: dict, curves: dict, peaks: list[float]) -> str:
    """What the two comparisons say, in words computed from them."""
    def name(label: str) -> str:  # "iol k=(2, 2)" -> "iol", "lqr, discrete (ours)" -> "lqr"
        return label.split()[0].rstrip(",")

    def order(d: dict) -> str:
        ranked = sorted((v, k) for k, v in d.items() if v is not None)
        return " < ".join(f"{name(k)} {v:.2f} s" for v, k in ranked)

    text = (f"Under the tightest limit (`omega_max = {OMEGA_LIMITS[0]:g}` rad/s) the settle "
            f"times rank {order(tight)}; under the loosest ({OMEGA_LIMITS[-1]:g} rad/s) "
            f"{order(loose)}.")
    if peaks:
        mid = peaks[len(peaks) // 2]
        at = {k: _at_peak(p, s, mid) for k, (p, s) in curves.items()}
        ranked = sorted((v, k) for k, v in at.items() if v is not None)
        text += f" At an equal peak input of {mid:.0f} rad/s: {order(at)}"
        if len(ranked) >= 2:
            (fast, kf), (slow, ks) = ranked[0], ranked[-1]
            second = ranked[1][0]
            near = (second - fast) / fast < 0.1
            text += (f"; {name(ks)} takes {slow / fast:.1f} times as long as {name(kf)}"
                     + (f", and {name(ranked[1][1])} is within 10 % of {name(kf)}" if near
                        else "") + ".")
    return text + "\n"


def _common_peaks(curves) -> list[float]:
    """A few peak inputs every law's gain sweep reaches."""
    lo = max(float(np.nanmin(p)) for p, _ in curves.values())
    hi = min(float(np.nanmax(p)) for p, _ in curves.values())
    if not lo < hi:
        return []
    return [float(x) for x in np.geomspace(lo, hi, 4)]


def _like_figure(settle, curves, path: Path) -> None:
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


MISMATCH = {  # case -> {robot: Plant}
    "none": {},
    "follower actuator noise 0.05 m/s, 0.2 rad/s": {"r2": cfg.Plant(noise=(0.05, 0.2))},
    "follower actuator noise 0.1 m/s, 0.5 rad/s": {"r2": cfg.Plant(noise=(0.1, 0.5))},
    "follower wheel slip, 10 % short": {"r2": cfg.Plant(scale=(0.9, 0.9))},
    "follower wheel slip, 20 % short": {"r2": cfg.Plant(scale=(0.8, 0.8))},
    "leader speed noise 0.1 m/s": {"r1": cfg.Plant(noise=(0.1, 0.0))},
    "leader speed noise 0.3 m/s": {"r1": cfg.Plant(noise=(0.3, 0.0))},
}


def mismatch(base: cfg.Config, estimators: dict[str, cfg.Observer], n_seeds: int,
             run: Callable[[list, str], list], figure: Path,
             draw: Callable[..., None] = now) -> list[str]:
    """How each estimator degrades when the plant is not the model it assumes."""
    cases: dict[tuple[str, str], list[cfg.Config]] = {}
    for est_label, obs in estimators.items():
        for case, plants in MISMATCH.items():
            c = cfg.with_robot(base, "r2", observer=obs)
            for rid, plant in plants.items():
                c = cfg.with_robot(c, rid, plant=plant)
            cases[est_label, case] = sweep.seeds(c, n_seeds)
    results = run_together(run, cases, f"mismatch: {len(estimators)} estimators x "
                                       f"{len(MISMATCH)} plants")
    out = ["| plant (unknown to the filter) | " + " | ".join(
        f"{e}: kept, median tail RMS, median estimate RMS" for e in estimators) + " |",
        "|---|" + "---|" * len(estimators)]
    table: dict[tuple[str, str], tuple[float, float, float]] = {}
    for case in MISMATCH:
        cells = []
        for est_label in estimators:
            docs = results[est_label, case]
            kept = sum(map(outcome.kept, docs)) / len(docs)
            rms = float(np.median([d["links"][0]["rms_tail"][0] for d in docs]))
            est = float(np.median([(d["links"][0]["est_rms_tail"] or [np.nan, np.nan])[1]
                                   for d in docs]))
            table[est_label, case] = kept, rms, est
            cells.append(f"{kept:.0%}, {rms:.4f} m, " + ("-" if np.isnan(est) else
                                                         f"{est:.4f} rad"))
        out.append(f"| {case} | " + " | ".join(cells) + " |")
    out.append("")
    draw(_mismatch_figure, table, estimators, figure)
    out.append(f"![estimators under model mismatch](figures/{figure.name})\n")
    filters = [e for e in estimators if np.isfinite(table[e, "none"][2])]
    worst = {e: max(MISMATCH, key=lambda c, e=e: table[e, c][2]) for e in filters}
    out.append("The bearing estimate's tail RMS grows most, for " + "; for ".join(
        f"{e}, under {worst[e]} ({table[e, 'none'][2]:.4f} -> {table[e, worst[e]][2]:.4f} "
        "rad)" for e in filters) + ". " + "; ".join(
        f"{e} keeps the formation in {table[e, 'none'][0]:.0%} of seeds on the exact plant, "
        f"{min(table[e, c][0] for c in MISMATCH):.0%} in its worst case" for e in estimators)
        + ".\n")
    return out


def _mismatch_figure(table, estimators, path: Path) -> None:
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


def _in_process(configs: list[cfg.Config], label: str, fn: Callable | None = None) -> list:
    """The studies' ``run``, here and now: ``fn`` of each config, or its metrics document."""
    return [fn(c) for c in configs] if fn is not None else documents(configs)


def smoke(out: Path) -> list[str]:
    """The three studies on tiny sizes (their figures into ``out``): their Markdown lines."""
    paper = Path(__file__).resolve().parents[1] / "configs" / "paper"

    def exp(n: int, **robot: object) -> cfg.Config:
        c = cfg.load_config(paper / f"exp{n}.toml")
        c = cfg.with_robot(c, "r2", **robot) if robot else c
        return cfg.with_overrides(c, rate=100.0, duration=c.duration / 10)

    laws = {"linearized a=12 (paper)": cfg.Linearized(a=12.0),
            "iol k=(2, 2)": cfg.IOL(k=(2.0, 2.0)), "lqr, discrete (ours)": cfg.LQR()}
    gains = {"linearized": [cfg.Linearized(a=a) for a in (5.0, 20.0)],
             "iol": [cfg.IOL(k=(k, k)) for k in (1.0, 4.0)],
             "lqr": [cfg.LQR(r=(r, 0.01 * r)) for r in (0.1, 10.0)]}
    estimators = {"bearing measured (no estimator)": cfg.NoObserver(),
                  "luenberger h1=10 (paper)": cfg.Luenberger(h1=10.0), "ekf (filterpy)": cfg.EKF()}
    return [*keep_maps(exp(2), laws, 1, _in_process, out / "keep-maps.png"),
            *like_for_like(exp(1), laws, gains, _in_process, out / "like-for-like.png"),
            *mismatch(exp(3, controller=cfg.IOL(k=(2.0, 2.0))), estimators, 1, _in_process,
                      out / "mismatch.png")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true",
                    help="the three studies on tiny sizes, their Markdown printed")
    ap.add_argument("--out", type=Path, help="directory for the figures (default: a temporary one)")
    args = ap.parse_args()
    if not args.smoke:
        ap.error("the studies run in full from tools/reproduce; --smoke runs them on tiny sizes")
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        print("\n".join(smoke(out)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
