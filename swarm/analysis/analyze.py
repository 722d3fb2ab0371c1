"""One analysis path for every recording, simulated or distributed.

:func:`analyze` reads the file (a truncated one too), aligns the true states in time
(:mod:`swarm.analysis.recording`), computes the metrics document and the link statistics
(:mod:`swarm.analysis.links`), and with ``out`` writes ``summary.json``, ``links.json``, the
plots and a ``report.md`` that embeds them.

What is analysed
----------------
- The config: the one recorded in the file, or a given one. A given config must be the
  recording's formation (name, robot ids, roles: :mod:`swarm.analysis.configmatch`), else
  :class:`AnalysisError` with ``code`` 2; if it differs otherwise, a note lists how.
- The duration: what was recorded, up to the robots' last state (a state counts when its
  stamp agrees with the time it was recorded, so a hostile stamp cannot stretch the run). A
  recording that ends before the configured duration (cut short) or runs past it (robots
  given a longer ``--duration``) is analysed as recorded, with a note. ``duration_hint`` is the
  duration the run was asked for, when it is not the config's (``launch --duration``).
- Contested data (:mod:`swarm.analysis.contest`): where a robot's recorded states are not
  one robot's (two senders under its name), its poses are unknown, the metrics of its links
  exclude the interval and a note says so; nothing on such data is declared diverged.
- The recorder's own account (:mod:`swarm.analysis.evidence`): every hole in a robot's
  recorded ticks, every refused, rate-limited or conflicting message it reported, as notes
  with counts and times.
- The document carries ``loops`` (each robot's ticks, missed deadlines and mean rate, from its
  telemetry: :mod:`swarm.analysis.loops`) when the recording has telemetry, and ``notes``
  (the same as :attr:`Analysis.notes`) always.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn

from swarm import config as cfg
from swarm.analysis.configmatch import difference_note, identity_problem
from swarm.analysis.consistency import filter_consistency
from swarm.analysis.contest import FRESH, Contest, contests, restarts, top_speed
from swarm.analysis.errors import AnalysisError
from swarm.analysis.evidence import event_notes, hole_notes, refusal_notes, restart_notes
from swarm.analysis.links import FollowerReport, follower_report
from swarm.analysis.loops import loop_notes, loop_stats
from swarm.analysis.outdir import prepare_out, undo_out
from swarm.analysis.recording import run_trace
from swarm.analysis.span import clock_offset, recorded_end
from swarm.rundata.metrics import trace_document

__all__ = ["Analysis", "analyze", "write_outputs"]


@dataclass
class Analysis:
    """Result of :func:`analyze`."""

    doc: dict
    trace: object
    reports: list[FollowerReport]
    notes: list[str] = field(default_factory=list)
    messages: int = 0
    loops: dict[str, dict] = field(default_factory=dict)


def _check_path(path: Path) -> None:
    if path.is_dir():
        hint = f" (did you mean {path / 'run.mcap'}?)" if (path / "run.mcap").is_file() else ""
        raise AnalysisError(f"{path}: is a directory, not a recording{hint}", 2)
    if not path.exists():
        raise AnalysisError(f"{path}: no such file", 2)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise AnalysisError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if size == 0:
        raise AnalysisError(f"{path}: empty file (0 bytes), not an MCAP recording")


def _read(path: Path, progress):
    from swarm.record.reader import read_run

    try:
        return read_run(path, progress=progress)
    except ValueError as exc:
        text = str(exc)
        raise AnalysisError(text if str(path) in text else f"{path}: {text}") from None
    except OSError as exc:
        raise AnalysisError(f"{path}: cannot read: {exc.strerror or exc}") from None


def _recording_notes(run) -> list[str]:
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
    return notes


def _config(path: Path, run, given: cfg.Config | None, given_name: str) -> tuple[cfg.Config,
                                                                                   list[str]]:
    """The config to analyse against, and the note saying it is not the recorded one."""
    recorded = None
    if run.config_text:
        try:
            recorded = cfg.parse_config(run.config_text, f"{path} (recorded config)")
        except cfg.ConfigError as exc:
            if given is None:
                raise AnalysisError(str(exc)) from None
    if given is None:
        if recorded is None:
            raise AnalysisError(f"{path}: no formation config recorded in the file; "
                                "pass one with --config")
        if run.formation is not None and recorded.name != run.formation:
            raise AnalysisError(f"{path}: the recorded config is formation {recorded.name!r} "
                                f"but the recording's messages are {run.formation!r}'s; pass "
                                "the right one with --config")
        return recorded, []
    problem = identity_problem(given, given_name, recorded, run.formation, run.robots,
                               str(path))
    if problem is not None:
        raise AnalysisError(problem, 2)
    if recorded is None:
        return given, [f"the recording holds no config: analysed against {given_name}"]
    note = difference_note(given_name, recorded, given)
    return given, [] if note is None else [note]


def _load(path: Path, given: cfg.Config | None, given_name: str, progress):
    run = _read(path, progress)
    notes = _recording_notes(run)
    if not run.states and run.truncated:
        raise AnalysisError(f"{path}: not a complete MCAP recording: {run.error}; no robot "
                            f"states in it ({run.messages} messages in all)")
    config, more = _config(path, run, given, given_name)
    notes += more
    if not run.states:
        raise AnalysisError(f"{path}: no robot states in the recording "
                            f"({run.messages} messages in all)")
    followers = [r for r in config.followers() if r.id in run.states]
    if not followers:
        found = ", ".join(sorted(run.states)) or "none"
        raise AnalysisError(f"{path}: no follower of formation {config.name!r} in the "
                            f"recording (robots found: {found}); nothing to measure")
    return run, config, notes


SPARSE = 10  # a robot records one state per tick: ten ticks per state at most is a recording


def _span(path: Path, run, config: cfg.Config,
          duration_hint: float | None) -> tuple[cfg.Config, list[str]]:
    """The config with the duration to analyse (what was recorded), and the notes on it."""
    end = recorded_end(run)
    if end < config.dt:
        raise AnalysisError(f"{path}: no robot states after t = 0 s (the last ones end at "
                            f"{end:.6g} s)")
    asked = config.duration if duration_hint is None else duration_hint
    notes = []
    if duration_hint is not None and abs(duration_hint - config.duration) > config.dt / 2:
        notes.append(f"the run was given {duration_hint:g} s (its config says "
                     f"{config.duration:g} s)")
    duration = asked
    if end < asked - config.dt:
        duration = round(end / config.dt) * config.dt
        notes.append(f"the recording ends at {end:.2f} s, before the {asked:g} s the run was "
                     f"to last (cut short); metrics use {duration:g} s")
    elif end > asked + config.dt:
        duration = round(end / config.dt) * config.dt
        notes.append(f"the robots ran to {end:.2f} s, past the {asked:g} s of the config; "
                     f"metrics use all {duration:g} s recorded")
    # The analysis grid has one point per tick; a recording far too sparse to fill it (a
    # hostile one: states 200 s apart under a config of 1e5 s) is not a recording of the run,
    # and aligning it would take gigabytes.
    ticks = duration * config.rate
    densest = max(len(s.t) for s in run.states.values())
    if ticks > SPARSE * densest + 10_000:
        raise AnalysisError(f"{path}: {densest} states per robot at most cannot describe "
                            f"{duration:g} s at {config.rate:g} Hz ({ticks:.3g} ticks); not a "
                            "recording of this run")
    if duration != config.duration:
        try:
            config = cfg.with_overrides(config, duration=duration)
        except cfg.ConfigError as exc:
            raise AnalysisError(f"{path}: cannot analyse {duration:g} s: {exc}") from None
    return config, notes


def analyze(
    path: Path, config: cfg.Config | None = None, out: Path | None = None,
    progress: bool = False, console: Console | None = None, *,
    config_name: str | None = None, duration_hint: float | None = None,
) -> Analysis:
    """Analyse the recording at ``path``; raises :class:`AnalysisError` when it cannot.

    ``config``: analyse against it instead of the recorded config (``config_name`` names it
    in notes and errors, e.g. its path); ``out``: directory for the report, checked before
    anything is read; ``duration_hint`` (s): the duration the run was given, if not its
    config's.
    """
    path = Path(path)
    console = console or Console(stderr=True)
    created = prepare_out(out) if out is not None else None
    try:
        _check_path(path)  # before any progress display: its error is the whole output
        return _analyze(path, config, out, progress, console,
                        config_name or "the given config", duration_hint)
    except BaseException:
        if created is not None:
            undo_out(out, created)
        raise


def _analyze(path, config, out, progress, console, config_name, duration_hint) -> Analysis:
    # A progress bar only on a terminal: elsewhere its transient display leaves a blank line.
    with Progress(TextColumn("{task.description}"), BarColumn(),
                  TextColumn("{task.percentage:>3.0f}%"), console=console, transient=True,
                  disable=not (progress and console.is_terminal)) as bar:
        task = bar.add_task(f"reading {path.name}", total=1.0)
        run, config, notes = _load(path, config, config_name,
                                   lambda f: bar.update(task, completed=f))
        bar.update(task, completed=1.0, description="aligning states")
        config, more = _span(path, run, config, duration_hint)
        notes += more
        missing = sorted({r.id for r in config.robots} - set(run.states))
        if missing:
            notes.append(f"no states recorded for {', '.join(missing)}")
        found = _contests(run, config)
        trace = run_trace(run, config, contested={
            rid: [(c.start, c.end) for c in cs] for rid, cs in found.items()})
        again = _restarts(run, config)
        notes += (restart_notes(run, again) + _contest_notes(found, config)
                  + hole_notes(run, again) + event_notes(run.events, again))
        doc = trace_document(trace)
        notes += _gaps(trace)
        reports = [follower_report(run, r.id, config.leaders_of(r), config.dt,
                                   restarts=again)
                   for r in config.followers() if r.id in run.states]
        notes += refusal_notes(reports)
        for rep in reports:
            rep.consistency = filter_consistency(run.telemetry.get(rep.follower),
                                                 rep.follower, config.duration)
        loops = loop_stats(run.telemetry, [r.id for r in config.robots], clock_offset(run),
                           again)
        notes += loop_notes(loops, run.telemetry, config.rate)
        notes += [f"{r.follower}'s filter is {r.consistency.verdict} (NIS)" for r in reports
                  if r.consistency is not None
                  and r.consistency.verdict in ("overconfident", "underconfident")]
        if loops:
            doc["loops"] = loops
        doc["notes"] = list(notes)
        if out is not None:
            bar.update(task, description="writing plots and report")
            write_outputs(out, doc, trace, reports, notes, path)
    return Analysis(doc, trace, reports, notes, run.messages, loops)


def _contests(run, config: cfg.Config) -> dict[str, list[Contest]]:
    """Each robot's contested intervals, judged against its configured limits."""
    from swarm.wire.bounds import Bounds

    bounds = Bounds.from_config(config)
    found = {}
    for r in config.robots:
        states = run.states.get(r.id)
        if states is not None and (cs := contests(r.id, states,
                                                   top_speed(bounds, r.id, config.d),
                                                   rate=config.rate, origin=r.pose[:2])):
            found[r.id] = cs
    return found


