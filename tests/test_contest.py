"""Contested data and the recording's own account of what it lacks, on recordings read back:
a second stream under a robot's name (conflicting sequence numbers, or jumps no robot can
make) is an interval of unknown errors, and holes and the recorder's events are notes."""

from __future__ import annotations

import dataclasses

import numpy as np

from swarm import config as cfg
from swarm.analysis.contest import contests
from swarm.analysis.evidence import event_notes, hole_notes, restart_notes
from swarm.analysis.recording import run_trace
from swarm.record.columns import RobotStates
from swarm.record.reader import read_run
from tests.test_analysis_trust import duo, record


def _with(states: RobotStates, rows: dict[str, np.ndarray]) -> RobotStates:
    """``states`` with ``rows`` appended (same fields), sorted by log time."""
    cols = {f.name: np.concatenate([getattr(states, f.name), rows[f.name]])
            for f in dataclasses.fields(states)}
    order = np.argsort(cols["log_time"], kind="stable")
    return RobotStates(**{k: v[order] for k, v in cols.items()})


def _forgery(s: RobotStates, a: float, b: float, dy: float, seq_shift: int) -> dict:
    """Copies of ``s``'s states stamped in ``[a, b)``, moved ``dy`` m, numbered + shift."""
    k = (s.t >= a) & (s.t < b)
    rows = {f.name: getattr(s, f.name)[k].copy() for f in dataclasses.fields(s)}
    rows["y"] = rows["y"] + dy
    rows["seq"] = rows["seq"] + seq_shift
    rows["log_time"] = rows["log_time"] + 1
    return rows


def test_a_clean_recording_has_no_contest_and_no_hole(tmp_path):
    run = read_run(record(tmp_path, duo(duration=4.0)))
    assert all(not contests(r, s, 0.8) for r, s in run.states.items())
    assert hole_notes(run) == []


def test_a_second_stream_is_contested_by_its_jumps_or_its_conflicts(tmp_path):
    text = duo(duration=6.0)
    config = cfg.parse_config(text, "duo")
    run = read_run(record(tmp_path, text))
    r1 = run.states["r1"]
    # Another stream under r1's name, 50 m aside: with numbers of its own (jumps only), or
    # under r1's numbers (conflicts as well).
    for shift, conflicts in ((100_000, 0), (0, 101)):
        forged = dataclasses.replace(run, states={**run.states, "r1": _with(
            r1, _forgery(r1, 2.0, 3.01, 50.0, shift))})
        (c,) = contests("r1", forged.states["r1"], 0.8)
        # From the first forgery to the first real state after the last one (the jump back).
        assert (round(c.start, 2), round(c.end, 2), c.conflicts) == (2.0, 3.01, conflicts)
        assert c.jumps >= 100 and c.top_speed > 100
        assert "r1's data is contested over 2.00-3.01 s" in c.note(["r2 <- r1"])
        # Trusted, the forged poses say the link diverged; contested, nothing is declared,
        # and the errors over the interval are unknown (NaN), the rest measured as usual.
        assert run_trace(forged, config).diverged
        trace = run_trace(forged, config, contested={"r1": [(c.start, c.end)]})
        clean = run_trace(run, config)
        assert not trace.diverged
        gone = ~np.isfinite(trace.links[0].errors[:, 0])
        window = (trace.t >= 1.99 - 1e-9) & (trace.t <= c.end + 0.25 + 1e-9)
        assert np.array_equal(gone, window | ~np.isfinite(clean.links[0].errors[:, 0]))
        np.testing.assert_array_equal(trace.links[0].errors[~gone], clean.links[0].errors[~gone])


def _restarted(s: RobotStates, down: float, up: float, beside: bool = False) -> RobotStates:
    """``s`` as if its robot stopped at ``down`` s and started again at ``up`` s: from its
    configured pose, its numbers from 0 (the first states of the run again, stamped later).
    ``beside``: the stopped robot went on all the same (a second sender, not a restart)."""
    keep = {f.name: getattr(s, f.name)[np.ones(len(s), bool) if beside else s.t < down]
            for f in dataclasses.fields(s)}
    k = s.t < s.t[-1] - up
    again = {f.name: getattr(s, f.name)[k].copy() for f in dataclasses.fields(s)}
    again["t"] = again["t"] + up
    for f in ("log_time", "publish_time"):
        again[f] = again[f] + int(up * 1e9) + 1
    return _with(RobotStates(**keep), again)


