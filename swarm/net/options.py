"""The command-line options and process plumbing every Zenoh process of a run shares.

``swarm robot``, ``swarm record``, ``swarm start`` and ``swarm router`` take the same Zenoh
options (the router has no mode to choose); a process started by ``swarm launch`` watches its
parent so that none outlives its launch.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

from swarm.net.stop import StopFlag


def seconds(text: str) -> float:
    """An argparse type: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text!r}")
    return value


# Loopback unless told otherwise: a router on every interface is a decision, not a default.
ROUTER_LISTEN = "tcp/127.0.0.1:7447"


def add_zenoh_args(p: argparse.ArgumentParser, router: bool = False) -> None:
    """The Zenoh options shared by ``swarm robot``, ``swarm record``, ``swarm start`` and,
    with ``router``, ``swarm router``.

    ``--zenoh-config FILE`` is loaded first; ``--connect``, ``--listen`` and ``--mode``, when
    given, override it (:func:`swarm.net.session.zenoh_config`). A router has no ``--mode``
    (it is one) and no ``--connect-timeout`` (it keeps serving whoever it reaches).
    """
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="another router to connect to, e.g. tcp/10.0.0.2:7447 (router "
                        "meshes; repeatable; replaces the --zenoh-config file's)" if router
                   else "router or peer endpoint, e.g. tcp/127.0.0.1:7447 (repeatable; "
                        "replaces the --zenoh-config file's)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help=f"endpoint to listen on (repeatable); default the --zenoh-config "
                        f"file's, else {ROUTER_LISTEN}; tcp/0.0.0.0:7447 for every interface"
                   if router else "endpoint to listen on (peer mode)")
    if not router:
        p.add_argument("--mode", choices=("client", "peer"), default=None,
                       help="Zenoh session mode (default: the --zenoh-config file's, else "
                            "client: all traffic through the router)")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="Zenoh JSON5 router config loaded first, e.g. router.json5 from swarm "
                        "secrets (authentication, access control, TLS)" if router
                   else "Zenoh JSON5 config loaded first, e.g. this client's file from "
                        "swarm secrets (credentials, TLS)")
    if not router:
        p.add_argument("--connect-timeout", type=seconds, default=30.0, metavar="S",
                       help="how long a client keeps trying its router before it fails "
                            "(default 30 s)")


def waiting_notice(who: str) -> Callable[[str], None]:
    """A callback for :func:`swarm.net.session.open_session` that says ``who`` is waiting."""
    def notice(line: str) -> None:
        sys.stderr.write(f"{who}: {line}\n")

    return notice


def watch_parent(stop: StopFlag) -> None:
    """Stop when the launching process dies, so no robot outlives its launch."""
    parent = os.getppid()
    while not stop.wait(0.25):
        if os.getppid() != parent:
            stop.set()


def watch_parent_if_launched(stop: StopFlag) -> None:
    """Start :func:`watch_parent` in a daemon thread if ``swarm launch`` started this process."""
    if os.environ.get("SWARM_WATCH_PARENT") == "1":
        import threading

        threading.Thread(target=watch_parent, args=(stop,), daemon=True).start()
