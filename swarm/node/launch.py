"""``swarm launch``: a whole formation as real processes on this machine.

An embedded Zenoh router (this process, no external binary) listens on a free loopback port;
one ``swarm robot`` process per robot and one ``swarm record`` process connect to it as
clients. The run starts as every run does (:mod:`swarm.node.start`, shared with ``swarm
start`` and docker compose): once every robot and the recorder hold their liveliness tokens,
the launcher sends the run's epoch on ``swarm/<formation>/start``, repeating it from its live
status loop while the resend window is open; that loop draws the live board
(:mod:`swarm.node.board`). At the end it stops everything, reads the recording back and writes
``summary.json``, ``links.json``, ``report.md``, plots and ``processes.json``, and returns the
verdict (:mod:`swarm.node.outcome`): interrupted, diverged, or a robot that did not keep its
rate.

Secure by default: the launcher writes per-run secrets (:func:`swarm.net.secrets.write_secrets`:
user/password per process and the formation's access control; ``security="tls"`` for mutual
TLS) into a private temporary directory (0700, files 0600), gives each child its own
``--zenoh-config`` file, and removes the directory when the run ends. The router's own session
(this process: telemetry, liveliness, start) is local to the router and not subject to its
access control. ``security="insecure"`` runs without authentication, as before.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh
from rich.console import Console
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn

from swarm import config as cfg
from swarm.net import keys
from swarm.net.secrets import write_secrets
from swarm.net.session import StopFlag, free_port, lean_runtime, open_session, zenoh_config
from swarm.node import outcome
from swarm.node.board import Board, render, take_telemetry, telemetry_feeds
from swarm.node.outcome import Outcome
from swarm.node.start import ALIVE_TIMEOUT, StartSignal, expected, not_alive, wait_alive

SECURITY = {"insecure": "none (insecure)", "auth": "user/password + access control",
            "tls": "mutual TLS + access control"}


@dataclass
class Child:
    """A process the launcher started."""

    name: str
    proc: subprocess.Popen
    log: Path
    exit_note: str | None = None
    fault: str | None = None  # why its end makes the run not the run asked for, if it does


def _spawn(name: str, args: list[str], logs: Path) -> Child:
    log = logs / f"{name}.log"
    env = dict(os.environ, SWARM_WATCH_PARENT="1", PYTHONUNBUFFERED="1")
    handle = log.open("wb")
    # Own session: a Ctrl-C reaches only the launcher, which then stops the robots first and
    # the recorder last. Children also stop by themselves if the launcher dies
    # (SWARM_WATCH_PARENT), so none outlives it.
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarm", *args], stdout=handle, stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL, env=env, start_new_session=True,
    )
    handle.close()
    return Child(name, proc, log)


def launch(
    config: cfg.Config, config_path: Path, out: Path, duration: float | None = None,
    console: Console | None = None, live: bool = True, ready_timeout: float = ALIVE_TIMEOUT,
    foxglove_port: int | None = None, security: str = "auth", port: int | None = None,
) -> Outcome:
    """Run ``config`` as processes; write ``out/run.mcap``, ``out/summary.json`` and plots.

    With ``foxglove_port``, also serve a live Foxglove WebSocket view on that loopback port
    (:class:`swarm.node.live.LiveView`). ``security`` is ``"auth"`` (per-run user/password
    and access control, the default), ``"tls"`` (per-run CA, mutual TLS and access control)
    or ``"insecure"`` (no authentication). ``port``: the embedded router's port on 127.0.0.1
    (a free one by default), for a tool that joins the run from outside.

    Returns the metrics document and the verdict; SIGINT and SIGTERM end the run early, and
    the outcome says so. Raises ``RuntimeError`` if the processes do not come up,
    ``ValueError`` for a config that cannot be launched (a reserved robot id under secrets, a
    Foxglove port that cannot be served), before any robot starts.
    """
    if security not in SECURITY:
        raise ValueError(f"launch: security must be one of {', '.join(SECURITY)}")
    # The embedded router on one Zenoh thread too (if this process has not started Zenoh yet):
    # it forwards every robot's messages, and its thread switches cost it a third more CPU.
    lean_runtime()
    console = console or Console(stderr=True)
    # The processes read the file, so the config in hand must be the file's (bar duration).
    on_disk = cfg.load_config(config_path)
    if cfg.with_overrides(on_disk, duration=config.duration) != config:
        raise ValueError(f"launch: the config given differs from {config_path}, which the "
                         "robot processes will read; write it to a file and launch that")
    config = cfg.with_overrides(config, duration=duration)
    duration = config.duration
    out.mkdir(parents=True, exist_ok=True)
    (out / "logs").mkdir(exist_ok=True)
    port = free_port() if port is None else port
    endpoint = f"{'tls' if security == 'tls' else 'tcp'}/127.0.0.1:{port}"
    secrets_dir = None
    if security != "insecure":
        # Private to this user (mkdtemp makes it 0700) and to this run: removed at the end.
        secrets_dir = Path(tempfile.mkdtemp(prefix=f"swarm-{config.name}-secrets-"))
        try:
            write_secrets(secrets_dir, config.name,
                          {r.id: config.leaders_of(r) for r in config.robots},
                          tls=security == "tls", port=port)
        except ValueError as exc:
            shutil.rmtree(secrets_dir, ignore_errors=True)
            raise ValueError(f"launch: {exc} (or launch with --insecure)") from None
    try:
        return _launch(config, config_path, out, console, live, ready_timeout, foxglove_port,
                       endpoint, secrets_dir, security)
    finally:
        if secrets_dir is not None:
            shutil.rmtree(secrets_dir, ignore_errors=True)


ROUTER_QUEUE = 8  # 64 KiB batches queued per link (Zenoh's default 2)
ROUTER_WAIT_BEFORE_DROP_US = 10_000  # Zenoh's default 1 ms


def _router_config(endpoint: str, router_file: Path | None) -> zenoh.Config:
    """The embedded router's config, with room for bursts on its links.

    Every robot of a phase publishes at the same instant and the recorder's one link takes
    all of it: with Zenoh's defaults (two batches queued, 1 ms before dropping) a busy
    router dropped bursts meant for the recorder (holes of a few ticks in 40-robot
    recordings) while every follower got its leaders' data.
    """
    conf = zenoh_config("router", listen=[endpoint], config_file=router_file)
    conf.insert_json5("transport/link/tx/queue/size/data", str(ROUTER_QUEUE))
    conf.insert_json5("transport/link/tx/queue/congestion_control/drop/wait_before_drop",
                      str(ROUTER_WAIT_BEFORE_DROP_US))
    return conf


def _zenoh_args(secrets_dir: Path | None, name: str, endpoint: str) -> list[str]:
    """A child's Zenoh options: its own credentials file, if any, and the router."""
    own = ["--zenoh-config", str(secrets_dir / f"{name}.json5")] if secrets_dir else []
    return [*own, "--connect", endpoint]


