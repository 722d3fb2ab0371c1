"""A formation as containers: the docker compose file of one run (``swarm compose``).

One container per robot, the recorder, the starter (``swarm start``: the start protocol of
:mod:`swarm.node.start`, as ``swarm launch`` runs it), the analysis of the recording, and the
official Zenoh router image; each process mounts only its own credential from ``swarm
secrets`` (docs/security.md) and runs as the invoking user (``SWARM_UID``/``SWARM_GID``), so
the recording and the analysis it writes are that user's files. No port is published.

The run ends by itself: the robots stop after the config's duration, the starter 2 s after
the epoch, the recorder :data:`RECORD_MARGIN` s after the run's end (its file closed), the
analysis once the recorder has exited successfully, and the router once its last client has
left (:data:`ROUTER_SCRIPT`). So ``docker compose up`` returns, with the analysis written.

One duration: the config file that every service reads (robots, recorder, the recorded
config); ``duration`` other than the config's is written into a config file of its own beside
the compose file (:func:`effective_config`).

Pure text, no Zenoh: the YAML is written by :func:`dump`, a small emitter for the few shapes a
compose file needs (mappings, lists, scalars, literal blocks).
"""

from __future__ import annotations

import json
import re
import textwrap
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from swarm import __version__
from swarm import config as cfg
from swarm.net.acl import RECORDER, ROUTER
from swarm.node import plan
from swarm.node.start import ALIVE_TIMEOUT, RESEND_UNTIL

IMAGE = f"swarm:{__version__}"
# The production router: the official image of the Zenoh that constraints.txt pins for the
# clients (a test holds them equal).
ROUTER_IMAGE = "eclipse/zenoh:1.10.2"
ANALYZE = "analyze"
# The recorder stops RECORD_MARGIN s of run time after the run's end (its --until counts from
# the epoch, however long the start took): the starter's last repeat is 2 s after the epoch,
# the robots' last states arrive within milliseconds of the end. Its --duration, counted from
# its own start, only bounds a run that never starts: the starter's wait and the run, and more.
RECORD_MARGIN = 2.0  # s
RECORD_BOUND = ALIVE_TIMEOUT + 60.0  # s beyond the duration
ROUTER_IDLE = 3  # s with no client connected, after one has been, before the router stops
ROUTER_WAIT = int(ALIVE_TIMEOUT + 60)  # s the router waits for its first client
USER = "${SWARM_UID:-1000}:${SWARM_GID:-1000}"
WIDTH = 100  # of the compose file's lines, where it can
HEALTH = {"interval": "2s", "timeout": "2s", "retries": 3, "start_period": "30s"}

# The router's entrypoint (sh, busybox's in the official image): runs the router command and
# stops it once every client has gone (no established TCP connection on the router's port for
# ROUTER_IDLE s after at least one), or if none came within ROUTER_WAIT s. Exit 0 when it
# stopped the router itself. @PORT@ is the port in hex, as /proc/net/tcp writes it.
ROUTER_SCRIPT = """\
"$@" &
pid=$!
trap 'kill -TERM $pid 2>/dev/null' INT TERM
seen=0; idle=0; waited=0; done=0
while kill -0 $pid 2>/dev/null; do
  n=$(cat /proc/net/tcp /proc/net/tcp6 2>/dev/null | grep -cE ':@PORT@ [0-9A-F]+:[0-9A-F]+ 01 ')
  if [ "$n" -gt 0 ]; then seen=1; idle=0
  elif [ $seen = 1 ]; then idle=$((idle + 1))
  else waited=$((waited + 1))
  fi
  if [ $done = 0 ] && { [ $idle -ge @IDLE@ ] || [ $waited -ge @WAIT@ ]; }; then
    if [ $seen = 1 ]; then echo "router: every client has left; stopping"
    else echo "router: no client in @WAIT@ s; stopping"; fi
    done=1; kill -TERM $pid
  fi
  sleep 1
done
wait $pid; code=$?
[ $done = 1 ] && [ $seen = 1 ] && exit 0
exit $code
"""


