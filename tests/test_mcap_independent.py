"""Every recording the project writes, read back by a reader that is not the project's own.

``tools/mcapcheck/check.mjs`` reads the file with Foxglove's TypeScript ``@mcap/core`` under node
(not this project's code, not the Python ``mcap`` package it writes with), checks the chunk,
summary, attachment and data-section CRCs, and validates every JSON message against its
channel's JSON Schema with ajv (draft 2020-12). ``tools/test`` installs its node packages from
``tools/mcapcheck/package-lock.json``; without node (or those packages) these tests skip, and
fail under ``CI=true``.

To cover a new way the project writes recordings, register a producer in
``RECORDING_PRODUCERS`` with ``@producer("name")``: a function of a fresh directory that writes
one recording and returns its path. ``test_recording_reads_back_independently`` runs on each.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh
from mcap.reader import make_reader
from mcap.writer import Writer

from swarm.net import keys
from swarm.net.keys import events_topic
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.net.stop import StopFlag
from swarm.record import schemas
from swarm.record.recorder import record
from swarm.record.writer import RunWriter
from swarm.wire.messages import LinkStats, State, Telemetry, encode
from tests.conftest import IN_CI, ROOT

MCAPCHECK = ROOT / "tools" / "mcapcheck"
CHECK = MCAPCHECK / "check.mjs"
NODE_PACKAGES = ("@mcap/core", "ajv", "@foxglove/wasm-zstd", "@foxglove/wasm-lz4", "@foxglove/crc")
CHECK_TIMEOUT = 120.0
F = "indep"
SCHEMA_NAMES = {schemas.STATE, schemas.TELEMETRY, schemas.EVENT, *schemas.FOXGLOVE_SCHEMAS}

CheckFn = Callable[..., dict]


# -- the independent reader ---------------------------------------------------------------------


def _unavailable(reason: str) -> None:
    """Skip, or fail under CI=true, where the independent check must run."""
    if IN_CI:
        pytest.fail(f"{reason} (CI=true: the independent MCAP check must run)", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="module")
def mcapcheck() -> CheckFn:
    """``mcapcheck(path, *args)``: check.mjs's JSON result for ``path`` (exit code checked)."""
    node = shutil.which("node")
    if node is None:
        _unavailable("node is not on PATH: install Node.js >= 18 (tools/test then installs "
                     "tools/mcapcheck's packages)")
    missing = [p for p in NODE_PACKAGES
               if not (MCAPCHECK / "node_modules" / p / "package.json").is_file()]
    if missing:
        _unavailable(f"tools/mcapcheck/node_modules lacks {', '.join(missing)}: run tools/test, "
                     "or `npm ci` in tools/mcapcheck")

    def run(path: Path, *args: str, timeout: float = CHECK_TIMEOUT) -> dict:
        proc = subprocess.run(
            [node, str(CHECK), str(path), *args], capture_output=True, text=True,
            timeout=timeout, cwd=MCAPCHECK,
        )
        lines = proc.stdout.strip().splitlines()
        assert len(lines) == 1, f"check.mjs printed {proc.stdout!r}, stderr {proc.stderr!r}"
        result = json.loads(lines[0])
        assert proc.returncode == (0 if result["ok"] else 1), (proc.returncode, result, proc.stderr)
        return result

    return run


def _python_counts(path: Path) -> dict[str, int]:
    """Messages per topic according to the Python ``mcap`` reader (CRCs checked)."""
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        for _, channel, _ in make_reader(f, validate_crcs=True).iter_messages(
                log_time_order=False):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def _assert_clean(result: dict, path: Path) -> None:
    """A complete recording, every CRC that it has checked, every message valid."""
    assert result["ok"], result
    assert result["errors"] == [] and result["invalid"] == [] and result["invalid_count"] == 0
    assert not result["truncated"]
    assert result["crc_checked"] and result["crc"]["summary"] is True
    assert result["crc"]["data_section"] is True  # RunWriter writes data-section CRCs
    assert result["crc"]["chunks"] == result["crc"]["chunks_total"] >= 1  # each chunk has a CRC
    assert result["skipped"] == [], "every channel must be JSON with a JSON Schema"
    assert {s["encoding"] for s in result["schemas"]} == {"jsonschema"}
    assert {s["name"] for s in result["schemas"]} <= SCHEMA_NAMES
    assert result["messages"] > 0
    counts = _python_counts(path)
    assert result["messages"] == sum(counts.values())
    assert result["channels"] == counts
    assert result["indexed"]["messages"] == result["messages"]
    assert result["indexed"]["statistics_messages"] == result["messages"]


