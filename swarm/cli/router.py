"""``swarm router``: an embedded Zenoh router, what docker compose runs as the official image."""

from __future__ import annotations

import argparse
import json
import sys

from swarm.cli.common import session_config, zenoh_failures
from swarm.net.stop import StopFlag

# Loopback unless told otherwise: a router on every interface is a decision, not a default.
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def add_parser(sub) -> None:
    r = sub.add_parser("router", help="an embedded Zenoh router (what docker compose runs as "
                                      "the official router image)")
    r.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help=f"endpoint to listen on (repeatable); default the --zenoh-config "
                        f"file's, else {DEFAULT_LISTEN}; tcp/0.0.0.0:7447 for every interface")
    r.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="another router to connect to (router meshes; repeatable)")
    r.add_argument("--zenoh-config", metavar="FILE",
                   help="Zenoh JSON5 router config loaded first, e.g. router.json5 from "
                        "swarm secrets (authentication, access control, TLS)")
    r.add_argument("--duration", type=float, help="stop after this many seconds")
    r.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm router`` from parsed arguments; returns the exit code."""
    from swarm.net.session import listens_by_default, open_session

    conf = session_config(args, mode="router")
    if not args.listen and listens_by_default(conf):
        conf.insert_json5("listen/endpoints", json.dumps([DEFAULT_LISTEN]))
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
