"""``swarm launch``: a whole formation as real processes on this machine.

An embedded Zenoh router (this process, no external binary) listens on a free loopback port;
one ``swarm robot`` process per robot and one ``swarm record`` process connect to it as
clients: the recorder and the robots of the run's process plan (:mod:`swarm.node.plan`,
shared with ``swarm compose`` and the network lab), the plan's router and starter being this
process. The run starts as every run does (:mod:`swarm.node.start`, shared with ``swarm
start`` and docker compose): once every robot and the recorder hold their liveliness tokens,
the launcher sends the run's epoch on ``swarm/<formation>/start``, repeating it from its live
status loop while the resend window is open; that loop draws the live board
(:mod:`swarm.node.board`). At the end it stops everything, reads the recording back and writes
``summary.json``, ``links.json``, ``report.md``, plots and ``processes.json``, and returns the
verdict (:mod:`swarm.node.outcome`): interrupted, diverged, or a robot that did not keep its
rate. On a terminal the live board shows the run; elsewhere (a pipe, a log, ``live=False``)
plain progress lines do (:mod:`swarm.node.progress`).

The run owns its output directory: it claims ``out/run.mcap`` (:mod:`swarm.net.claim`) before
anything starts and holds it to the end, its recorder inheriting the claim, so a second launch
into the same directory, or a recorder aimed at its file, is refused at once. A signal
(SIGINT, SIGTERM, SIGHUP) ends the run early with every output written from what was recorded;
a terminal that hung up only loses what would have been printed on it.

Secure by default: the launcher writes per-run secrets (:func:`swarm.net.secrets.write_secrets`:
user/password per process and the formation's access control; ``security="tls"`` for mutual
TLS) into a private temporary directory (0700, files 0600, :mod:`swarm.node.secretsdir`),
gives each child its own ``--zenoh-config`` file, and removes the directory when the run ends
(and those left by launchers killed with SIGKILL when the next run starts). The router's own session
(this process: telemetry, liveliness, start) is local to the router and not subject to its
access control. ``security="insecure"`` runs without authentication.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh
from rich.console import Console
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn

from swarm import config as cfg
from swarm.net import claim, keys
from swarm.net.secrets import write_secrets
from swarm.net.session import free_port, lean_runtime, open_session, zenoh_config
from swarm.net.stop import StopFlag
from swarm.node import halt, outcome, plan, secretsdir
from swarm.node.board import Board, render, take_telemetry, telemetry_feeds
from swarm.node.outcome import Outcome
from swarm.node.progress import ProgressLines, interval
from swarm.node.start import ALIVE_TIMEOUT, StartSignal, expected, not_alive, wait_alive

SECURITY = {"insecure": "none (insecure)", "auth": "user/password + access control",
            "tls": "mutual TLS + access control"}


@dataclass
class Child:
    """A process the launcher started: one of the plan's (:mod:`swarm.node.plan`)."""

    name: str
    role: str
    proc: subprocess.Popen
    log: Path
    exit_note: str | None = None
    fault: str | None = None  # why its end makes the run not the run asked for, if it does


def _spawn(planned: plan.Process, connection: list[str], logs: Path,
           held: claim.Claim | None = None) -> Child:
    """Start the planned process with its ``connection`` options, its output into ``logs``;
    ``held``: a claim it inherits."""
    log = logs / f"{planned.name}.log"
    env = dict(os.environ, SWARM_WATCH_PARENT="1", PYTHONUNBUFFERED="1")
    env.pop(claim.ENV, None)
    if held is not None:
        env[claim.ENV] = str(held.fd)
    handle = log.open("wb")
    # Own session: a Ctrl-C or a hang-up reaches only the launcher, which then stops the
    # robots first and the recorder last. Children also stop by themselves if the launcher
    # dies (SWARM_WATCH_PARENT), so none outlives it.
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarm", *planned.argv(connection)], stdout=handle,
        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env, start_new_session=True,
        pass_fds=() if held is None else (held.fd,),
    )
    handle.close()
    return Child(planned.name, planned.role, proc, log)


