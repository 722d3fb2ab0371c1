"""What a launch gives: each robot's loop statistics, whether the run was interrupted, and the
verdict that ``swarm launch`` writes (``processes.json``), prints (the final table) and returns
(the exit code).

A run is *as asked* when it was not interrupted, did not diverge, and every robot kept its
control rate as the analysis judges it (:func:`swarm.analysis.loops.kept_rate`). The loop
statistics come from the robots' own telemetry (every robot publishes ``seq``, ``loop_hz``,
``missed``, ``late`` and ``faults`` each tick), never from their logs: ``processes.json`` has
the last telemetry the launcher received; the verdict takes the analysis's ``doc["loops"]``
(from the recording) over it where it has them.
"""

from __future__ import annotations

import json
import signal
from dataclasses import dataclass, field
from pathlib import Path

from rich import box
from rich.console import Console
from rich.table import Table

from swarm import config as cfg
from swarm.analysis.loops import kept_rate
from swarm.wire.messages import Telemetry


@dataclass
class Outcome:
    """A launch's result: the metrics document (``None`` if there is none) and its verdict.

    ``problems`` lists, one line each, why the run is not the run asked for (empty when it
    is); ``signal`` is the signal that interrupted it, if one did.
    """

    doc: dict | None
    problems: list[str] = field(default_factory=list)
    signal: int | None = None

    @property
    def exit_code(self) -> int:
        """128 + the signal if interrupted (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP), 1 if not as
        asked, else 0."""
        if self.signal is not None:
            return 128 + self.signal
        return 1 if self.problems else 0

    @property
    def verdict(self) -> dict:
        """``{"as_asked": bool, "problems": [...]}``, as ``summary.json`` and
        ``processes.json`` hold it."""
        return verdict(self.problems)


def verdict(problems: list[str]) -> dict:
    """The verdict of a run with these ``problems`` (one line each, none if as asked)."""
    return {"as_asked": not problems, "problems": list(problems)}


def verdict_line(verdict: dict) -> str:
    """The verdict in one line: ``as asked``, or ``not as asked: <problem>; <problem>``."""
    if verdict["as_asked"]:
        return "as asked"
    return "not as asked: " + "; ".join(verdict["problems"])


def signal_name(signum: int | None) -> str | None:
    """``"SIGTERM"`` for 15; ``None`` for ``None``."""
    if signum is None:
        return None
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def describe_exit(code: int) -> str:
    """How a process ended, from its return code: ``"killed by SIGKILL"``, ``"exited normally"``."""
    if code < 0:
        return f"killed by {signal_name(-code)}"
    return "exited normally" if code == 0 else f"exited with code {code}"


def board_loops(config: cfg.Config, telemetry: dict[str, Telemetry]) -> dict[str, dict]:
    """Each robot's loop statistics from the last telemetry it sent.

    Returns ``{robot: {"ticks", "missed", "late", "rate_hz", "loop_hz", "faults", "t"}}``:
    ticks run (``seq + 1``), deadlines missed, ticks run late (started more than half a period
    after their slot, :class:`swarm.node.clock.Deadlines`), mean rate over the run (Hz), the
    robot's own smoothed rate at its last tick (Hz), failed ticks and the run time of that tick
    (s). Robots that sent nothing are absent.
    """
    loops = {}
    for r in config.robots:
        tel = telemetry.get(r.id)
        if tel is None:
            continue
        loops[r.id] = {"ticks": tel.seq + 1, "missed": tel.missed, "late": tel.late,
                       "rate_hz": round(tel.seq / tel.t, 3) if tel.t > 0 else 0.0,
                       "loop_hz": round(tel.loop_hz, 3), "faults": tel.faults,
                       "t": round(tel.t, 4)}
    return loops


def merged_loops(doc: dict, board: dict[str, dict]) -> dict[str, dict]:
    """``board``'s statistics with the analysis's (``doc["loops"]``, from the recording) over
    them where it has them: the recording is what the metrics were computed from."""
    recorded = doc.get("loops") or {}
    return {rid: {**board.get(rid, {}), **recorded.get(rid, {})}
            for rid in dict.fromkeys([*board, *recorded])}


