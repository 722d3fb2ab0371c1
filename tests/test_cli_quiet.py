"""``--quiet`` means one thing wherever it exists (``swarm sim``, ``sweep``, ``analyze``): no
progress display and no status lines on stderr; stdout, notes and errors are unchanged. Each
command runs as a real process with its stderr on a pseudo-terminal, where rich draws its
progress, and its stdout through a pipe."""

from __future__ import annotations

import argparse
import os
import pty
import re
import select
import subprocess
import sys
import time

import pytest

from swarm.cli import parser
from swarm.cli.common import QUIET
from tests.conftest import ROOT

CHAIN5 = str(ROOT / "configs" / "chain5.toml")
EXP2 = str(ROOT / "configs" / "paper" / "exp2.toml")


def on_a_terminal(*args: str, timeout: float = 240) -> tuple[int, str, str]:
    """``swarm *args`` with stderr on a pseudo-terminal: exit code, stdout, what the terminal
    showed (read as it comes, so a chatty progress display never fills the terminal)."""
    master, slave = pty.openpty()
    env = dict(os.environ, PYTHONPATH=str(ROOT), TERM="xterm-256color", COLUMNS="100")
    env.pop("NO_COLOR", None)
    out_path = f"/tmp/swarm-quiet-{os.getpid()}-{time.monotonic_ns()}.out"
    with open(out_path, "w+") as out:
        p = subprocess.Popen([sys.executable, "-m", "swarm", *args], stdout=out, stderr=slave,
                             stdin=subprocess.DEVNULL, cwd=ROOT, env=env)
        os.close(slave)
        shown = bytearray()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if select.select([master], [], [], 0.5)[0]:
                try:
                    data = os.read(master, 65536)
                except OSError:  # EIO: the process closed the terminal's last descriptor
                    break
                if not data:
                    break
                shown += data
            elif p.poll() is not None:
                break
        os.close(master)
        code = p.wait(timeout=max(1.0, deadline - time.monotonic()))
        out.seek(0)
        stdout = out.read()
    os.unlink(out_path)
    return code, stdout, shown.decode(errors="replace")


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    code, _, shown = on_a_terminal("sim", CHAIN5, "--duration", "3", "--quiet", "--out",
                                   str(out))
    assert code == 0, shown
    return out / "run.mcap"


CASES = {
    "sim": (["sim", CHAIN5, "--duration", "3"], "sim chain5"),
    "sweep": (["sweep", EXP2, "--set", "duration=1", "--seeds", "2", "--workers", "1"],
              "sweep paper-exp2"),
    "analyze": (["analyze", "{recording}"], "reading run.mcap"),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_quiet_leaves_the_terminal_empty_and_stdout_as_it_was(tmp_path, recording, name):
    args, progress = CASES[name]
    args = [a.replace("{recording}", str(recording)) for a in args]
    code, stdout, shown = on_a_terminal(*args, "--out", str(tmp_path / "loud"))
    assert code == 0, shown
    assert progress in shown, shown  # the progress display, drawn on the terminal
    assert f"swarm {name}: wrote {tmp_path / 'loud'}/: " in shown, shown
    code, quiet_stdout, quiet_shown = on_a_terminal(*args, "--out", str(tmp_path / "quiet"),
                                                    "--quiet")
    assert code == 0, quiet_shown
    assert notes(quiet_shown) == notes(shown)  # analyze notes the 3 s run as cut short
    assert plain(quiet_shown) == "".join(f"note: {n}\n" for n in notes(shown))  # nothing else
    assert quiet_stdout == stdout != ""  # the result itself is the same
    assert sorted(p.name for p in (tmp_path / "quiet").iterdir()) == \
        sorted(p.name for p in (tmp_path / "loud").iterdir())


def plain(shown: str) -> str:
    """What a terminal showed, colours and cursor moves taken out, lines ended by ``\\n``."""
    return re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", shown).replace("\r\n", "\n")


def notes(shown: str) -> list[str]:
    """The notes a terminal showed."""
    return [line.strip()[len("note: "):] for line in re.split(r"[\r\n]+", plain(shown))
            if line.strip().startswith("note: ")]


def test_quiet_keeps_errors_and_notes(tmp_path, recording):
    code, stdout, shown = on_a_terminal("analyze", str(tmp_path / "none.mcap"), "--quiet")
    assert code == 2 and stdout == ""
    assert shown.strip().startswith("swarm analyze: error: "), shown
    code, _, shown = on_a_terminal("analyze", str(recording), "--quiet")
    assert code == 0 and any("cut short" in n for n in notes(shown)), shown


def test_every_quiet_option_has_the_one_meaning():
    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    having = {name: [a for a in p._actions if "--quiet" in a.option_strings]
              for name, p in sub.choices.items()}
    having = {name: found[0] for name, found in having.items() if found}
    assert sorted(having) == ["analyze", "sim", "sweep"]
    assert all(a.help == QUIET and a.nargs == 0 for a in having.values())
