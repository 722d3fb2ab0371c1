"""docker-compose.yml: written by ``swarm compose``, validated statically, and its commands run
as local processes with ``swarm router`` standing in for the Zenoh router image. (It runs in
real containers in tests/test_containers.py, through tools/compose-check.)"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
from importlib.metadata import version

import pytest
import yaml

from swarm import config as cfg
from swarm.cli import parser as _parser
from swarm.net.session import free_port
from swarm.node import compose
from swarm.node.start import ALIVE_TIMEOUT, RESEND_UNTIL
from swarm.record.reader import read_run
from tests.conftest import ROOT, run_swarm

TEXT = (ROOT / "docker-compose.yml").read_text()
COMPOSE = yaml.safe_load(TEXT)
SERVICES = COMPOSE["services"]
CHAIN5 = cfg.load_config(ROOT / "configs" / "chain5.toml")
SECRETS = "./out/secrets/chain5"  # where the header's `swarm secrets` writes, on the host
USER = "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
CLIENTS = [*(r.id for r in CHAIN5.robots), "recorder", "start"]


def _interpolate(arg: str, env: dict[str, str]) -> str:
    """Compose's ``${VAR:-default}`` substitution."""
    return re.sub(r"\$\{(\w+):-([^}]*)\}", lambda m: env.get(m.group(1), m.group(2)), arg)


def _header(text: str = TEXT) -> str:
    """The header comment as one line of words."""
    lines = text.split("\nservices:")[0].splitlines()
    return " ".join(line.lstrip("# ") for line in lines).replace("\\ ", "")


def _secrets_command(text: str = TEXT) -> list[str]:
    """The ``swarm secrets`` command of a compose file's header comment, as arguments."""
    m = re.search(r"swarm (secrets .*?) mkdir", _header(text))
    assert m, "the header shows no swarm secrets command"
    return m.group(1).split()


def test_the_shipped_file_is_swarm_compose_of_chain5():
    r = run_swarm("compose", "configs/chain5.toml")
    assert r.returncode == 0, r.stderr
    assert r.stdout == TEXT, "docker-compose.yml is stale: swarm compose configs/chain5.toml " \
                             "--out docker-compose.yml"


def test_router_is_the_official_image_of_the_pinned_zenoh_with_the_generated_secrets():
    router = SERVICES["router"]
    assert router["image"] == compose.ROUTER_IMAGE
    tag = router["image"].split(":")[1]
    pins = dict(line.split("==") for line in (ROOT / "constraints.txt").read_text().splitlines()
                if "==" in line)
    assert pins["eclipse-zenoh"] == tag == version("eclipse-zenoh")
    assert router["command"] == ["/zenohd", "-c", "/secrets/router.json5"]
    assert sorted(router["volumes"]) == [f"{SECRETS}/router.json5:/secrets/router.json5:ro",
                                         f"{SECRETS}/users.txt:/secrets/users.txt:ro"]
    cmd = _secrets_command()
    assert cmd[:4] == ["secrets", "configs/chain5.toml", "--out", SECRETS.removeprefix("./")]
    assert cmd[cmd.index("--router-host") + 1] == "router"
    assert cmd[cmd.index("--files-at") + 1] == "/secrets"


def test_no_port_is_published_and_each_service_sees_only_its_own_credential():
    for name, s in SERVICES.items():
        assert "ports" not in s, name
        mine = [v for v in s["volumes"] if v.startswith(SECRETS)]
        if name == "router":
            continue
        expect = [] if name == "analyze" else [f"{SECRETS}/{name}.json5:/secrets/{name}.json5:ro"]
        assert mine == expect, name
        assert not any(v.startswith(("./out:", "./out/secrets:")) for v in s["volumes"]), name
    rec = SERVICES["recorder"]["command"]
    assert rec[rec.index("--zenoh-config") + 1] == "/secrets/recorder.json5"


def test_one_container_per_robot_plus_recorder_starter_and_analysis():
    robots = {name for name, s in SERVICES.items() if s["command"][0] == "robot"}
    assert robots == {r.id for r in CHAIN5.robots}
    for name in robots:
        cmd = SERVICES[name]["command"]
        assert cmd == ["robot", "configs/chain5.toml", "--id", name,
                       "--zenoh-config", f"/secrets/{name}.json5"]  # the config's duration
    assert SERVICES["recorder"]["command"][0] == "record"
    assert SERVICES["start"]["command"][0] == "start"
    assert SERVICES["analyze"]["command"][:2] == ["analyze", "out/compose/run.mcap"]
    assert set(SERVICES) == {"router", *CLIENTS, "analyze"}


