"""One analysis path for every recording, simulated or distributed.

:func:`analyze` reads the file (a truncated one too), aligns the true states in time
(:mod:`swarm.analysis.recording`), computes the metrics document and the link statistics
(:mod:`swarm.analysis.links`), and with ``out`` writes ``summary.json``, ``links.json``, the
plots and a ``report.md`` that embeds them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn

from swarm import config as cfg
from swarm.analysis.links import FollowerReport, follower_report
from swarm.analysis.recording import run_trace
from swarm.sim.metrics import trace_document


class AnalysisError(Exception):
    """The recording cannot give metrics; ``str`` says what was found instead."""


@dataclass
class Analysis:
    """Result of :func:`analyze`."""

    doc: dict
    trace: object
    reports: list[FollowerReport]
    notes: list[str] = field(default_factory=list)
    messages: int = 0


def _load(path: Path, config: cfg.Config | None, progress) -> tuple[object, cfg.Config, list]:
    from swarm.record.reader import read_run

    try:
        run = read_run(path, progress=progress)
    except ValueError as exc:
        text = str(exc)
        raise AnalysisError(text if str(path) in text else f"{path}: {text}") from None
    except OSError as exc:
        raise AnalysisError(f"{path}: cannot read: {exc.strerror or exc}") from None
    notes = []
    if run.truncated:
        what = " and ".join(w for w, on in (("damaged", run.damaged),
                                            ("truncated", run.ending)) if on) or "incomplete"
        notes.append(f"recording is {what} ({run.error}); recovered {run.messages} messages")
    if run.other_topics:
        shown = ", ".join(f"{k} ({v})" for k, v in sorted(run.other_topics.items())[:5])
        notes.append(f"ignored messages on channels this analysis does not know: {shown}")
    if getattr(run, "undecodable", 0):
        notes.append(f"{run.undecodable} messages on known channels did not decode")
    if config is None:
        if not run.config_text:
            raise AnalysisError(f"{path}: no formation config recorded in the file; "
                                "pass one with --config")
        try:
            config = cfg.parse_config(run.config_text, f"{path} (recorded config)")
        except cfg.ConfigError as exc:
            raise AnalysisError(str(exc)) from None
    if not run.states:
        raise AnalysisError(f"{path}: no robot states in the recording "
                            f"({run.messages} messages in all)")
    followers = [r for r in config.followers() if r.id in run.states]
    if not followers:
        found = ", ".join(sorted(run.states)) or "none"
        raise AnalysisError(f"{path}: no follower of formation {config.name!r} in the "
                            f"recording (robots found: {found}); nothing to measure")
    return run, config, notes


def analyze(
    path: Path, config: cfg.Config | None = None, out: Path | None = None,
    progress: bool = False, console: Console | None = None,
) -> Analysis:
    """Analyse the recording at ``path``; raises :class:`AnalysisError` when it cannot."""
    console = console or Console(stderr=True)
    with Progress(TextColumn("{task.description}"), BarColumn(),
                  TextColumn("{task.percentage:>3.0f}%"), console=console, transient=True,
                  disable=not progress) as bar:
        task = bar.add_task(f"reading {path.name}", total=1.0)
        run, config, notes = _load(path, config, lambda f: bar.update(task, completed=f))
        bar.update(task, completed=1.0, description="aligning states")
        ends = [s.t[-1] for s in run.states.values() if len(s.t)]
        if max(ends) < config.dt:
            raise AnalysisError(f"{path}: no robot states after t = 0 s (the last ones end at "
                                f"{max(ends):.6g} s)")
        if max(ends) < config.duration - config.dt:
            config = cfg.with_overrides(config, duration=round(max(ends) / config.dt) * config.dt)
            notes.append(f"the recording ends at {max(ends):.2f} s, before the configured "
                         f"duration; metrics use {config.duration:g} s")
        missing = sorted({r.id for r in config.robots} - set(run.states))
        if missing:
            notes.append(f"no states recorded for {', '.join(missing)}")
        trace = run_trace(run, config)
        doc = trace_document(trace)
        notes += _gaps(trace)
        reports = [follower_report(run, r.id, config.leaders_of(r), config.dt)
                   for r in config.followers() if r.id in run.states]
        if out is not None:
            bar.update(task, description="writing plots and report")
            write_outputs(out, doc, trace, reports, notes, path)
    return Analysis(doc, trace, reports, notes, run.messages)


def _gaps(trace) -> list[str]:
    """Notes for links whose true errors stop before the run ends (a robot died or froze)."""
    import numpy as np

    notes = []
    for link in trace.links:
        ok = np.flatnonzero(np.all(np.isfinite(link.errors), axis=1))
        end = float(trace.t[-1]) if len(trace.t) else 0.0
        last = float(trace.t[ok[-1]]) if len(ok) else None
        if last is None or last < end - 0.5:
            when = "at all" if last is None else f"after t = {last:.2f} s"
            notes.append(f"{link.follower} <- {', '.join(link.leaders)}: no true errors {when} "
                         f"of {end:.2f} s (a robot stopped sending); reported as not settled")
    return notes


def write_outputs(out: Path, doc: dict, trace, reports: list[FollowerReport], notes: list[str],
                  source: Path) -> None:
    """``summary.json``, ``links.json``, plots and ``report.md`` into ``out``."""
    from swarm.analysis.linkplots import plot_delays, plot_loss
    from swarm.analysis.plots import plot_trace
    from swarm.analysis.report import write_report

    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(doc, indent=2) + "\n")
    (out / "links.json").write_text(json.dumps([r.summary() for r in reports], indent=2) + "\n")
    figures = [p.name for p in plot_trace(trace, out)]
    plot_delays(reports, out / "delays.png")
    plot_loss(reports, out / "loss.png")
    figures += ["delays.png", "loss.png"]
    write_report(out / "report.md", doc, reports, notes, figures, source)
