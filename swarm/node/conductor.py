"""``swarm router`` and ``swarm start``: the two pieces of a launch that a deployment runs on
its own (docker compose: the official Zenoh router image instead of ``swarm router``).

``swarm start`` waits until every robot of the formation (and, unless told otherwise, the
recorder) holds its liveliness token, then sends the run's epoch on
``swarm/<formation>/start``, repeating it for a moment so a late subscriber still gets it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import TYPE_CHECKING

from swarm.net import keys
from swarm.net.messages import Start, encode
from swarm.net.stop import StopFlag

if TYPE_CHECKING:  # Zenoh loads only when a router or a starter runs, not for `swarm sim`
    import zenoh

# Loopback unless told otherwise: a router on every interface is a decision, not a default.
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def wait_alive(session: zenoh.Session, formation: str, robots: set[str], recorder: bool,
               timeout: float, stop: StopFlag) -> set[str]:
    """Block until ``robots`` (and the recorder) are alive; returns who is still missing."""
    import zenoh

    alive: set[str] = set()
    want = set(robots) | ({".recorder"} if recorder else set())

    def on_alive(sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is not None and parsed[1] in want:  # made-up names are not kept
            (alive.add if sample.kind == zenoh.SampleKind.PUT else alive.discard)(parsed[1])

    sub = session.liveliness().declare_subscriber(keys.alive_glob(formation),
                                                  on_alive, history=True)
    t0 = time.monotonic()
    try:
        while not want <= alive and time.monotonic() - t0 < timeout and not stop.is_set():
            time.sleep(0.05)
    finally:
        sub.undeclare()
    return want - alive


def send_start(session: zenoh.Session, formation: str, lead: float = 0.5,
               repeat_for: float = 1.5) -> float:
    """Send the epoch ``now + lead`` (Unix s) on the start key for ``repeat_for`` s; returns it."""
    epoch = time.time() + lead
    payload = encode(Start(formation, epoch))
    while time.time() < epoch + repeat_for - lead:
        session.put(keys.start_key(formation), payload)
        time.sleep(0.1)
    return epoch


def add_parsers(sub) -> None:
    from swarm.node.cli import add_zenoh_args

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
    r.set_defaults(func=router_main)

    s = sub.add_parser("start", help="wait for every robot and the recorder, then start the run")
    s.add_argument("config", help="formation config (TOML)")
    add_zenoh_args(s)
    s.add_argument("--no-recorder", action="store_true", help="do not wait for a recorder")
    s.add_argument("--timeout", type=float, default=120.0, help="give up after this many s")
    s.set_defaults(func=start_main)


def router_main(args: argparse.Namespace) -> int:
    import zenoh

    from swarm.net.session import (
        ZenohConfigError,
        error_text,
        listens_by_default,
        open_session,
        zenoh_config,
    )
    try:
        conf = zenoh_config("router", connect=args.connect, listen=args.listen,
                            config_file=args.zenoh_config)
    except ZenohConfigError as exc:
        sys.stderr.write(f"swarm: error: {exc}\n")
        return 2
    if not args.listen and listens_by_default(conf):
        conf.insert_json5("listen/endpoints", json.dumps([DEFAULT_LISTEN]))
    listen = json.loads(conf.get_json("listen/endpoints"))
    if isinstance(listen, dict):  # endpoints per mode, as Zenoh's own defaults are written
        listen = listen.get("router", [])
    secured = "access control" if json.loads(conf.get_json("access_control/enabled")) else \
        "no access control"
    stop = StopFlag()
    try:
        with open_session(conf):
            sys.stderr.write(f"swarm router: listening on {', '.join(listen)} ({secured})\n")
            stop.wait(args.duration)  # None: until SIGINT or SIGTERM
    except zenoh.ZError as exc:
        sys.stderr.write(f"swarm router: zenoh: {error_text(exc)}\n")
        return 1
    return 0


def start_main(args: argparse.Namespace) -> int:
    import zenoh

    from swarm.config import ConfigError, load_config
    from swarm.net.session import (
        SessionError,
        ZenohConfigError,
        error_text,
        open_session,
        zenoh_config,
    )
    from swarm.node.cli import waiting_notice

    try:
        config = load_config(args.config)
    except ConfigError as exc:
        sys.stderr.write(f"swarm: error: {exc}\n")
        return 2
    try:
        conf = zenoh_config(args.mode, args.connect, args.listen,
                            config_file=args.zenoh_config, connect_timeout=args.connect_timeout)
    except ZenohConfigError as exc:
        sys.stderr.write(f"swarm: error: {exc}\n")
        return 2
    stop = StopFlag()
    try:
        with open_session(conf, waiting_notice("swarm start")) as session:
            missing = wait_alive(session, config.name, {r.id for r in config.robots},
                                 not args.no_recorder, args.timeout, stop)
            if missing:
                sys.stderr.write(f"swarm start: not alive after {args.timeout:g} s: "
                                 f"{', '.join(sorted(missing))}\n")
                return 1
            epoch = send_start(session, config.name)
    except SessionError as exc:
        sys.stderr.write(f"swarm start: {exc}\n")
        return 1
    except zenoh.ZError as exc:
        sys.stderr.write(f"swarm start: zenoh: {error_text(exc)}\n")
        return 1
    sys.stderr.write(f"swarm start: {config.name} started at epoch {epoch:.3f}\n")
    return 0