def launch(
    config: cfg.Config, config_path: Path, out: Path, duration: float | None = None,
    console: Console | None = None, live: bool = True, ready_timeout: float = ALIVE_TIMEOUT,
    foxglove_port: int | None = None, security: str = "auth", port: int | None = None,
    claimed: claim.Claim | None = None,
) -> Outcome:
    """Run ``config`` as processes; write ``out/run.mcap``, ``out/summary.json`` and plots.

    With ``foxglove_port``, also serve a live Foxglove WebSocket view on that loopback port
    (:class:`swarm.node.live.LiveView`). ``security`` is ``"auth"`` (per-run user/password
    and access control, the default), ``"tls"`` (per-run CA, mutual TLS and access control)
    or ``"insecure"`` (no authentication). ``port``: the embedded router's port on 127.0.0.1
    (a free one by default), for a tool that joins the run from outside. ``claimed``: the
    caller's claim on ``out`` (:func:`claim_out`), else the launch takes it.

    Returns the metrics document and the verdict; SIGINT, SIGTERM and SIGHUP end the run
    early, and the outcome says so. Raises ``RuntimeError`` if the processes do not come up,
    ``ValueError`` for a config that cannot be launched (a reserved robot id under secrets, a
    Foxglove port that cannot be served) or an ``out`` another run holds, before any robot
    starts.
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
    held = claimed or claim_out(out)
    try:
        # From here a signal ends the run with its outputs written and its secrets removed.
        stop = StopFlag()
        return _with_secrets(config, config_path, out, console, live, ready_timeout,
                             foxglove_port, security, port, stop, held)
    finally:
        if claimed is None:
            held.release()


def claim_out(out: Path) -> claim.Claim:
    """Claim the output directory ``out`` (its ``run.mcap``) for one run; ``ValueError`` in
    one line, naming the directory and the holder's pid, if another run holds it."""
    out.mkdir(parents=True, exist_ok=True)
    try:
        return claim.claim(out / "run.mcap")
    except claim.Claimed as exc:
        by = f" (pid {exc.pid})" if exc.pid else ""
        raise ValueError(f"--out {out}: in use by another run{by}; wait for it to end or "
                         "choose another --out") from None
    except OSError as exc:
        raise ValueError(f"--out {out}: cannot write run.mcap: {exc.strerror or exc}") from None


def _with_secrets(config, config_path, out, console, live, ready_timeout, foxglove_port,
                  security, port, stop, held) -> Outcome:
    """The run with its secrets, if any, in a private directory removed however it ends."""
    (out / "logs").mkdir(exist_ok=True)
    for stale in secretsdir.remove_stale():
        console.print(f"swarm launch: removed {stale}, left by a launcher that was killed",
                      markup=False, highlight=False, soft_wrap=True)
    port = free_port() if port is None else port
    endpoint = f"{'tls' if security == 'tls' else 'tcp'}/127.0.0.1:{port}"
    secrets_dir = secrets_held = None
    if security != "insecure":
        # Private to this user (mkdtemp makes it 0700) and to this run: removed at the end.
        secrets_dir, secrets_held = secretsdir.make(config.name)
    try:
        if secrets_dir is not None:
            try:
                write_secrets(secrets_dir, config.name,
                              {r.id: config.leaders_of(r) for r in config.robots},
                              tls=security == "tls", port=port)
            except ValueError as exc:
                raise ValueError(f"launch: {exc} (or launch with --insecure)") from None
        return _launch(config, config_path, out, console, live, ready_timeout, foxglove_port,
                       endpoint, secrets_dir, security, stop, held)
    finally:
        if secrets_dir is not None:
            secretsdir.remove(secrets_dir, secrets_held)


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


def _zenoh_args(secrets_dir: Path | None, planned: plan.Process, endpoint: str) -> list[str]:
    """A child's Zenoh options: its own credentials file, if any, and the router."""
    own = ["--zenoh-config", str(secrets_dir / planned.credential)] if secrets_dir else []
    return [*own, "--connect", endpoint]


def _launch(config, config_path, out, console, live, ready_timeout, foxglove_port, endpoint,
            secrets_dir, security, stop, held) -> Outcome:
    duration = config.duration
    logs = out / "logs"
    board = Board()
    # The live board where someone watches a terminal; plain lines anywhere else.
    lines = None if live and console.is_terminal else \
        ProgressLines(config, console, interval(duration))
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

    # The router and the starter are this process; the recorder and the robots its children.
    run = plan.plan(config, str(config_path), str(out / "run.mcap"), duration=duration)
    router_file = secrets_dir / plan.router().credential if secrets_dir else None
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
            for p in run:
                if p.role in (plan.RECORDER_ROLE, plan.ROBOT):
                    children.append(_spawn(p, _zenoh_args(secrets_dir, p, endpoint), logs,
                                           held if p.role == plan.RECORDER_ROLE else None))
            started = _wait_ready(config, router, children, ready_timeout, stop, console,
                                  lines)
            if started:
                start = StartSignal(formation)
                run_end[0] = start.epoch + duration
                if lines is not None:
                    lines.say(f"started: {len(config.robots)} robots and the recorder alive")
                _run_live(config, board, children, router, start, stop, console, lines, feeds)
        finally:
            if view is not None:
                view.close()
            _stop_all(children, board)
            take_telemetry(board, feeds, formation)  # the robots' last words
            for s in subs:
                s.undeclare()
    if lines is not None:
        lines.events(board)  # those of the stop
    signal_name = outcome.signal_name(stop.signal)
    loops = outcome.board_loops(config, board.telemetry)
    exits = {c.name: c.exit_note for c in children}

    def processes(verdict: dict | None) -> None:
        outcome.write_processes(out, exits, board.events, SECURITY[security], loops,
                                signal_name, verdict)

    processes(None)  # there whatever the analysis does
    if not started:
        result = Outcome(None, [f"interrupted by {signal_name} during start-up; nothing ran"],
                         stop.signal)
    else:
        result = outcome.summarize(config, config_path, out, board.stopped_at, loops, exits,
                                   console, signum=stop.signal,
                                   faults=[c.fault for c in children if c.fault])
    processes(result.verdict)
    return result


