"""Zenoh sessions: one place that builds configs, opens sessions and closes them on every path.

Multicast scouting is off by default everywhere: a formation's processes find each other only
through the endpoints they are given (loopback in tests, explicit addresses in deployments).
``configs/zenoh/`` holds the JSON5 equivalents for deployments.
"""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import threading
from collections.abc import Iterator, Sequence

import zenoh


def zenoh_config(
    mode: str = "client", connect: Sequence[str] = (), listen: Sequence[str] = (),
    multicast: bool = False, config_file: str | None = None, connect_timeout: float = 30.0,
) -> zenoh.Config:
    """A Zenoh config for ``mode`` (``"client"``, ``"peer"`` or ``"router"``).

    Parameters
    ----------
    mode : str
        Session mode.
    connect, listen : sequence of str
        Endpoints such as ``"tcp/127.0.0.1:7447"``.
    multicast : bool
        Enable multicast scouting (off by default).
    config_file : str, optional
        Start from this JSON5 file; the explicit arguments override it when given.
    connect_timeout : float
        How long (s) to keep retrying the ``connect`` endpoints before giving up.
    """
    if mode not in ("client", "peer", "router"):
        raise ValueError(f"zenoh mode must be client, peer or router, got {mode!r}")
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
        # A process may start before its router (docker compose, a slow machine): keep trying
        # for a while, then fail with a clear error rather than hang.
        conf.insert_json5("connect/timeout_ms", json.dumps(int(connect_timeout * 1000)))
        conf.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
    if mode == "peer":
        # Peers learn of each other only through the router they are given, not by gossip
        # to arbitrary addresses.
        conf.insert_json5("scouting/gossip/enabled", "true")
    return conf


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
