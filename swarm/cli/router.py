"""``swarm router``: an embedded Zenoh router, what docker compose runs as the official image."""

from __future__ import annotations

import argparse
import json
import sys

from swarm.cli.common import session_config, zenoh_failures
from swarm.net.options import ROUTER_LISTEN, add_zenoh_args, seconds
from swarm.net.stop import StopFlag


def add_parser(sub) -> None:
    r = sub.add_parser("router", help="an embedded Zenoh router (what docker compose runs as "
                                      "the official router image)")
    add_zenoh_args(r, router=True)
    r.add_argument("--duration", type=seconds, metavar="S", help="stop after S seconds")
    r.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm router`` from parsed arguments; returns the exit code."""
    from swarm.net.session import listens_by_default, open_session

    conf = session_config(args, mode="router")
    if not args.listen and listens_by_default(conf):
        conf.insert_json5("listen/endpoints", json.dumps([ROUTER_LISTEN]))
    listen = json.loads(conf.get_json("listen/endpoints"))
    if isinstance(listen, dict):  # endpoints per mode, as Zenoh's own defaults are written
        listen = listen.get("router", [])
    secured = "access control" if json.loads(conf.get_json("access_control/enabled")) else \
        "no access control"
    stop = StopFlag()
    with zenoh_failures("swarm router"), open_session(conf):
        sys.stderr.write(f"swarm router: listening on {', '.join(listen)} ({secured})\n")
        stop.wait(args.duration)  # None: until SIGINT, SIGTERM or SIGHUP
    return 0
