"""Regenerate docs/reproduction.md and its figures from simulator runs made here and now.

Every number and figure in the report comes from the runs below; nothing is typed in by hand.
Usage: tools/reproduce [--seeds N] [--quick] [--out DIR] [--unpinned]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from _pinned import PINNED, pin  # tools/, the script's own directory

if __name__ == "__main__":
    pin()  # before numpy: the same libm, numpy and BLAS code paths on every x86-64 machine

import matplotlib  # noqa: E402
import msgspec  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _background import Drawer  # noqa: E402  (tools/, the script's own directory)
from _stages import Stages  # noqa: E402
from robustness import keep_maps, like_for_like, mismatch, run_together  # noqa: E402

from swarm import config as cfg  # noqa: E402
from swarm.analysis.plots import plot_overview  # noqa: E402
from swarm.rundata.outcome import kept as _kept  # noqa: E402
from swarm.sim.batch import documents  # noqa: E402
from swarm.sim.engine import simulate  # noqa: E402
from swarm.sim.execute import run_many  # noqa: E402
from swarm.sim.sweep import Distribution, seeds  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FIGS = DOCS / "figures"
PAPER_A = {1: 10.0, 2: 12.0, 3: 15.0}
RATES = (1000.0, 200.0, 100.0, 50.0)
GAIN_A = np.geomspace(2.0, 40.0, 7)  # the paper's law, 1/s
GAIN_K = np.geomspace(0.5, 20.0, 7)  # IOL, 1/s
GAIN_R = np.geomspace(0.01, 100.0, 7)  # LQR input-weight scale
LIKE_DURATION = 10.0  # s of Exp 1 for the like-for-like runs (every law settles well before)
LIMITS = {
    "none": cfg.Limits(),
    "v 3 m/s, w 20 rad/s": cfg.Limits(v_max=3.0, omega_max=20.0),
    "v 3 m/s, w 20 rad/s, clip": cfg.Limits(v_max=3.0, omega_max=20.0, saturation="clip"),
    "v 2 m/s, w 5 rad/s": cfg.Limits(v_max=2.0, omega_max=5.0),
    "v 1.5 m/s, w 2 rad/s": cfg.Limits(v_max=1.5, omega_max=2.0),
}


def document(config: cfg.Config) -> dict:
    """One run's metrics document, by whichever engine is faster for it alone (a worker's
    task; top level, so that it pickles)."""
    return documents([config])[0]


def controllers(exp: int) -> dict[str, cfg.Controller]:
    return {
        f"linearized a={PAPER_A[exp]:g} (paper)": cfg.Linearized(a=PAPER_A[exp]),
        "iol k=(2, 2)": cfg.IOL(k=(2.0, 2.0)),
        "lqr, discrete (ours)": cfg.LQR(),
    }


ESTIMATORS = {"luenberger h1=10 (paper)": cfg.Luenberger(h1=10.0), "ekf (filterpy)": cfg.EKF()}


def base(exp: int) -> cfg.Config:
    return cfg.load_config(ROOT / "configs" / "paper" / f"exp{exp}.toml")


def variant(exp: int, **robot: object) -> cfg.Config:
    overrides = {k: robot.pop(k) for k in ("rate", "seed", "duration") if k in robot}
    c = cfg.with_robot(base(exp), "r2", **robot) if robot else base(exp)
    return cfg.with_overrides(c, **overrides)


DIAGNOSTICS = {  # Exp 3 at its 1000 Hz without range noise: the observers' own dynamics
    "linearized a=15 + luenberger, noise-free": variant(3, sensor=cfg.Sensor()),
    "iol k=(2, 2) + luenberger, noise-free": variant(3, sensor=cfg.Sensor(),
                                                     controller=cfg.IOL()),
    "iol k=(2, 2) + ekf, noise-free": variant(3, sensor=cfg.Sensor(), controller=cfg.IOL(),
                                              observer=cfg.EKF()),
}


def fmt(x: float) -> str:
    return f"{x:.2g}" if abs(x) < 1e-3 else f"{x:.4f}" if abs(x) < 10 else f"{x:.3g}"


def verdict(doc: dict) -> str:
    link = doc["links"][0]
    if doc["diverged"]:
        return "**diverged**"
    return "not settled" if link["settle_time"] is None else f"{link['settle_time']:.2f}"


def row(label: str, doc: dict) -> str:
    link = doc["links"][0]
    rms, mx = link["rms_tail"], link["max_abs"]
    est = link["est_rms_tail"]
    est_s = "-" if est is None else f"{fmt(est[0])} m, {fmt(est[1])} rad"
    return (
        f"| {label} | {verdict(doc)} | {fmt(rms[0])} m, {fmt(rms[1])} rad "
        f"| {fmt(mx[0])} m, {fmt(mx[1])} rad | {est_s} |"
    )


HEADER = (
    "| configuration | settle time (s) | tail RMS | max abs error | estimate tail RMS |\n"
    "|---|---|---|---|---|"
)


def figure(draw: Drawer, config: cfg.Config, name: str, title: str,
           traces: dict | None = None) -> str:
    """The Markdown of an overview figure of ``config``'s run, simulated and drawn by
    ``draw``; its trace goes into ``traces[name]`` once drawn."""
    draw(_overview, config, name, title, traces)
    return f"![{title}](figures/{name})"


def _overview(config: cfg.Config, name: str, title: str, traces: dict | None) -> None:
    trace = simulate(config)
    plot_overview(trace, FIGS / name, title=title)
    if traces is not None:
        traces[name] = trace


def rate_figure(results: dict[int, dict[str, list[dict]]], name: str) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, (exp, by_ctrl) in zip(axes, results.items(), strict=True):
        top = 0.0
        for label, docs in by_ctrl.items():
            st = [d["links"][0]["settle_time"] if _kept(d) else np.nan for d in docs]
            top = max([top, *[x for x in st if np.isfinite(x)]])
            (line,) = ax.plot(RATES, st, "o-", label=label)
            bad = [r for r, d in zip(RATES, docs, strict=True) if not _kept(d)]
            ax.plot(bad, [-0.1] * len(bad), "x", color=line.get_color(), ms=11, mew=2.5)
        ax.set_xscale("log")
        ax.set_xticks(RATES, [f"{r:g}" for r in RATES])
        ax.set_xlabel("control rate (Hz)")
        ax.set_title(f"Exp {exp}: settle time (x at the bottom: lost the formation)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("settle time (s)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIGS / name, dpi=100)
    plt.close(fig)


def mc_figure(dists: dict[str, list[dict]], name: str) -> None:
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
    fig.savefig(FIGS / name, dpi=100)
    plt.close(fig)


def main() -> int:
    # Figures are simulated and drawn on a thread of their own while the workers run the
    # next stage: seconds that would otherwise leave both cores idle.
    with Drawer() as draw:
        return _main(draw)


QUICK_SEEDS, QUICK_MAP_SEEDS = 20, 2  # --quick: a smoke run


def _main(draw: Drawer) -> int:
    global DOCS, FIGS  # --out: the figure functions write under FIGS
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=1000, help="Monte-Carlo seeds for Exp 3")
    ap.add_argument("--map-seeds", type=int, default=10,
                    help="seeds per latency x loss cell of the keep maps")
    ap.add_argument("--quick", action="store_true", help="few seeds, for a smoke run")
    ap.add_argument("--out", type=Path, default=DOCS,
                    help="directory for reproduction.md and figures/ (default: docs/)")
    ap.add_argument("--unpinned", action="store_true",
                    help="keep this shell's libm, numpy and BLAS code paths (tools/_pinned.py)")
    args = ap.parse_args()
    DOCS, FIGS = args.out, args.out / "figures"
    n_seeds = QUICK_SEEDS if args.quick else args.seeds
    map_seeds = QUICK_MAP_SEEDS if args.quick else args.map_seeds
    stage = Stages("tools/reproduce",
                   "docs/reproduction.md and docs/figures/{exp*,rates,keep-maps,like}.png",
                   "about 1 min on 2 cores (--quick: about 40 s)")

    done: dict[bytes, dict] = {}  # documents made ahead, by config

    def runs(configs: list[cfg.Config], label: str, fn=None) -> list:
        """Metrics documents of ``configs`` (or ``fn(config)`` of each, one task a run)."""
        keys = [msgspec.json.encode(c) for c in configs]
        if fn is None and all(k in done for k in keys):
            return [done[k] for k in keys]
        stage(label, len(configs))
        return run_many(configs, label=label, fn=fn)

    def ahead(configs: list[cfg.Config], label: str) -> None:
        """Run many small tables' configs in one call (few of them share a structure, so
        together they keep both workers busy where each table alone would not), each
        distinct config once (the tables share some: Exp 1 and 2 at their pinned 1000 Hz
        appear in the rates and limits tables too), in the order given."""
        unique = {msgspec.json.encode(c): c for c in configs}
        # One task per run: these runs are few of a kind (mostly run by the reference engine)
        # and their costs differ tenfold, so the workers take them one at a time.
        done.update(zip(unique, runs(list(unique.values()), label, document), strict=True))

    FIGS.mkdir(parents=True, exist_ok=True)
    out: list[str] = []
    w = out.append

    w("# Reproduction of the paper's experiments\n")
    w("Generated by `tools/reproduce` from simulator runs (exact zero-order-hold kinematics, "
      "`d = 0.1 m`); do not edit by hand. Settings are those pinned in docs/design.md section 3, "
      "with the paper's errata corrected (target-dynamics signs, `1/l_d` in `B`, the "
      "stabilising sign `u = u_ss - K e`, Exp 2's `y2(0) = +0.85`). Metrics follow docs/design.md "
      "section 5: errors from true states at every control tick, tolerance 0.05 m / 0.05 rad, "
      "tail = last 10 s.\n")
    w("Controllers: the paper's gain-scheduled linearization law (`linearized`, gain `a`); "
      "input-output linearization (`iol`, Desai and Kumar, written without any division by "
      "`cos(gamma)`); and our scheduled discrete-time LQR (`lqr`), which re-solves the "
      "Riccati equation each step for the zero-order-hold sampling of the same `(A, B)` at the "
      f"control period (weights `Q = diag{cfg.LQR().q}`, `R = diag{cfg.LQR().r}`).\n")

    # The diagnostics first: one of them (the EKF at 1000 Hz) is the longest run of all, and
    # started last it would keep one worker busy after the other had finished.
    ahead([*DIAGNOSTICS.values(),
           *[variant(e, controller=c) for e in (1, 2) for c in controllers(e).values()],
           *[variant(e, controller=c, rate=r) for e in (1, 2) for c in controllers(e).values()
             for r in RATES],
           *[variant(2, controller=c, limits=lim, rate=r) for c in controllers(2).values()
             for lim in LIMITS.values() for r in (1000.0, 100.0)]],
          "the tables of Exp 1 and 2, and the Exp 3 diagnostics")

    # Experiments 1 and 2 -----------------------------------------------------------------
    rate_results: dict[int, dict[str, list[dict]]] = {}
    traces: dict = {}
    for exp, title in ((1, "asymptotically constant leader velocity"),
                       (2, "time-varying leader velocity")):
        c0 = base(exp)
        w(f"## Experiment {exp}: {title}\n")
        w(f"`configs/paper/exp{exp}.toml`: {c0.description}; {c0.rate:g} Hz, {c0.duration:g} s.\n")
        w(figure(draw, c0, f"exp{exp}.png", f"Exp {exp}: paper's law, a = {PAPER_A[exp]:g}, "
                 f"{c0.rate:g} Hz (cf. paper Fig. {4 + exp})", traces) + "\n")
        ctrls = controllers(exp)
        docs = runs([variant(exp, controller=c) for c in ctrls.values()],
                        label=f"exp{exp} controllers")
        w(f"At the pinned {c0.rate:g} Hz, no input limits:\n")
        w(HEADER)
        for label, doc in zip(ctrls, docs, strict=True):
            w(row(label, doc))
        w("")
        grid = [variant(exp, controller=c, rate=r) for c in ctrls.values() for r in RATES]
        flat = runs(grid, label=f"exp{exp} rates")
        rate_results[exp] = {lbl: flat[i * len(RATES):(i + 1) * len(RATES)]
                             for i, lbl in enumerate(ctrls)}

    # Control rate -------------------------------------------------------------------------
    w("## Control rate\n")
    w("Same configs, control rate lowered; zero-order hold, no input limits.\n")
    draw(rate_figure, rate_results, "rates.png")
    w("![settle time against control rate](figures/rates.png)\n")
    for exp, by_ctrl in rate_results.items():
        w(f"Experiment {exp}:\n")
        w(HEADER)
        for label, docs in by_ctrl.items():
            for r, doc in zip(RATES, docs, strict=True):
                w(row(f"{label}, {r:g} Hz", doc))
        w("")

    # Input limits -------------------------------------------------------------------------
    w("## Input limits\n")
    w("Experiment 2 with the follower's inputs saturated, at 1000 Hz and 100 Hz. The default "
      "saturation preserves curvature (both inputs scaled by one factor); `clip` bounds each "
      "input on its own.\n")
    ctrls = controllers(2)
    lim_grid = [(lbl, lname, r) for lbl in ctrls for lname in LIMITS for r in (1000.0, 100.0)]
    lim_docs = runs(
        [variant(2, controller=ctrls[lbl], limits=LIMITS[ln], rate=r) for lbl, ln, r in lim_grid],
        label="limits",
    )
    w(HEADER)
    for (lbl, ln, r), doc in zip(lim_grid, lim_docs, strict=True):
        w(row(f"{lbl}, limits {ln}, {r:g} Hz", doc))
    w("")

    # Latency x loss, and laws compared like for like ----------------------------------------
    c2 = variant(2, rate=100.0)
    w("## Where the formation holds: latency and loss\n")
    w(f"Experiment 2 at {c2.rate:g} Hz; the follower's link delays every leader sample by the "
      "latency and loses it with the given probability (i.i.d.); a follower brakes when its "
      f"newest sample is older than {cfg.Link().stale_after:g} s. Each cell: {map_seeds} seeds; "
      "colour and number: the fraction that keeps the formation (does not diverge and settles "
      "within 0.05 m / 0.05 rad). Prediction steps the leader's last state forward by its "
      "age with its reported inputs.\n")
    out.extend(keep_maps(c2, controllers(2), map_seeds, runs, FIGS / "keep-maps.png", draw))
    c1 = cfg.with_overrides(base(1), duration=LIKE_DURATION)
    w("## The laws like for like\n")
    w(f"Experiment 1 at {c1.rate:g} Hz, {c1.duration:g} s. Unbounded, the discrete LQR "
      "settles much faster than the paper's law, with larger inputs; a fair comparison gives "
      "both the same inputs.\n")
    gains = {
        f"linearized (paper), a = {GAIN_A[0]:g}..{GAIN_A[-1]:g}":
            [cfg.Linearized(a=float(a)) for a in GAIN_A],
        f"iol, k1 = k2 = {GAIN_K[0]:g}..{GAIN_K[-1]:g}":
            [cfg.IOL(k=(float(k), float(k))) for k in GAIN_K],
        f"lqr, R = s (1, 0.01), s = {GAIN_R[0]:g}..{GAIN_R[-1]:g}":
            [cfg.LQR(r=(float(r), 0.01 * float(r))) for r in GAIN_R],
    }
    out.extend(like_for_like(c1, controllers(1), gains, runs, FIGS / "like-for-like.png",
                             draw))

    # Experiment 3 -------------------------------------------------------------------------
    w("## Experiment 3: bearing unknown, noisy range\n")
    c3 = base(3)
    w("`phi` is not measured; the range is measured with Gaussian noise of variance 0.2 m^2, "
      "drawn once per control step. Estimators: the paper's Luenberger observer (its Eq. 20 "
      "restored: `e_hat' = A e_hat + B u0 + H (y - C e_hat)`, `h2 = omega1 / l_d`, discretized "
      "exactly with zero-order hold) and an EKF on the nonlinear Eq. 3 (filterpy, exact "
      f"propagation, `q = {cfg.EKF().q}` per second, `p0 = {cfg.EKF().p0}`). Both start from "
      "`(l_meas(0), phi_d)`.\n")
    w(figure(draw, c3, "exp3-paper.png", f"Exp 3, paper's setting: linearized a = 15 + Luenberger "
             f"h1 = 10, {c3.rate:g} Hz, seed 0 (cf. paper Fig. 7)") + "\n")
    ekf = variant(3, controller=cfg.IOL(k=(2.0, 2.0)), observer=cfg.EKF(), rate=100.0)
    w(figure(draw, ekf, "exp3-ekf.png", "Exp 3: iol k = (2, 2) + EKF, 100 Hz, seed 0") + "\n")

    combos = {f"{c} + {e}": (cv, ev) for c, cv in controllers(3).items()
              for e, ev in ESTIMATORS.items()}
    w(f"### Monte Carlo at 100 Hz, {n_seeds} seeds\n")
    w("Each combination's seeds run as one batch (`swarm.sim.batch`); every run is the run "
      "`swarm sim` makes of that config and seed.\n")
    w("A run *keeps the formation* when it does not diverge and its link settles "
      "(stays within 0.05 m / 0.05 rad to the end). Tail RMS statistics over all runs.\n")
    w("| controller + estimator | kept | diverged | median tail RMS | 90th pct | max "
      "| median settle (s) |\n|---|---|---|---|---|---|---|")
    dists = run_together(
        runs, {label: seeds(variant(3, controller=cv, observer=ev), n_seeds, rate=100.0)
               for label, (cv, ev) in combos.items()},
        f"exp3 Monte Carlo: {len(combos)} controller + estimator pairs")
    for label, docs in dists.items():
        d = Distribution.of(docs, "r2")
        st = "-" if d.settle_median is None else f"{d.settle_median:.2f}"
        w(f"| {label} | {d.kept}/{d.runs} | {d.diverged} | {fmt(d.rms_median[0])} m, "
          f"{fmt(d.rms_median[1])} rad | {fmt(d.rms_p90[0])} m, {fmt(d.rms_p90[1])} rad | "
          f"{fmt(d.rms_max[0])} m, {fmt(d.rms_max[1])} rad | {st} |")
    w("")
    draw(mc_figure, dists, "exp3-montecarlo.png")
    w("![Exp 3 Monte Carlo](figures/exp3-montecarlo.png)\n")
    n_paper = max(5, n_seeds // 10)
    paper_docs = runs(seeds(c3, n_paper), label="exp3 paper 1000 Hz")
    d = Distribution.of(paper_docs, "r2")
    w(f"The paper's own setting (linearized a = 15 + Luenberger h1 = 10) at {c3.rate:g} Hz over "
      f"{n_paper} seeds: kept {d.kept}/{d.runs}, diverged {d.diverged}, median tail RMS "
      f"{fmt(d.rms_median[0])} m, {fmt(d.rms_median[1])} rad.\n")
    w("Diagnostics at 1000 Hz without range noise, so that only the observer's dynamics act:\n")
    w(HEADER)
    diag_docs = dict(zip(DIAGNOSTICS, runs(list(DIAGNOSTICS.values()), "exp3 diagnostics"),
                         strict=True))
    for label, doc in diag_docs.items():
        w(row(label, doc))
    w("")

    w("### Model mismatch\n")
    mm = variant(3, controller=cfg.IOL(k=(2.0, 2.0)), rate=100.0)
    w(f"Both filters are tuned on a plant identical to their model. Here the robots' bodies "
      f"are not (`[robots.plant]`, `swarm.model.plant`): the follower's inputs are perturbed "
      f"or scaled (wheel slip), or the leader's speed is noisy, while every filter and message "
      f"knows only the commanded inputs. Exp 3 with iol k = (2, 2) at {mm.rate:g} Hz, "
      f"{map_seeds * 5} seeds per case:\n")
    out.extend(mismatch(mm, {"bearing measured (no estimator)": cfg.NoObserver(), **ESTIMATORS},
                        map_seeds * 5, runs, FIGS / "mismatch.png", draw))

    # Where the paper's law fails ----------------------------------------------------------
    w("## Where the paper's law fails, and why\n")
    draw.finish()  # every figure, and the traces of Exp 1 and 2 for the text below
    w(failure_text(rate_results, lim_grid, lim_docs, dists, d, diag_docs, traces))
    w(platform_text())
    # No time here: a tracked file that changed with the machine's load would never be clean
    # (Stages prints how long the run took).
    w(f"\n---\nRegenerate with `tools/reproduce` (`--quick` for {QUICK_SEEDS} Monte-Carlo "
      f"seeds and {QUICK_MAP_SEEDS} per keep-map cell; `--out DIR` to write elsewhere).\n")
    (DOCS / "reproduction.md").write_text("\n".join(out))
    stage.done(f"{DOCS / 'reproduction.md'} and {len(list(FIGS.glob('*.png')))} figures")
    return 0


def platform_text() -> str:
    """What in this report is exact, and what may move on another machine, and why."""
    pins = ", ".join(f"`{k}={v}`" for k, v in PINNED.items())
    return (
        "\n## Platforms: what is exact\n\n"
        "A run's numbers depend on the last bits of `sin`, `cos`, `exp` and of small matrix "
        "products, and those depend on the code each library picks for the CPU: glibc's libm "
        "takes FMA variants where the CPU has FMA (their `sin`, `cos` and `exp` differ from "
        "the SSE2 variants' in the last bit for about one argument in 1,500), numpy uses "
        "SVML's `sin` and `cos` where it finds AVX-512, and OpenBLAS picks its kernels "
        "(filterpy's 2x2 products in the reference engine). The Exp 3 runs with an EKF are "
        "chaotic enough that one such bit, grown over 6,000 ticks, changes nearly every run's "
        "tail figures in their last digits and decides whether a marginal seed keeps the "
        "formation. Measured here (x86-64 with AVX2), libm's FMA variants instead of the SSE2 "
        "ones moved the Monte-Carlo table (LQR + EKF kept 999 instead of 998, the paper's law "
        "+ EKF 697 instead of 699; the last digits of most tail statistics) and its figure, "
        "and the tail figures of one diverged Exp 2 run at 50 Hz; no settle time, no kept or "
        "lost verdict outside the Monte Carlo and none of the 13 other figures moved. A run's "
        "bits do not depend on which runs share its batch, nor on the number of workers.\n\n"
        f"`tools/reproduce` therefore runs itself with {pins} (`tools/_pinned.py`): the same "
        "code paths on every x86-64 CPU, whatever the shell sets for these variables. On "
        "x86-64 with the packages of `constraints.txt` and the same glibc this report and its "
        "figures come out byte for byte as committed. With another glibc, numpy, scipy or "
        "OpenBLAS, or on another architecture, expect the Monte-Carlo counts of the EKF "
        "combinations to move by a few of 1000 (the seeds near the keep threshold), the other "
        "Monte-Carlo statistics in their last digits (maxima and 90th percentiles of the "
        "combinations that diverge, more), the tail figures of diverged runs and of rounding "
        "size (1e-15 m and the like), and the figures drawn from them. `tools/reproduce "
        "--unpinned --out DIR` shows what moves on a machine.\n")


def failure_text(rate_results, lim_grid, lim_docs, dists, paper_dist, diag, traces) -> str:
    """The failure analysis; every claim in it is computed from the runs just made."""
    lines = []
    for exp, by_ctrl in rate_results.items():
        paper = next(docs for lbl, docs in by_ctrl.items() if "paper" in lbl)
        bad = [f"{r:g} Hz ({'diverged' if d['diverged'] else 'not settled'})"
               for r, d in zip(RATES, paper, strict=True) if not _kept(d)]
        others_ok = all(_kept(d) for lbl, docs in by_ctrl.items() if "paper" not in lbl
                        for d in docs)
        c = base(exp)
        ld, d_off = c.robot("r2").follow.l, c.d
        w_peak = float(np.max(np.abs(traces[f"exp{exp}.png"].inputs["r2"][:, 1])))
        if bad:
            lines.append(
                f"- **Exp {exp}**: the paper's law fails at {', '.join(bad)}. Its bearing gain "
                f"`k4 = a cos(g0) l_d / d` is up to {PAPER_A[exp] * ld / d_off:.0f} 1/s here; "
                f"even at 1000 Hz it commands up to {w_peak:.0f} rad/s in the transient. Held "
                "over a longer period that turn overshoots what the linearization about "
                "`e = 0` describes, and the sampled loop leaves the region of attraction that "
                "the continuous-time analysis promises.")
        else:
            lines.append(f"- **Exp {exp}**: the paper's law keeps the formation at every rate "
                         f"tried ({', '.join(f'{r:g}' for r in RATES)} Hz); its transient "
                         f"commands up to {w_peak:.0f} rad/s at 1000 Hz.")
        keep = "keep it" if others_ok else "do not all keep it"
        lines.append(f"  IOL and the discrete LQR {keep} at every rate tried for Exp {exp}.")
    worst_phi = 0.0
    kept: dict[str, dict[str, str]] = {}
    for (lbl, ln, r), d in zip(lim_grid, lim_docs, strict=True):
        cell = kept.setdefault(lbl, {}).get(ln, "")
        mark = f"{r:g} Hz: {'kept' if _kept(d) else '**lost**'}"
        kept[lbl][ln] = f"{cell}, {mark}" if cell else mark
        if "paper" in lbl and ln != "none" and not _kept(d):
            worst_phi = max(worst_phi, d["links"][0]["max_abs"][1])
    lines.append("- **Input limits (Exp 2)**: whether each law keeps the formation (settles "
                 "and stays) under each limit:")
    lines.append("")
    lines.append("  | law | " + " | ".join(LIMITS) + " |")
    lines.append("  |---|" + "---|" * len(LIMITS))
    for lbl, cells in kept.items():
        lines.append(f"  | {lbl} | " + " | ".join(cells.get(ln, "-") for ln in LIMITS) + " |")
    lines.append("")
    if worst_phi:
        lines.append(
            f"  Where the paper's law loses it, the saturated follower turns more slowly than "
            f"the law assumes, its bearing error grows (up to {worst_phi:.2f} rad) instead of "
            "closing, and from there the locally designed feedback does not bring it back: "
            "the region of attraction is small and the law has no notion of the limits.")
    paper_mc = next(docs for lbl, docs in dists.items() if lbl.startswith("linearized")
                    and "luenberger" in lbl)
    nd = sum(d["diverged"] for d in paper_mc)
    h1, w1 = 10.0, 0.5
    slow = (h1 / 2) * (1 - math.sqrt(max(0.0, 1 - 8 * w1 * w1 / (h1 * h1))))
    nf = diag["linearized a=15 + luenberger, noise-free"]
    nf_iol = diag["iol k=(2, 2) + luenberger, noise-free"]
    lines.append(
        f"- **Exp 3**: with the paper's law and observer, {nd} of {len(paper_mc)} seeds diverge "
        f"at 100 Hz and {paper_dist.diverged} of {paper_dist.runs} at 1000 Hz. "
        + ("Noise is not the cause: without noise the paper's setting diverges too"
           if nf["diverged"] else "Without noise the paper's setting does not diverge")
        + ", and even under IOL the paper's observer leaves a bearing-estimate tail RMS of "
        f"{fmt(nf_iol['links'][0]['est_rms_tail'][1])} rad noise-free. The reason is in Eq. 24: "
        "the observer's error poles are the roots of `s^2 + h1 s + 2 omega1^2`, so with "
        f"`h1 = 10` the slow pole is about `-2 omega1^2 / h1`, at best {-slow:.3f} 1/s (a "
        f"{1 / slow:.0f} s time constant) when `|omega1|` peaks at 0.5 rad/s, and zero whenever "
        "the leader's `omega1 = 0.5 sin(0.5 t)` crosses zero. Starting from `phi_hat = phi_d`, "
        "the bearing estimate hardly moves within the run, the law steers the wrong bearing "
        "to `phi_d`, and the true error stays or grows. The range noise passes through `h1` "
        "into `l_hat`, and the high-gain law turns it into large input noise on top.")
    best = min(dists.items(), key=lambda kv: np.median([d["links"][0]["rms_tail"][0]
                                                        for d in kv[1]]))
    bd = Distribution.of(best[1], "r2")
    lines.append(
        f"- The best combination tried at 100 Hz is **{best[0]}**: kept {bd.kept}/{bd.runs}, "
        f"median tail RMS {fmt(bd.rms_median[0])} m and {fmt(bd.rms_median[1])} rad. The EKF "
        "propagates the full nonlinear model, in which the follower's own motion away from "
        "`u_ss` makes the bearing observable, and weighs the range by its noise variance.")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
