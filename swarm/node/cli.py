"""``swarm robot``: one robot as its own process."""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time

from swarm.net.stop import StopFlag


def add_zenoh_args(p: argparse.ArgumentParser) -> None:
    """The Zenoh options shared by ``swarm robot``, ``swarm record`` and ``swarm start``.

    ``--zenoh-config FILE`` is loaded first; ``--connect``, ``--listen`` and ``--mode``, when
    given, override it (:func:`swarm.net.session.zenoh_config`).
    """
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="router or peer endpoint, e.g. tcp/127.0.0.1:7447 (repeatable; "
                        "replaces the --zenoh-config file's)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to listen on (peer mode)")
    p.add_argument("--mode", choices=("client", "peer"), default=None,
                   help="Zenoh session mode (default: the --zenoh-config file's, else client: "
                        "all traffic through the router)")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="Zenoh JSON5 config loaded first, e.g. this client's file from "
                        "swarm secrets (credentials, TLS)")
    p.add_argument("--connect-timeout", type=_positive, default=30.0, metavar="S",
                   help="how long a client keeps trying its router before it fails "
                        "(default 30 s)")


def _positive(text: str) -> float:
    """An argparse type: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}")
    return value


def waiting_notice(who: str):
    """A callback for :func:`swarm.net.session.open_session` that says ``who`` is waiting."""
    return lambda line: sys.stderr.write(f"{who}: {line}\n")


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
    p.set_defaults(func=main)


def watch_parent(stop: StopFlag) -> None:
    """Stop when the launching process dies, so no robot outlives its launch."""
    parent = os.getppid()
    while not stop.wait(0.25):
        if os.getppid() != parent:
            stop.set()


def main(args: argparse.Namespace) -> int:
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
        sys.stderr.write(f"swarm: error: {exc}\n")
        return 2
    except KeyError:
        sys.stderr.write(f"swarm: error: {args.config}: no robot with id {args.id!r}\n")
        return 2
    stop = StopFlag()
    if os.environ.get("SWARM_WATCH_PARENT") == "1":
        threading.Thread(target=watch_parent, args=(stop,), daemon=True).start()
    epoch = args.epoch if args.epoch is not None else (
        time.time() + args.epoch_in if args.epoch_in is not None else None)
    import zenoh

    try:
        conf = zenoh_config(args.mode, args.connect, args.listen, config_file=args.zenoh_config,
                            connect_timeout=args.connect_timeout)
    except ZenohConfigError as exc:
        sys.stderr.write(f"swarm: error: {exc}\n")
        return 2
    user = credential_name(conf.get_json("transport/auth/usrpwd/user"))
    if user is not None and user.startswith("robot-") and user != robot_user(args.id):
        # Another robot's file: the router would silently drop everything this robot says.
        sys.stderr.write(f"swarm: error: --zenoh-config {args.zenoh_config}: holds the "
                         f"credentials of {user}, not of robot {args.id}\n")
        return 2
    try:
        with open_session(conf, waiting_notice(f"swarm robot {args.id}")) as session:
            node = RobotNode(config, args.id, session, RunClock(epoch), stop)
            loop = node.run(start_timeout=args.start_timeout)
    except (TimeoutError, SessionError) as exc:
        sys.stderr.write(f"swarm robot {args.id}: {exc}\n")
        return 1
    except zenoh.ZError as exc:
        sys.stderr.write(f"swarm robot {args.id}: zenoh: {error_text(exc)}\n")
        return 1
    sys.stderr.write(f"swarm robot {args.id}: {loop.ticks} ticks, {loop.missed} missed, "
                     f"{loop.rate:.1f} Hz\n")
    return 0