# -- message builders ---------------------------------------------------------------------------


def _state(robot: str, seq: int, t: float, formation: str = F) -> State:
    return State(formation=formation, robot=robot, seq=seq, t=t, x=0.1 * seq, y=-0.2 * seq,
                 theta=0.01 * seq, v=0.5, omega=-0.05)


def _telemetry(robot: str, seq: int, t: float, formation: str = F) -> Telemetry:
    return Telemetry(
        formation=formation, robot=robot, seq=seq, t=t, status="ok" if seq else "waiting",
        errors=(0.01 * seq, -0.02) if seq else None, estimate=(1.5, -2.0) if seq % 2 else None,
        command=(0.4, 0.1), applied=(0.4, 0.1), saturated=seq % 7 == 0,
        links={"L": LinkStats(received=seq, delivered=seq, age=0.01 if seq else None,
                              latency=0.001 if seq else None)},
        loop_hz=50.0, missed=0,
    )


def _write_run(path: Path, n: int = 60, compression: str = "zstd", every: int = 20) -> int:
    """A RunWriter recording: State, Telemetry and Event messages, a flush every ``every``
    ticks (several chunks), metadata and an attachment. Returns the message count."""
    with RunWriter(path, fsync=False, compression=compression) as w:
        w.write_meta(F, f'name = "{F}"\n', 10**18)
        w.add_attachment("config.toml", f'name = "{F}"\n'.encode())
        for i in range(n):
            t = 0.01 * i
            stamp = 10**18 + i * 10**7
            for r in ("A", "B"):
                w.write(keys.state_key(F, r), schemas.STATE, _state(r, i, t), stamp, stamp)
            w.write(keys.telemetry_key(F, "B"), schemas.TELEMETRY, _telemetry("B", i, t), stamp)
            if (i + 1) % every == 0:
                w.flush()
        for event in ("alive", "gone", "rejected"):
            ev = {"t": 1.0, "robot": "B", "event": event, "detail": "undecodable: x"}
            w.write(events_topic(F), schemas.EVENT, ev, 2 * 10**18)
        return w.total


def _wait(cond: Callable[[], object], timeout: float, what: str, period: float = 0.05) -> object:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = cond()
        if got:
            return got
        time.sleep(period)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


# -- the project's recording producers ----------------------------------------------------------

RECORDING_PRODUCERS: dict[str, Callable[[Path], Path]] = {}


def producer(name: str) -> Callable[[Callable[[Path], Path]], Callable[[Path], Path]]:
    """Register a producer: ``fn(directory) -> path of the recording it wrote there``."""
    def register(fn: Callable[[Path], Path]) -> Callable[[Path], Path]:
        assert name not in RECORDING_PRODUCERS, name
        RECORDING_PRODUCERS[name] = fn
        return fn
    return register


@producer("run-writer-zstd")
def _run_writer_zstd(tmp: Path) -> Path:
    _write_run(tmp / "w.mcap", compression="zstd")
    return tmp / "w.mcap"


@producer("run-writer-lz4")
def _run_writer_lz4(tmp: Path) -> Path:
    _write_run(tmp / "w.mcap", compression="lz4")
    return tmp / "w.mcap"


@producer("run-writer-none")
def _run_writer_none(tmp: Path) -> Path:
    _write_run(tmp / "w.mcap", compression="none")
    return tmp / "w.mcap"