def test_a_restarted_robot_is_not_contested_a_second_sender_beside_it_is(tmp_path):
    text = duo(duration=6.0)
    config = cfg.parse_config(text, "duo")
    r1 = read_run(record(tmp_path, text)).states["r1"]
    origin = config.robot("r1").pose[:2]
    back = _restarted(r1, 2.0, 2.5)
    assert back.seq[np.argmax(back.t >= 2.5)] == 0
    assert contests("r1", back, 0.8, rate=config.rate, origin=origin) == []
    # Judged as one stream, the numbers it reused would be conflicts over the whole run.
    found = contests("r1", back, 0.8)
    assert sum(c.conflicts for c in found) == 400 and found[-1].end > 4.0, found
    # The same restart far from the robot's configured pose is no restart of this robot.
    assert contests("r1", back, 0.8, rate=config.rate, origin=(origin[0] + 5.0, origin[1]))
    # Beside the robot that went on, the fresh numbers interleave with its own: contested.
    beside = _restarted(r1, 2.0, 2.5, beside=True)
    (c,) = contests("r1", beside, 0.8, rate=config.rate, origin=origin)
    assert c.end > 5.9 and c.conflicts > 300 and c.jumps > 300, c


def test_a_restart_is_a_note_and_its_ticks_are_counted_run_by_run(tmp_path):
    text = duo(duration=6.0)
    run = read_run(record(tmp_path, text))
    r1 = run.states["r1"]
    back = _restarted(r1, 2.0, 2.5)
    hole = (back.t >= 3.0) & (back.t < 3.2)  # 20 ticks of the second run lost
    back = RobotStates(**{f.name: getattr(back, f.name)[~hole] for f in dataclasses.fields(back)})
    run = dataclasses.replace(run, states={**run.states, "r1": back}, telemetry={})
    # As one run the reused numbers fill the hole: nothing would be said.
    assert hole_notes(run) == []
    (note,) = hole_notes(run, {"r1": [2.5]})
    assert note.startswith("r1's recorded states have 1 hole: 20 of ") and "at 2.99-3.20 s" in note
    (note,) = restart_notes(run, {"r1": [2.5]})
    assert note.startswith("r1 restarted at 2.50 s after 0.51 s of silence") and "from 0" in note


def test_holes_and_the_recorders_events_are_notes_with_counts_and_times(tmp_path):
    run = read_run(record(tmp_path, duo(duration=4.0)))
    s = run.states["r2"]
    keep = ~(((s.t > 1.0) & (s.t < 1.3)) | ((s.t > 2.0) & (s.t < 2.05)))
    run.states["r2"] = RobotStates(*(getattr(s, f.name)[keep] for f in dataclasses.fields(s)))
    (note,) = hole_notes(run)
    lost = int(np.count_nonzero(~keep))
    assert note.startswith(f"r2's recorded states have 2 holes: {lost} of 401 ticks missing")
    assert "-1.30 s" in note and "-2.05 s" in note
    events = [
        {"t": 1.2, "robot": "r2", "event": "limited", "detail": "state: over its budget"},
        {"t": 2.2, "robot": "r2", "event": "limited", "detail": "999 more limited in 1.0 s: x"},
        {"t": 2.5, "robot": "", "event": "rejected", "detail": "state of 'x', not a robot"},
        {"t": 3.0, "robot": "r1", "event": "conflict", "detail": "4 more kept in 1.0 s: y"},
        {"t": 3.0, "robot": "r1", "event": "alive", "detail": ""},
    ]
    notes = event_notes(events)
    assert notes == [
        "the recorder refused 1 messages under no robot of the formation (payloads that "
        "failed the recorder's checks), at 2.50-2.50 s (1 s with some)",
        "the recorder recorded 4 conflicting messages of r1: different messages under one "
        "sequence number (more than one sender under its name), all kept, at 3.00-3.00 s "
        "(1 s with some)",
        "the recorder rate-limited r2: it sent more than its budget (a flood on its key; "
        "1,000 messages over it seen and not recorded, more dropped before the recorder saw "
        "them), at 1.20-2.20 s (2 s with some)",
    ]
