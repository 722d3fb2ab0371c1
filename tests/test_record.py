"""The MCAP recorder: real Zenoh sessions in one process, schemas, durability under SIGKILL."""

from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import jsonschema
import msgspec
import numpy as np
import pytest
import zenoh
from mcap.reader import make_reader
from mcap.writer import Writer

from swarm.net import keys
from swarm.net.keys import events_topic
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.net.stop import StopFlag
from swarm.record import schemas
from swarm.record.reader import read_run
from swarm.record.recorder import record
from swarm.record.writer import RunWriter
from swarm.wire.messages import LinkStats, Start, State, Telemetry, encode

ROOT = Path(__file__).resolve().parents[1]
F = "rec"
N = 50  # per robot and kind: 2 robots x (state + telemetry) x 50 = 200 messages
CFG = 'name = "rec"\nduration = 5.0\n'


def _state(robot: str, seq: int, t: float, formation: str = F, **kw: float) -> State:
    vals = dict(x=0.1 * seq, y=-0.2 * seq, theta=0.01 * seq, v=0.5, omega=0.05)
    vals.update(kw)
    return State(formation=formation, robot=robot, seq=seq, t=t, **vals)


def _telemetry(robot: str, seq: int, t: float) -> Telemetry:
    return Telemetry(
        formation=F, robot=robot, seq=seq, t=t, status="ok" if seq else "waiting",
        errors=(0.01 * seq, -0.02) if seq else None, estimate=None,
        command=(0.4, 0.1), applied=(0.4, 0.1), saturated=False,
        links={"L": LinkStats(received=seq, delivered=seq, age=0.01 if seq else None)},
        loop_hz=50.0, missed=0,
    )