def _live_view(config: cfg.Config, router: zenoh.Session, port: int):
    """The Foxglove live view on ``port``; ``ValueError`` in one line if it cannot serve."""
    from swarm.node.live import LiveView

    try:
        return LiveView(config, router, port=port)
    except RuntimeError as exc:  # foxglove-sdk raises "FoxgloveError: Failed to bind port..."
        why = str(exc).removeprefix("FoxgloveError: ").split(" (os error")[0]
        raise ValueError(f"--foxglove-port {port}: cannot serve the live view on "
                         f"127.0.0.1:{port}: {why}") from None


def _wait_ready(config, router, children, timeout, stop, console,
                lines: ProgressLines | None) -> bool:
    """Wait as :func:`swarm.node.start.wait_alive` does, showing who is still awaited (on
    the status line, or in a progress line every few seconds): ``True`` once every robot and
    the recorder are alive, ``False`` if a signal came; ``RuntimeError`` if a child exits
    first or someone is missing after ``timeout`` s."""
    want = expected(config)
    t0, said = time.monotonic(), [0.0]
    shown = console.status("starting robots and recorder...") if lines is None else \
        contextlib.nullcontext()
    with shown as status:
        def progress(alive: set[str]) -> None:
            dead = [c for c in children if c.proc.poll() is not None]
            if dead:  # sooner than the timeout: its log says why
                tail = dead[0].log.read_text(errors="replace").strip().splitlines()[-3:]
                raise RuntimeError(f"{dead[0].name} exited during start-up: " + " | ".join(tail))
            awaited = sorted(want - alive)
            more = f" and {len(awaited) - 4} more" if len(awaited) > 4 else ""
            text = (f"starting: {len(alive)} of {len(want)} alive; waiting for "
                    f"{', '.join(awaited[:4])}{more}")
            if status is not None:
                status.update(text)
            elif time.monotonic() - t0 >= said[0] + lines.every:
                said[0] = time.monotonic() - t0
                lines.say(text)

        missing = wait_alive(router, config.name, want, timeout, stop, progress)
    if stop.is_set():
        return False
    if missing:
        raise RuntimeError(not_alive(missing, timeout))
    return True


def _run_live(config, board, children, router, start: StartSignal, stop, console,
              lines: ProgressLines | None, feeds):
    """Show the run until the robots are done (the live board, or progress ``lines``),
    putting the start while its window is open."""
    duration = config.duration
    progress = Progress(TextColumn("run time"), BarColumn(), TextColumn("{task.completed:.1f} / "
                                                                        "{task.total:.1f} s"))
    task = progress.add_task("run", total=duration)
    shown = contextlib.nullcontext() if lines is not None else \
        Live(console=console, refresh_per_second=4, transient=False, auto_refresh=False)

    def show(t: float) -> None:
        if lines is not None:
            lines.update(t, board)
        else:
            progress.update(task, completed=min(max(t, 0.0), duration))
            view.update(render(config, board, _exit_codes(children), progress), refresh=True)

    with shown as view:
        t = _follow(config, board, children, router, start, stop, feeds, show)
        if lines is not None:
            lines.update(t, board, final=True)
        else:
            view.update(render(config, board, _exit_codes(children), progress), refresh=True)


def _follow(config, board, children, router, start: StartSignal, stop, feeds, show) -> float:
    """Watch the processes until the robots are done, a signal or the time is up, calling
    ``show(t)`` after each look; the run time (s) it ends at."""
    duration, epoch = config.duration, start.epoch
    robots = [c for c in children if c.role == plan.ROBOT]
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
            return t
        if all(c.proc.poll() is not None for c in robots):
            return t
        if t > duration + 15.0:
            board.events.append("robots did not finish in time; stopping them")
            return t
        take_telemetry(board, feeds, config.name)
        show(t)
        time.sleep(0.05)


def _exit_codes(children: list[Child]) -> dict[str, int | None]:
    """Each child's exit code so far (``None``: still running), as the board shows them."""
    return {c.name: c.proc.poll() for c in children}


def _stop_all(children: list[Child], board: Board) -> None:
    """By the plan's stop groups: the robots first, then the recorder, so it records to the
    end (:func:`swarm.node.halt.halt`: SIGINT, then SIGKILL after the grace)."""
    groups = plan.stop_groups(children)
    killed = halt.halt([[c.proc for c in g] for g in groups])
    for c in (c for g in groups for c in g):
        if c.proc in killed:
            board.events.append(f"{c.name} did not stop on SIGINT; killed")
            c.fault = c.fault or f"{c.name} did not stop on SIGINT and was killed"
        if c.exit_note is None:
            c.exit_note = outcome.describe_exit(c.proc.returncode)
