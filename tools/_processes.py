"""Real ``swarm`` processes for a formation run through a live router on loopback (the tests
that run one, and the flood rig of :mod:`_flood`): each process started as a user would, with
its output in a file, and the usual set of them (a router, the recorder and every robot) in
one call."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import zenoh

ROOT = Path(__file__).resolve().parents[1]


class Procs:
    """Processes started as a user would, each with its output in a file."""

    def __init__(self, tmp: Path) -> None:
        self.tmp, self.procs = tmp, {}

    def start(self, name: str, *args: str) -> None:
        log = (self.tmp / f"{name}.log").open("w")
        env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
        self.procs[name] = subprocess.Popen(
            [sys.executable, "-m", "swarm", *args], stdout=log, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, cwd=ROOT, env=env)

    def formation(self, config_file: Path, formation: str, robots: Sequence[str], ep: str,
                  router_args: Sequence[str] = (), out: str = "run.mcap") -> None:
        """A router listening on ``ep`` (with ``router_args``), the recorder into
        ``tmp/out`` (with the config) and each of ``robots``, all its clients."""
        self.start("router", "router", "--listen", ep, *router_args)
        self.start("recorder", "record", "--formation", formation, "--connect", ep,
                   "--out", str(self.tmp / out), "--config", str(config_file))
        for rid in robots:
            self.start(rid, "robot", str(config_file), "--id", rid, "--connect", ep)

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text()

    def wait(self, name: str, timeout: float) -> int:
        """``name``'s exit code; one that has not exited in ``timeout`` s fails the test with
        the end of its output (where it stuck: a wedged teardown prints its stacks)."""
        try:
            return self.procs[name].wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{name} still running {timeout:g} s later; its output ends:\n"
                                 + self.log(name)[-4000:]) from None

    def stop(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.terminate()
        for p in self.procs.values():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def wait_alive(session: zenoh.Session, who: list[str], formation: str = "pair",
               timeout: float = 30.0) -> None:
    """Until every one of ``who`` has its liveliness token (``.recorder`` the recorder's)."""
    t0 = time.monotonic()
    alive: set[str] = set()
    while time.monotonic() - t0 < timeout:
        alive = {str(r.ok.key_expr).split("/")[2] for r in
                 session.liveliness().get(f"swarm/{formation}/*/alive", timeout=1.0) if r.ok}
        if set(who) <= alive:
            return
        time.sleep(0.1)
    raise AssertionError(f"not alive: {set(who) - alive}")