def _restarts(run, config: cfg.Config) -> dict[str, list[float]]:
    """The run times (s) each robot started again at (:func:`swarm.analysis.contest.restarts`)."""
    from swarm.wire.bounds import Bounds

    bounds = Bounds.from_config(config)
    found = {}
    for r in config.robots:
        s = run.states.get(r.id)
        if s is None or len(s) < 2:
            continue
        at = restarts(s, config.rate, r.pose[:2], FRESH * top_speed(bounds, r.id, config.d))
        if len(at):
            found[r.id] = [float(np.sort(s.t)[i]) for i in at]
    return found


def _contest_notes(found: dict[str, list[Contest]], config: cfg.Config) -> list[str]:
    notes = []
    for rid, cs in found.items():
        links = [f"{r.id} <- {', '.join(config.leaders_of(r))}" for r in config.followers()
                 if rid == r.id or rid in config.leaders_of(r)]
        notes += [c.note(links) for c in cs]
    return notes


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
    from swarm.analysis.linkplots import plot_delays, plot_loss, plot_nis
    from swarm.analysis.plots import plot_trace
    from swarm.analysis.report import write_report

    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(doc, indent=2) + "\n")
    (out / "links.json").write_text(json.dumps([r.summary() for r in reports], indent=2) + "\n")
    figures = [p.name for p in plot_trace(trace, out)]
    plot_delays(reports, out / "delays.png")
    plot_loss(reports, out / "loss.png")
    figures += ["delays.png", "loss.png"]
    if any(r.consistency is not None for r in reports):
        plot_nis(reports, out / "nis.png")
        figures.append("nis.png")
    write_report(out / "report.md", doc, reports, notes, figures, source)