def rate_problems(loops: dict[str, dict], rate: float) -> list[str]:
    """One line per robot that did not keep ``rate`` (Hz): the analysis's criterion, so that
    the exit code and the notes of ``summary.json`` agree."""
    problems = []
    for rid, loop in loops.items():
        missed, slots = loop.get("missed", 0), loop.get("ticks", 0) + loop.get("missed", 0)
        run = loop.get("rate_hz", 0.0)
        if slots and not kept_rate(loop, rate):
            problems.append(
                f"{rid} did not keep its rate: {missed} of {slots} ticks missed "
                f"({100 * missed / slots:.1f} %), {run:.1f} Hz run of {rate:g} Hz asked")
    return problems


def write_processes(out: Path, exits: dict[str, str | None], events: list[str], security: str,
                    loops: dict[str, dict], interrupted: str | None,
                    verdict: dict | None = None) -> None:
    """``out/processes.json``: how each process ended, what happened, each robot's loop, and
    the run's ``verdict`` (``None`` until it is known)."""
    report = {"processes": exits, "interrupted": interrupted, "loops": loops,
              "events": events, "security": security, "verdict": verdict}
    (out / "processes.json").write_text(json.dumps(report, indent=2) + "\n")


def print_loops(loops: dict[str, dict], exits: dict[str, str | None], rate: float,
                console: Console) -> None:
    """The final table's second half: one row per robot, its loop and how it ended."""
    table = Table(title=f"robot loops ({rate:g} Hz asked)", box=box.SIMPLE_HEAD)
    for col in ("robot", "ticks", "missed", "rate Hz", "faults", "process"):
        table.add_column(col, justify="left" if col in ("robot", "process") else "right")
    for rid, exit_note in exits.items():
        if rid == "recorder":
            continue
        loop = loops.get(rid)
        if loop is None:
            table.add_row(rid, "-", "-", "-", "-", exit_note or "")
            continue
        missed = f"{loop['missed']}" + (" [red]![/]" if rate_problems({rid: loop}, rate) else "")
        table.add_row(rid, str(loop["ticks"]), missed,
                      f"{loop.get('rate_hz', 0):.1f}", str(loop.get("faults", "-")),
                      exit_note or "")
    console.print(table)


def summarize(config: cfg.Config, config_path: Path, out: Path, stopped_at: float | None,
              loops: dict, exits: dict, console: Console, signum: int | None,
              faults: list[str] | None = None) -> Outcome:
    """Analyse a launch's recording like ``swarm analyze --out``, add what only the launcher
    knows (an interruption at run time ``stopped_at`` s, processes that died or ended early:
    ``faults``), write the outputs with the verdict, print the final table and return it."""
    from swarm.analysis.analyze import AnalysisError, analyze, write_outputs
    from swarm.analysis.summary import print_summary

    mcap = out / "run.mcap"
    try:
        # Against the file the processes read, for the duration they were given: a --duration
        # override is a note of its own, not a config that differs from the recorded one.
        result = analyze(mcap, cfg.load_config(config_path), console=console,
                         config_name=str(config_path), duration_hint=config.duration)
    except AnalysisError as exc:
        return Outcome(None, [f"cannot analyse the recording: {exc}"], signum)
    problems, notes = [], list(result.notes)
    if signum is not None:
        problems.append(f"interrupted by {signal_name(signum)} at t = "
                        f"{stopped_at or 0:.2f} s of {config.duration:g} s; the metrics "
                        "cover what ran")
        notes.append(problems[-1])
    problems += faults or []  # the rest of the swarm went on, but not the run asked for
    notes += faults or []
    if result.doc["diverged"]:
        problems.append("the formation diverged")
    loops = merged_loops(result.doc, loops)
    rates = rate_problems(loops, config.rate)
    problems += rates
    if "loops" not in result.doc:  # the analysis did not look at the loops: say it here
        notes += rates
    doc = {**result.doc, "notes": notes} if notes else dict(result.doc)
    doc["verdict"] = verdict(problems)
    write_outputs(out, doc, result.trace, result.reports, notes, mcap)
    stdout = Console()
    print_summary(doc, stdout)
    print_loops(loops, exits, config.rate, stdout)
    for note in notes:
        if note not in problems:  # those end the output, as the verdict
            console.print(f"[yellow]note:[/] {note}", soft_wrap=True)
    return Outcome(doc, problems, signum)