def _launch(config, config_path, out, console, live, ready_timeout, foxglove_port, endpoint,
            secrets_dir, security) -> Outcome:
    duration = config.duration
    logs = out / "logs"
    stop = StopFlag()
    board = Board()
    children: list[Child] = []
    formation = config.name
    view = None

    ids = {r.id for r in config.robots}

    run_end = [float("inf")]  # epoch + duration once started: tokens leave normally after it

    # Who is alive before the start is the start protocol's to watch; this one tells of robots
    # that lose their token, at start-up or during the run.
    def on_alive(sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is not None and parsed[1] in ids and sample.kind == zenoh.SampleKind.DELETE:
            rid = parsed[1]
            if run_end[0] == float("inf"):
                board.events.append(f"start-up: {rid} lost its liveliness token")
            elif time.time() < run_end[0] - 0.2 and not stop.is_set():
                t = time.time() - (run_end[0] - duration)
                board.events.append(f"t={t:.2f} s: {rid} lost its liveliness token")

    router_file = secrets_dir / "router.json5" if secrets_dir else None
    started = False
    with open_session(_router_config(endpoint, router_file)) as router:
        feeds = telemetry_feeds(router, config)
        subs = [
            *feeds.values(),
            router.liveliness().declare_subscriber(keys.formation_glob(formation), on_alive,
                                                   history=True),
        ]
        try:
            if foxglove_port is not None:  # a port it cannot serve fails before any robot
                view = _live_view(config, router, foxglove_port)
                console.print(f"foxglove: live view at {view.url}")
            children.append(_spawn("recorder", [
                "record", "--formation", formation,
                *_zenoh_args(secrets_dir, "recorder", endpoint),
                "--out", str(out / "run.mcap"), "--config", str(config_path),
            ], logs))
            for r in config.robots:
                children.append(_spawn(r.id, [
                    "robot", str(config_path), "--id", r.id,
                    *_zenoh_args(secrets_dir, r.id, endpoint), "--duration", repr(duration),
                ], logs))
            started = _wait_ready(config, router, children, ready_timeout, stop, console)
            if started:
                start = StartSignal(formation)
                run_end[0] = start.epoch + duration
                _run_live(config, board, children, router, start, stop, console, live, feeds)
        finally:
            if view is not None:
                view.close()
            _stop_all(children, board)
            take_telemetry(board, feeds, formation)  # the robots' last words
            for s in subs:
                s.undeclare()
    signal_name = outcome.signal_name(stop.signal)
    loops = outcome.board_loops(config, board.telemetry)
    exits = {c.name: c.exit_note for c in children}
    outcome.write_processes(out, exits, board.events, SECURITY[security], loops, signal_name)
    if not started:
        return Outcome(None, [f"interrupted by {signal_name} during start-up; nothing ran"],
                       stop.signal)
    return _summarize(config, config_path, out, board, loops, exits, console,
                      echo_events=not live, signum=stop.signal,
                      faults=[c.fault for c in children if c.fault])


def _live_view(config: cfg.Config, router: zenoh.Session, port: int):
    """The Foxglove live view on ``port``; ``ValueError`` in one line if it cannot serve."""
    from swarm.node.live import LiveView

    try:
        return LiveView(config, router, port=port)
    except RuntimeError as exc:  # foxglove-sdk raises "FoxgloveError: Failed to bind port..."
        why = str(exc).removeprefix("FoxgloveError: ").split(" (os error")[0]
        raise ValueError(f"--foxglove-port {port}: cannot serve the live view on "
                         f"127.0.0.1:{port}: {why}") from None


def _wait_ready(config, router, children, timeout, stop, console) -> bool:
    """Wait as :func:`swarm.node.start.wait_alive` does, showing who is still awaited:
    ``True`` once every robot and the recorder are alive, ``False`` if a signal came;
    ``RuntimeError`` if a child exits first or someone is missing after ``timeout`` s."""
    want = expected(config)
    with console.status("starting robots and recorder...") as status:
        def progress(alive: set[str]) -> None:
            dead = [c for c in children if c.proc.poll() is not None]
            if dead:  # sooner than the timeout: its log says why
                tail = dead[0].log.read_text(errors="replace").strip().splitlines()[-3:]
                raise RuntimeError(f"{dead[0].name} exited during start-up: " + " | ".join(tail))
            awaited = sorted(want - alive)
            more = f" and {len(awaited) - 4} more" if len(awaited) > 4 else ""
            status.update(f"starting: {len(alive)} of {len(want)} alive; waiting for "
                          f"{', '.join(awaited[:4])}{more}")

        missing = wait_alive(router, config.name, want, timeout, stop, progress)
    if stop.is_set():
        return False
    if missing:
        raise RuntimeError(not_alive(missing, timeout))
    return True


def _run_live(config, board, children, router, start: StartSignal, stop, console, live, feeds):
    """The live board until the robots are done, putting the start while its window is open."""
    duration, epoch = config.duration, start.epoch
    progress = Progress(TextColumn("run time"), BarColumn(), TextColumn("{task.completed:.1f} / "
                                                                        "{task.total:.1f} s"))
    task = progress.add_task("run", total=duration)
    robots = [c for c in children if c.name != "recorder"]
    with Live(console=console, refresh_per_second=4, transient=False, auto_refresh=False) as view:
        while True:
            t = time.time() - epoch
            start.pump(router)
            for c in children:
                code = c.proc.poll()
                if code is not None and c.exit_note is None:
                    c.exit_note = outcome.describe_exit(code)
                    if not (code == 0 and t >= duration - 0.5):
                        board.events.append(f"t={max(t, 0):.2f} s: {c.name} {c.exit_note}")
                        if not stop.is_set():  # a signal to the launcher stops them all
                            c.fault = (f"{c.name} {c.exit_note} at t = {max(t, 0):.2f} s of "
                                       f"{duration:g} s")
            if stop.is_set():
                board.stopped_at = max(t, 0.0)
                board.events.append(f"t={max(t, 0):.2f} s: interrupted by "
                                    f"{outcome.signal_name(stop.signal)}")
                break
            if all(c.proc.poll() is not None for c in robots):
                break
            if t > duration + 15.0:
                board.events.append("robots did not finish in time; stopping them")
                break
            progress.update(task, completed=min(max(t, 0.0), duration))
            take_telemetry(board, feeds, config.name)
            if live:
                view.update(render(config, board, _exit_codes(children), progress), refresh=True)
            time.sleep(0.05)
        if live:
            view.update(render(config, board, _exit_codes(children), progress), refresh=True)


def _exit_codes(children: list[Child]) -> dict[str, int | None]:
    """Each child's exit code so far (``None``: still running), as the board shows them."""
    return {c.name: c.proc.poll() for c in children}


def _stop_all(children: list[Child], board: Board) -> None:
    """Robots first, then the recorder, so it records to the end: SIGINT, then SIGKILL."""
    robots = [c for c in children if c.name != "recorder"]
    recorder = [c for c in children if c.name == "recorder"]
    for group in (robots, recorder):
        for c in group:
            if c.proc.poll() is None:
                c.proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for c in group:
            try:
                c.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait(5)
                board.events.append(f"{c.name} did not stop on SIGINT; killed")
                c.fault = c.fault or f"{c.name} did not stop on SIGINT and was killed"
            if c.exit_note is None:
                c.exit_note = outcome.describe_exit(c.proc.returncode)


def _summarize(config, config_path: Path, out: Path, board: Board, loops: dict, exits: dict,
               console, echo_events: bool, signum: int | None,
               faults: list[str] | None = None) -> Outcome:
    """Analyse the recording like ``swarm analyze --out``, add what only the launcher knows
    (an interruption, processes that died or ended early: ``faults``), print the final table
    and return the verdict."""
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
        problems.append(f"interrupted by {outcome.signal_name(signum)} at t = "
                        f"{board.stopped_at or 0:.2f} s of {config.duration:g} s; the metrics "
                        "cover what ran")
        notes.append(problems[-1])
    problems += faults or []  # the rest of the swarm went on, but not the run asked for
    notes += faults or []
    if result.doc["diverged"]:
        problems.append("the formation diverged")
    loops = outcome.merged_loops(result.doc, loops)
    rates = outcome.rate_problems(loops, config.rate)
    problems += rates
    if "loops" not in result.doc:  # the analysis did not look at the loops: say it here
        notes += rates
    doc = {**result.doc, "notes": notes} if notes else result.doc
    write_outputs(out, doc, result.trace, result.reports, notes, mcap)
    stdout = Console()
    print_summary(doc, stdout)
    outcome.print_loops(loops, exits, config.rate, stdout)
    for note in notes:
        if note not in problems:  # those end the output, as the verdict
            console.print(f"[yellow]note:[/] {note}", soft_wrap=True)
    if echo_events:  # the live view already showed them
        for e in board.events:
            console.print(f"[yellow]{e}[/]", soft_wrap=True)
    return Outcome(doc, problems, signum)
