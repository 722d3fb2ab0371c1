"""``swarm launch`` as a user runs it: real processes, an embedded router, faults injected
with real signals, and the recording read back."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

# The chain r1 -> r2 -> r3 the flood rig runs too: one definition.
from _flood import TRIO  # noqa: E402

from swarm.record.reader import read_run
from tests.conftest import ROOT


def _procs() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, command line) of every process, from /proc."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        out[int(entry)] = (ppid, cmd)
    return out


def _child(parent: int, needle: str, timeout: float = 30.0) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        for pid, (ppid, cmd) in _procs().items():
            if ppid == parent and needle in cmd:
                return pid
        time.sleep(0.05)
    raise AssertionError(f"no child of {parent} running {needle!r}")


def _mentioning(text: str) -> list[int]:
    return [pid for pid, (_, cmd) in _procs().items() if text in cmd and pid != os.getpid()]


def _launch(tmp_path: Path, duration: float, out: Path, text: str = TRIO,
            *extra: str) -> subprocess.Popen:
    cfg = tmp_path / "trio.toml"
    cfg.write_text(text.format(duration=duration))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen(
        [sys.executable, "-m", "swarm", "launch", str(cfg), "--out", str(out), "--no-live",
         *extra],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )


def _wait_started(out: Path, timeout: float = 60.0) -> None:
    """Until the recorder has written states (the run is under way)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        mcap = out / "run.mcap"
        if mcap.exists() and mcap.stat().st_size > 20_000:
            return
        time.sleep(0.1)
    raise AssertionError("run did not start")


def _about(m: dict, status: str, leader: str) -> bool:
    """Whether recorded telemetry ``m`` has ``status`` about ``leader`` (``stale``, ``r1``)."""
    return m["status"] == status and m["leader"] == leader


def _status_times(run, robot: str, status: str, leader: str) -> np.ndarray:
    return np.array([m["t"] for m in run.telemetry.get(robot, []) if _about(m, status, leader)])


@pytest.mark.slow
@pytest.mark.serial  # each robot's own tick count is asserted (<= 1 % missed): alone
def test_launch_of_three_robots_records_and_converges(tmp_path, metrics_schema):
    import jsonschema

    out = tmp_path / "run"
    p = _launch(tmp_path, 6.0, out)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 0, stderr
    run = read_run(out / "run.mcap")
    assert not run.truncated
    for rid in ("r1", "r2", "r3"):
        t = run.states[rid].t
        assert len(t) >= 0.95 * 6.0 * 100, (rid, len(t))
        rate = (len(t) - 1) / (t[-1] - t[0])
        assert 97.0 <= rate <= 101.0, (rid, rate)
        assert np.all(np.diff(run.states[rid].seq) == 1)
    doc = json.loads((out / "summary.json").read_text())
    jsonschema.validate(doc, metrics_schema)
    assert not doc["diverged"]
    for link in doc["links"]:
        assert link["settle_time"] is not None and link["settle_time"] < 4.0, link
    processes = json.loads((out / "processes.json").read_text())
    assert set(processes["processes"].values()) == {"exited normally"}
    assert processes["interrupted"] is None
    for rid in ("r1", "r2", "r3"):  # every robot's own loop, leader included
        loop = processes["loops"][rid]
        assert loop["ticks"] >= 0.99 * 600 and loop["missed"] <= 6, (rid, loop)
        assert 97.0 <= loop["rate_hz"] <= 101.0 and loop["faults"] == 0, (rid, loop)
    assert "trio" in stdout  # the summary table
    # The final table through a pipe: one line per link and per robot, within 80 columns.
    lines = stdout.splitlines()
    assert max(map(len, lines)) <= 80, stdout
    assert len([ln for ln in lines if "<-" in ln]) == 2, stdout
    assert len([ln for ln in lines if "exited normally" in ln]) == 3, stdout
    assert f"wrote {out}/" in stderr
    for png in ("overview.png", "errors.png", "trajectories.png"):
        assert (out / png).stat().st_size > 10_000