def test_the_starter_starts_as_launch_does():
    """No option of its own: the start protocol's timeout and resend window, as launch's."""
    start = SERVICES["start"]
    assert start["command"][:2] == ["start", "configs/chain5.toml"]
    assert not {"--timeout", "--no-recorder"} & set(start["command"])
    assert start["restart"] == "no"  # it exits once the window is over
    said = _header()
    assert f"waits up to {ALIVE_TIMEOUT:g} s" in said
    assert f"repeats the epoch until {RESEND_UNTIL:g} s after it" in said


def test_every_service_runs_as_the_invoking_user_on_one_image():
    for name, s in SERVICES.items():
        assert s["user"] == USER, name
        if name != "router":
            assert s["image"] == compose.IMAGE and s["build"] == ".", name
    assert "SWARM_UID=$(id -u) SWARM_GID=$(id -g) docker compose up" in _header()
    # the image's own user, for docker run without compose
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert "USER 10001:10001" in dockerfile and "constraints.txt" in dockerfile


def test_healthchecks_and_the_order_they_give():
    def cond(name: str) -> dict[str, str]:
        return {k: v["condition"] for k, v in SERVICES[name]["depends_on"].items()}

    assert "healthcheck" in SERVICES["router"]
    for name in ["recorder", *(r.id for r in CHAIN5.robots)]:
        assert SERVICES[name]["healthcheck"]["test"] == SERVICES["recorder"]["healthcheck"]["test"]
        assert cond(name) == {"router": "service_healthy"}
    assert cond("start") == {n: "service_healthy" for n in CLIENTS if n != "start"}
    assert cond("analyze") == {"recorder": "service_completed_successfully"}
    assert SERVICES["recorder"]["stop_signal"] == "SIGINT"


def test_the_run_ends_by_itself_and_the_duration_reaches_every_service(tmp_path):
    """``--duration``: a config file with it beside the compose file, which every service reads
    (and the recorder records); the recorder stops after it; no SWARM_DURATION any more."""
    assert "SWARM_DURATION" not in TEXT
    rec = SERVICES["recorder"]["command"]
    assert float(rec[rec.index("--until") + 1]) == CHAIN5.duration + compose.RECORD_MARGIN
    assert float(rec[rec.index("--duration") + 1]) == CHAIN5.duration + compose.RECORD_BOUND
    out = tmp_path / "deploy" / "docker-compose.yml"
    r = run_swarm("compose", "configs/chain5.toml", "--duration", "7", "--out", str(out))
    assert r.returncode == 0, r.stderr
    written = out.parent / "chain5-7s.toml"
    run_config = cfg.load_config(written)
    assert run_config == cfg.with_overrides(CHAIN5, duration=7.0)
    text = out.read_text()
    services = yaml.safe_load(text)["services"]
    for name, s in services.items():
        mounts = [v for v in s["volumes"] if v.endswith(":/app/configs/chain5.toml:ro")]
        assert mounts == ([] if name in ("router", "analyze") else
                          ["./chain5-7s.toml:/app/configs/chain5.toml:ro"]), name
    rec = services["recorder"]["command"]
    assert rec[rec.index("--config") + 1] == "configs/chain5.toml"  # the recorded config
    assert float(rec[rec.index("--until") + 1]) == 7 + compose.RECORD_MARGIN
    assert "after 7 s of run" in _header(text)
    host = services["r1"]["volumes"][1].split(":")[0]  # relative to the compose file
    assert (out.parent / host).resolve() == ROOT / "out" / "secrets" / "chain5" / "r1.json5"
    assert (out.parent / services["r1"]["build"]).resolve() == ROOT
    # the same duration as the config's: no second file
    r = run_swarm("compose", "configs/chain5.toml", "--duration", "60")
    assert r.returncode == 0 and r.stdout == TEXT


@pytest.mark.parametrize("path", sorted((ROOT / "configs").rglob("*.toml")),
                         ids=lambda p: p.stem)
def test_any_formation_gets_its_compose_file(path):
    formation = cfg.load_config(path)
    r = run_swarm("compose", str(path.relative_to(ROOT)))
    assert r.returncode == 0, r.stderr
    services = yaml.safe_load(r.stdout)["services"]
    assert set(services) == {"router", "recorder", "start", "analyze",
                             *(x.id for x in formation.robots)}
    start = services["start"]["depends_on"]
    assert set(start) == {"recorder", *(x.id for x in formation.robots)}
    for x in formation.robots:
        assert services[x.id]["command"][:4] == ["robot", f"configs/{formation.name}.toml",
                                                 "--id", x.id]


