"""Network namespaces on one bridge: a small lab network for the swarm's processes.

A :class:`NetLab` owns a *hub* namespace holding a Linux bridge, and one namespace per node
(a router, a robot, the recorder...). Each node has one interface, ``eth0``, with an address
on a private /24 (``10.77.0.0/24`` by default), whose veth peer sits in the hub on the
bridge::

      node r1 (10.77.0.2)   node r2 (10.77.0.3)        node router (10.77.0.1)
        eth0                  eth0                       eth0
         |                     |                          |
      [hub: v-r1 ------------ v-r2 ---- bridge br0 ---- v-router]

Nothing is created in the caller's own namespace: the bridge and every veth live in
namespaces of the lab, so a lab cannot clash with the host's interfaces, routes or firewall,
and two labs (parallel tests, a leftover from a killed run) can use the same subnet. Deleting
the namespaces deletes everything; :meth:`NetLab.close` does it on every path (return,
exception, Ctrl-C), after killing what runs inside, and :func:`sweep_leftovers` removes the
namespaces of labs whose process died without closing them (their names carry its pid).

Traffic between nodes crosses the hub's bridge, where :mod:`swarm.lab.filter` drops it
(loss, partitions) with nftables.
"""

from __future__ import annotations

import atexit
import contextlib
import itertools
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

PREFIX = "swl"  # every namespace of a lab is named swl-<pid>-<n>-<node>
IFNAMSIZ = 15  # Linux interface names are at most 15 characters
_counter = itertools.count()


class LabUnavailable(RuntimeError):
    """Namespaces cannot be made here (not root, no ``ip``, a kernel or container that
    forbids them); the message says which."""


def _run(argv: Sequence[str], check: bool = True, timeout: float = 30.0,
         input: str | None = None) -> subprocess.CompletedProcess:
    """Run a short command; a failure raises with its stderr (ip and nft explain themselves)."""
    proc = subprocess.run(list(argv), capture_output=True, text=True, timeout=timeout,
                          input=input)
    if check and proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}: exit {proc.returncode}: "
                           f"{(proc.stderr or proc.stdout).strip()}")
    return proc


def unavailable() -> str | None:
    """Why namespaces cannot be made on this machine, or ``None`` if they can.

    Tries for real (creates and deletes one namespace): being root is not enough in a
    container without ``CAP_SYS_ADMIN``.
    """
    if os.geteuid() != 0:
        return "network namespaces need root (run as root, or in CI)"
    if shutil.which("ip") is None:
        return "the `ip` command (iproute2) is not installed"
    probe = f"{PREFIX}-{os.getpid()}-probe"
    proc = _run(["ip", "netns", "add", probe], check=False)
    if proc.returncode != 0:
        return f"cannot create a network namespace: {proc.stderr.strip()}"
    _run(["ip", "netns", "del", probe], check=False)
    return None


def _namespaces() -> list[str]:
    proc = _run(["ip", "netns", "list"], check=False)
    return [line.split()[0] for line in proc.stdout.splitlines() if line.strip()]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _kill_inside(ns: str) -> None:
    """SIGKILL whatever still runs in namespace ``ns`` (a namespace outlives its deletion
    while a process holds it)."""
    proc = _run(["ip", "netns", "pids", ns], check=False)
    for pid in proc.stdout.split():
        with contextlib.suppress(ProcessLookupError, ValueError):
            os.kill(int(pid), signal.SIGKILL)


def _delete(ns: str) -> None:
    _kill_inside(ns)
    _run(["ip", "netns", "del", ns], check=False)


def sweep_leftovers() -> list[str]:
    """Delete the namespaces of labs whose process is gone (killed with SIGKILL, say).

    Returns the names deleted. Namespaces of labs still running (another test, another
    ``tools/netlab``) are left alone: their creator's pid is alive.
    """
    gone = []
    for ns in _namespaces():
        parts = ns.split("-")
        if len(parts) >= 3 and parts[0] == PREFIX and parts[1].isdigit():
            if not _pid_alive(int(parts[1])):
                _delete(ns)
                gone.append(ns)
    return gone


@dataclass
class Node:
    """One namespace of a lab: its name in the lab, the namespace, its address on the lab's
    subnet and the hub-side name of its veth (where :mod:`swarm.lab.filter` matches it)."""

    name: str
    ns: str
    addr: str
    port: str  # the veth peer on the hub's bridge


