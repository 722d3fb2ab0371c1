"""One error style for every command: bad usage or bad input ends in one line on stderr,
``swarm <command>: error: ...``, nothing on stdout, exit code 2. Each case is input that gets
past argparse to the command's own checks (argparse's own errors say the same prefix); none
needs a router: each is refused before a session is opened or a process started."""

from __future__ import annotations

import pytest

from swarm.cli import COMMANDS
from tests.conftest import ROOT, run_swarm
from tests.test_cli import in_process

CHAIN5 = str(ROOT / "configs" / "chain5.toml")

BAD = {
    "sim": (["sim", "no-such.toml"], "no-such.toml"),
    "sweep": (["sweep", CHAIN5, "--workers", "0"], "--workers"),
    "launch": (["launch", CHAIN5, "--out", "/dev/null/x"], "--out /dev/null/x"),
    "robot": (["robot", CHAIN5, "--id", "r9"], "r9"),
    "record": (["record", "--formation", "a b", "--out", "{tmp}/x.mcap"], "--formation"),
    "router": (["router", "--connect", "127.0.0.1:7447"], "--connect 127.0.0.1:7447"),
    "start": (["start", "no-such.toml"], "no-such.toml"),
    "analyze": (["analyze", "{tmp}/no-such.mcap"], "no-such.mcap"),
    "secrets": (["secrets", CHAIN5, "--out", "{tmp}/s", "--files-at", "rel"], "--files-at"),
    "compose": (["compose", CHAIN5, "--port", "0"], "--port 0"),
    "study": (["study", "reproduce", "--seeds", "0", "--out", "{tmp}/r"], "--seeds"),
}
PROG = {"study": "swarm study reproduce"}  # a command of subcommands: the one that refused


def test_every_command_has_a_case():
    assert sorted(BAD) == sorted(c.__name__.rsplit(".", 1)[1] for c in COMMANDS)


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_input_is_one_line_with_the_commands_prefix_and_exit_2(capsys, tmp_path, name):
    args, needle = BAD[name]
    code, out, err = in_process(capsys, *[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert code == 2, err
    assert out == "" and len(err.splitlines()) == 1 and err.endswith("\n"), err
    assert err.startswith(f"{PROG.get(name, f'swarm {name}')}: error: ") and needle in err, err


@pytest.mark.parametrize("args", [["sim", CHAIN5], ["router"], ["start", CHAIN5]])
def test_usage_errors_say_the_same_prefix(capsys, args):
    # argparse leaves an unknown option to the top-level parser: "swarm: error: ..."
    name = args[0]
    code, out, err = in_process(capsys, *args, "--no-such-option")
    assert code == 2 and out == "" and len(err.splitlines()) == 1, err
    assert err.startswith(f"swarm {name}: error: unrecognized arguments: --no-such-option")


def test_from_a_real_process_too(tmp_path):
    r = run_swarm("record", "--formation", "chain5", "--out", str(tmp_path), timeout=60)
    assert r.returncode == 2 and r.stdout == "", r.stderr
    assert r.stderr == f"swarm record: error: --out {tmp_path}: is a directory\n"
