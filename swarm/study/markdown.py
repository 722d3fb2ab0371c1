"""The reproduction's tables in Markdown, from the results the studies computed."""

from __future__ import annotations

import numpy as np

from swarm.sim.sweep import Distribution
from swarm.study.keepmaps import LATENCIES, LOSSES, Maps, reach
from swarm.study.likeforlike import OMEGA_LIMITS, Curve, LikeForLike, at_peak, common_peaks
from swarm.study.mismatch import MISMATCH, Cell

HEADER = (
    "| configuration | settle time (s) | tail RMS | max abs error | estimate tail RMS |\n"
    "|---|---|---|---|---|"
)


def fmt(x: float) -> str:
    """``x`` to two significant digits below 1e-3, four decimals below 10, else three
    significant digits."""
    return f"{x:.2g}" if abs(x) < 1e-3 else f"{x:.4f}" if abs(x) < 10 else f"{x:.3g}"


def verdict(doc: dict) -> str:
    """A run's settle time (s), or that it diverged or did not settle."""
    link = doc["links"][0]
    if doc["diverged"]:
        return "**diverged**"
    return "not settled" if link["settle_time"] is None else f"{link['settle_time']:.2f}"


def row(label: str, doc: dict) -> str:
    """One run's row of a :data:`HEADER` table."""
    link = doc["links"][0]
    rms, mx = link["rms_tail"], link["max_abs"]
    est = link["est_rms_tail"]
    est_s = "-" if est is None else f"{fmt(est[0])} m, {fmt(est[1])} rad"
    return (
        f"| {label} | {verdict(doc)} | {fmt(rms[0])} m, {fmt(rms[1])} rad "
        f"| {fmt(mx[0])} m, {fmt(mx[1])} rad | {est_s} |"
    )


def distribution_row(label: str, d: Distribution) -> str:
    """One combination's row of the Monte-Carlo table."""
    st = "-" if d.settle_median is None else f"{d.settle_median:.2f}"
    return (f"| {label} | {d.kept}/{d.runs} | {d.diverged} | {fmt(d.rms_median[0])} m, "
            f"{fmt(d.rms_median[1])} rad | {fmt(d.rms_p90[0])} m, {fmt(d.rms_p90[1])} rad | "
            f"{fmt(d.rms_max[0])} m, {fmt(d.rms_max[1])} rad | {st} |")


def keep_map_lines(maps: Maps, figure: str) -> list[str]:
    """The keep maps' figure (file ``figure`` under figures/) and their summary table."""
    out = [f"![keep probability over latency and loss](figures/{figure})\n",
           "| controller | prediction | every seed kept at every latency up to (no loss) | "
           "every seed kept at every loss up to (50 ms) | cells with every seed kept |",
           "|---|---|---|---|---|"]
    j50 = LATENCIES.index(0.05)
    for (label, predict), m in maps.items():
        lat = reach(LATENCIES, m[:, 0] == 1.0)
        loss = reach(LOSSES, m[j50] == 1.0)
        out.append(f"| {label} | {'on' if predict else 'off'} | "
                   f"{'none' if lat is None else f'{1000 * lat:g} ms'} | "
                   f"{'none' if loss is None else f'{loss:g}'} | "
                   f"{int((m == 1.0).sum())} of {m.size} |")
    out.append("")
    return out