def test_compose_command_errors():
    r = run_swarm("compose", "configs/chain5.toml", "--duration", "7")
    assert r.returncode == 2 and "needs --out" in r.stderr and r.stderr.count("\n") == 1
    r = run_swarm("compose", "configs/nope.toml")
    assert r.returncode == 2 and "nope.toml" in r.stderr
    r = run_swarm("compose", "configs/chain5.toml", "--out", "configs")
    assert r.returncode == 2 and "is a directory" in r.stderr


def test_tls_mounts_each_party_its_key_and_the_ca():
    r = run_swarm("compose", "configs/chain5.toml", "--tls")
    services = yaml.safe_load(r.stdout)["services"]
    assert sorted(v.split(":")[1] for v in services["r2"]["volumes"][1:]) == [
        "/secrets/ca.pem", "/secrets/r2.json5", "/secrets/r2.key", "/secrets/r2.pem"]
    assert "/secrets/users.txt" not in str(services["router"]["volumes"])
    assert "--tls" in _secrets_command(r.stdout)


def test_the_local_router_override_runs_swarm_router_on_the_same_secrets():
    override = yaml.safe_load((ROOT / "docker-compose.local-router.yml").read_text())
    router = override["services"]["router"]
    assert set(override["services"]) == {"router"}
    assert router["image"] == compose.IMAGE
    assert router["command"][0] == "swarm"
    args = _parser().parse_args(router["command"][1:])
    assert args.command == "router" and args.zenoh_config == "/secrets/router.json5"


def test_every_swarm_command_parses():
    parser = _parser()
    for name, s in SERVICES.items():
        if name == "router":
            continue
        args = parser.parse_args([_interpolate(a, {}) for a in s["command"]])
        assert callable(args.func), name


@pytest.mark.parametrize("doc", [
    {"a": {"b": ["x", "yes", "no", "1.5", "2", "a: b", "#c", "$x", "", "true", "-c", "~"]}},
    {"s": {"t": {"u": "line one\n  two $$x\n", "v": ["sh", "-c", "a\nb"], "w": {}}}},
    {"k": [1, 2.5, True, None, "x y"], "l": "plain/path:ro", "m": "2s", "n": "."},
    {"long": {"c": [f"argument-{i}" for i in range(40)]}, "volumes": ["./a:/b:ro", "./c:/d"]},
])
def test_the_yaml_emitter_reads_back(doc):
    text = compose.dump(doc)
    assert yaml.safe_load(text) == doc
    assert all(len(line) <= compose.WIDTH for line in text.splitlines())


# The router image is Alpine (busybox's sh and grep); the swarm image is Debian (dash, GNU grep).
SHELLS = [pytest.param(["/bin/sh"], id="sh"), pytest.param(
    ["busybox", "sh"], id="busybox", marks=pytest.mark.skipif(
        shutil.which("busybox") is None,
        reason="no busybox here (tools/test --system installs it)"))]


def _grep(pattern: list[str], shell: list[str]) -> bool:
    """Run a compose healthcheck's ``grep`` on this machine's /proc/net/tcp."""
    assert pattern[0] == "CMD" and pattern[1] == "grep"
    grep = ["busybox", "grep"] if shell[0] == "busybox" else ["grep"]
    return subprocess.run([*grep, *pattern[2:]]).returncode == 0


@pytest.mark.parametrize("shell", SHELLS)
def test_healthchecks_see_a_listener_and_a_connected_client(shell):
    port = free_port()
    with socket.create_server(("127.0.0.1", port)) as server:
        assert _grep(compose._listening(port), shell)
        assert not _grep(compose._connected(port), shell)
        with socket.create_connection(("127.0.0.1", port)):
            conn, _ = server.accept()
            assert _grep(compose._connected(port), shell)
            conn.close()
    assert not _grep(compose._listening(port), shell)


def _router_script(port: int, wait: int = 60) -> str:
    """The router entrypoint of the compose file for ``port``, as sh runs it (``$$`` read)."""
    services = compose.services(CHAIN5, compose.Layout(config="c.toml", secrets="s",
                                                       port=port))
    script = services["router"]["entrypoint"][2].replace("$$", "$")
    return script.replace(f"-ge {compose.ROUTER_WAIT} ]", f"-ge {wait} ]")


LISTEN = "import socket, sys, time; s = socket.create_server(('127.0.0.1', int(sys.argv[1]))); " \
         "c = [s.accept() for _ in range(1)]; time.sleep(600)"