@pytest.mark.slow
def test_kill_9_follower_then_its_follower_stops_and_the_rest_go_on(tmp_path):
    out = tmp_path / "run"
    p = _launch(tmp_path, 8.0, out)
    try:
        _wait_started(out)
        time.sleep(2.0)
        victim = _child(p.pid, "--id r2")
        os.kill(victim, signal.SIGKILL)
        killed_at = time.time()
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    # The rest went on, but a robot died: not the run asked for, and the verdict says why.
    assert p.returncode == 1, stderr
    assert "r2 killed by SIGKILL at t = " in stderr.strip().splitlines()[-1], stderr
    run = read_run(out / "run.mcap")
    t_kill = killed_at - run.epoch_ns / 1e9
    lost = _status_times(run, "r3", "lost", "r2")
    assert len(lost) and lost[0] - t_kill < 0.2, (lost[:1], t_kill)
    after = [m for m in run.telemetry["r3"] if m["t"] > t_kill + 1.5]
    assert after and all(m["applied"] == [0.0, 0.0] for m in after)  # stopped safely
    # The leader and the recorder kept going to the end.
    assert run.states["r1"].t[-1] > 7.5
    assert run.states["r3"].t[-1] > 7.5
    assert run.states["r2"].t[-1] < t_kill + 0.05
    procs = json.loads((out / "processes.json").read_text())
    assert procs["processes"]["r2"] == "killed by SIGKILL"
    assert any("r2" in e and "SIGKILL" in e for e in procs["events"])
    summary = {k["follower"]: k for k in json.loads((out / "summary.json").read_text())["links"]}
    # r2's data ends at the kill, and so do r3's true errors: neither can be called settled.
    assert summary["r2"]["settle_time"] is None and summary["r3"]["settle_time"] is None
    assert "r2" in stderr and "SIGKILL" in stderr
    assert "stopped sending" in stderr  # the analysis says why
    notes = json.loads((out / "summary.json").read_text())["notes"]
    assert any(n.startswith("r2 killed by SIGKILL at t = ") for n in notes), notes


@pytest.mark.slow
def test_sigstop_leader_makes_its_follower_brake(tmp_path):
    out = tmp_path / "run"
    p = _launch(tmp_path, 7.0, out)
    try:
        _wait_started(out)
        time.sleep(2.0)
        leader = _child(p.pid, "--id r1")
        os.kill(leader, signal.SIGSTOP)
        stopped_at = time.time()
        time.sleep(1.5)
        os.kill(leader, signal.SIGCONT)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    # 1.5 s frozen: the leader did not keep its rate, and the verdict says so.
    assert p.returncode == 1, stderr
    loop = json.loads((out / "processes.json").read_text())["loops"]["r1"]
    assert loop["missed"] >= 120, loop
    verdict = stderr.strip().splitlines()[-1]
    assert verdict.startswith("swarm launch: not as asked: ") and \
        "r1 did not keep its rate" in verdict, stderr
    assert any("r1" in note for note in json.loads((out / "summary.json").read_text())["notes"])
    run = read_run(out / "run.mcap")
    t_stop = stopped_at - run.epoch_ns / 1e9
    stale = [m for m in run.telemetry["r2"] if _about(m, "stale", "r1")]
    assert stale, "r2 never saw stale leader data"
    assert 0.25 <= stale[0]["t"] - t_stop <= 0.45  # stale_after = 0.3 s
    speeds = [abs(m["applied"][0]) for m in stale if m["t"] < t_stop + 1.5]
    assert speeds[-1] == 0.0  # braked to a stop


