"""Zenoh sessions: one place that builds configs, opens sessions and closes them on every path.

Multicast scouting is off by default everywhere: a formation's processes find each other only
through the endpoints they are given (loopback in tests, explicit addresses in deployments).
``configs/zenoh/`` holds the JSON5 equivalents for deployments, and ``swarm secrets`` writes
per-client files with credentials (:mod:`swarm.net.secrets`); a ``--zenoh-config`` file is
loaded first and the explicit ``--connect/--listen/--mode`` options override it.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import socket
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import zenoh

from swarm.net import teardown

# Zenoh's runtimes (app, acc, tx, rx, net) all on one worker thread. By default a client has
# five or more threads, and each sample crossed two or three of them (its socket's reader,
# the routing, the sender), a thread switch each: on two cores with 40 robot processes those
# switches cost more than the robots' own Python. One thread is plenty for a process that
# sends two messages and receives a few each tick. Measured: docs/benchmarks.md.
LEAN_RUNTIME = ("(app: (worker_threads: 1), tx: (handover: app), rx: (handover: app), "
                "acc: (handover: app), net: (handover: app))")


def lean_runtime() -> None:
    """Run this process's Zenoh on one thread (:data:`LEAN_RUNTIME`) unless ``ZENOH_RUNTIME``
    already says otherwise; call before the process opens its first session (Zenoh reads
    the variable once, when it starts its runtime)."""
    os.environ.setdefault("ZENOH_RUNTIME", LEAN_RUNTIME)


class ZenohConfigError(ValueError):
    """A ``--zenoh-config`` file that is missing or that Zenoh refuses, or an endpoint that is
    not one (one-line message)."""


class SessionError(RuntimeError):
    """A session that could not be opened: no router answered in time (one-line message)."""


# Zenoh's link protocols whose address is HOST:PORT (unix sockets, serial, vsock are paths).
_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_PATH_PROTOCOLS = ("unixsock-stream", "unixpipe", "serial", "vsock")
_HOST_PORT = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")


def check_endpoint(endpoint: str, flag: str) -> None:
    """Refuse ``endpoint`` unless it reads ``<proto>/<host>:<port>`` (or ``<proto>/<path>``).

    Zenoh's own refusal is a Rust error naming its source files; this one names the option.

    Raises
    ------
    ZenohConfigError
        ``"{flag} 127.0.0.1:7447: not an endpoint; write PROTO/HOST:PORT ..."``.
    """
    proto, _, rest = endpoint.partition("/")
    address = re.split(r"[?#]", rest, maxsplit=1)[0]  # Zenoh's ?metadata and #config
    if proto in _PATH_PROTOCOLS and address:
        return
    match = _HOST_PORT.match(address) if proto in _IP_PROTOCOLS else None
    if match and 0 < int(match[2]) < 65536:
        return
    why = ("port must be 1-65535" if match else f"unknown protocol {proto!r}"
           if rest and proto not in _IP_PROTOCOLS else "not an endpoint")
    raise ZenohConfigError(f"{flag} {endpoint}: {why}; write PROTO/HOST:PORT with PROTO one of "
                           f"{', '.join(_IP_PROTOCOLS)}, e.g. tcp/127.0.0.1:7447")


def error_text(exc: Exception) -> str:
    """Zenoh's error text on one line, without its Rust source location."""
    text = re.sub(r"\s+at /\S+\.rs:\d+\.?$", "", " ".join(str(exc).split()))
    serde = re.search(r'msg: "(.*?)", location: Some\(Location \{ line: (\d+), column: (\d+)',
                      text)
    if serde:  # a key or value Zenoh does not know
        return f"line {serde[2]}, column {serde[3]}: {serde[1]}"
    syntax = re.match(r"--> (\d+):(\d+) .*= (.*)$", text)
    if syntax:  # not JSON5
        return f"line {syntax[1]}, column {syntax[2]}: {syntax[3]}"
    return text


def load_zenoh_file(path: str | Path) -> zenoh.Config:
    """Read a Zenoh JSON5 config file; :class:`ZenohConfigError` names the file if it cannot."""
    if not Path(path).is_file():
        raise ZenohConfigError(f"--zenoh-config {path}: no such file")
    try:
        return zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        raise ZenohConfigError(f"--zenoh-config {path}: {error_text(exc)}") from None


def _check_protocols(conf: zenoh.Config, endpoints: Sequence[str], origin: str) -> None:
    """Refuse endpoints whose protocol the config forbids (``tls/`` only under mutual TLS)."""
    allowed = json.loads(conf.get_json("transport/link/protocols"))
    if not allowed:
        return
    for e in endpoints:
        if e.split("/", 1)[0] not in allowed:
            raise ZenohConfigError(f"{e}: {origin} allows only {', '.join(allowed)} endpoints "
                                   f"(e.g. {allowed[0]}/HOST:PORT)")


