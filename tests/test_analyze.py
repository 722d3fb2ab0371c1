"""``swarm analyze``: the same verdicts from simulated and distributed recordings, recovery
after a killed recorder, and clear failures on bad files."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import SeekingReader

from swarm import config as cfg
from swarm.analysis.links import follower_report
from swarm.record.reader import read_run
from swarm.record.schemas import STATE
from swarm.record.writer import RunWriter
from tests.conftest import ROOT, run_swarm
from tests.timing import same_period_ages

CHAIN5 = ROOT / "configs" / "chain5.toml"


@pytest.fixture(scope="module")
def sim_recording(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    r = run_swarm("sim", str(CHAIN5), "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    return out


def test_analyze_of_sim_recording_equals_the_simulator(sim_recording, metrics_schema, tmp_path):
    r = run_swarm("analyze", str(sim_recording / "run.mcap"), "--json", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    jsonschema.validate(doc, metrics_schema)
    direct = json.loads((sim_recording / "metrics.json").read_text())
    for a, b in zip(doc["links"], direct["links"], strict=True):
        assert a["follower"] == b["follower"]
        assert a["settle_time"] == pytest.approx(b["settle_time"], abs=1e-6)
        assert a["rms_tail"] == pytest.approx(b["rms_tail"], rel=1e-6, abs=1e-9)
    report = (tmp_path / "report.md").read_text()
    for png in ("trajectories.png", "errors.png", "delays.png", "loss.png"):
        assert f"]({png})" in report and (tmp_path / png).stat().st_size > 10_000
    links = json.loads((tmp_path / "links.json").read_text())
    assert {f["follower"] for f in links} == {"r2", "r3", "r4", "r5"}
    # The report's link table gives the delay and its three parts as links.json has them.
    rows = {line.split(" | ")[0].lstrip("| "): line for line in report.splitlines()
            if " -> " in line and line.startswith("| ")}
    for f in links:
        for k in f["links"]:
            cells = rows[f"{k['leader']} -> {f['follower']}"].strip("| ").split(" | ")
            for i, part in enumerate(("delay", "latency", "queueing", "phase")):
                want = " / ".join("-" if k[f"{part}_p{q}"] is None else
                                  f"{1000 * k[f'{part}_p{q}']:.1f}" for q in (50, 99))
                assert cells[7 + i] == want, (k["leader"], f["follower"], part)
            assert cells[6] == f"{k['probations']} / {k['resumed']}" == "0 / 0"
    assert any(k["phase_p50"] for f in links for k in f["links"])  # 2 ms phase steps


@pytest.mark.slow
@pytest.mark.serial  # the age of leader data at use is a real-time figure: alone
def test_sim_and_launch_agree_on_every_link(sim_recording, tmp_path, metrics_schema):
    """Same verdict per link and settle times within 10 %, sim against a real launch; the
    launch's document carries every robot's loop statistics, and its lossless links lose
    nothing in any second."""
    out = tmp_path / "launch"
    r = run_swarm("launch", str(CHAIN5), "--duration", "20", "--out", str(out), "--no-live",
                  timeout=180)
    assert r.returncode == 0, r.stderr
    launched = json.loads((out / "summary.json").read_text())
    jsonschema.validate(launched, metrics_schema)
    assert set(launched["loops"]) == {"r1", "r2", "r3", "r4", "r5"}
    for loop in launched["loops"].values():
        assert loop["ticks"] > 1900 and 90 < loop["rate_hz"] < 101
    run = read_run(out / "run.mcap")
    c = cfg.load_config(CHAIN5)
    for r in c.followers():
        for k in follower_report(run, r.id, c.leaders_of(r), c.dt).links:
            if k.delivered == k.sent:
                assert np.nanmax(k.loss_rate) == pytest.approx(0.0, abs=1e-12), (
                    k.leader, r.id, k.loss_rate)
        # Phased ticks (swarm.agent.phase): a follower uses its leaders' state of the same
        # period, 2 ms (r1 -> r2) to 4 ms (r1 -> r3) old, not the previous period's, wherever
        # the leader had sent it in time (on a busy machine a leader is late now and then).
        tel = run.telemetry[r.id]
        for leader in c.leaders_of(r):
            log = tel.links[leader]
            ages, share = same_period_ages(tel.t[log.rows], log.age, run.states[leader].t,
                                           c.dt)
            assert share > 0.5 and np.median(ages) < c.dt / 2, (leader, r.id, share, ages)
    sim = json.loads(run_swarm("sim", str(CHAIN5), "--json", "--duration", "20").stdout)
    for a, b in zip(launched["links"], sim["links"], strict=True):
        assert (a["settle_time"] is None) == (b["settle_time"] is None), (a, b)
        assert a["settle_time"] == pytest.approx(b["settle_time"], rel=0.10), (a, b)
    again = run_swarm("analyze", str(out / "run.mcap"), "--json")
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["links"] == launched["links"]


@pytest.mark.slow
def test_recorder_killed_with_sigkill_loses_at_most_the_last_half_second(tmp_path):
    out = tmp_path / "run"
    cfg_path = tmp_path / "chain5.toml"
    shutil.copy(CHAIN5, cfg_path)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "swarm", "launch", str(cfg_path), "--duration",
                          "12", "--out", str(out), "--no-live"], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        mcap = out / "run.mcap"
        t0 = time.monotonic()
        while not (mcap.exists() and mcap.stat().st_size > 200_000):
            assert time.monotonic() - t0 < 90, "run did not start"
            time.sleep(0.1)
        time.sleep(3.0)
        recorder = next(pid for pid in map(int, filter(str.isdigit, os.listdir("/proc")))
                        if f"{mcap}" in Path(f"/proc/{pid}/cmdline").read_bytes().decode(
                            errors="replace").replace("\0", " ") and pid != p.pid)
        os.kill(recorder, signal.SIGKILL)
        killed = time.time()
        p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    run = read_run(out / "run.mcap")
    assert run.truncated
    t_kill = killed - run.epoch_ns / 1e9
    for rid, states in run.states.items():
        assert states.t[-1] >= t_kill - 0.5, (rid, states.t[-1], t_kill)
        assert (abs(states.seq[1:] - states.seq[:-1]) == 1).all()  # nothing missing before
    r = run_swarm("analyze", str(out / "run.mcap"), "--json")
    assert r.returncode == 0, r.stderr
    assert "truncated" in r.stderr
    assert json.loads(r.stdout)["links"]


def _bad(tmp_path: Path, name: str, data: bytes) -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def _expect_clear_failure(path: Path, *needles: str) -> str:
    r = run_swarm("analyze", str(path), "--json")
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert r.stdout == ""
    assert all(n in r.stderr for n in needles), r.stderr
    return r.stderr


def test_not_an_mcap_file(tmp_path):
    _expect_clear_failure(_bad(tmp_path, "x.mcap", b"hello, this is not mcap" * 10),
                          "x.mcap", "not an MCAP file")


def test_truncated_file_is_analysed_with_a_note(sim_recording, tmp_path):
    data = (sim_recording / "run.mcap").read_bytes()
    p = _bad(tmp_path, "cut.mcap", data[: len(data) * 2 // 3])
    r = run_swarm("analyze", str(p), "--json")
    assert r.returncode == 0, r.stderr
    assert "truncated" in r.stderr and "Traceback" not in r.stderr
    doc = json.loads(r.stdout)
    assert doc["duration"] < 60.0 and len(doc["links"]) == 4


def test_corrupted_chunk_is_skipped_and_reading_goes_on(sim_recording, tmp_path):
    data = bytearray((sim_recording / "run.mcap").read_bytes())
    with open(sim_recording / "run.mcap", "rb") as f:
        chunks = SeekingReader(f).get_summary().chunk_indexes
    chunk = chunks[len(chunks) // 2]
    mid = chunk.chunk_start_offset + chunk.chunk_length // 2  # inside its compressed records
    data[mid:mid + 64] = bytes(64)
    p = _bad(tmp_path, "bad.mcap", bytes(data))
    r = run_swarm("analyze", str(p), "--json")
    assert "Traceback" not in r.stderr
    assert r.returncode == 0 and "recording is damaged (1 damaged chunk skipped" in r.stderr
    assert json.loads(r.stdout)["duration"] == 60.0  # what comes after it is analysed too


def test_file_cut_before_any_state(sim_recording, tmp_path):
    data = (sim_recording / "run.mcap").read_bytes()
    _expect_clear_failure(_bad(tmp_path, "head.mcap", data[:200]), "head.mcap")


def test_unknown_channels_are_noted_and_ignored(tmp_path):
    c = cfg.load_config(CHAIN5)
    p = tmp_path / "extra.mcap"
    with RunWriter(p) as w:
        w.write_meta(c.name, CHAIN5.read_text(), 0)
        for k in range(200):
            t = k * 0.01
            for r in c.robots:
                w.write(f"swarm/{c.name}/{r.id}/state", STATE, {
                    "formation": c.name, "robot": r.id, "seq": k, "t": t, "x": r.pose[0],
                    "y": r.pose[1], "theta": r.pose[2], "v": 0.0, "omega": 0.0},
                    round(t * 1e9))
            w.write("/camera/info", STATE, {"formation": "x", "robot": "cam", "seq": k, "t": t,
                    "x": 0.0, "y": 0.0, "theta": 0.0, "v": 0.0, "omega": 0.0}, round(t * 1e9))
    r = run_swarm("analyze", str(p), "--json")
    assert r.returncode == 0, r.stderr
    assert "/camera/info" in r.stderr
    assert len(json.loads(r.stdout)["links"]) == 4


def test_recording_without_follower_says_so(tmp_path):
    c = cfg.load_config(CHAIN5)
    p = tmp_path / "leader.mcap"
    with RunWriter(p) as w:
        w.write_meta(c.name, CHAIN5.read_text(), 0)
        for k in range(100):
            w.write(f"swarm/{c.name}/r1/state", STATE, {
                "formation": c.name, "robot": "r1", "seq": k, "t": k * 0.01, "x": 0.0,
                "y": 0.0, "theta": 0.0, "v": 0.0, "omega": 0.0}, k * 10_000_000)
    _expect_clear_failure(p, "no follower", "r1")


def test_recording_without_config_needs_one(tmp_path, sim_recording):
    c = cfg.load_config(CHAIN5)
    p = tmp_path / "noconf.mcap"
    with RunWriter(p) as w:
        w.write(f"swarm/{c.name}/r1/state", STATE, {
            "formation": c.name, "robot": "r1", "seq": 0, "t": 0.0, "x": 0.0, "y": 0.0,
            "theta": 0.0, "v": 0.0, "omega": 0.0}, 0)
    _expect_clear_failure(p, "--config")
