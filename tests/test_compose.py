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

import pytest
import yaml

from swarm import config as cfg
from swarm.cli import parser as _parser
from swarm.net.session import free_port
from swarm.record.reader import read_run
from tests.conftest import ROOT

COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]
CHAIN5 = cfg.load_config(ROOT / "configs" / "chain5.toml")


def _interpolate(arg: str, env: dict[str, str]) -> str:
    """Compose's ``${VAR:-default}`` substitution."""
    return re.sub(r"\$\{(\w+):-([^}]*)\}", lambda m: env.get(m.group(1), m.group(2)), arg)


SECRETS = "./out/secrets/chain5"  # where the header's `swarm secrets` writes, on the host


def _secrets_command() -> list[str]:
    """The ``swarm secrets`` command of the file's header comment, as arguments."""
    header = (ROOT / "docker-compose.yml").read_text().split("\nx-swarm")[0]
    m = re.search(r"swarm (secrets .*?)\n#\s*SWARM_DURATION", header, re.S)
    assert m, "the header shows no swarm secrets command"
    return [a for a in m.group(1).replace("\\\n#", " ").split() if a]


def test_router_is_the_official_image_with_the_generated_secrets():
    router = SERVICES["router"]
    assert router["image"].startswith("eclipse/zenoh:")
    assert router["command"] == ["-c", "/secrets/router.json5"]
    assert sorted(router["volumes"]) == [f"{SECRETS}/router.json5:/secrets/router.json5:ro",
                                         f"{SECRETS}/users.txt:/secrets/users.txt:ro"]
    cmd = _secrets_command()
    assert cmd[:4] == ["secrets", "configs/chain5.toml", "--out", SECRETS.removeprefix("./")]
    assert cmd[cmd.index("--router-host") + 1] == "router"
    assert cmd[cmd.index("--files-at") + 1] == "/secrets"


def test_no_port_is_published_and_each_service_sees_only_its_own_credential():
    for name, s in SERVICES.items():
        assert "ports" not in s, name
        if name == "router":
            continue
        mine = [v for v in s["volumes"] if v.startswith(SECRETS)]
        assert mine == [f"{SECRETS}/{name}.json5:/secrets/{name}.json5:ro"], name
        assert "./out:/app/out" not in s["volumes"], name  # out/secrets must stay out of sight
    assert SERVICES["recorder"]["command"][
        SERVICES["recorder"]["command"].index("--zenoh-config") + 1] == "/secrets/recorder.json5"


def test_one_container_per_robot_plus_recorder_and_starter():
    robots = {name for name, s in SERVICES.items() if s.get("command", [None])[0] == "robot"}
    assert robots == {r.id for r in CHAIN5.robots}
    for name in robots:
        cmd = SERVICES[name]["command"]
        assert cmd[:6] == ["robot", "configs/chain5.toml", "--id", name,
                           "--zenoh-config", f"/secrets/{name}.json5"]
    assert SERVICES["recorder"]["command"][0] == "record"
    assert SERVICES["start"]["command"][0] == "start"


def test_the_starter_starts_as_launch_does():
    """No option of its own: the start protocol's timeout and resend window, as launch's."""
    from swarm.node.start import ALIVE_TIMEOUT, RESEND_UNTIL

    start = SERVICES["start"]
    assert start["command"][:2] == ["start", "configs/chain5.toml"]
    assert not {"--timeout", "--no-recorder"} & set(start["command"])
    assert start["restart"] == "no"  # it exits once the window is over
    header = (ROOT / "docker-compose.yml").read_text().split("\nx-swarm")[0]
    said = " ".join(line.lstrip("# ") for line in header.splitlines())
    assert f"waits up to {ALIVE_TIMEOUT:g} s" in said
    assert f"repeats the epoch until {RESEND_UNTIL:g} s after it" in said


def test_every_swarm_command_parses():
    parser = _parser()
    for name, s in SERVICES.items():
        if name == "router":
            continue
        args = parser.parse_args([_interpolate(a, {}) for a in s["command"]])
        assert callable(args.func), name


@pytest.mark.slow
def test_compose_commands_run_as_local_processes(tmp_path):
    """The same commands with secrets made by the header's ``swarm secrets`` (router on
    loopback, the /secrets mounts mapped to the local directory) and a short duration."""
    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT), SWARM_DURATION="4")
    (tmp_path / "configs").symlink_to(ROOT / "configs")  # the volume mount of the compose file
    secrets = tmp_path / "secrets"
    cmd = _secrets_command()
    cmd[cmd.index("--out") + 1] = str(secrets)
    cmd[cmd.index("--router-host") + 1] = "127.0.0.1"
    cmd[cmd.index("--files-at") + 1] = str(secrets)
    made = subprocess.run([sys.executable, "-m", "swarm", *cmd, "--port", str(port)],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    procs: dict[str, subprocess.Popen] = {}

    def spawn(name: str, args: list[str]) -> None:
        args = [_interpolate(a, env).replace("/secrets/", f"{secrets}/") for a in args]
        log = (tmp_path / f"{name}.log").open("w")
        procs[name] = subprocess.Popen([sys.executable, "-m", "swarm", *args], cwd=tmp_path,
                                       env=env, stdout=log, stderr=subprocess.STDOUT)
        log.close()

    def output(name: str) -> str:
        return (tmp_path / f"{name}.log").read_text()

    try:
        spawn("router", ["router", "--zenoh-config", "/secrets/router.json5"])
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
