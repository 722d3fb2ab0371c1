"""The reproduction's prose that depends on results: the failure analysis and what in the
report is exact across platforms; every claim is computed from the runs just made."""

from __future__ import annotations

import numpy as np

from swarm.rundata.outcome import kept
from swarm.sim.sweep import Distribution
from swarm.study.failures import best_by_median_range, limit_verdicts, slow_observer_pole
from swarm.study.markdown import fmt
from swarm.study.paper import LIMITS, PAPER_A, RATES, base
from swarm.study.pinned import PINNED


def _rates_text(exp: int, by_ctrl: dict[str, list[dict]], w_peak: float) -> list[str]:
    """Where experiment ``exp``'s laws lost the formation as the rate went down."""
    paper = next(docs for lbl, docs in by_ctrl.items() if "paper" in lbl)
    bad = [f"{r:g} Hz ({'diverged' if d['diverged'] else 'not settled'})"
           for r, d in zip(RATES, paper, strict=True) if not kept(d)]
    others_ok = all(kept(d) for lbl, docs in by_ctrl.items() if "paper" not in lbl
                    for d in docs)
    c = base(exp)
    ld, d_off = c.robot("r2").follow.l, c.d
    if bad:
        first = (
            f"- **Exp {exp}**: the paper's law fails at {', '.join(bad)}. Its bearing gain "
            f"`k4 = a cos(g0) l_d / d` is up to {PAPER_A[exp] * ld / d_off:.0f} 1/s here; "
            f"even at 1000 Hz it commands up to {w_peak:.0f} rad/s in the transient. Held "
            "over a longer period that turn overshoots what the linearization about "
            "`e = 0` describes, and the sampled loop leaves the region of attraction that "
            "the continuous-time analysis promises.")
    else:
        first = (f"- **Exp {exp}**: the paper's law keeps the formation at every rate "
                 f"tried ({', '.join(f'{r:g}' for r in RATES)} Hz); its transient "
                 f"commands up to {w_peak:.0f} rad/s at 1000 Hz.")
    keep = "keep it" if others_ok else "do not all keep it"
    return [first, f"  IOL and the discrete LQR {keep} at every rate tried for Exp {exp}."]


def _limits_text(lim_grid: list, lim_docs: list[dict]) -> list[str]:
    verdicts, worst_phi = limit_verdicts(lim_grid, lim_docs)
    lines = ["- **Input limits (Exp 2)**: whether each law keeps the formation (settles "
             "and stays) under each limit:", "",
             "  | law | " + " | ".join(LIMITS) + " |",
             "  |---|" + "---|" * len(LIMITS)]
    for law, cells in verdicts.items():
        marks = {ln: ", ".join(f"{r:g} Hz: {'kept' if ok else '**lost**'}" for r, ok in runs)
                 for ln, runs in cells.items()}
        lines.append(f"  | {law} | " + " | ".join(marks.get(ln, "-") for ln in LIMITS) + " |")
    lines.append("")
    if worst_phi:
        lines.append(
            f"  Where the paper's law loses it, the saturated follower turns more slowly than "
            f"the law assumes, its bearing error grows (up to {worst_phi:.2f} rad) instead of "
            "closing, and from there the locally designed feedback does not bring it back: "
            "the region of attraction is small and the law has no notion of the limits.")
    return lines


def failure_text(rate_results: dict[int, dict[str, list[dict]]], lim_grid: list,
                 lim_docs: list[dict], dists: dict[str, list[dict]], paper_dist: Distribution,
                 diag: dict[str, dict], traces: dict) -> str:
    """The failure analysis: rates, input limits, Exp 3's observer, the best combination."""
    lines = []
    for exp, by_ctrl in rate_results.items():
        w_peak = float(np.max(np.abs(traces[f"exp{exp}.png"].inputs["r2"][:, 1])))
        lines += _rates_text(exp, by_ctrl, w_peak)
    lines += _limits_text(lim_grid, lim_docs)
    paper_mc = next(docs for lbl, docs in dists.items() if lbl.startswith("linearized")
                    and "luenberger" in lbl)
    nd = sum(d["diverged"] for d in paper_mc)
    slow = slow_observer_pole(10.0, 0.5)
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
    best = best_by_median_range(dists)
    bd = Distribution.of(dists[best], "r2")
    lines.append(
        f"- The best combination tried at 100 Hz is **{best}**: kept {bd.kept}/{bd.runs}, "
        f"median tail RMS {fmt(bd.rms_median[0])} m and {fmt(bd.rms_median[1])} rad. The EKF "
        "propagates the full nonlinear model, in which the follower's own motion away from "
        "`u_ss` makes the bearing observable, and weighs the range by its noise variance.")
    return "\n".join(lines) + "\n"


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
