"""What ``swarm analyze`` says about the data path and the robots themselves: loss
per second that counts only real losses, the robots' loop statistics and the notes on them,
and the EKF's consistency from its NIS."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import jsonschema
import numpy as np
import pytest

from swarm import config as cfg
from swarm.analysis.analyze import analyze
from swarm.analysis.consistency import filter_consistency
from swarm.analysis.links import follower_report
from swarm.cli.sim import record_simulation
from swarm.record.reader import read_run
from swarm.record.schemas import STATE, TELEMETRY
from swarm.record.writer import RunWriter
from tests.conftest import ROOT
from tests.test_analysis_trust import duo, record

FAST = duo(duration=2.0).replace("rate = 100.0", "rate = 1000.0")  # a 1 kHz pair


@pytest.mark.parametrize("latency", [0.0, 0.0155, 0.047])
def test_lossless_link_loses_nothing_in_any_second(tmp_path, latency):
    # With latency, a sample sent at the end of a second is used in the next one: it is late,
    # not lost (a count per bin of sending time would call it 1 % loss in one bin, none next).
    run = read_run(record(tmp_path, duo(duration=6.0, latency=latency)))
    k = follower_report(run, "r2", ["r1"], 0.01).links[0]
    assert k.dropped == 0 and len(k.loss_rate) == 6
    # Per-bin shares are sums of fractions of samples: zero to rounding, not bit for bit.
    assert np.nanmax(k.loss_rate) == pytest.approx(0.0, abs=1e-12), k.loss_rate


def test_lossy_link_per_second_matches_the_overall_loss(tmp_path):
    text = duo(duration=6.0).replace("latency = 0.0", "latency = 0.0\nloss = 0.3")
    run = read_run(record(tmp_path, text))
    k = follower_report(run, "r2", ["r1"], 0.01).links[0]
    assert 0.2 < k.loss < 0.4
    assert np.all((k.loss_rate >= 0) & (k.loss_rate <= 1))
    assert np.mean(k.loss_rate) == pytest.approx(k.loss, abs=0.01)
    assert np.std(k.loss_rate) > 0.005  # per second, not one number spread


def _synthetic(path: Path, skip_every: int, faults_at: int | None) -> None:
    """FAST's formation at 1 kHz where r2's loop skips one slot in ``skip_every`` (it runs
    late, its ``missed`` counts the skipped slots), and counts a fault from tick ``faults_at``."""
    c = cfg.parse_config(FAST, "fast")
    with RunWriter(path) as w:
        w.write_meta(c.name, FAST, 0)
        for rid in ("r1", "r2"):
            seq = missed = 0
            for slot in range(2001):
                if rid == "r2" and slot % skip_every == skip_every - 1:
                    missed += 1
                    continue
                t = slot / 1000
                ns = round(t * 1e9)
                x = 0.5 * t - (1.0 if rid == "r2" else 0.0)
                w.write(f"swarm/{c.name}/{rid}/state", STATE, {
                    "formation": c.name, "robot": rid, "seq": seq, "t": t, "x": x, "y": 0.0,
                    "theta": 0.0, "v": 0.5, "omega": 0.0}, ns)
                faults = int(faults_at is not None and rid == "r2" and seq >= faults_at) * 4
                w.write(f"swarm/{c.name}/{rid}/telemetry", TELEMETRY, {
                    "formation": c.name, "robot": rid, "seq": seq, "t": t, "status": "ok",
                    "errors": None if rid == "r1" else [0.0, 0.0], "estimate": None,
                    "command": [0.5, 0.0], "applied": [0.5, 0.0], "saturated": False,
                    "links": {} if rid == "r1" else {"r1": {
                        "received": seq + 1, "delivered": seq + 1, "age": 0.0,
                        "latency": 0.0, "seq": slot}},
                    "loop_hz": 1000.0, "missed": missed, "faults": faults}, ns)
                seq += 1


def test_loops_and_notes_say_when_a_robot_did_not_keep_its_rate(tmp_path, metrics_schema):
    path = tmp_path / "slow.mcap"
    _synthetic(path, skip_every=4, faults_at=100)  # r2 misses a quarter of its slots
    result = analyze(path, out=tmp_path / "out")
    doc = result.doc
    jsonschema.validate(doc, metrics_schema)
    r1, r2 = doc["loops"]["r1"], doc["loops"]["r2"]
    assert r1 == {"ticks": 2001, "missed": 0, "late": 0, "rate_hz": pytest.approx(1000.0)}
    assert r2["ticks"] == 1501 and r2["missed"] == 500
    assert r2["rate_hz"] == pytest.approx(1500 / 2.0)  # (seq_last - seq_first) / span
    assert "r2 ran at 750 Hz of 1,000 Hz (500 missed ticks, 25.0 % of its slots)" in \
        "; ".join(doc["notes"])
    assert any(n.startswith("r2 had 4 failed ticks") for n in doc["notes"])
    assert not any(n.startswith("r1") for n in doc["notes"])
    assert doc["notes"] == result.notes
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| robot | ticks | missed | mean rate (Hz) |" in report
    assert "| r2 | 1,501 | 500 | 750.0 |" in report
    assert "> note: r2 ran at 750 Hz" in report
    assert json.loads((tmp_path / "out" / "summary.json").read_text()) == doc


def test_a_few_missed_ticks_are_no_note(tmp_path):
    path = tmp_path / "ok.mcap"
    _synthetic(path, skip_every=200, faults_at=None)  # 0.5 % of slots
    doc = analyze(path).doc
    assert doc["loops"]["r2"]["missed"] == 10 and doc["notes"] == []


def test_simulated_recording_has_loops_and_no_notes(tmp_path, metrics_schema):
    doc = analyze(record(tmp_path, duo())).doc
    jsonschema.validate(doc, metrics_schema)
    assert doc["loops"] == {r: {"ticks": 401, "missed": 0, "late": 0, "rate_hz": 100.0}
                            for r in ("r1", "r2")}
    assert doc["notes"] == []


def test_old_and_new_status_forms_read_alike(tmp_path):
    """A recording made before the leader had its own field (``"stale:r1"``) reads like one
    made after (status ``"stale"``, leader ``"r1"``): the same columns, the same episodes."""
    c = cfg.parse_config(FAST, "fast")
    path = tmp_path / "mixed.mcap"
    with RunWriter(path) as w:
        w.write_meta(c.name, FAST, 0)
        for seq in range(300):
            t = seq / 1000
            form = {"status": "ok"}
            if 100 <= seq < 150:
                form = {"status": "stale:r1"}  # as recorded before
            elif 200 <= seq < 250:
                form = {"status": "stale", "leader": "r1", "late": 3}
            w.write(f"swarm/{c.name}/r2/telemetry", TELEMETRY, {
                "formation": c.name, "robot": "r2", "seq": seq, "t": t, "errors": [0.0, 0.0],
                "estimate": None, "command": [0.5, 0.0], "applied": [0.5, 0.0],
                "saturated": False, "links": {}, "loop_hz": 1000.0, "missed": 0, **form},
                round(t * 1e9))
    run = read_run(path)
    tel = run.telemetry["r2"]
    assert sorted(tel.statuses) == ["ok", "stale"] and tel.leaders == ["r1"]
    assert (tel[120]["status"], tel[120]["leader"], tel[120]["late"]) == ("stale", "r1", 0)
    assert (tel[220]["status"], tel[220]["leader"], tel[220]["late"]) == ("stale", "r1", 3)
    assert tel[0]["leader"] is None
    episodes = follower_report(run, "r2", ["r1"], 0.001).episodes
    assert [why for _, _, why in episodes] == ["stale:r1", "stale:r1"]
    assert [x for a, b, _ in episodes for x in (a, b)] == pytest.approx([0.1, 0.15, 0.2, 0.25])


class _NisLog(SimpleNamespace):
    """The two telemetry columns the consistency check reads (t in s, NIS)."""

    def __len__(self) -> int:
        return len(self.t)


@pytest.mark.parametrize("scale, verdict", [(1.0, "consistent"), (1.6, "overconfident"),
                                            (0.6, "underconfident")])
def test_nis_verdict(scale, verdict):
    nis = scale * np.random.default_rng(0).chisquare(1, 2000)  # chi-square(1) if consistent
    c = filter_consistency(_NisLog(t=np.arange(2000) * 0.01, nis=nis), "r2", 20.0)
    assert c.verdict == verdict and c.samples == 1499  # after t = duration / 4 = 5 s
    assert c.band[0] < 1 < c.band[1]


def test_exp3_ekf_is_consistent_and_reported(tmp_path):
    src = ROOT / "configs" / "paper" / "exp3-ekf.toml"
    text = src.read_text().replace("duration = 40.0", "duration = 20.0")
    path = tmp_path / "run.mcap"
    record_simulation(cfg.parse_config(text, str(src)), path, text)
    result = analyze(path, out=tmp_path / "out")
    c = result.reports[0].consistency
    # The paper's configs tick every robot on one grid (phase_step = 0): t = 5.01 ... 20 s.
    assert c.verdict == "consistent" and c.samples == 1500
    assert 0.9 < c.mean_nis < 1.1 and 0.03 < c.share_above < 0.08
    links = json.loads((tmp_path / "out" / "links.json").read_text())
    assert links[0]["nis"]["verdict"] == "consistent"
    assert links[0]["nis"]["mean_nis"] == pytest.approx(c.mean_nis)
    report = (tmp_path / "out" / "report.md").read_text()
    assert "## Filter consistency (NIS)" in report and "**consistent**" in report
    assert "](nis.png)" in report and (tmp_path / "out" / "nis.png").stat().st_size > 10_000


def test_no_nis_without_an_ekf(tmp_path):
    result = analyze(record(tmp_path, duo()), out=tmp_path / "out")
    assert result.reports[0].consistency is None
    assert json.loads((tmp_path / "out" / "links.json").read_text())[0]["nis"] is None
    assert not (tmp_path / "out" / "nis.png").exists()


@pytest.mark.parametrize("loop, rate, kept", [
    ({"ticks": 600, "missed": 8, "rate_hz": 98.7}, 100.0, True),  # a short run's start-up
    ({"ticks": 6000, "missed": 55, "rate_hz": 99.1}, 100.0, True),  # under 1 % of a minute
    ({"ticks": 6000, "missed": 70, "rate_hz": 98.8}, 100.0, False),  # beyond 1 % and 0.5 s
    ({"ticks": 4830, "missed": 1170, "rate_hz": 766.0}, 1000.0, False),  # a 1 kHz run far behind
    ({"ticks": 6000, "missed": 0, "rate_hz": 90.0}, 100.0, False),  # slow without missing
])
def test_kept_rate_forgives_a_few_ticks_not_a_share(loop, rate, kept):
    from swarm.analysis.loops import kept_rate

    assert kept_rate(loop, rate) is kept