@pytest.mark.slow
def test_ctrl_c_on_launch_leaves_no_process_behind(tmp_path):
    out = tmp_path / "run"
    p = _launch(tmp_path, 30.0, out)
    marker = str(tmp_path / "trio.toml")
    try:
        _wait_started(out)
        assert len(_mentioning(marker)) >= 4  # launch + three robots
        os.killpg(p.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        _, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 130 and "interrupted by SIGINT" in stderr
    time.sleep(0.5)
    assert _mentioning(marker) == []
    assert _mentioning(str(out / "run.mcap")) == []  # the recorder too
    run = read_run(out / "run.mcap")
    assert not run.truncated  # the recorder finished its file cleanly
    processes = json.loads((out / "processes.json").read_text())
    procs = processes["processes"]
    assert set(procs.values()) == {"exited normally"}, procs  # each stopped cleanly
    assert processes["interrupted"] == "SIGINT"
    notes = json.loads((out / "summary.json").read_text())["notes"]
    assert any("interrupted by SIGINT" in n for n in notes), notes
    assert "interrupted by SIGINT" in (out / "report.md").read_text()
    # The recorder was stopped after the robots: it holds their last states.
    last = {rid: s.t[-1] for rid, s in run.states.items()}
    assert max(last.values()) - min(last.values()) < 0.5


@pytest.mark.slow
def test_sigterm_on_launch_exits_143_and_says_so_everywhere(tmp_path):
    out = tmp_path / "run"
    p = _launch(tmp_path, 30.0, out)
    try:
        _wait_started(out)
        os.kill(p.pid, signal.SIGTERM)  # what a service manager or `kill` sends
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 143, stderr
    assert "interrupted by SIGTERM" in stderr.strip().splitlines()[-1]
    processes = json.loads((out / "processes.json").read_text())
    assert processes["interrupted"] == "SIGTERM"
    assert any("SIGTERM" in e for e in processes["events"])
    assert any("interrupted by SIGTERM" in n
               for n in json.loads((out / "summary.json").read_text())["notes"])
    assert "trio" in stdout  # the final table of what ran


@pytest.mark.slow
def test_a_diverged_launch_exits_1_with_its_outputs(tmp_path):
    # The leader drives at 8 m/s, its follower may not exceed 0.5: the distance error passes
    # ten times its target (1 m) after about 1.5 s, whatever the machine's timing.
    text = TRIO.replace('v = "0.5"', 'v = "8.0"').replace(
        "phi = 3.0\n[robots.link]", "phi = 3.0\n[robots.limits]\nv_max = 0.5\n[robots.link]", 1)
    out = tmp_path / "run"
    p = _launch(tmp_path, 3.0, out, text)
    stdout, stderr = p.communicate(timeout=120)
    assert json.loads((out / "summary.json").read_text())["diverged"] is True
    assert p.returncode == 1, stderr
    assert stderr.strip().splitlines()[-1].startswith("swarm launch: not as asked: ")
    assert "the formation diverged" in stderr.strip().splitlines()[-1] and "DIVERGED" in stdout


def test_an_unservable_foxglove_port_fails_before_any_robot(tmp_path):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        out = tmp_path / "run"
        p = _launch(tmp_path, 3.0, out, TRIO, "--foxglove", "--foxglove-port", str(port))
        stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 2, stderr
    assert stderr.strip().splitlines()[-1] == (
        f"swarm launch: error: --foxglove-port {port}: cannot serve the live view on "
        f"127.0.0.1:{port}: Failed to bind port: Address already in use")
    assert "Traceback" not in stderr and "FoxgloveError" not in stderr
    assert list((out / "logs").iterdir()) == []  # no process was started


def test_sigterm_during_start_up_is_recorded_too(tmp_path):
    out = tmp_path / "run"
    p = _launch(tmp_path, 30.0, out)
    try:
        t0 = time.monotonic()
        while not (out / "logs" / "r3.log").exists() and time.monotonic() - t0 < 30:
            time.sleep(0.01)
        os.kill(p.pid, signal.SIGTERM)  # the robots are still importing: nothing has run
        _, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 143, stderr
    assert "interrupted by SIGTERM during start-up; nothing ran" in stderr
    assert json.loads((out / "processes.json").read_text())["interrupted"] == "SIGTERM"
    assert _mentioning(str(tmp_path / "trio.toml")) == []


@pytest.mark.slow
def test_duration_override_is_analysed_against_the_file_the_robots_read(tmp_path):
    out = tmp_path / "run"
    p = _launch(tmp_path, 30.0, out, TRIO, "--duration", "3")
    _, stderr = p.communicate(timeout=120)
    assert p.returncode == 0, stderr
    doc = json.loads((out / "summary.json").read_text())
    assert doc["duration"] == 3.0
    # Not "a config that differs from the recorded one", nor "cut short": the run was 3 s.
    assert not any("differs" in n or "cut short" in n for n in doc["notes"]), doc["notes"]