def _wait(cond, timeout: float, what: str, period: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _events(path: Path) -> list[dict]:
    return read_run(path).events if path.exists() else []


# -- schemas ------------------------------------------------------------------------------------


def test_schemas_are_valid_2020_12_and_self_contained():
    for name, sch in schemas.SCHEMAS.items():
        jsonschema.Draft202012Validator.check_schema(sch)
        assert sch["$schema"].endswith("2020-12/schema")
        assert sch["title"] == name and sch["type"] == "object"
        assert "$ref" not in json.dumps(sch) and "$defs" not in sch
    tel = jsonschema.Draft202012Validator(schemas.TELEMETRY_SCHEMA)
    as_json = lambda m: json.loads(msgspec.json.encode(m))  # noqa: E731
    tel.validate(as_json(_telemetry("A", 3, 1.0)))
    tel.validate(as_json(_telemetry("A", 0, 0.0)))
    with pytest.raises(jsonschema.ValidationError):
        tel.validate({**as_json(_telemetry("A", 3, 1.0)), "errors": [1.0]})
    tel.validate({**as_json(_telemetry("A", 3, 1.0)), "status": "stale", "leader": "L"})
    with pytest.raises(jsonschema.ValidationError):  # the leader has its own field
        tel.validate({**as_json(_telemetry("A", 3, 1.0)), "status": "stale:L"})
    ev = jsonschema.Draft202012Validator(schemas.EVENT_SCHEMA)
    ev.validate({"t": 1.0, "robot": "A", "event": "gone", "detail": ""})
    with pytest.raises(jsonschema.ValidationError):
        ev.validate({"t": 1.0, "robot": "A", "event": "exploded", "detail": ""})


# -- the recorder over real Zenoh ---------------------------------------------------------------


def test_record_real_zenoh_sessions(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "run.mcap"
    epoch = time.time_ns()
    sent: dict[tuple[str, str, int], float] = {}
    garbage = 0
    with open_session(zenoh_config("router", listen=[ep])) as _router, \
            open_session(zenoh_config("client", connect=[ep])) as pub, \
            open_session(zenoh_config("client", connect=[ep])) as rec_session:
        token_b = pub.liveliness().declare_token(keys.alive_key(F, "B"))  # before: history
        stop = StopFlag(install=False)
        result: dict = {}

        def run() -> None:
            try:
                result["stats"] = record(
                    rec_session, F, out, stop, config_text=CFG, epoch_ns=epoch,
                )
            except BaseException as exc:  # surfaced by the assertion below
                result["error"] = exc

        th = threading.Thread(target=run, name="recorder", daemon=True)
        th.start()
        try:
            block = zenoh.CongestionControl.BLOCK
            pubs = {
                (r, k): pub.declare_publisher(
                    keys.state_key(F, r) if k == "state" else keys.telemetry_key(F, r),
                    congestion_control=block,
                )
                for r in ("A", "B") for k in ("state", "telemetry")
            }
            _wait(lambda: all(p.matching_status.matching for p in pubs.values()), 10,
                  "the subscriber")
            _wait(lambda: any(e["event"] == "alive" and e["robot"] == "B"
                              for e in _events(out)), 10, "B's alive event (history)")

            for seq in range(N):
                for r in ("A", "B"):
                    t = (time.time_ns() - epoch) / 1e9
                    sent[(r, "state", seq)] = t
                    pubs[(r, "state")].put(encode(_state(r, seq, t)))
                    t = (time.time_ns() - epoch) / 1e9
                    sent[(r, "telemetry", seq)] = t
                    pubs[(r, "telemetry")].put(encode(_telemetry(r, seq, t)))
                if seq == 10:
                    pubs[("A", "state")].put(b"\x00\x01garbage")
                    pubs[("B", "telemetry")].put(b"\xc1")
                    pubs[("A", "state")].put(encode(_state("A", 999, 0.5, x=math.nan)))
                    pubs[("B", "state")].put(encode(_state("Z", 999, 0.5)))  # wrong robot
                    pubs[("A", "telemetry")].put(encode(_state("A", 999, 0.5)))  # wrong type
                    garbage += 5
                    pub.put(f"swarm/{F}/A/other", b"x", congestion_control=block)
                    pub.put(f"swarm/{F}/status", b"y", congestion_control=block)
                if seq % 10 == 0:
                    time.sleep(0.01)

            token_c = pub.liveliness().declare_token(keys.alive_key(F, "C"))
            _wait(lambda: any(e["event"] == "alive" and e["robot"] == "C"
                              for e in _events(out)), 10, "C's alive event")
            token_c.undeclare()

            def complete():
                run_ = read_run(out)
                ok = (
                    all(len(run_.states.get(r, [])) == N for r in ("A", "B"))
                    and all(len(run_.telemetry.get(r, [])) == N for r in ("A", "B"))
                    and any(e["event"] == "gone" and e["robot"] == "C" for e in run_.events)
                )
                return run_ if ok else None

            live = _wait(complete, 10, "everything to reach the file")
            assert live.truncated  # read while still being written: no footer yet
        finally:
            stop.set()
            th.join(timeout=10)
        assert not th.is_alive(), "recorder did not stop"
        assert "error" not in result, result.get("error")
        token_b.undeclare()

    stats = result["stats"]
    topics = {keys.state_key(F, r) for r in "AB"} | {keys.telemetry_key(F, r) for r in "AB"}
    for topic in topics:
        assert stats.counts[topic] == N
    assert stats.rejected == garbage
    assert stats.overflow == 0
    assert stats.ignored == {f"swarm/{F}/A/other": 1, f"swarm/{F}/status": 1}
    n_events = stats.counts[events_topic(F)]
    # Refusals are throttled: per robot, the first with its reason, then one count of the rest
    # (A: 3 refused, B: 2); plus alive B, alive C, gone C.
    assert n_events == stats.events == 2 * 2 + 3
    refused = [e for e in read_run(out).events if e["event"] == "rejected"]
    assert any(e["robot"] == "A" and e["detail"].startswith("2 more refused") for e in refused)
    assert any(e["robot"] == "B" and e["detail"].startswith("1 more refused") for e in refused)

    # -- independently, with the mcap library and jsonschema --------------------------------
    with open(out, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        visual = stats.counts.get("/tf", 0) + stats.counts.get("/scene", 0)  # Foxglove views
        assert visual > 0
        assert summary is not None
        assert summary.statistics.message_count == 4 * N + n_events + visual
        assert len(summary.chunk_indexes) >= 1
        counts: dict[str, int] = {}
        validators: dict[int, jsonschema.Draft202012Validator] = {}
        last_log = 0
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            if schema.id not in validators:
                sch = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(sch)
                validators[schema.id] = jsonschema.Draft202012Validator(sch)
            obj = json.loads(message.data)
            validators[schema.id].validate(obj)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert message.log_time >= last_log, "log times go back in file order"
            last_log = message.log_time
            parsed = keys.parse(channel.topic)
            if channel.topic == events_topic(F):
                assert schema.name == schemas.EVENT
                assert message.publish_time == message.log_time
                continue
            if channel.topic in ("/tf", "/scene"):
                assert schema.name in schemas.FOXGLOVE_SCHEMAS
                continue
            _, robot, kind = parsed
            assert schema.name == (schemas.STATE if kind == "state" else schemas.TELEMETRY)
            assert obj["robot"] == robot and obj["formation"] == F
            t_sent = sent[(robot, kind, obj["seq"])]
            assert obj["t"] == t_sent
            assert message.publish_time == epoch + round(t_sent * 1e9)
            assert message.publish_time <= message.log_time + 1_000_000  # same clock
        metadata = list(reader.iter_metadata())
    views = {t: stats.counts[t] for t in ("/tf", "/scene") if t in stats.counts}
    assert counts == {**{t: N for t in topics}, events_topic(F): n_events, **views}
    assert [m.name for m in metadata] == [f"swarm/{F}/meta"]
    assert metadata[0].metadata["config"] == CFG

    # -- with read_run ----------------------------------------------------------------------
    run_ = read_run(out)
    assert not run_.truncated and run_.error is None
    assert run_.formation == F and run_.config_text == CFG and run_.epoch_ns == epoch
    assert run_.robots == ["A", "B"] and run_.other_topics == {} and run_.undecodable == 0
    assert run_.messages == 4 * N + n_events + visual
    assert run_.visual_topics == views
    for r in ("A", "B"):
        st = run_.states[r]
        np.testing.assert_array_equal(st.seq, np.arange(N))
        np.testing.assert_allclose(st.x, 0.1 * np.arange(N))
        np.testing.assert_array_equal(
            st.t, [sent[(r, "state", s)] for s in range(N)])
        assert np.all(np.diff(st.log_time) >= 0)
        assert st.log_time.dtype == np.int64 and st.publish_time[0] > 10**18
        assert [m["seq"] for m in run_.telemetry[r]] == list(range(N))
        assert run_.telemetry[r][5]["links"]["L"]["received"] == 5
        assert len(run_.telemetry_log_time[r]) == N
    ev = [(e["event"], e["robot"]) for e in run_.events]
    assert ev.count(("alive", "B")) == 1
    assert ev.index(("alive", "C")) < ev.index(("gone", "C"))
    rejected = [e for e in run_.events if e["event"] == "rejected"]
    assert len(rejected) == 4  # throttled: the first refusal per robot, then a count
    assert sorted(e["robot"] for e in rejected) == ["A", "A", "B", "B"]
    assert any("non-finite" in e["detail"] for e in rejected)
    assert any("names rec/Z" in e["detail"] for e in rejected)
    assert all(0 < len(e["detail"]) <= 200 for e in rejected)


def test_a_recorder_behind_its_input_drains_zenoh_between_slices_and_loses_nothing(
        tmp_path, monkeypatch):
    """A sink slower than the arrivals (1 ms a sample against 2 samples a ms): the samples
    still leave Zenoh's queue at least every SLICE items of work, where each one holds Zenoh's
    receive buffer (a recorder seconds behind 40 robots grew to 600-700 MiB), and everything
    is recorded in order. Before, each drain took everything queued and the next waited for
    all of it to be written: the drains grew to most of the backlog."""
    import swarm.record.recorder as recorder_mod

    class SlowSink(recorder_mod._Sink):
        def handle(self, *item):
            time.sleep(0.001)
            super().handle(*item)

    taken: list[int] = []

    class CountingInbox(recorder_mod.Inbox):
        def take(self):
            items = super().take()
            taken.append(len(items))
            return items

    monkeypatch.setattr(recorder_mod, "_Sink", SlowSink)
    monkeypatch.setattr(recorder_mod, "Inbox", CountingInbox)
    monkeypatch.setattr(recorder_mod, "SLICE", 50)
    n = 1500
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "run.mcap"
    epoch = time.time_ns()
    with open_session(zenoh_config("router", listen=[ep])) as _router, \
            open_session(zenoh_config("client", connect=[ep])) as pub, \
            open_session(zenoh_config("client", connect=[ep])) as rec_session:
        stop = StopFlag(install=False)
        result: dict = {}
        th = threading.Thread(target=lambda: result.update(stats=record(
            rec_session, F, out, stop, config_text=CFG, epoch_ns=epoch)), daemon=True)
        th.start()
        try:
            p = pub.declare_publisher(keys.state_key(F, "A"),
                                      congestion_control=zenoh.CongestionControl.BLOCK)
            _wait(lambda: p.matching_status.matching, 10, "the recorder's subscriber")
            for seq in range(n):  # 2 a millisecond, in bursts of 20
                p.put(encode(_state("A", seq, (time.time_ns() - epoch) / 1e9, theta=0.0)))
                if seq % 20 == 19:
                    time.sleep(0.01)
            _wait(lambda: len(read_run(out).states.get("A", [])) == n, 30, "every state")
        finally:
            stop.set()
            th.join(timeout=30)
    assert not th.is_alive() and "stats" in result
    assert result["stats"].counts[keys.state_key(F, "A")] == n
    run_ = read_run(out)
    np.testing.assert_array_equal(run_.states["A"].seq, np.arange(n))
    assert np.all(np.diff(run_.states["A"].log_time) >= 0)
    # Each drain got what arrived during one slice (50 ms of the slow sink: ~100), with room
    # for a slow machine; draining everything queued at once would take most of the 1500.
    assert max(taken) <= 400, taken


# -- the reader on damaged files ----------------------------------------------------------------


def _write_sample(path: Path, n: int = 120, every: int = 20) -> list[int]:
    with RunWriter(path, fsync=False) as w:
        w.write_meta("dmg", "cfg", 0)
        for i in range(n):
            w.write(keys.state_key("dmg", "A"), schemas.STATE,
                    _state("A", i, i * 0.01, formation="dmg"), 10**9 + i, 10**9 + i)
            if (i + 1) % every == 0:
                w.flush()
    return list(range(n))


def test_writer_memory_does_not_grow_with_the_number_of_chunks(tmp_path):
    """Chunk indexes wait on disk (swarm.record.chunkindex), not in memory: an hour of 0.25 s
    chunks must not cost the recorder megabytes. The summary still lists every chunk, and a
    time-range read (which goes through the chunk indexes) finds each chunk's messages."""
    import tracemalloc

    topics = [f"swarm/{F}/r{i}/state" for i in range(12)]  # per-chunk offsets for 12 channels
    path = tmp_path / "long.mcap"
    tracemalloc.start()
    try:
        with RunWriter(path, fsync=False) as w:
            def chunks(first: int, n: int) -> None:
                for c in range(first, first + n):
                    for topic in topics:
                        w.write(topic, schemas.STATE, _state("A", c, c * 0.25), 10**18 + c * 10**6)
                    w.flush()
            chunks(0, 100)
            before = tracemalloc.get_traced_memory()[0]
            chunks(100, 1500)
            grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    # mcap's own list of ChunkIndex objects grew ~1 KB a chunk here (1.5 MB for these 1500).
    assert grown < 100_000, f"the writer grew {grown} B over 1500 chunks"
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) == 1600 == summary.statistics.chunk_count
        assert [ci.message_start_time for ci in summary.chunk_indexes] == [
            10**18 + c * 10**6 for c in range(1600)]
        picked = list(reader.iter_messages(starting_at=10**18 + 777 * 10**6,
                                           ending_before=10**18 + 779 * 10**6))
    assert len(picked) == 2 * len(topics)


def test_reader_recovers_every_complete_chunk_of_a_truncated_file(tmp_path):
    full = tmp_path / "full.mcap"
    seqs = _write_sample(full)
    data = full.read_bytes()
    clean = read_run(full)
    assert not clean.truncated and len(clean.states["A"]) == len(seqs)
    cut = tmp_path / "cut.mcap"
    last = -1
    for size in [0, 3, 8, 20, *range(40, len(data), 97), len(data) - 1]:
        cut.write_bytes(data[:size])
        run_ = read_run(cut)
        assert run_.truncated and run_.error
        got = list(run_.states["A"].seq) if "A" in run_.states else []
        assert got == seqs[: len(got)], "recovered messages must be a prefix"
        assert len(got) >= last, "a longer prefix never recovers less"
        assert len(got) % 20 == 0  # whole chunks only
        last = len(got)
        if size > 200:
            assert run_.config_text == "cfg"
    assert last == len(seqs)  # everything but the footer/summary region


@pytest.mark.parametrize("footer", [True, False])
def test_reader_skips_a_corrupt_chunk_and_reads_on(tmp_path, footer):
    path = tmp_path / "c.mcap"
    _write_sample(path)
    data = bytearray(path.read_bytes())
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    mid = summary.chunk_indexes[2]
    data[mid.chunk_start_offset + mid.chunk_length - 5] ^= 0xFF  # inside compressed data
    if not footer:
        data = data[:summary.chunk_indexes[-1].chunk_start_offset + 200]  # last chunk cut too
    path.write_bytes(bytes(data))
    run_ = read_run(path)
    assert run_.truncated and "1 damaged chunk skipped" in run_.error
    assert run_.damaged == [mid.chunk_start_offset]
    kept = list(range(40)) + list(range(60, 100 if not footer else 120))
    assert list(run_.states["A"].seq) == kept
    assert (run_.ending is None) is footer  # without: the cut last chunk is reported too
    assert footer or "file ends inside an incomplete record" in run_.error


def test_reader_keeps_unknown_channels_as_other_topics(tmp_path):
    path = tmp_path / "o.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("swarm.State", "jsonschema", schemas.schema_bytes(schemas.STATE))
        other = w.register_schema("foo.Bar", "jsonschema", b"{}")
        c1 = w.register_channel(keys.state_key("o", "A"), "json", sid)
        c2 = w.register_channel("/camera", "json", other)
        c3 = w.register_channel("swarm/o/A/extra", "json", other)
        c4 = w.register_channel(keys.state_key("o", "B"), "json", sid)
        w.add_message(c1, 5, msgspec.json.encode(_state("A", 0, 0.0, formation="o")), 5)
        for i in range(3):
            w.add_message(c2, 6 + i, b'{"a": 1}', 6)
        w.add_message(c3, 9, b"{}", 9)
        w.add_message(c4, 10, b'{"robot": "B"}', 10)  # state channel, bad content
        w.finish()
    run_ = read_run(path)
    assert not run_.truncated
    assert run_.other_topics == {"/camera": 3, "swarm/o/A/extra": 1}
    assert run_.undecodable == 1 and list(run_.states) == ["A"] and run_.formation == "o"
    with pytest.raises(ValueError):
        (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
        read_run(tmp_path / "junk.mcap")


# -- durability: SIGKILL a writing process ------------------------------------------------------

CHILD = textwrap.dedent("""
    import sys, time
    from swarm.record.writer import RunWriter
    path, side = sys.argv[1], sys.argv[2]
    w = RunWriter(path, flush_every=0.5)
    w.write_meta("dur", "name = 'dur'\\n", 0)
    with open(side, "a") as s:
        i, nxt = 0, time.monotonic()
        while True:
            now = time.time_ns()
            msg = dict(formation="dur", robot="A", seq=i, t=now / 1e9, x=float(i), y=0.0,
                       theta=0.0, v=0.0, omega=0.0)
            w.write("swarm/dur/A/state", "swarm.State", msg, now, now)
            s.write(f"{i} {now}\\n")
            s.flush()
            i += 1
            nxt += 0.01
            time.sleep(max(0.0, nxt - time.monotonic()))
""")


def test_sigkill_loses_at_most_the_last_half_second(tmp_path):
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    out, side = tmp_path / "k.mcap", tmp_path / "written.txt"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen([sys.executable, str(script), str(out), str(side)], env=env)
    try:
        def lines() -> list[str]:
            if not side.exists():
                return []
            text = side.read_text()
            return text.splitlines() if text.endswith("\n") else text.splitlines()[:-1]

        _wait(lambda: child.poll() is not None or len(lines()) >= 200, 20, "2 s of writing")
        time.sleep(random.uniform(0.0, 0.3))  # kill at any phase of the flush cycle
        assert child.poll() is None, "writer child died"
        kill_ns = time.time_ns()
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=10)
    written = [tuple(map(int, line.split())) for line in lines()]
    assert [s for s, _ in written] == list(range(len(written)))
    run_ = read_run(out)
    assert run_.truncated and run_.config_text == "name = 'dur'\n"
    got = list(run_.states["A"].seq) if "A" in run_.states else []
    assert got == list(range(len(got))), "recovered messages are a prefix of those written"
    lost = written[len(got):]
    oldest_lost_age = (kill_ns - lost[0][1]) / 1e9 if lost else 0.0
    print(f"\nSIGKILL after {len(written)} messages: recovered {len(got)}, lost {len(lost)}, "
          f"oldest lost message written {oldest_lost_age:.3f} s before the kill")
    assert oldest_lost_age <= 0.5
    assert all(t > kill_ns - 500_000_000 for _, t in lost)
    assert len(got) >= len(written) - 55


# -- the command --------------------------------------------------------------------------------


def test_cli_records_until_sigterm_and_closes_the_file(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "cli.mcap"
    cfg = tmp_path / "f.toml"
    cfg.write_text(CFG)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with open_session(zenoh_config("router", listen=[ep])) as _router, \
            open_session(zenoh_config("client", connect=[ep])) as pub:
        proc = subprocess.Popen(
            [sys.executable, "-m", "swarm", "record", "--formation", F, "--connect", ep,
             "--out", str(out), "--config", str(cfg)],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        try:
            p = pub.declare_publisher(keys.state_key(F, "A"),
                                      congestion_control=zenoh.CongestionControl.BLOCK)
            _wait(lambda: proc.poll() is not None or p.matching_status.matching, 15, "the recorder")
            assert proc.poll() is None, proc.communicate()
            # Nothing is recorded before the run's start signal gives the recorder its epoch.
            p.put(encode(_state("A", 0, 0.0)))
            epoch = time.time()
            pub.put(keys.start_key(F), encode(Start(F, epoch)))
            time.sleep(0.3)
            for i in range(20):
                p.put(encode(_state("A", i, time.time() - epoch)))
            _wait(lambda: len(read_run(out).states.get("A", [])) == 20, 10, "20 states")
            proc.send_signal(signal.SIGTERM)
            stdout, stderr = proc.communicate(timeout=15)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate(timeout=10)
    assert proc.returncode == 0, stderr
    assert "swarm/rec/A/state: 20" in stdout and "rejected 1" in stdout
    run_ = read_run(out)
    assert not run_.truncated and len(run_.states["A"]) == 20 and run_.config_text == CFG


def test_cli_bad_usage_exits_2(tmp_path):
    from swarm.cli import main as swarm

    def main(argv):
        return swarm(["record", *argv])

    with pytest.raises(SystemExit) as exc:
        main(["--formation", F])  # --out missing
    assert exc.value.code == 2
    assert main(["--formation", "a/b", "--out", str(tmp_path / "x.mcap")]) == 2
    (tmp_path / "plain").write_text("a file, not a directory")
    assert main(["--formation", F, "--out", str(tmp_path / "plain" / "x.mcap")]) == 2
    assert main(["--formation", F, "--out", str(tmp_path / "x.mcap"), "--duration", "0"]) == 2


def test_cli_whose_reader_is_gone_still_finishes_its_file_and_exits_0(tmp_path):
    # Its terminal closed, or the pipe's reader left: its last line cannot be written, and
    # that must not turn a finished recording into a failure.
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "cli.mcap"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with open_session(zenoh_config("router", listen=[ep])):
        proc = subprocess.Popen(
            [sys.executable, "-m", "swarm", "record", "--formation", F, "--connect", ep,
             "--out", str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        try:
            proc.stdout.close()  # nobody reads what it prints
            _wait(lambda: proc.poll() is not None or (out.exists() and out.stat().st_size),
                  30, "the recorder")
            proc.send_signal(signal.SIGHUP)
            stderr = proc.communicate(timeout=30)[1].decode()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate(timeout=10)
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr and "BrokenPipe" not in stderr, stderr
    assert not read_run(out).truncated
