"""A formation's processes in a :class:`~swarm.lab.netns.NetLab`: routers, robots, the
recorder and the starter, each a ``swarm`` command in a namespace of its own.

This is what a deployment on several machines runs (docs/security.md, "Setting it up"), with
namespaces for machines: ``swarm secrets`` for the credentials and the router's ACL, ``swarm
router --listen tcp/0.0.0.0:7447`` in the router's namespace, ``swarm robot CONFIG --id ID
--connect tcp/ROUTER:7447`` in each robot's, ``swarm record`` and ``swarm start`` in an
operator's namespace. Robots reach their router by its address on the lab's bridge, never by
loopback. No Zenoh in this process: it only starts commands, waits, and reads their outputs.

The commands are the run's process plan (:mod:`swarm.node.plan`, as ``swarm launch`` and
``swarm compose`` run it): the lab chooses the nodes, the routers and the endpoints, and stops
everything by the plan's stop groups (:func:`swarm.node.halt.halt`).

Typical use::

    with NetLab() as net:
        lab = SwarmLab(net, Path("configs/chain5.toml"), out, duration=20.0)
        lab.router()
        lab.recorder()
        lab.robots()
        lab.start()
        lab.mark("partition r5")
        ...
        lab.wait()
        result = lab.analyze()

Every wall-clock moment the caller marks (:meth:`SwarmLab.mark`) becomes a run time once the
recording's epoch is known (:meth:`SwarmLab.at`).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from swarm import config as cfg
from swarm.lab.netns import NetLab
from swarm.node import halt, plan

PORT = 7447
OPS = "ops"  # the operator's node: recorder and starter


@dataclass
class Proc:
    """One ``swarm`` process of the lab: what it is, where it runs, its log."""

    name: str
    node: str
    popen: subprocess.Popen
    log: Path
    role: str  # its role in the plan (swarm.node.plan): robot, recorder, starter, router
    args: tuple[str, ...] = ()  # after ``swarm``

    def running(self) -> bool:
        return self.popen.poll() is None

    def text(self) -> str:
        """Its log so far (stdout and stderr)."""
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def listens(self, port: int) -> bool:
        """Whether a TCP socket of its network namespace listens on ``port`` (read from
        ``/proc/PID/net/tcp``: the namespace's table, no process spawned to look)."""
        for table in ("tcp", "tcp6"):
            try:
                lines = Path(f"/proc/{self.popen.pid}/net/{table}").read_text().splitlines()[1:]
            except OSError:
                return False
            for line in lines:
                local, state = line.split()[1], line.split()[3]
                if state == "0A" and int(local.rsplit(":", 1)[1], 16) == port:
                    return True
        return False

    def wait_listening(self, port: int, timeout: float = 30.0) -> float:
        """Until it listens on ``port`` (polled every 10 ms); returns the Unix time of the last
        look that found it not listening yet: it began to listen after that. (The look that
        finds it listening can come a busy machine's sleep later, and clients that retry on
        their own may be connected by then.) ``RuntimeError`` if the process ends first or
        ``timeout`` s pass."""
        deadline = time.monotonic() + timeout
        before = time.time()
        while not self.listens(port):
            if not self.running() or time.monotonic() > deadline:
                raise RuntimeError(f"{self.name}: not listening on port {port}: "
                                   + " | ".join(self.text().strip().splitlines()[-3:]))
            before = time.time()
            time.sleep(0.01)
        return before


@dataclass
class SwarmLab:
    """The processes of one formation run in a lab network.

    Parameters
    ----------
    net : NetLab
        The namespaces; nodes are added here as processes need them (a robot's node is
        named after it, the operator's is ``ops``, routers are named by the caller).
    config_path : Path
        The formation config every process reads.
    out : Path
        Directory for ``run.mcap``, ``logs/``, ``secrets/`` and the analysis.
    duration : float, optional
        Run time (s) instead of the config's.
    secure : bool
        Per-process credentials and the router's ACL from ``swarm secrets`` (the default),
        or none.
    tls : bool
        With ``secure``: mutual TLS (``swarm secrets --tls``, ``tls/`` endpoints) instead of
        user/password over TCP.
    """

    net: NetLab
    config_path: Path
    out: Path
    duration: float | None = None
    secure: bool = True
    tls: bool = False
    procs: dict[str, Proc] = field(default_factory=dict)
    marks: list[tuple[str, float]] = field(default_factory=list)
    epoch: float | None = None

    def __post_init__(self) -> None:
        self.config = cfg.load_config(self.config_path)
        if self.duration is not None:
            self.config = cfg.with_overrides(self.config, duration=self.duration)
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "logs").mkdir(exist_ok=True)
        self.secrets_dir: Path | None = None
        self.routers: dict[str, str] = {}  # router name -> its node
        self.robot_router: dict[str, str] = {}  # robot id -> the router it connects to
        self.mesh: list[str] = []  # routers of a mesh, each with its own file

    # -- nodes and files --------------------------------------------------------------------
    def node(self, name: str):
        """Node ``name`` of the lab, added on first use."""
        return self.net.nodes.get(name) or self.net.add(name)

    @property
    def proto(self) -> str:
        """The link protocol of the lab's clients and routers by default."""
        return "tls" if self.tls else "tcp"

    def endpoint(self, router: str, proto: str | None = None) -> str:
        """Where clients reach router ``router``: its address on the bridge."""
        return f"{proto or self.proto}/{self.net.node(self.routers.get(router, router)).addr}" \
               f":{PORT}"

    def write_secrets(self, router: str = "router") -> Path:
        """``swarm secrets CONFIG --out out/secrets --router-host ADDR`` for ``router``'s
        address (its node is added if need be); returns the directory."""
        addr = self.node(router).addr
        self.secrets_dir = self.out / "secrets"
        self._swarm_here("secrets", str(self.config_path), "--out", str(self.secrets_dir),
                         "--router-host", addr, "--port", str(PORT), *self._tls_flag())
        return self.secrets_dir

    def write_mesh_secrets(self, routers: Sequence[str], out: str = "secrets") -> Path:
        """``swarm secrets CONFIG --out out/<out> --mesh NAME=ADDR:PORT ...`` for ``routers``
        (nodes added if need be), each connecting to those before it; returns the directory.
        Another ``out`` writes credentials of their own for the same names: an outsider's."""
        where = [a for r in routers for a in ("--mesh", f"{r}={self.node(r).addr}:{PORT}")]
        path = self.out / out
        self._swarm_here("secrets", str(self.config_path), "--out", str(path), *where,
                         *self._tls_flag())
        if out == "secrets":
            self.secrets_dir, self.mesh = path, list(routers)
        return path

    def _tls_flag(self) -> list[str]:
        return ["--tls"] if self.tls else []

    def _swarm_here(self, *args: str) -> str:
        proc = subprocess.run([sys.executable, "-m", "swarm", *args], capture_output=True,
                              text=True, timeout=120)
        if proc.returncode != 0:
            raise RuntimeError(f"swarm {args[0]}: exit {proc.returncode}: {proc.stderr.strip()}")
        return proc.stderr

    def _zenoh_file(self, credential: str, secrets: Path | None = None) -> list[str]:
        """``--zenoh-config`` of the credential file, if secure (the secrets written first)."""
        if not self.secure:
            return []
        if secrets is None and self.secrets_dir is None:
            self.write_secrets(next(iter(self.routers), "router"))
        return ["--zenoh-config", str((secrets or self.secrets_dir) / credential)]

    def _client(self, planned: plan.Process, router: str, proto: str | None = None,
                secrets: Path | None = None) -> list[str]:
        """A planned client's arguments, with its credential and ``router``'s endpoint."""
        return planned.argv([*self._zenoh_file(planned.credential, secrets),
                             "--connect", self.endpoint(router, proto)])

    def _spawn(self, name: str, node: str, role: str, args: Sequence[str],
               stdout: Path | None = None) -> Proc:
        self.node(node)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        log = self.out / "logs" / f"{name}.log"
        popen = self.net.spawn(node, [sys.executable, "-m", "swarm", *args], log, env, stdout)
        self.procs[name] = proc = Proc(name, node, popen, log, role, tuple(args))
        return proc

    # -- processes --------------------------------------------------------------------------
    def router(self, name: str = "router", connect: Sequence[str] = (),
               listen: Sequence[str] = (), zenoh_file: Path | None = None) -> Proc:
        """``swarm router`` in node ``name``, listening on every address of its namespace
        (``tcp/`` or ``tls/0.0.0.0:7447`` unless ``listen`` says otherwise) and connecting to
        the routers named in ``connect`` (a mesh). Secure: ``router.json5`` of ``swarm
        secrets``, ``router-<name>.json5`` of a mesh's, or ``zenoh_file``."""
        self.routers[name] = name
        self.node(name)
        planned = plan.router(f"router-{name}.json5") if name in self.mesh else plan.router()
        options = ["--zenoh-config", str(zenoh_file)] if zenoh_file else \
            self._zenoh_file(planned.credential)
        for e in listen or [f"{self.proto}/0.0.0.0:{PORT}"]:
            options += ["--listen", e]
        for other in connect:
            options += ["--connect", self.endpoint(other)]
        return self._spawn(name, name, planned.role, planned.argv(options))

    def restart_router(self, name: str = "router", down: float = 0.0,
                       how: int = signal.SIGKILL) -> Proc:
        """Kill router ``name`` with ``how`` (marked ``"<name> down"``), wait ``down`` s, and
        start it again with the same command (marked ``"<name> started"``, then ``"<name>
        up"`` at the last look before its port listened: a Python router takes a second or so to
        import)."""
        old = self.procs[name]
        os.killpg(old.popen.pid, how)
        old.popen.wait(10)
        self.mark(f"{name} down")
        time.sleep(down)
        self.procs[f"{name}-before-restart"] = old
        old.log = old.log.rename(old.log.with_name(f"{name}-before-restart.log"))
        proc = self._spawn(name, old.node, old.role, old.args)
        self.mark(f"{name} started")
        self.mark(f"{name} up", proc.wait_listening(PORT))
        return proc

    def robot(self, rid: str, router: str = "router", proto: str | None = None) -> Proc:
        """``swarm robot CONFIG --id rid`` in node ``rid``, a client of ``router``."""
        self.robot_router[rid] = router
        # --duration only if the lab's is not the file's.
        planned = plan.robot(self.config, rid, str(self.config_path),
                             self.config.duration if self.duration is not None else None)
        return self._spawn(rid, rid, planned.role, self._client(planned, router, proto))

    def robots(self, where: dict[str, str] | None = None,
               proto: dict[str, str] | None = None) -> list[Proc]:
        """Every robot of the config, each a client of ``where[id]`` (default ``"router"``),
        over ``proto[id]`` (default the lab's: ``tcp``, or ``tls``)."""
        where, proto = where or {}, proto or {}
        return [self.robot(r.id, where.get(r.id, "router"), proto.get(r.id))
                for r in self.config.robots]

    def recorder(self, router: str = "router", name: str = "recorder", node: str = OPS,
                 file: str = "run.mcap", secrets: Path | None = None) -> Proc:
        """``swarm record`` in ``node`` (the operator's), a client of ``router``, into
        ``out/<file>``. A second one (another ``name``, node and file) records what another
        router sees: across a partition each side has its own view. ``secrets``: a directory
        of credentials other than the lab's (an outsider's)."""
        planned = plan.recorder(self.config, str(self.config_path), str(self.out / file))
        return self._spawn(name, node, planned.role, self._client(planned, router,
                                                                  secrets=secrets))

    def start(self, router: str = "router", timeout: float = 120.0) -> float:
        """``swarm start`` in the operator's node: waits until every robot and the recorder
        are alive, sends the epoch; returns it (Unix s). ``RuntimeError`` with the logs'
        last lines if it fails or a process died first."""
        started = self.out / "logs" / "start.json"  # what swarm start --json prints
        planned = plan.starter(self.config, str(self.config_path))
        proc = self._spawn(planned.name, OPS, planned.role, [
            *self._client(planned, router), "--timeout", repr(timeout), "--json"],
            stdout=started)
        deadline = time.monotonic() + timeout + 30.0
        while proc.running() and time.monotonic() < deadline:
            dead = [p for p in self.procs.values() if p is not proc and not p.running()]
            if dead:
                raise RuntimeError(f"{dead[0].name} exited before the start: "
                                   + " | ".join(dead[0].text().strip().splitlines()[-3:]))
            time.sleep(0.05)
        if proc.running() or proc.popen.returncode != 0:
            raise RuntimeError("swarm start failed: "
                               + " | ".join(proc.text().strip().splitlines()[-3:]))
        self.epoch = float(json.loads(started.read_text())["epoch"])
        return self.epoch

    # -- the run ----------------------------------------------------------------------------
    def mark(self, what: str, at: float | None = None) -> float:
        """Note that ``what`` happened now (or at Unix time ``at``); returns that time."""
        when = time.time() if at is None else at
        self.marks.append((what, when))
        return when

    def at(self, what: str) -> float:
        """Run time (s) of the first mark called ``what``."""
        if self.epoch is None:
            raise RuntimeError("the run has no epoch yet")
        return next(w for m, w in self.marks if m == what) - self.epoch

    def sleep_until(self, t: float) -> None:
        """Sleep until run time ``t`` (s)."""
        if self.epoch is None:
            raise RuntimeError("the run has no epoch yet")
        time.sleep(max(0.0, self.epoch + t - time.time()))

    def robot_procs(self) -> list[Proc]:
        return [self.procs[r.id] for r in self.config.robots if r.id in self.procs]

    def wait(self, margin: float = 30.0) -> None:
        """Until every robot has ended (they stop by themselves at the run's duration), at
        most ``margin`` s past it; then stop the rest (:meth:`stop`)."""
        if self.epoch is not None:
            deadline = self.epoch + self.config.duration + margin
            while any(p.running() for p in self.robot_procs()) and time.time() < deadline:
                time.sleep(0.1)
        self.stop()

    def stop(self) -> None:
        """By the plan's stop groups: robots first, then the recorders and the starter (so they
        record to the end), then the routers; SIGINT to each process group, and SIGKILL for
        any that does not end within :data:`swarm.node.plan.STOP_GRACE` s."""
        groups = plan.stop_groups(self.procs.values())
        halt.halt([[p.popen for p in g] for g in groups], halt.to_group)

    def exits(self) -> dict[str, int | None]:
        """Exit code of every process (``None`` while running)."""
        return {n: p.popen.poll() for n, p in self.procs.items()}

    def analyze(self, name: str = "analysis", file: str = "run.mcap"):
        """``swarm analyze out/<file> --out out/<name>`` in this process (the same function
        the command runs), against the config file; returns the
        :class:`swarm.analysis.analyze.Analysis` (metrics document, trace, link reports)."""
        from rich.console import Console

        from swarm.analysis.analyze import analyze

        return analyze(self.out / file, cfg.load_config(self.config_path),
                       out=self.out / name, console=Console(stderr=True, quiet=True),
                       config_name=str(self.config_path), duration_hint=self.config.duration)
