"""A launch owns its outputs and writes them however it ends, in a form read anywhere: real
launches hung up through a real pseudo-terminal and by signal, two launches into one
directory, a launcher killed with SIGKILL, and the progress a pipe receives."""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import jsonschema
import pytest

from swarm.record.reader import read_run
from tests.conftest import ROOT
from tests.test_launch import TRIO, _mentioning, _wait_started

PLOTS = ("overview.png", "errors.png", "trajectories.png")


def _start(tmp_path: Path, duration: float, out: Path, *extra: str, **popen) -> subprocess.Popen:
    """``swarm launch`` of the three-robot formation, its secrets under ``tmp_path/tmp``."""
    cfg = tmp_path / "trio.toml"
    cfg.write_text(TRIO.format(duration=duration))
    (tmp_path / "tmp").mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT), TMPDIR=str(tmp_path / "tmp"))
    popen.setdefault("stdout", subprocess.PIPE)
    popen.setdefault("stderr", subprocess.PIPE)
    return subprocess.Popen(
        [sys.executable, "-m", "swarm", "launch", str(cfg), "--out", str(out), *extra],
        cwd=ROOT, env=env, start_new_session=True, **popen)


def _secrets(tmp_path: Path) -> list[Path]:
    return sorted((tmp_path / "tmp").glob("swarm-*-secrets-*"))


def _ended_with_everything(out: Path, metrics_schema: dict, signame: str) -> dict:
    """Check the outputs of a run stopped by ``signame``; its summary."""
    doc = json.loads((out / "summary.json").read_text())
    jsonschema.validate(doc, metrics_schema)
    assert doc["verdict"]["as_asked"] is False
    assert any(f"interrupted by {signame}" in p for p in doc["verdict"]["problems"]), doc
    assert f"interrupted by {signame}" in (out / "report.md").read_text()
    for png in PLOTS:
        assert (out / png).stat().st_size > 10_000
    processes = json.loads((out / "processes.json").read_text())
    assert processes["interrupted"] == signame
    assert processes["verdict"] == doc["verdict"]
    assert set(processes["processes"].values()) == {"exited normally"}, processes
    assert not read_run(out / "run.mcap").truncated
    return doc