def _record_over_zenoh(out: Path, n: int = 40, live_check: CheckFn | None = None) -> dict:
    """The recorder on real in-process Zenoh sessions (router + two clients): two robots'
    state and telemetry, undecodable payloads (rejected events), a liveliness token that comes
    and goes. ``live_check``, if given, is run on the file while it is still being written.
    Returns the recorder's stats and the live check's result."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    result: dict = {}
    with open_session(zenoh_config("router", listen=[ep])) as _router, \
            open_session(zenoh_config("client", connect=[ep])) as pub, \
            open_session(zenoh_config("client", connect=[ep])) as rec_session:
        stop = StopFlag(install=False)

        def run() -> None:
            try:
                result["stats"] = record(rec_session, F, out, stop, config_text=f"name = '{F}'\n",
                                         epoch_ns=time.time_ns())
            except BaseException as exc:  # surfaced by the assertion below
                result["error"] = exc

        th = threading.Thread(target=run, name="recorder", daemon=True)
        th.start()
        try:
            block = zenoh.CongestionControl.BLOCK
            pubs = {
                (r, k): pub.declare_publisher(
                    keys.state_key(F, r) if k == "state" else keys.telemetry_key(F, r),
                    congestion_control=block)
                for r in ("A", "B") for k in ("state", "telemetry")
            }
            _wait(lambda: all(p.matching_status.matching for p in pubs.values()), 10,
                  "the recorder's subscriber")
            token = pub.liveliness().declare_token(keys.alive_key(F, "A"))
            t0 = time.time()
            for seq in range(n):
                for r in ("A", "B"):
                    pubs[(r, "state")].put(encode(_state(r, seq, time.time() - t0)))
                    pubs[(r, "telemetry")].put(encode(_telemetry(r, seq, time.time() - t0)))
                if seq == n // 2:
                    pubs[("A", "state")].put(b"\x00garbage")
                    pubs[("B", "telemetry")].put(encode(_state("B", 999, 0.5)))  # wrong type
                if seq % 10 == 0:
                    time.sleep(0.01)
            token.undeclare()
            if live_check is not None:
                expected = 4 * n

                def live_done() -> dict | None:
                    res = live_check(out, "--allow-truncated")
                    data = sum(c for t, c in res["channels"].items()
                               if t not in (events_topic(F), "/tf", "/scene"))
                    return res if data == expected else None

                result["live"] = _wait(live_done, 20, "every message in the live file", 0.2)
        finally:
            stop.set()
            th.join(timeout=15)
        assert not th.is_alive(), "recorder did not stop"
        assert "error" not in result, result.get("error")
    return result


@producer("recorder-zenoh")
def _recorder_zenoh(tmp: Path) -> Path:
    out = tmp / "rec.mcap"
    stats = _record_over_zenoh(out)["stats"]
    assert stats.total > 0 and stats.overflow == 0
    return out


@producer("swarm-launch-chain5")
def _swarm_launch_chain5(tmp: Path) -> Path:
    out = tmp / "launch"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-m", "swarm", "launch", "configs/chain5.toml", "--duration", "3",
         "--no-live", "--out", str(out)],
        capture_output=True, text=True, timeout=240, cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
    )
    assert proc.returncode == 0, f"swarm launch failed:\n{proc.stdout}\n{proc.stderr}"
    return out / "run.mcap"


# -- every producer -----------------------------------------------------------------------------


@producer("swarm-sim-exp3-ekf")
def _swarm_sim(tmp: Path) -> Path:
    out = tmp / "sim"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-m", "swarm", "sim", "configs/paper/exp3-ekf.toml", "--duration", "5",
         "--quiet", "--out", str(out)],
        capture_output=True, text=True, timeout=240, cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
    )
    assert proc.returncode == 0, f"swarm sim failed:\n{proc.stdout}\n{proc.stderr}"
    return out / "run.mcap"


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.slow) if "launch" in n else n for n in RECORDING_PRODUCERS])
def test_recording_reads_back_independently(name, tmp_path, mcapcheck):
    path = RECORDING_PRODUCERS[name](tmp_path)
    assert path.is_file(), f"{name} wrote no {path}"
    _assert_clean(mcapcheck(path), path)


# -- (a) RunWriter ------------------------------------------------------------------------------


def test_run_writer_counts_match(tmp_path, mcapcheck):
    path = tmp_path / "a.mcap"
    total = _write_run(path, n=60, every=20)
    res = mcapcheck(path)
    _assert_clean(res, path)
    assert res["messages"] == total == 60 * 3 + 3
    assert res["channels"] == {
        keys.state_key(F, "A"): 60, keys.state_key(F, "B"): 60,
        keys.telemetry_key(F, "B"): 60, events_topic(F): 3,
    }
    assert {s["name"] for s in res["schemas"]} == {schemas.STATE, schemas.TELEMETRY,
                                                   schemas.EVENT}
    assert res["crc"]["chunks"] >= 3 and res["crc"]["attachments"] == 1


# -- (b) the recorder over real Zenoh, live and closed ------------------------------------------


def test_recorder_live_and_closed(tmp_path, mcapcheck):
    out = tmp_path / "rec.mcap"
    n = 40
    got = _record_over_zenoh(out, n=n, live_check=mcapcheck)
    live = got["live"]  # read while the recorder was still writing: no footer yet
    assert live["ok"] and live["truncated"] and live["errors"] == [], live
    assert live["crc_checked"] and live["invalid_count"] == 0 and live["indexed"] is None
    stats = got["stats"]
    res = mcapcheck(out)
    _assert_clean(res, out)
    assert res["channels"] == stats.counts
    views = stats.counts.get("/tf", 0) + stats.counts.get("/scene", 0)  # Foxglove channels
    assert views > 0
    assert res["messages"] == stats.total == 4 * n + stats.events + views
    assert stats.rejected == 2 and stats.events >= 2  # + alive/gone when seen
    assert {s["name"] for s in res["schemas"]} == SCHEMA_NAMES


# -- (c) corruption -----------------------------------------------------------------------------


def _flip_in_chunk(src: Path, dst: Path, index: int = 1, back: int = 5) -> None:
    """Copy ``src`` to ``dst`` with one byte inverted near the end of chunk ``index``'s data."""
    data = bytearray(src.read_bytes())
    with open(src, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    chunk = chunks[min(index, len(chunks) - 1)]
    data[chunk.chunk_start_offset + chunk.chunk_length - back] ^= 0xFF
    dst.write_bytes(bytes(data))


def test_flipped_byte_in_uncompressed_chunk_is_a_crc_error(tmp_path, mcapcheck):
    src, bad = tmp_path / "a.mcap", tmp_path / "bad.mcap"
    total = _write_run(src, compression="none")
    _flip_in_chunk(src, bad)
    res = mcapcheck(bad)
    assert not res["ok"]
    crc_errors = [e for e in res["errors"] if "Incorrect chunk CRC" in e]
    assert any(e.startswith("stream reader:") for e in crc_errors), res["errors"]
    assert any(e.startswith("indexed reader:") for e in crc_errors), res["errors"]
    assert res["messages"] < total


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_flipped_byte_in_compressed_chunk_is_an_error(tmp_path, mcapcheck, compression):
    src, bad = tmp_path / "a.mcap", tmp_path / "bad.mcap"
    _write_run(src, compression=compression)
    for back in (5, 40):
        _flip_in_chunk(src, bad, back=back)
        res = mcapcheck(bad)
        assert not res["ok"]
        # The chunk CRC catches what still decompresses; the rest does not decompress.
        assert any("Incorrect chunk CRC" in e or "does not decompress" in e
                   for e in res["errors"]), res["errors"]


def test_corrupt_recorder_chunk_fails(tmp_path, mcapcheck):
    src, bad = tmp_path / "rec.mcap", tmp_path / "bad.mcap"
    _record_over_zenoh(src, n=20)
    _flip_in_chunk(src, bad, index=0, back=8)
    res = mcapcheck(bad)
    assert not res["ok"] and res["errors"], res


def test_flipped_byte_in_summary_is_a_crc_error(tmp_path, mcapcheck):
    src, bad = tmp_path / "a.mcap", tmp_path / "bad.mcap"
    _write_run(src)
    data = bytearray(src.read_bytes())
    # Footer: opcode, length, summary_start (u64), summary_offset_start, summary_crc; magic.
    footer = len(data) - 8 - (1 + 8 + 8 + 8 + 4)
    assert data[footer] == 0x02
    summary_start = int.from_bytes(data[footer + 9:footer + 17], "little")
    assert 0 < summary_start < footer
    data[summary_start + 30] ^= 0x01  # past DataEnd (13 bytes): inside the summary records
    bad.write_bytes(bytes(data))
    res = mcapcheck(bad)
    assert not res["ok"]
    assert any("Incorrect summary CRC" in e for e in res["errors"]), res["errors"]


def test_data_section_crc_is_checked_when_present(tmp_path, mcapcheck):
    """RunWriter leaves the data-section CRC at 0 (mcap's default); check.mjs verifies it when a
    writer sets it, and catches a change outside any chunk (here, in the Header record)."""
    path, bad = tmp_path / "d.mcap", tmp_path / "bad.mcap"
    with open(path, "wb") as f:
        w = Writer(f, enable_data_crcs=True)
        w.start(profile="", library="test-library")
        sid = w.register_schema(schemas.STATE, "jsonschema", schemas.schema_bytes(schemas.STATE))
        cid = w.register_channel(keys.state_key(F, "A"), "json", sid)
        w.add_message(cid, 1, json.dumps(_state_dict(0)).encode(), 1)
        w.finish()
    assert mcapcheck(path)["crc"]["data_section"] is True
    data = bytearray(path.read_bytes())
    at = data.index(b"test-library")
    data[at] ^= 0x20
    bad.write_bytes(bytes(data))
    res = mcapcheck(bad)
    assert not res["ok"] and res["crc"]["data_section"] is False
    assert any("Incorrect data section CRC" in e for e in res["errors"]), res["errors"]


# -- (d) truncation -----------------------------------------------------------------------------


def test_truncated_copies_are_reported_truncated(tmp_path, mcapcheck):
    src, cut = tmp_path / "a.mcap", tmp_path / "cut.mcap"
    total = _write_run(src, n=60, every=10)
    data = src.read_bytes()
    last = -1
    for size in (8, 40, len(data) // 3, len(data) // 2, (2 * len(data)) // 3, len(data) - 1):
        cut.write_bytes(data[:size])
        res = mcapcheck(cut)
        assert res["truncated"] and not res["ok"], (size, res)
        assert any("truncated" in e for e in res["errors"]), res["errors"]
        lenient = mcapcheck(cut, "--allow-truncated")
        assert lenient["truncated"] and lenient["ok"], (size, lenient)
        assert lenient["errors"] == [] and lenient["invalid_count"] == 0
        assert lenient["indexed"] is None
        assert last <= lenient["messages"] <= total, "a longer prefix never reads fewer"
        last = lenient["messages"]
    assert last == total  # everything but the footer's last byte


def test_empty_and_foreign_files_are_not_ok(tmp_path, mcapcheck):
    empty, junk = tmp_path / "empty.mcap", tmp_path / "junk.mcap"
    empty.write_bytes(b"")
    junk.write_bytes(b"not an mcap file at all")
    res = mcapcheck(empty, "--allow-truncated")
    assert not res["ok"] and res["truncated"]
    res = mcapcheck(junk)
    assert not res["ok"] and not res["truncated"] and "bad magic" in res["errors"][0]


# -- schema validation --------------------------------------------------------------------------


def _state_dict(seq: int, robot: str = "A") -> dict:
    return {"formation": F, "robot": robot, "seq": seq, "t": 0.01 * seq, "x": 1.0, "y": 2.0,
            "theta": 0.0, "v": 0.5, "omega": 0.0}


def test_schema_violations_are_reported(tmp_path, mcapcheck):
    """Messages that break their schema (written with mcap's own Writer, since RunWriter's
    messages all conform) are invalid; channels without a JSON Schema are skipped."""
    path = tmp_path / "v.mcap"
    bad_payloads = [
        b'{"robot": "A"}',  # required properties missing
        json.dumps({**_state_dict(1), "omega": None}).encode(),  # NaN written as null
        json.dumps({**_state_dict(2), "seq": -1}).encode(),  # below the minimum
        json.dumps({**_state_dict(3), "extra": 1}).encode(),  # unknown field
        b"not json",
        b"\xff\xfe",  # not UTF-8
    ]
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema(schemas.STATE, "jsonschema", schemas.schema_bytes(schemas.STATE))
        state = w.register_channel(keys.state_key(F, "A"), "json", sid)
        other = w.register_channel("/camera", "cdr", 0)
        w.add_message(state, 1, json.dumps(_state_dict(0)).encode(), 1)
        for i, payload in enumerate(bad_payloads):
            w.add_message(state, 2 + i, payload, 2 + i)
        w.add_message(other, 20, b"\x00\x01", 20)
        w.finish()
    res = mcapcheck(path)
    assert not res["ok"] and res["errors"] == []
    assert res["invalid_count"] == len(bad_payloads) == len(res["invalid"])
    assert {i["topic"] for i in res["invalid"]} == {keys.state_key(F, "A")}
    assert [i["log_time"] for i in res["invalid"]] == [str(2 + i) for i in range(len(bad_payloads))]
    assert res["skipped"] == [{"topic": "/camera", "message_encoding": "cdr",
                               "schema_encoding": "", "messages": 1}]
    assert res["messages"] == len(bad_payloads) + 2