@dataclass(frozen=True)
class Layout:
    """Where things are, as paths relative to the compose file's directory (or absolute).

    ``config``: the formation config the services read; ``secrets``: the directory ``swarm
    secrets`` wrote (with ``--router-host router --files-at /secrets``); ``out``: the directory
    the recording and the analysis go to (it must exist, owned by the invoking user); ``context``:
    the Docker build context (the repository, with the Dockerfile).
    """

    config: str
    secrets: str
    out: str = "out/compose"
    context: str = "."
    tls: bool = False
    port: int = 7447


def _host(path: str) -> str:
    """A bind mount's host path: compose reads a bare name as a named volume."""
    return path if path.startswith(("/", "./", "../")) or path in (".", "..") else f"./{path}"


def _listening(port: int) -> list[str]:
    return ["CMD", "grep", "-qsE", f":{port:04X} [0-9A-F]+:0000 0A", "/proc/net/tcp",
            "/proc/net/tcp6"]


def _connected(port: int) -> list[str]:
    return ["CMD", "grep", "-qsE", f" [0-9A-F]+:{port:04X} 01 ", "/proc/net/tcp",
            "/proc/net/tcp6"]


def _credentials(layout: Layout, proc: plan.Process) -> list[str]:
    """The bind mounts of one process's own secrets, read-only."""
    files = [proc.credential]
    if layout.tls:
        name = proc.credential.removesuffix(".json5")
        files += ["ca.pem", f"{name}.key", f"{name}.pem"]
    elif proc.role == plan.ROUTER_ROLE:
        files += ["users.txt"]
    return [f"{_host(layout.secrets)}/{f}:/secrets/{f}:ro" for f in files]


def inside(config: cfg.Config) -> str:
    """Where the services see the config file (relative to the image's /app)."""
    return f"configs/{config.name}.toml"


def services(config: cfg.Config, layout: Layout) -> dict[str, Any]:
    """The ``services`` mapping of the compose file of ``config``: the run's process plan
    (:mod:`swarm.node.plan`), one service each, then the analysis."""
    conf = inside(config)
    config_mount = f"{_host(layout.config)}:/app/{conf}:ro"
    out_mount = f"{_host(layout.out)}:/app/out/compose"
    record = "out/compose/run.mcap"
    # Up, for a router: it listens; for a client: it is connected to the router.
    health = {"test": _connected(layout.port), **HEALTH}

    def swarm(command: list[str], volumes: list[str], depends: dict[str, str],
              **extra: Any) -> dict[str, Any]:
        return {"build": layout.context, "image": IMAGE, "user": USER, "command": command,
                "volumes": volumes,
                "depends_on": {s: {"condition": c} for s, c in depends.items()}, **extra}

    out: dict[str, Any] = {}
    run = plan.plan(config, conf, record, record_until=config.duration + RECORD_MARGIN,
                    record_bound=config.duration + RECORD_BOUND)
    for proc in run:
        if proc.role == plan.ROUTER_ROLE:
            out[proc.name] = _router(layout, proc)
            continue
        command = proc.argv(["--zenoh-config", f"/secrets/{proc.credential}"])
        mounts = [config_mount, *([out_mount] if proc.role == plan.RECORDER_ROLE else []),
                  *_credentials(layout, proc)]
        up = {w: "service_healthy" for w in proc.waits_for}
        # Nobody waits for the starter to be up; it ends once its window is closed.
        extra = {"restart": "no"} if proc.role == plan.STARTER_ROLE else {"healthcheck": health}
        out[proc.name] = swarm(command, mounts, up, **extra, stop_signal="SIGINT")
    out[ANALYZE] = swarm(
        ["analyze", record, "--out", "out/compose", "--quiet"], [out_mount],
        {RECORDER: "service_completed_successfully"}, restart="no")
    return out


