"""``swarm record``: record a formation's Zenoh traffic into an MCAP file.

    swarm record --formation NAME --connect tcp/127.0.0.1:7447 [--mode client|peer]
                 [--zenoh-config FILE] --out run.mcap [--epoch-ns N] [--duration S]
                 [--config CONFIG.toml]

Ends on SIGINT, SIGTERM or SIGHUP or after ``--duration``, finishing the file (summary and
footer), exit code 0. Bad usage: one-line message, exit 2; so is an ``--out`` file that another
recorder or launch is writing (:mod:`swarm.net.claim`: the file is held for the whole
recording, and a recorder started by ``swarm launch`` inherits its launcher's claim). The
router cannot be reached: exit 1.
"""

from __future__ import annotations

import argparse
import contextlib
import re
import sys
import threading
from pathlib import Path

from swarm.cli.common import CommandError, session_config, zenoh_failures
from swarm.net import claim
from swarm.net.options import add_zenoh_args, waiting_notice, watch_parent_if_launched
from swarm.net.stop import StopFlag

_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--formation", required=True, help="formation name (swarm/<NAME>/**)")
    add_zenoh_args(p)
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="output MCAP file")
    p.add_argument(
        "--epoch-ns", type=int, default=0, metavar="N",
        help="run epoch, ns since the Unix epoch (message stamps count from it); by default "
             "it comes from the run's start signal, and nothing is recorded before it",
    )
    p.add_argument("--duration", type=float, metavar="S",
                   help="stop S seconds after this recorder started")
    p.add_argument("--until", type=float, metavar="S",
                   help="stop once the run is S seconds past its epoch (e.g. the run's "
                        "duration plus a margin), however long the start took; with "
                        "--duration, whichever comes first")
    p.add_argument(
        "--config", type=Path, metavar="FILE",
        help="the run's config file, stored in the recording's metadata; with it only the "
             "config's robots are recorded, each from a queue of its own held to its budget "
             "(a flood on one robot's key crowds out no other); without it, a name is "
             "recorded as a robot once its data passes the bounds",
    )
    p.add_argument(
        "--flush-every", type=float, default=0.5, metavar="S",
        help="at most this much data is lost if the recorder is killed (default 0.5 s)",
    )


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``record`` on the ``swarm`` command's subparsers (sets ``func``)."""
    p = subparsers.add_parser(
        "record", help="record a formation's Zenoh traffic into an MCAP file",
        description="Record swarm/<formation>/** and its liveliness tokens into an MCAP file.",
    )
    _add_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm record`` from parsed arguments; returns the exit code."""
    if not _NAME.match(args.formation):
        raise CommandError(f"--formation {args.formation!r}: use letters, digits, '_', '-', '.'")
    if args.duration is not None and not args.duration > 0:
        raise CommandError(f"--duration must be > 0, got {args.duration}")
    if args.until is not None and not 0 < args.until < float("inf"):
        raise CommandError(f"--until must be a number of seconds > 0, got {args.until}")
    if not args.flush_every > 0:
        raise CommandError(f"--flush-every must be > 0, got {args.flush_every}")
    if args.zenoh_config is not None and not Path(args.zenoh_config).is_file():
        raise CommandError(f"--zenoh-config {args.zenoh_config}: no such file")
    if args.out.is_dir():
        raise CommandError(f"--out {args.out}: is a directory")
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandError(f"--out {args.out}: cannot create {args.out.parent}: "
                           f"{exc.strerror}") from None
    config_text = None
    if args.config is not None:
        try:
            config_text = args.config.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise CommandError(f"--config {args.config}: {exc}") from None
    from swarm.net.session import lean_runtime

    lean_runtime()  # before anything starts Zenoh's runtime
    conf = session_config(args)  # a bad Zenoh config is refused before the file is claimed
    try:
        held = claim.inherited(args.out) or claim.claim(args.out)
    except claim.Claimed as exc:
        raise CommandError(f"--out {args.out}: being written by another recorder or launch"
                           + (f" (pid {exc.pid})" if exc.pid else "")) from None
    except OSError as exc:
        raise CommandError(f"--out {args.out}: cannot open it: {exc.strerror or exc}") from None
    with held:  # until the file is finished: another recorder would interleave with it
        return _record(args, config_text, conf)


def _record(args: argparse.Namespace, config_text: str | None, conf) -> int:
    """Record into the claimed ``--out`` file until the stop; the exit code."""
    from swarm.net.session import open_session
    from swarm.record.recorder import record

    stop = StopFlag()
    watch_parent_if_launched(stop)
    timer = None
    if args.duration is not None:
        timer = threading.Timer(args.duration, stop.set)
        timer.daemon = True
    try:
        # Each robot's keys over sessions of their own (swarm.record.drain), closed with the
        # recorder's once the file is finished.
        with zenoh_failures("swarm record"), contextlib.ExitStack() as more, open_session(
                conf, waiting_notice("swarm record")) as session:
            if timer is not None:
                timer.start()
            stats = record(
                session, args.formation, args.out, stop, config_text=config_text,
                flush_every=args.flush_every, epoch_ns=args.epoch_ns, until=args.until,
                more=lambda: more.enter_context(open_session(conf)),
            )
    except OSError as exc:
        raise CommandError(f"--out {args.out}: {exc}", 1) from None
    finally:
        if timer is not None:
            timer.cancel()
    per_topic = ", ".join(f"{t}: {n}" for t, n in sorted(stats.counts.items())) or "nothing"
    sys.stdout.write(
        f"swarm record: {stats.total} messages in {stats.duration:.1f} s to {args.out} "
        f"({per_topic}; rejected {stats.rejected}"
        + (f", overflow {stats.overflow}" if stats.overflow else "") + ")\n"
    )
    return 0