def like_lines(found: LikeForLike, figure: str) -> list[str]:
    """The like-for-like tables, the figure (``figure`` under figures/) and the finding."""
    out = ["**Under the same input limits** (`omega_max` as given, `v_max` unbounded, "
           "curvature-preserving saturation):\n",
           "| controller | " + " | ".join(f"w <= {w:g} rad/s" for w in OMEGA_LIMITS) + " |",
           "|---|" + "---|" * len(OMEGA_LIMITS)]
    for label, docs in found.limited.items():
        out.append(f"| {label} | " + " | ".join(
            "diverged" if d["diverged"] else
            ("not settled" if s is None else f"{s:.2f} s") for d, s in
            zip(docs, found.settle[label], strict=True)) + " |")
    out.append("")
    out.append(f"![settle time against input limit and peak input](figures/{figure})\n")
    out.append("**At equal peak input** (each law's gain swept without limits; settle time "
               "read off each law's curve at the same peak `|omega|`, linear interpolation "
               "between swept gains):\n")
    curves = found.curves
    peaks = common_peaks(curves)
    out.append("| peak abs(omega) (rad/s) | " + " | ".join(curves) + " | fastest |")
    out.append("|---|" + "---|" * (len(curves) + 1))
    for p in peaks:
        at = {label: at_peak(peak, st, p) for label, (peak, st) in curves.items()}
        best = min((v, k) for k, v in at.items() if v is not None)[1] if any(
            v is not None for v in at.values()) else "-"
        out.append(f"| {p:.0f} | " + " | ".join(
            "out of range" if v is None else f"{v:.2f} s" for v in at.values())
            + f" | {best.split(',')[0]} |")
    out.append("")
    loose = {label: s[-1] for label, s in found.settle.items()}
    tight = {label: s[0] for label, s in found.settle.items()}
    out.append(finding(tight, loose, curves, peaks))
    return out


def _name(label: str) -> str:
    """A law's short name: "iol k=(2, 2)" -> "iol", "lqr, discrete (ours)" -> "lqr"."""
    return label.split()[0].rstrip(",")


def _order(d: dict) -> str:
    ranked = sorted((v, k) for k, v in d.items() if v is not None)
    return " < ".join(f"{_name(k)} {v:.2f} s" for v, k in ranked)


def finding(tight: dict, loose: dict, curves: dict[str, Curve], peaks: list[float]) -> str:
    """What the two comparisons say, in words computed from them."""
    text = (f"Under the tightest limit (`omega_max = {OMEGA_LIMITS[0]:g}` rad/s) the settle "
            f"times rank {_order(tight)}; under the loosest ({OMEGA_LIMITS[-1]:g} rad/s) "
            f"{_order(loose)}.")
    if peaks:
        mid = peaks[len(peaks) // 2]
        at = {k: at_peak(p, s, mid) for k, (p, s) in curves.items()}
        ranked = sorted((v, k) for k, v in at.items() if v is not None)
        text += f" At an equal peak input of {mid:.0f} rad/s: {_order(at)}"
        if len(ranked) >= 2:
            (fast, kf), (slow, ks) = ranked[0], ranked[-1]
            second = ranked[1][0]
            near = (second - fast) / fast < 0.1
            text += (f"; {_name(ks)} takes {slow / fast:.1f} times as long as {_name(kf)}"
                     + (f", and {_name(ranked[1][1])} is within 10 % of {_name(kf)}" if near
                        else "") + ".")
    return text + "\n"


def mismatch_lines(table: dict[tuple[str, str], Cell], estimators: list[str],
                   figure: str) -> list[str]:
    """The model-mismatch table, its figure (``figure`` under figures/) and what it says."""
    out = ["| plant (unknown to the filter) | " + " | ".join(
        f"{e}: kept, median tail RMS, median estimate RMS" for e in estimators) + " |",
        "|---|" + "---|" * len(estimators)]
    for case in MISMATCH:
        cells = []
        for e in estimators:
            kept, rms, est = table[e, case]
            cells.append(f"{kept:.0%}, {rms:.4f} m, " + ("-" if np.isnan(est) else
                                                         f"{est:.4f} rad"))
        out.append(f"| {case} | " + " | ".join(cells) + " |")
    out.append("")
    out.append(f"![estimators under model mismatch](figures/{figure})\n")
    filters = [e for e in estimators if np.isfinite(table[e, "none"][2])]
    worst = {e: max(MISMATCH, key=lambda c, e=e: table[e, c][2]) for e in filters}
    out.append("The bearing estimate's tail RMS grows most, for " + "; for ".join(
        f"{e}, under {worst[e]} ({table[e, 'none'][2]:.4f} -> {table[e, worst[e]][2]:.4f} "
        "rad)" for e in filters) + ". " + "; ".join(
        f"{e} keeps the formation in {table[e, 'none'][0]:.0%} of seeds on the exact plant, "
        f"{min(table[e, c][0] for c in MISMATCH):.0%} in its worst case" for e in estimators)
        + ".\n")
    return out