def zenoh_config(
    mode: str | None = "client", connect: Sequence[str] = (), listen: Sequence[str] = (),
    multicast: bool = False, config_file: str | Path | None = None,
    connect_timeout: float = 30.0,
) -> zenoh.Config:
    """A Zenoh config: ``config_file`` if given, with the explicit arguments over it.

    Parameters
    ----------
    mode : str, optional
        ``"client"``, ``"peer"`` or ``"router"``; ``None`` keeps the file's mode (``"client"``
        without a file).
    connect, listen : sequence of str
        Endpoints such as ``"tcp/127.0.0.1:7447"``; when given they replace the file's.
    multicast : bool
        Enable multicast scouting (off by default, whatever the file says).
    config_file : str or Path, optional
        Start from this JSON5 file (credentials, TLS, access control: ``swarm secrets``).
    connect_timeout : float
        How long (s) to keep retrying the ``connect`` endpoints before giving up.

    Raises
    ------
    ZenohConfigError
        The file is missing or refused, or an endpoint's protocol is not one the file allows.
    """
    if mode not in (None, "client", "peer", "router"):
        raise ValueError(f"zenoh mode must be client, peer or router, got {mode!r}")
    conf = load_zenoh_file(config_file) if config_file else zenoh.Config()
    if mode is not None or not config_file:
        conf.insert_json5("mode", json.dumps(mode or "client"))
    for flag, endpoints in (("--connect", connect), ("--listen", listen)):
        for e in endpoints:
            check_endpoint(e, flag)
    origin = f"--zenoh-config {config_file}"
    _check_protocols(conf, [*connect, *listen], origin)
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if json.loads(conf.get_json("connect/endpoints")):
        # A process may start before its router (docker compose, a slow machine): keep trying
        # for a while, then fail with a clear error rather than hang.
        conf.insert_json5("connect/timeout_ms", json.dumps(int(connect_timeout * 1000)))
        conf.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    # Zenoh would move every payload above 3 KiB through shared memory: a 16 MiB pool in each
    # publisher, mapped by each subscriber on the machine (a recorder of 40 robots sending
    # batched telemetry held 880 MiB). Our payloads are small; a message's size must not
    # decide how much memory a process holds.
    conf.insert_json5("transport/shared_memory/transport_optimization/enabled", "false")
    if json.loads(conf.get_json("mode") or "null") == "peer":
        if _has_credentials(conf):
            raise ZenohConfigError(
                f"{origin}: peer mode under swarm secrets: peers exchange data directly, past "
                "the router's access control; run as a client (the file's mode)")
        # Peers learn of each other only through the router they are given, not by gossip
        # to arbitrary addresses.
        conf.insert_json5("scouting/gossip/enabled", "true")
    return conf


def _has_credentials(conf: zenoh.Config) -> bool:
    """Whether ``conf`` authenticates (a user, or a client certificate): a swarm secrets file."""
    user = json.loads(conf.get_json("transport/auth/usrpwd/user") or "null")
    cert = json.loads(conf.get_json("transport/link/tls/connect_certificate") or "null")
    return bool(user) or bool(cert)


def listens_by_default(conf: zenoh.Config) -> bool:
    """True if ``conf`` has Zenoh's default listen endpoints (every interface), none of its own."""
    return conf.get_json("listen/endpoints") == zenoh.Config().get_json("listen/endpoints")


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago (for an embedded router)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _connect_plan(conf: zenoh.Config) -> tuple[list[str], float] | None:
    """The endpoints a client must reach and for how long it retries them (s), if it must."""
    if json.loads(conf.get_json("mode") or "null") != "client":
        return None
    endpoints = json.loads(conf.get_json("connect/endpoints"))
    if isinstance(endpoints, dict):  # endpoints per mode, as Zenoh's defaults are written
        endpoints = endpoints.get("client", [])
    timeout = json.loads(conf.get_json("connect/timeout_ms"))
    if isinstance(timeout, dict):
        timeout = timeout.get("client", -1)
    return (endpoints, timeout / 1000) if endpoints and timeout and timeout > 0 else None


@contextlib.contextmanager
def open_session(
    conf: zenoh.Config, on_wait: Callable[[str], None] | None = None, wait_notice: float = 0.5,
) -> Iterator[zenoh.Session]:
    """Open a session and close it however the block ends (return, exception, signal); the
    close is waited for at most ``TEARDOWN_S`` s (:mod:`swarm.net.teardown`).

    Parameters
    ----------
    conf : zenoh.Config
        From :func:`zenoh_config`.
    on_wait : callable, optional
        Called once with a line such as ``"waiting for a Zenoh router at tcp/...:7447 (up to
        30 s)"`` if a client has not reached its router after ``wait_notice`` s, so that a
        missing router is not silence.

    Raises
    ------
    SessionError
        A client reached none of its endpoints within its retry time (one-line message).
    """
    plan = _connect_plan(conf)
    notice = None
    if plan is not None and on_wait is not None:
        where, timeout = ", ".join(plan[0]), plan[1]
        notice = threading.Timer(wait_notice, on_wait,
                                 (f"waiting for a Zenoh router at {where} (up to {timeout:g} s)",))
        notice.daemon = True
        notice.start()
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        if plan is None or "Unable to connect" not in str(exc):
            raise
        raise SessionError(f"no Zenoh router answered at {', '.join(plan[0])} within "
                           f"{plan[1]:g} s") from None
    finally:
        if notice is not None:
            notice.cancel()
    try:
        yield session
    finally:
        teardown.within(session.close, "closing the session")