def _router(layout: Layout, proc: plan.Process) -> dict[str, Any]:
    """The router's service: the official image, stopped once its last client has gone."""
    script = ROUTER_SCRIPT.replace("@PORT@", f"{layout.port:04X}").replace(
        "@IDLE@", str(ROUTER_IDLE)).replace("@WAIT@", str(ROUTER_WAIT))
    return {
        "image": ROUTER_IMAGE, "user": USER,
        "entrypoint": ["/bin/sh", "-c", script.replace("$", "$$"), proc.name],
        "command": ["/zenohd", "-c", f"/secrets/{proc.credential}"],
        "volumes": _credentials(layout, proc),
        "healthcheck": {"test": _listening(layout.port), **HEALTH},
    }


def secrets_command(config_path: str, layout: Layout) -> str:
    """The ``swarm secrets`` command that writes what the compose file mounts."""
    port = "" if layout.port == 7447 else f" --port {layout.port}"
    return (f"swarm secrets {config_path} --out {layout.secrets} --router-host {ROUTER} "
            f"--files-at /secrets{port}{' --tls' if layout.tls else ''}")


def compose_file(config: cfg.Config, config_path: str, layout: Layout, made_by: str) -> str:
    """The compose file of ``config`` (YAML text with its header comment).

    ``config_path``: the formation's config as the user names it (for the header's commands);
    ``made_by``: the ``swarm compose`` command that writes this file (said in the header).
    """
    o = layout.out
    header = f"""\
{config.name} as a distributed swarm, one container per robot. Written by

  {made_by} --out FILE

Do not edit: change the config or the options and write it again. Paths and commands are
relative to this file's directory.

The official Zenoh router image, the robots, the recorder, `swarm start`, which sends the run's
epoch once every robot and the recorder are alive, and `swarm analyze`. The starter starts the
run as `swarm launch` does (swarm/node/start.py, the same waiting and resend constants): it
waits up to {ALIVE_TIMEOUT:g} s for every liveliness token, repeats the epoch until
{RESEND_UNTIL:g} s after it, then exits. Multicast scouting is off; everything connects to the
router by name.

Run it (secure by default, docs/security.md: write the formation's secrets once, again to
rotate them; the output directory must exist and be yours):

  {secrets_command(config_path, layout)}
  mkdir -p {o}
  SWARM_UID=$(id -u) SWARM_GID=$(id -g) docker compose up --build

It ends by itself after {config.duration:g} s of run (the duration of {layout.config}, which every
service reads): the robots stop, the recorder closes {o}/run.mcap {RECORD_MARGIN:g} s after the
run, the analysis writes {o}/summary.json, report.md and plots, and the router stops once
its last client has left. The processes run as SWARM_UID:SWARM_GID (default 1000:1000), so
the files are yours and each container can read its own 0600 credential. To look again:

  swarm analyze {o}/run.mcap

Each service mounts only its own credential (the router's access control lets robot X put
only X's state and telemetry and declare only X's token, only `start` put the start signal,
the recorder only listen). No port is published: the router is reachable only on this
compose network; to reach it from this machine (loopback only), give the router service

  ports: ["127.0.0.1:{layout.port}:{layout.port}"]

Healthchecks: the router listens on its port, each client is connected to it.
"""
    doc = {"services": services(config, layout)}
    comment = "".join(f"# {line}".rstrip() + "\n" for line in _wrap(header))
    return comment + "\n" + dump(doc)


def _wrap(text: str, width: int = WIDTH - 6) -> list[str]:
    """Paragraphs of ``text`` wrapped to ``width``; indented lines (commands) kept as they are,
    those over ``width`` continued with a backslash."""
    lines: list[str] = []
    for para in text.split("\n\n"):
        if lines:
            lines.append("")
        if para.startswith("  "):
            for line in para.splitlines():
                while len(line) > width and " --" in line[:width - 2].strip():
                    cut = line.rindex(" --", 0, width - 2)
                    lines.append(line[:cut] + " \\")
                    line = "      " + line[cut + 1:]
                lines.append(line)
        else:
            lines += textwrap.wrap(para, width, break_on_hyphens=False)
    return lines