@pytest.mark.slow  # about 5 s: ROUTER_IDLE of them waiting for the router to stop
@pytest.mark.parametrize("shell", SHELLS)
def test_the_router_entrypoint_stops_the_router_once_its_clients_have_left(shell):
    port = free_port()
    proc = subprocess.Popen([*shell, "-c", _router_script(port), "router", sys.executable,
                             "-c", LISTEN, str(port)], stdout=subprocess.PIPE, text=True)
    try:
        for _ in range(100):
            try:
                client = socket.create_connection(("127.0.0.1", port))
                break
            except OSError:
                time.sleep(0.05)
        time.sleep(1.5)
        assert proc.poll() is None  # a client is connected: the router stays
        client.close()
        assert proc.wait(compose.ROUTER_IDLE + 4) == 0
        assert "every client has left" in proc.stdout.read()
    finally:
        proc.kill()


@pytest.mark.parametrize("shell", SHELLS)
def test_the_router_entrypoint_gives_up_without_clients_and_passes_the_exit_code_on(shell):
    port = free_port()
    proc = subprocess.run([*shell, "-c", _router_script(port, wait=1), "router",
                           sys.executable, "-c", LISTEN, str(port)],
                          capture_output=True, text=True, timeout=20)
    assert proc.returncode != 0 and "no client" in proc.stdout
    proc = subprocess.run([*shell, "-c", _router_script(port), "router", "sh", "-c",
                           "exit 3"], capture_output=True, text=True, timeout=20)
    assert proc.returncode == 3


@pytest.mark.slow
def test_compose_commands_run_as_local_processes(tmp_path):
    """The commands of a compose file written by ``swarm compose --duration 4``, with secrets
    made by its header's ``swarm secrets`` (router on loopback, /secrets mapped to the local
    directory, /app to a directory laid out as the mounts lay it out), then the analysis."""
    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    deploy = tmp_path / "deploy"
    r = run_swarm("compose", "configs/chain5.toml", "--duration", "4", "--out",
                  str(deploy / "docker-compose.yml"))
    assert r.returncode == 0, r.stderr
    text = (deploy / "docker-compose.yml").read_text()
    services = yaml.safe_load(text)["services"]
    app = tmp_path / "app"
    (app / "configs").mkdir(parents=True)
    (app / "configs" / "chain5.toml").symlink_to(deploy / "chain5-4s.toml")  # the mounts
    (app / "out" / "compose").mkdir(parents=True)
    secrets = tmp_path / "secrets"
    cmd = _secrets_command(text)
    cmd[cmd.index("--out") + 1] = str(secrets)
    cmd[cmd.index("--router-host") + 1] = "127.0.0.1"
    cmd[cmd.index("--files-at") + 1] = str(secrets)
    # The header's command names the config relative to the compose file: run it from there.
    made = subprocess.run([sys.executable, "-m", "swarm", *cmd, "--port", str(port)],
                          cwd=deploy, env=env, capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    procs: dict[str, subprocess.Popen] = {}

    def spawn(name: str, args: list[str]) -> None:
        args = [_interpolate(a, env).replace("/secrets/", f"{secrets}/") for a in args]
        log = (tmp_path / f"{name}.log").open("w")
        procs[name] = subprocess.Popen([sys.executable, "-m", "swarm", *args], cwd=app,
                                       env=env, stdout=log, stderr=subprocess.STDOUT)
        log.close()

    def output(name: str) -> str:
        return (tmp_path / f"{name}.log").read_text()

    try:
        spawn("router", ["router", "--zenoh-config", "/secrets/router.json5"])
        time.sleep(1.0)
        for name, s in services.items():
            if name not in ("router", "analyze"):
                spawn(name, s["command"])
        assert procs["start"].wait(90) == 0, output("start")
        for r in CHAIN5.robots:
            assert procs[r.id].wait(60) == 0, output(r.id)
        # The recorder ends by itself, RECORD_MARGIN s of run time after the run's end.
        assert procs["recorder"].wait(30) == 0, output("recorder")
        spawn("analyze", services["analyze"]["command"])
        assert procs["analyze"].wait(120) == 0, output("analyze")
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(10)
    mcap = app / "out" / "compose" / "run.mcap"
    run = read_run(mcap)
    assert not run.truncated
    for r in CHAIN5.robots:
        # Every state each robot published, once: its ticks run, which with the slots it
        # missed (what a busy machine cost it) make the whole 4 s.
        seq, tel = run.states[r.id].seq, run.telemetry[r.id]
        assert sorted(seq) == list(range(len(seq))), r.id
        assert len(seq) + tel.missed[-1] >= 4 * CHAIN5.rate, (r.id, len(seq), tel.missed[-1])
    doc = json.loads((app / "out" / "compose" / "summary.json").read_text())
    assert doc["duration"] == 4 and not doc["diverged"] and len(doc["links"]) == 4
    assert (app / "out" / "compose" / "report.md").exists()
