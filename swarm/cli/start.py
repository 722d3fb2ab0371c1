"""``swarm start``: wait for every robot and the recorder of a formation, then start the run."""

from __future__ import annotations

import argparse
import json
import sys
import time

from swarm.cli.common import CommandError, load, session_config, zenoh_failures
from swarm.net.options import add_zenoh_args, waiting_notice
from swarm.net.stop import StopFlag


def add_parser(sub) -> None:
    s = sub.add_parser(
        "start", help="wait for every robot and the recorder, then start the run",
        description="Wait until every robot of the formation (and its recorder) holds its "
                    "liveliness token, then send the run's epoch, repeated over the resend "
                    "window. Exit code 0 once the run started; 1 if someone was not alive in "
                    "time or the router cannot be reached; 128 + the signal if interrupted "
                    "(the run was not started); 2 on bad usage or a bad config.")
    s.add_argument("config", help="formation config (TOML)")
    add_zenoh_args(s)
    s.add_argument("--no-recorder", action="store_true", help="do not wait for a recorder")
    s.add_argument("--timeout", type=float, default=None,
                   help="give up after this many s (default 120 s, as long as swarm launch "
                        "waits)")
    s.add_argument("--json", action="store_true",
                   help="once started, print the start on stdout as one JSON object: "
                        "formation, epoch (Unix s), robots (ids), recorder (whether it was "
                        "waited for), waited (s until all were alive)")
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm start`` from parsed arguments; returns the exit code."""
    from swarm.net.session import open_session
    from swarm.node.outcome import signal_name
    from swarm.node.start import ALIVE_TIMEOUT, expected, not_alive, send_start, wait_alive

    config = load(args.config)
    conf = session_config(args)
    timeout = ALIVE_TIMEOUT if args.timeout is None else args.timeout
    stop = StopFlag()
    who = "swarm start"
    with zenoh_failures(who), open_session(conf, waiting_notice(who)) as session:
        t0 = time.monotonic()
        missing = wait_alive(session, config.name,
                             expected(config, recorder=not args.no_recorder), timeout, stop)
        waited = time.monotonic() - t0
        if stop.is_set():
            raise CommandError(f"interrupted by {signal_name(stop.signal)}; the run was not "
                               "started", 128 + (stop.signal or 0))
        if missing:
            raise CommandError(not_alive(missing, timeout), 1)
        epoch = send_start(session, config.name, stop)
    sys.stderr.write(f"{who}: {config.name} started at epoch {epoch:.3f}\n")
    if args.json:
        sys.stdout.write(json.dumps({
            "formation": config.name, "epoch": epoch, "robots": [r.id for r in config.robots],
            "recorder": not args.no_recorder, "waited": round(waited, 3)}) + "\n")
    return 0
