"""``swarm router`` and ``swarm start``: the two pieces of a launch that a deployment runs on
its own (docker compose: the official Zenoh router image instead of ``swarm router``).

``swarm start`` waits until every robot of the formation (and, unless told otherwise, the
recorder) holds its liveliness token, then sends the run's epoch on
``swarm/<formation>/start``, repeating it for a moment so a late subscriber still gets it.
"""

from __future__ import annotations

import argparse
import sys
import time

import zenoh

from swarm.net import keys
from swarm.net.messages import Start, encode
from swarm.net.session import StopFlag, open_session, zenoh_config


def wait_alive(session: zenoh.Session, formation: str, robots: set[str], recorder: bool,
               timeout: float, stop: StopFlag) -> set[str]:
    """Block until ``robots`` (and the recorder) are alive; returns who is still missing."""
    alive: set[str] = set()

    def on_alive(sample: zenoh.Sample) -> None:
        parsed = keys.parse(str(sample.key_expr))
        if parsed is not None:
            (alive.add if sample.kind == zenoh.SampleKind.PUT else alive.discard)(parsed[1])

    sub = session.liveliness().declare_subscriber(f"{keys.PREFIX}/{formation}/*/alive",
                                                  on_alive, history=True)
    want = set(robots) | ({".recorder"} if recorder else set())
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
                   help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    r.add_argument("--duration", type=float, help="stop after this many seconds")
    r.set_defaults(func=router_main)

    s = sub.add_parser("start", help="wait for every robot and the recorder, then start the run")
    s.add_argument("config", help="formation config (TOML)")
    add_zenoh_args(s)
    s.add_argument("--no-recorder", action="store_true", help="do not wait for a recorder")
    s.add_argument("--timeout", type=float, default=120.0, help="give up after this many s")
    s.set_defaults(func=start_main)


def router_main(args: argparse.Namespace) -> int:
    stop = StopFlag()
    listen = args.listen or ["tcp/0.0.0.0:7447"]
    with open_session(zenoh_config("router", listen=listen)):
        sys.stderr.write(f"swarm router: listening on {', '.join(listen)}\n")
        stop.wait(args.duration)  # None: until SIGINT or SIGTERM
    return 0


def start_main(args: argparse.Namespace) -> int:
    from swarm.config import ConfigError, load_config

    try:
        config = load_config(args.config)
    except ConfigError as exc:
        sys.stderr.write(f"swarm: error: {exc}\n")
        return 2
    stop = StopFlag()
    try:
        conf = zenoh_config(args.mode, args.connect, args.listen,
                            config_file=args.zenoh_config)
        with open_session(conf) as session:
            missing = wait_alive(session, config.name, {r.id for r in config.robots},
                                 not args.no_recorder, args.timeout, stop)
            if missing:
                sys.stderr.write(f"swarm start: not alive after {args.timeout:g} s: "
                                 f"{', '.join(sorted(missing))}\n")
                return 1
            epoch = send_start(session, config.name)
    except zenoh.ZError as exc:
        sys.stderr.write(f"swarm start: zenoh: {str(exc).splitlines()[0]}\n")
        return 1
    sys.stderr.write(f"swarm start: {config.name} started at epoch {epoch:.3f}\n")
    return 0