def effective_config(config: cfg.Config, source: str, duration: float) -> str:
    """TOML of ``config`` with ``duration``: the file the services read for a longer run."""
    run = cfg.with_overrides(config, duration=duration)
    return (f"# {source} with duration = {duration:g} s, written by swarm compose for its "
            "compose file.\n" + cfg.dumps(run))


# -- a small YAML emitter ---------------------------------------------------------------------

_PLAIN = re.compile(r"[A-Za-z0-9_/.][A-Za-z0-9_./:@-]*")
# What YAML 1.1 would read as a number (ints, floats, sexagesimals), so quoted when a string.
_NUMBER = re.compile(r"(?=.*[0-9])[-+]?[0-9._:]+([eE][-+]?[0-9]+)?")
_WORDS = {"y", "n", "yes", "no", "on", "off", "true", "false", "null", "~"}
BLOCK_LISTS = {"volumes"}  # lists written one item a line; the others in flow style


def _scalar(value: Any, quote: bool = False) -> str:
    """A scalar as YAML: strings plain where YAML reads them back as the same string (unless
    ``quote``), else double-quoted."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, int | float):
        return json.dumps(value)
    text = str(value)
    if (not quote and _PLAIN.fullmatch(text) and not _NUMBER.fullmatch(text)
            and text.lower() not in _WORDS and not text.endswith(":")):
        return text
    return json.dumps(text)  # a YAML double-quoted string is a superset of a JSON string


def _flow(items: list[Any], start: int) -> list[str]:
    """A list of scalars in flow style, wrapped to WIDTH; continuation lines under ``[``."""
    lines, line = [], "["
    for i, item in enumerate(items):
        piece = _scalar(item, quote=True) + ("," if i < len(items) - 1 else "]")
        if len(line) > 1 and start + len(line) + 1 + len(piece) > WIDTH:
            lines.append(line)
            line = " " * (start + 1) + piece
        else:
            line += ("" if line.endswith("[") else " ") + piece
    lines.append(line)
    return lines


def _block(text: str, indent: int) -> list[str]:
    chomp = "" if text.endswith("\n") else "-"
    return [f"|{chomp}", *(" " * indent + line if line else "" for line in
                           text.rstrip("\n").split("\n"))]


def _value(key_prefix: str, value: Any, indent: int) -> list[str]:
    """``key_prefix`` (``"key:"`` or ``"-"``) followed by ``value`` at ``indent``."""
    pad = " " * indent
    if isinstance(value, Mapping):
        if not value:
            return [f"{pad}{key_prefix} {{}}"]
        lines = [f"{pad}{key_prefix}"]
        for k, v in value.items():
            lines += _value(f"{_scalar(k)}:", v, indent + 2)
        return lines
    if isinstance(value, list):
        scalars = all(not isinstance(v, Mapping | list) and not
                      (isinstance(v, str) and "\n" in v) for v in value)
        if scalars and key_prefix.rstrip(":") not in BLOCK_LISTS:
            flow = _flow(value, indent + len(key_prefix) + 1)
            return [f"{pad}{key_prefix} {flow[0]}", *flow[1:]]
        lines = [f"{pad}{key_prefix}"]
        for v in value:
            lines += _value("-", v, indent + 2)
        return lines
    if isinstance(value, str) and "\n" in value:
        first, *rest = _block(value, indent + 2)
        return [f"{pad}{key_prefix} {first}", *rest]
    return [f"{pad}{key_prefix} {_scalar(value)}"]


def dump(doc: Mapping[str, Any]) -> str:
    """YAML text of ``doc``: mappings in block style, scalar lists in flow style, multi-line
    strings as literal blocks; ``yaml.safe_load`` reads it back into ``doc``."""
    lines: list[str] = []
    for i, (k, v) in enumerate(doc.items()):
        if i:
            lines.append("")
        if isinstance(v, Mapping):
            lines.append(f"{_scalar(k)}:")
            for j, (k2, v2) in enumerate(v.items()):
                if j:
                    lines.append("")
                lines += _value(f"{_scalar(k2)}:", v2, 2)
        else:
            lines += _value(f"{_scalar(k)}:", v, 0)
    return "\n".join(lines) + "\n"