@pytest.mark.slow
def test_a_hang_up_of_its_terminal_ends_the_run_with_every_output(tmp_path, metrics_schema):
    master, slave = os.openpty()
    out = tmp_path / "run"

    def controlling_terminal() -> None:  # in the child, after setsid: the pty is its terminal
        fcntl.ioctl(0, termios.TIOCSCTTY, 0)

    p = _start(tmp_path, 30.0, out, stdin=slave, stdout=slave, stderr=slave,
               preexec_fn=controlling_terminal)
    os.close(slave)
    shown = bytearray()

    def read() -> None:  # the terminal's screen: it must not fill up and block the launch
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                return
            if not chunk:
                return
            shown.extend(chunk)

    threading.Thread(target=read, daemon=True).start()
    try:
        _wait_started(out)
        time.sleep(1.0)
        assert b"run time" in shown  # the live board was drawn on the terminal
        assert len(_secrets(tmp_path)) == 1
        os.close(master)  # the terminal goes: the kernel hangs up on the launch
        p.wait(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 128 + signal.SIGHUP
    _ended_with_everything(out, metrics_schema, "SIGHUP")
    assert _secrets(tmp_path) == []
    assert _mentioning(str(tmp_path / "trio.toml")) == []


@pytest.mark.slow
def test_sighup_with_its_output_piped_writes_everything_in_whole_lines(tmp_path,
                                                                        metrics_schema):
    out = tmp_path / "run"
    p = _start(tmp_path, 30.0, out)  # the live board asked for, but no terminal to draw it on
    try:
        _wait_started(out)
        time.sleep(1.0)
        os.kill(p.pid, signal.SIGHUP)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 129, stderr
    _ended_with_everything(out, metrics_schema, "SIGHUP")
    assert _secrets(tmp_path) == []
    text = stderr.decode()
    assert text.endswith("\n")
    for line in text.splitlines():  # one message a line: none glued to the next
        assert line.startswith(("swarm launch: ", "note: ")), line
        assert "swarm launch:" not in line[1:] and "note:" not in line[1:], line
    assert text.splitlines()[-1].startswith(
        "swarm launch: not as asked: interrupted by SIGHUP at t = ")
    assert "\x1b" not in text  # no terminal codes into a pipe
    assert b"trio" in stdout  # the final table of what ran


def _lines_as_they_come(stream) -> list[tuple[float, str]]:
    """Read ``stream`` in a thread: each line and when it came (monotonic s)."""
    got: list[tuple[float, str]] = []

    def read() -> None:
        for raw in iter(stream.readline, b""):
            got.append((time.monotonic(), raw.decode()))

    threading.Thread(target=read, daemon=True).start()
    return got


@pytest.mark.slow
def test_a_second_launch_into_one_directory_is_refused_and_the_first_goes_as_asked(
        tmp_path, metrics_schema):
    duration = 6.0
    out = tmp_path / "run"
    first = _start(tmp_path, duration, out)
    lines = _lines_as_they_come(first.stderr)
    try:
        _wait_started(out)
        second = _start(tmp_path, duration, out, "--no-live")
        stdout, stderr = second.communicate(timeout=60)
        first_stdout = first.stdout.read()
        first.wait(timeout=120 + 4 * duration)
    finally:
        for p in (first, second):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
    assert second.returncode == 2
    assert stderr.decode().splitlines() == [
        f"swarm launch: error: --out {out}: in use by another run (pid {first.pid}); wait for "
        "it to end or choose another --out"]
    assert stdout == b""
    # The first ran untouched: its recording whole, its verdict as asked, said in a pipe.
    assert first.returncode == 0, "".join(line for _, line in lines)
    run = read_run(out / "run.mcap")
    assert not run.truncated
    # Whole: every state each robot ran is in it (its ticks are its sequence numbers; a busy
    # machine decides how many it ran).
    for r in ("r1", "r2", "r3"):
        seq = run.states[r].seq
        assert len(set(seq.tolist())) == int(seq.max()) + 1 > 0.5 * duration * 100, r
    doc = json.loads((out / "summary.json").read_text())
    jsonschema.validate(doc, metrics_schema)
    assert doc["verdict"] == {"as_asked": True, "problems": []}
    assert json.loads((out / "processes.json").read_text())["verdict"] == doc["verdict"]
    assert "**Verdict: as asked.**" in (out / "report.md").read_text()
    assert b"trio" in first_stdout
    # Progress came while the run went on, a line at a time, and the verdict last.
    assert all(line.endswith("\n") for _, line in lines)
    progress = [(t, line) for t, line in lines if line.startswith("swarm launch: t = ")]
    assert len(progress) >= 3, lines
    assert progress[-1][0] - progress[0][0] >= duration / 2, progress
    assert "worst error" in progress[-1][1] and "missed ticks" in progress[-1][1]
    assert lines[-1][1] == "swarm launch: as asked\n"


@pytest.mark.slow
def test_a_launcher_killed_with_sigkill_leaves_secrets_the_next_launch_removes(tmp_path):
    out = tmp_path / "run"
    p = _start(tmp_path, 30.0, out, "--no-live")
    try:
        _wait_started(out)
        (left,) = _secrets(tmp_path)
        assert f"-secrets-{p.pid}-" in left.name
        os.kill(p.pid, signal.SIGKILL)  # nothing of its own clean-up runs
        p.communicate(timeout=30)
        t0 = time.monotonic()  # its children see it gone and stop by themselves
        while _mentioning(str(tmp_path / "trio.toml")) and time.monotonic() - t0 < 60:
            time.sleep(0.1)
        assert _mentioning(str(tmp_path / "trio.toml")) == []
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert left.exists()
    assert not read_run(out / "run.mcap").truncated  # its recorder finished the file
    # The next launch into the same directory: the dead run's claim went with its processes.
    again = _start(tmp_path, 2.0, out, "--no-live")
    _, stderr = again.communicate(timeout=180)
    assert again.returncode in (0, 1), stderr  # ran (its timing is not the point here)
    assert f"swarm launch: removed {left}, left by a launcher that was killed" in \
        stderr.decode()
    assert _secrets(tmp_path) == []