@dataclass
class NetLab:
    """A bridge in a hub namespace and one namespace per node (see the module docstring).

    Parameters
    ----------
    subnet : str
        The first three octets of the lab's /24 (``"10.77.0"``); nodes get ``.1``, ``.2``...
        in the order they are added.

    Use as a context manager (or call :meth:`close`): the namespaces, and every process in
    them, are gone when it ends, however it ends.

    Raises
    ------
    LabUnavailable
        Namespaces cannot be made here (:func:`unavailable` says why).
    """

    subnet: str = "10.77.0"
    nodes: dict[str, Node] = field(default_factory=dict)
    procs: list[subprocess.Popen] = field(default_factory=list)

    def __post_init__(self) -> None:
        why = unavailable()
        if why is not None:
            raise LabUnavailable(why)
        sweep_leftovers()
        self.tag = f"{PREFIX}-{os.getpid()}-{next(_counter)}"
        self.hub = f"{self.tag}-hub"
        self._closed = False
        atexit.register(self.close)  # a backstop: the caller's finally is the real path
        try:
            _run(["ip", "netns", "add", self.hub])
            self.ip_in(self.hub, "link", "add", "br0", "type", "bridge")
            self.ip_in(self.hub, "link", "set", "br0", "up")
        except BaseException:
            self.close()
            raise

    # -- building ---------------------------------------------------------------------------
    def ip_in(self, ns: str, *args: str) -> subprocess.CompletedProcess:
        """``ip -n NS ARGS``: an iproute2 command inside namespace ``ns``."""
        return _run(["ip", "-n", ns, *args])

    def add(self, name: str) -> Node:
        """A new node ``name`` (letters, digits, ``-``; at most 13 characters) on the bridge,
        with the next address of the subnet and its loopback up."""
        if name in self.nodes or name == "hub":
            raise ValueError(f"netlab: node {name!r} exists already")
        port = f"v-{name}"
        if len(port) > IFNAMSIZ or not name.replace("-", "").isalnum():
            raise ValueError(f"netlab: node name {name!r}: use at most {IFNAMSIZ - 2} "
                             "letters, digits or '-'")
        ns = f"{self.tag}-{name}"
        addr = f"{self.subnet}.{len(self.nodes) + 1}"
        _run(["ip", "netns", "add", ns])
        self.nodes[name] = node = Node(name, ns, addr, port)
        # Both ends are made inside the lab's namespaces, never in the caller's.
        self.ip_in(ns, "link", "add", "eth0", "type", "veth", "peer", "name", port,
                   "netns", self.hub)
        self.ip_in(ns, "addr", "add", f"{addr}/24", "dev", "eth0")
        self.ip_in(ns, "link", "set", "eth0", "up")
        self.ip_in(ns, "link", "set", "lo", "up")
        self.ip_in(self.hub, "link", "set", port, "master", "br0")
        self.ip_in(self.hub, "link", "set", port, "up")
        return node

    def node(self, name: str) -> Node:
        """The node called ``name``."""
        return self.nodes[name]

    # -- running ----------------------------------------------------------------------------
    def spawn(self, name: str, argv: Sequence[str], log: Path,
              env: Mapping[str, str] | None = None,
              stdout: Path | None = None) -> subprocess.Popen:
        """Start ``argv`` inside node ``name``'s namespace, stdout and stderr to ``log``
        (stdout to ``stdout`` instead, if given: a result to read apart from the log).

        The process gets its own session (a Ctrl-C at the terminal reaches the lab, which
        stops its processes in order) and is killed by :meth:`close` if still running.
        """
        ns = self.nodes[name].ns
        with log.open("wb") as handle, contextlib.ExitStack() as stack:
            out = handle if stdout is None else stack.enter_context(stdout.open("wb"))
            proc = subprocess.Popen(
                ["ip", "netns", "exec", ns, *argv], stdout=out,
                stderr=subprocess.STDOUT if stdout is None else handle,
                stdin=subprocess.DEVNULL, env=dict(env) if env is not None else None,
                start_new_session=True,
            )
        self.procs.append(proc)
        return proc

    # -- ending -----------------------------------------------------------------------------
    def close(self) -> None:
        """Kill every process started in the lab and delete its namespaces (idempotent)."""
        if getattr(self, "_closed", True):
            return
        self._closed = True
        with contextlib.suppress(Exception):
            atexit.unregister(self.close)
        for proc in self.procs:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
        for proc in self.procs:
            with contextlib.suppress(Exception):
                proc.wait(5)
        for node in self.nodes.values():
            _delete(node.ns)
        _delete(self.hub)
        # `ip netns del` returns before the kernel has torn the veths down; wait, so the next
        # lab's `ip netns list` does not show this one.
        deadline = time.monotonic() + 5.0
        mine = {n.ns for n in self.nodes.values()} | {self.hub}
        while mine & set(_namespaces()) and time.monotonic() < deadline:
            time.sleep(0.05)

    def __enter__(self) -> NetLab:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
