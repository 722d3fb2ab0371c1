"""``swarm robot``: one robot as its own process."""

from __future__ import annotations

import argparse
import sys
import time

from swarm.cli.common import fail
from swarm.net.options import add_zenoh_args, waiting_notice, watch_parent_if_launched
from swarm.net.stop import StopFlag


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
    p.add_argument("--start-timeout", type=float, default=120.0,
                   help="give up if no start signal comes within this many seconds")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm robot`` from parsed arguments; returns the exit code."""
    import zenoh

    from swarm.config import ConfigError, load_config, with_overrides
    from swarm.net.acl import robot_user
    from swarm.net.secrets import credential_name
    from swarm.net.session import (
        SessionError,
        ZenohConfigError,
        error_text,
        open_session,
        zenoh_config,
    )
    from swarm.node.clock import RunClock
    from swarm.node.robot import RobotNode

    try:
        config = with_overrides(load_config(args.config), duration=args.duration)
        config.robot(args.id)
    except ConfigError as exc:
        return fail(str(exc))
    except KeyError:
        return fail(f"{args.config}: no robot with id {args.id!r}")
    stop = StopFlag()
    watch_parent_if_launched(stop)
    epoch = args.epoch if args.epoch is not None else (
        time.time() + args.epoch_in if args.epoch_in is not None else None)
    try:
        conf = zenoh_config(args.mode, args.connect, args.listen, config_file=args.zenoh_config,
                            connect_timeout=args.connect_timeout)
    except ZenohConfigError as exc:
        return fail(str(exc))
    user = credential_name(conf.get_json("transport/auth/usrpwd/user"))
    if user is not None and user.startswith("robot-") and user != robot_user(args.id):
        # Another robot's file: the router would silently drop everything this robot says.
        return fail(f"--zenoh-config {args.zenoh_config}: holds the credentials of {user}, "
                    f"not of robot {args.id}")
    who = f"swarm robot {args.id}"
    try:
        with open_session(conf, waiting_notice(who)) as session:
            node = RobotNode(config, args.id, session, RunClock(epoch), stop)
            loop = node.run(start_timeout=args.start_timeout)
    except (TimeoutError, SessionError) as exc:
        return fail(str(exc), 1, who)
    except zenoh.ZError as exc:
        return fail(f"zenoh: {error_text(exc)}", 1, who)
    sys.stderr.write(f"{who}: {loop.ticks} ticks, {loop.missed} missed, {loop.rate:.1f} Hz\n")
    return 0
