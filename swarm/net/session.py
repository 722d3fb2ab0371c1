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
import re
import signal
import socket
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

import zenoh


class ZenohConfigError(ValueError):
    """A ``--zenoh-config`` file that is missing or that Zenoh refuses (one-line message)."""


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
    if json.loads(conf.get_json("mode") or "null") == "peer":
        # Peers learn of each other only through the router they are given, not by gossip
        # to arbitrary addresses.
        conf.insert_json5("scouting/gossip/enabled", "true")
    return conf


def listens_by_default(conf: zenoh.Config) -> bool:
    """True if ``conf`` has Zenoh's default listen endpoints (every interface), none of its own."""
    return conf.get_json("listen/endpoints") == zenoh.Config().get_json("listen/endpoints")


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago (for an embedded router)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def open_session(conf: zenoh.Config) -> Iterator[zenoh.Session]:
    """Open a session and close it however the block ends (return, exception, signal)."""
    session = zenoh.open(conf)
    try:
        yield session
    finally:
        with contextlib.suppress(Exception):
            session.close()


class StopFlag:
    """Set by SIGINT/SIGTERM (when installed in the main thread) or by :meth:`set`.

    Process loops poll it (or wait on it) so they end their loop, and sessions are closed by
    the ``finally`` of :func:`open_session`, instead of dying with a subscriber still holding
    the process open.
    """

    def __init__(self, install: bool = True) -> None:
        self._event = threading.Event()
        self.signal: int | None = None
        if install and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, self._handle)

    def _handle(self, signum: int, _frame: object) -> None:
        self.signal = signum
        self._event.set()

    def set(self) -> None:
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float | None) -> bool:
        return self._event.wait(timeout)
