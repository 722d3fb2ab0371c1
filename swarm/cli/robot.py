"""``swarm robot``: one robot as its own process."""

from __future__ import annotations

import argparse
import sys
import time

from swarm.cli.common import CommandError, load, session_config, zenoh_failures
from swarm.net.options import add_zenoh_args, waiting_notice, watch_parent_if_launched
from swarm.net.stop import StopFlag
from swarm.node.start import ALIVE_TIMEOUT


def add_parser(sub) -> None:
    p = sub.add_parser("robot", help="run one robot of a formation as this process")
    p.add_argument("config", help="formation config (TOML)")
    p.add_argument("--id", required=True, help="robot id in the config")
    add_zenoh_args(p)
    start = p.add_mutually_exclusive_group()
    start.add_argument("--epoch", type=float, help="run epoch, Unix time (s)")
    start.add_argument("--epoch-in", type=float, metavar="S",
                       help="start S seconds from now (one robot alone, or for testing)")
    p.add_argument("--duration", type=float, help="override the config's duration (s)")
    # Longer than the starter waits for the whole formation: the first robot up must not give
    # up while the starter still waits for the last one.
    p.add_argument("--start-timeout", type=float, default=ALIVE_TIMEOUT + 30.0, metavar="S",
                   help=f"give up if no start signal comes within S seconds (default "
                        f"{ALIVE_TIMEOUT + 30.0:g}: the starter's {ALIVE_TIMEOUT:g} s wait and "
                        f"a margin)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm robot`` from parsed arguments; returns the exit code."""
    from swarm.net.acl import robot_user
    from swarm.net.secrets import credential_name
    from swarm.net.session import lean_runtime, open_session
    from swarm.node.clock import RunClock
    from swarm.node.robot import RobotNode

    config = load(args.config, duration=args.duration)
    if args.id not in {r.id for r in config.robots}:
        raise CommandError(f"{args.config}: no robot with id {args.id!r}")
    stop = StopFlag()
    watch_parent_if_launched(stop)
    epoch = args.epoch if args.epoch is not None else (
        time.time() + args.epoch_in if args.epoch_in is not None else None)
    conf = session_config(args)
    user = credential_name(conf.get_json("transport/auth/usrpwd/user"))
    if user is not None and user.startswith("robot-") and user != robot_user(args.id):
        # Another robot's file: the router would silently drop everything this robot says.
        raise CommandError(f"--zenoh-config {args.zenoh_config}: holds the credentials of {user}, "
                    f"not of robot {args.id}")
    who = f"swarm robot {args.id}"
    lean_runtime()
    with zenoh_failures(who):
        try:
            with open_session(conf, waiting_notice(who)) as session:
                node = RobotNode(config, args.id, session, RunClock(epoch), stop)
                loop = node.run(start_timeout=args.start_timeout)
        except TimeoutError as exc:
            raise CommandError(str(exc), 1, who) from None
    sys.stderr.write(f"{who}: {loop.ticks} ticks, {loop.missed} missed, {loop.rate:.1f} Hz\n")
    return 0
