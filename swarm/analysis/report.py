"""``report.md``: the metrics, the link statistics and the plots of one run, in Markdown."""

from __future__ import annotations

from pathlib import Path

CAPTIONS = {
    "overview.png": "Overview: trajectories, errors, and estimates or inputs",
    "trajectories.png": "Trajectories; dashed lines join each follower to its leaders at "
                        "regular instants, showing the formation's shape",
    "errors.png": "Formation errors per link (shaded band: settle tolerance)",
    "estimates.png": "Estimated against true (l, phi)",
    "inputs.png": "Applied inputs",
    "delays.png": "Delay of leader data per link",
    "loss.png": "Loss of leader data over time",
    "nis.png": "Normalized innovation squared of each EKF follower (dashed: chi-square 95 % "
               "bound)",
}


def _pair(p, units: tuple[str, str]) -> str:
    return "-" if p is None else f"{p[0]:.4g} {units[0]}, {p[1]:.4g} {units[1]}"


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{1000 * x:.1f}"


def write_report(path: Path, doc: dict, reports, notes: list[str], figures: list[str],
                 source: Path) -> None:
    """Write the report for the metrics document ``doc`` of the recording ``source``."""
    lines = [f"# Run report: {doc['name']}", "",
             f"Recording `{source}`; {doc['duration']:g} s analysed"
             + (", **diverged**" if doc["diverged"] else "") + ".", ""]
    if (verdict := doc.get("verdict")) is not None:  # a launch's: whether it ran as asked
        lines += [("**Verdict: as asked.**" if verdict["as_asked"] else
                   "**Verdict: not as asked**: " + "; ".join(verdict["problems"])), ""]
    for n in notes:
        lines.append(f"> note: {n}")
    if notes:
        lines.append("")
    lines += _loops(doc)
    lines += ["## Formation errors (true states)", "",
              "| follower | leaders | scheme | settle (s) | tail RMS | max abs | final "
              "| estimate tail RMS |", "|---|---|---|---|---|---|---|---|"]
    for k in doc["links"]:
        units = ("m", "rad") if k["scheme"] == "l-phi" else ("m", "m")
        st = "not settled" if k["settle_time"] is None else f"{k['settle_time']:.2f}"
        lines.append(f"| {k['follower']} | {', '.join(k['leaders'])} | {k['scheme']} | {st} | "
                     f"{_pair(k['rms_tail'], units)} | {_pair(k['max_abs'], units)} | "
                     f"{_pair(k['final'], units)} | {_pair(k['est_rms_tail'], ('m', 'rad'))} |")
    lines += ["", "## Leader data per link", "",
              "Delay is the age of the leader's data at the tick that first uses it, in three "
              "parts: network (the publication and the hop to the router), queueing (the "
              "injected impairment delay) and phase (the hop from the router and the wait for "
              "the follower's tick); each part's percentiles are its own.", "",
              "| link | sent | used | loss | injected drops | rejected | probations / resumed "
              "| delay p50 / p99 (ms) | network p50 / p99 (ms) | queueing p50 / p99 (ms) "
              "| phase p50 / p99 (ms) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in reports:
        for k in r.links:
            s = k.summary()
            lines.append(
                f"| {k.leader} -> {k.follower} | {s['sent']} | {s['delivered']} | "
                f"{100 * s['loss']:.1f} % | {s['dropped']} | {s['rejected']} | "
                f"{s['probations']} / {s['resumed']} | "
                f"{_ms(s['delay_p50'])} / {_ms(s['delay_p99'])} | "
                + " | ".join(f"{_ms(s[part + '_p50'])} / {_ms(s[part + '_p99'])}"
                             for part in ("latency", "queueing", "phase")) + " |")
    lines += ["", "## Staleness and saturation", "",
              "| follower | stale or lost episodes | time stale or lost (s) | saturated (s) |",
              "|---|---|---|---|"]
    for r in reports:
        eps = "; ".join(f"{a:.2f}-{b:.2f} s {why}" for a, b, why in r.episodes[:6]) or "none"
        if len(r.episodes) > 6:
            eps += f"; ... ({len(r.episodes)} in all)"
        total = sum(b - a for a, b, _ in r.episodes)
        lines.append(f"| {r.follower} | {eps} | {total:.2f} | {r.saturated_s:.2f} |")
    lines += _filters(reports)
    lines += ["", "## Figures", ""]
    for f in figures:
        lines += [f"![{CAPTIONS.get(f, f)}]({f})", "", f"*{CAPTIONS.get(f, f)}.*", ""]
    path.write_text("\n".join(lines))


def _loops(doc: dict) -> list[str]:
    """The robots' loop table (``doc["loops"]``), if the recording had telemetry."""
    loops = doc.get("loops")
    if not loops:
        return []
    lines = ["## Robot loops", "", "| robot | ticks | missed | mean rate (Hz) |",
             "|---|---|---|---|"]
    for rid, s in loops.items():
        lines.append(f"| {rid} | {s['ticks']:,} | {s['missed']:,} | {s['rate_hz']:,.1f} |")
    return [*lines, ""]


def _filters(reports) -> list[str]:
    """Filter consistency (NIS) of each EKF follower."""
    rows = [r for r in reports if r.consistency is not None]
    if not rows:
        return []
    lines = ["", "## Filter consistency (NIS)", "",
             "| follower | samples | mean NIS | 95 % band of a consistent mean | above 3.841 "
             "| expected share | verdict |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        c = r.consistency
        if not c.samples:
            lines.append(f"| {r.follower} | 0 | - | - | - | - | {c.verdict} |")
            continue
        lines.append(f"| {r.follower} | {c.samples} | {c.mean_nis:.3f} | {c.band[0]:.3f}-"
                     f"{c.band[1]:.3f} | {100 * c.share_above:.1f} % | "
                     f"{100 * c.share_band[0]:.1f}-{100 * c.share_band[1]:.1f} % | "
                     f"**{c.verdict}** |")
    c = rows[0].consistency
    lines += ["", f"Samples after t = {c.start:.3g} s (a quarter of the run: the filter's "
              f"start-up is left out). Verdict from the mean NIS, with a tolerance of at least "
              f"1 +/- {c.tolerance:.3g} around 1 (the statistical band narrows with many "
              "samples below what the model's linearisation alone accounts for): above, "
              "overconfident (innovation variance too small); below, underconfident."]
    return lines
