"""docker-compose.yml: validated statically (no Docker engine here), and its commands run as
local processes with ``swarm router`` standing in for the Zenoh router image."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import yaml
import zenoh

from swarm import config as cfg
from swarm.cli import _parser
from swarm.net.session import free_port
from swarm.record.reader import read_run
from tests.conftest import ROOT

COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]
CHAIN5 = cfg.load_config(ROOT / "configs" / "chain5.toml")


def _interpolate(arg: str, env: dict[str, str]) -> str:
    """Compose's ``${VAR:-default}`` substitution."""
    return re.sub(r"\$\{(\w+):-([^}]*)\}", lambda m: env.get(m.group(1), m.group(2)), arg)


def test_router_is_the_official_image_with_our_config():
    router = SERVICES["router"]
    assert router["image"].startswith("eclipse/zenoh:")
    assert any("configs/zenoh/router.json5" in v for v in router["volumes"])
    conf = zenoh.Config.from_file(str(ROOT / "configs" / "zenoh" / "router.json5"))
    data = json.loads(conf.get_json("listen/endpoints"))
    assert any(e.endswith(":7447") for e in (data.get("router", data) if isinstance(data, dict)
                                             else data))
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


def test_one_container_per_robot_plus_recorder_and_starter():
    robots = {name for name, s in SERVICES.items() if s.get("command", [None])[0] == "robot"}
    assert robots == {r.id for r in CHAIN5.robots}
    for name in robots:
        cmd = SERVICES[name]["command"]
        assert cmd[:4] == ["robot", "configs/chain5.toml", "--id", name]
        assert "tcp/router:7447" in cmd
    assert SERVICES["recorder"]["command"][0] == "record"
    assert SERVICES["start"]["command"][0] == "start"


def test_every_swarm_command_parses():
    parser = _parser()
    for name, s in SERVICES.items():
        if name == "router":
            continue
        args = parser.parse_args([_interpolate(a, {}) for a in s["command"]])
        assert callable(args.func), name


def test_compose_commands_run_as_local_processes(tmp_path):
    """The same commands, with the router's address on loopback and a short duration."""
    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT), SWARM_DURATION="4")
    (tmp_path / "configs").symlink_to(ROOT / "configs")  # the volume mount of the compose file
    (tmp_path / "out").mkdir()
    procs: dict[str, subprocess.Popen] = {}

    def spawn(name: str, args: list[str]) -> None:
        args = [_interpolate(a, env).replace("tcp/router:7447", f"tcp/127.0.0.1:{port}")
                for a in args]
        log = (tmp_path / f"{name}.log").open("w")
        procs[name] = subprocess.Popen([sys.executable, "-m", "swarm", *args], cwd=tmp_path,
                                       env=env, stdout=log, stderr=subprocess.STDOUT)
        log.close()

    def output(name: str) -> str:
        return (tmp_path / f"{name}.log").read_text()

    try:
        spawn("router", ["router", "--listen", f"tcp/127.0.0.1:{port}"])
        time.sleep(1.0)
        for name, s in SERVICES.items():
            if name != "router":
                spawn(name, s["command"])
        assert procs["start"].wait(90) == 0, output("start")
        for r in CHAIN5.robots:
            assert procs[r.id].wait(60) == 0, output(r.id)
        procs["recorder"].send_signal(signal.SIGINT)
        assert procs["recorder"].wait(30) == 0
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(10)
    run = read_run(tmp_path / "out" / "compose" / "run.mcap")
    assert not run.truncated
    for r in CHAIN5.robots:
        assert len(run.states[r.id].t) >= 0.9 * 4 * CHAIN5.rate, r.id
    r = subprocess.run([sys.executable, "-m", "swarm", "analyze",
                        str(tmp_path / "out" / "compose" / "run.mcap"), "--json"],
                       capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert not doc["diverged"] and len(doc["links"]) == 4
