"""Telemetry in batches (the config's ``telemetry_batch``): on the wire, from a robot process
loop over real Zenoh, and into the recording one MCAP message per tick."""

from __future__ import annotations

import contextlib
import threading
import time
from datetime import UTC, datetime, timedelta

import msgspec
import pytest
import zenoh

from swarm import config as cfg
from swarm.config.schema import TELEMETRY_BATCH_MAX
from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.net.stop import StopFlag
from swarm.record.reader import read_run
from swarm.record.recorder import record
from swarm.wire.messages import MAX_BATCH, WireError, decode_telemetry_batch, encode
from tests.test_node_inprocess import Swarm, pair
from tests.test_record import CFG, F, _telemetry, _wait


def test_a_batch_decodes_to_its_messages_and_is_bounded():
    one = _telemetry("A", 3, 1.0)
    assert decode_telemetry_batch(encode(one), F, "A") == [one]
    batch = [_telemetry("A", k, 0.01 * k) for k in range(1, 6)]
    assert decode_telemetry_batch(encode(batch), F, "A") == batch
    for bad in ([], [one] * (MAX_BATCH + 1)):
        with pytest.raises(WireError, match="undecodable"):
            decode_telemetry_batch(encode(bad), F, "A")
    with pytest.raises(WireError, match="names"):  # every message must be the key's robot's
        decode_telemetry_batch(encode([one, _telemetry("B", 4, 1.0)]), F, "A")


def test_the_config_bounds_the_batch_and_defaults_to_every_tick():
    assert pair().telemetry_batch == 1
    assert cfg.parse_config(cfg.dumps(msgspec.structs.replace(pair(), telemetry_batch=10)),
                            "x.toml").telemetry_batch == 10
    for bad in (0, TELEMETRY_BATCH_MAX + 1):
        with pytest.raises(cfg.ConfigError, match="telemetry_batch"):
            cfg.parse_config(cfg.dumps(pair()) + f"\ntelemetry_batch = {bad}\n", "x.toml")


def test_a_robot_publishes_every_tick_in_batches_and_the_last_one_at_the_end():
    config = msgspec.structs.replace(pair(duration=1.5), telemetry_batch=7)
    batches: list[int] = []

    with Swarm(config) as sw:
        sw._sub.undeclare()  # count the messages as well as the ticks in them
        lock = threading.Lock()

        def on_sample(sample) -> None:
            rid = keys.parse(str(sample.key_expr))[1]
            msgs = decode_telemetry_batch(sample.payload.to_bytes(), config.name, rid)
            with lock:
                sw.telemetry[rid].extend(msgs)
                batches.append(len(msgs))

        sw._sub = sw.router.declare_subscriber(f"swarm/{config.name}/*/telemetry", on_sample)
        sw.start("r1")
        sw.start("r2")
        sw.join()
    for rid in ("r1", "r2"):
        seqs = [m.seq for m in sw.telemetry[rid]]
        ticks = sw.loops[rid].ticks
        assert seqs == list(range(ticks)), rid  # every tick, once, in order, the last included
        assert sw.telemetry[rid][-1].missed == sw.loops[rid].missed
    assert max(batches) == 7 and len(batches) <= 2 * (150 // 7 + 2)


@contextlib.contextmanager
def _recording(out, epoch: int):
    """A router, a recorder of formation ``F`` into ``out`` in a thread, and a publisher on
    A's telemetry key once the recorder listens; yields it and the recorder's stats (filled
    when the block ends)."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    result: dict = {}
    with open_session(zenoh_config("router", listen=[ep])) as _router, \
            open_session(zenoh_config("client", connect=[ep])) as pub, \
            open_session(zenoh_config("client", connect=[ep])) as rec_session:
        stop = StopFlag(install=False)

        def run() -> None:
            result["stats"] = record(rec_session, F, out, stop, config_text=CFG,
                                     epoch_ns=epoch)

        th = threading.Thread(target=run, name="recorder", daemon=True)
        th.start()
        p = pub.declare_publisher(keys.telemetry_key(F, "A"),
                                  congestion_control=zenoh.CongestionControl.BLOCK)
        _wait(lambda: p.matching_status.matching, 10, "the subscriber")
        try:
            yield p, result
        finally:
            stop.set()
            th.join(10)


def _recorded(out, n: int) -> None:
    _wait(lambda: out.exists() and len(read_run(out).telemetry.get("A", [])) == n, 10,
          "the messages in the file")


def test_the_recorder_writes_each_tick_of_a_batch_and_refuses_copies_and_forgeries(tmp_path):
    out, epoch = tmp_path / "run.mcap", time.time_ns()
    with _recording(out, epoch) as (p, result):
        now = (time.time_ns() - epoch) / 1e9
        first = encode([_telemetry("A", k, now + 0.001 * k) for k in range(10)])
        p.put(first)
        p.put(first)  # a replay: copies, not conflicts
        p.put(encode([_telemetry("A", k, now + 0.001 * k) for k in range(10, 15)]))
        forged = [_telemetry("A", 15, now), _telemetry("B", 16, now)]
        p.put(encode(forged))  # names another robot: the whole payload is refused
        p.put(encode(_telemetry("A", 16, now + 0.016)))  # one message, as with a batch of 1
        _recorded(out, 16)
    stats = result["stats"]
    assert stats.counts[keys.telemetry_key(F, "A")] == 16
    assert stats.duplicates == 10 and stats.conflicts == 0 and stats.rejected == 1
    tel = read_run(out).telemetry["A"]
    assert list(tel.seq) == [*range(15), 16]


def test_the_recorder_logs_router_stamps_but_not_a_publishers_forged_ones(tmp_path):
    out, epoch = tmp_path / "run.mcap", time.time_ns()
    with _recording(out, epoch) as (p, _):
        zid = bytes(16 * [7])
        now = datetime.now(UTC)
        sent = []
        for k, when in enumerate((None, now + timedelta(hours=1), now - timedelta(hours=1))):
            sent.append(time.time_ns())
            stamp = None if when is None else zenoh.Timestamp(when, zid)
            p.put(encode(_telemetry("A", k, (sent[-1] - epoch) / 1e9)), timestamp=stamp)
        _recorded(out, 3)
    logged = read_run(out).telemetry["A"].log_time
    # Each within the moment it was sent and the end of the run: no hour ahead, none behind.
    assert all(s <= int(t) <= time.time_ns() for s, t in zip(sent, logged, strict=True))
