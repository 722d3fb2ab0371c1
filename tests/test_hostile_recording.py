"""``swarm analyze`` on recordings holding hostile messages: never a traceback.

Recordings are written with the ``mcap`` Writer on the real channels (state, telemetry and
events schemas) as raw JSON bytes: mutated real messages, extreme numbers, huge sequence
numbers, wrong types, NaN/Infinity, strings where numbers go, huge strings, beside valid data.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import jsonschema
import msgspec
import pytest
from mcap.writer import Writer

from swarm import config as cfg
from swarm.record import schemas
from swarm.record.reader import read_run
from tests.conftest import ROOT, run_swarm

CHAIN5 = ROOT / "configs" / "chain5.toml"
CONFIG = cfg.load_config(CHAIN5)
F = CONFIG.name
U64 = 2**64 - 1


def _state(robot: str, k: int, **kw) -> dict:
    return {"formation": F, "robot": robot, "seq": k, "t": k * 0.01, "x": -0.5 * int(robot[1:]),
            "y": 0.0, "theta": 0.0, "v": 0.8, "omega": 0.0, **kw}


def _telemetry(robot: str, k: int, **kw) -> dict:
    return {"formation": F, "robot": robot, "seq": k, "t": k * 0.01, "status": "ok",
            "errors": [0.1, 0.0], "estimate": [1.5, -2.0], "command": [0.8, 0.0],
            "applied": [0.8, 0.0], "saturated": False, "loop_hz": 100.0, "missed": 0,
            "links": {"r1": {"received": k, "rejected": 0, "dropped": 0, "delivered": k,
                             "age": 0.01, "latency": 0.001, "seq": k}}, **kw}


EXTREMES: list[tuple[str, dict]] = [
    ("state", {"t": 1e12}), ("state", {"t": -1e308}), ("state", {"t": 9.1e9}),
    ("state", {"t": -9.1e9}), ("state", {"x": 1e308, "v": -1e308}), ("state", {"seq": U64}),
    ("state", {"seq": -1}), ("state", {"seq": 2**63 - 1}), ("state", {"seq": 10**30}),
    ("state", {"x": "1.5"}), ("state", {"x": None}), ("state", {"theta": [1, 2]}),
    ("state", {"robot": "r9"}), ("state", {"robot": "x" * 100_000}), ("state", {"t": True}),
    ("telemetry", {"t": 1e12}), ("telemetry", {"t": 9.1e9}), ("telemetry", {"seq": U64}),
    ("telemetry", {"status": "s" * 1_000_000}), ("telemetry", {"status": 5}),
    ("telemetry", {"saturated": "yes"}), ("telemetry", {"errors": [1.0]}),
    ("telemetry", {"estimate": [1e308, -1e308]}), ("telemetry", {"estimate": "none"}),
    ("telemetry", {"links": []}), ("telemetry", {"links": {"r1": {"seq": U64}}}),
    ("telemetry", {"links": {"r1": {"age": 1e308, "latency": -1e308, "seq": 2**63 - 1,
                                    "delivered": 2**63 - 1}}}),
    ("telemetry", {"links": {f"l{i}": {} for i in range(1000)}}),
    ("telemetry", {"loop_hz": "fast"}), ("telemetry", {"missed": -5}),
    ("event", {"t": 1e12}), ("event", {"detail": "d" * 100_000}), ("event", {"robot": 7}),
]
RAW = [b'{"t": NaN}', b'{"t": Infinity, "x": -Infinity}', b"", b"null", b"[]", b"{", b"\xff\xfe",
       b'{"formation": "chain5", "robot": "r2", "seq": 1, "t": NaN, "x": 0, "y": 0, '
       b'"theta": 0, "v": 0, "omega": 0}', b"1e999", b'"' + b"a" * 2_000_000 + b'"']


def _mutate(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        if not b:
            break
        op, i = rng.randrange(4), rng.randrange(len(b))
        if op == 0:
            b[i] = rng.randrange(256)
        elif op == 1:
            del b[i:i + rng.randint(1, 8)]
        elif op == 2:
            b[i:i] = rng.choice([b"9", b"e308", b"-", b'"', b"null", b"1e400", b"NaN", b"[1,"])
        else:
            b = b[:i]
    return bytes(b) or b"{"


def _write(path: Path, seconds: float, hostile, seed: int, valid: bool = True) -> None:
    """Valid chain5 states and telemetry for ``seconds`` (if ``valid``), plus ``hostile``."""
    rng = random.Random(seed)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata(f"swarm/{F}/meta", {"formation": F, "config": CHAIN5.read_text()})
        sid = {n: w.register_schema(n, "jsonschema", schemas.schema_bytes(n))
               for n in (schemas.STATE, schemas.TELEMETRY, schemas.EVENT)}
        ch = {}
        for r in CONFIG.robots:
            ch["state", r.id] = w.register_channel(f"swarm/{F}/{r.id}/state", "json",
                                                   sid[schemas.STATE])
            ch["telemetry", r.id] = w.register_channel(f"swarm/{F}/{r.id}/telemetry", "json",
                                                       sid[schemas.TELEMETRY])
        ch["event", ""] = w.register_channel(f"swarm/{F}/events", "json", sid[schemas.EVENT])
        n = int(seconds * 100)
        for k in range(n):
            ns = k * 10_000_000
            for r in CONFIG.robots if valid else []:
                w.add_message(ch["state", r.id], ns, msgspec.json.encode(_state(r.id, k)), ns)
                if r.follow is not None:
                    w.add_message(ch["telemetry", r.id], ns,
                                  msgspec.json.encode(_telemetry(r.id, k)), ns)
            for kind, robot, data, log_time in hostile(rng, k, n):
                w.add_message(ch[kind, robot], log_time if log_time is not None else ns, data,
                              ns)
        w.finish()


def _extremes(rng, k, n):
    out = []
    if k % 10 == 0 or k == n - 1:  # spread over the run, and all at its very end
        for kind, fields in EXTREMES if k == n - 1 else [rng.choice(EXTREMES)]:
            robot = "" if kind == "event" else rng.choice(["r1", "r2", "r3", "r5"])
            base = {"t": 1.0, "robot": "r1", "event": "alive", "detail": ""} \
                if kind == "event" else (_state if kind == "state" else _telemetry)(robot, k)
            out.append((kind, robot, json.dumps({**base, **fields}).encode(), None))
        for raw in RAW if k == n - 1 else []:
            out.append((rng.choice(["state", "telemetry"]), "r2", raw, None))
        out.append(("state", "r3", msgspec.json.encode(_state("r3", k)), U64))  # log time
    return out


def _mutated(rng, k, n):
    kind, robot = rng.choice([("state", "r2"), ("telemetry", "r4"), ("state", "r1")])
    data = msgspec.json.encode((_state if kind == "state" else _telemetry)(robot, k + n))
    return [(kind, robot, _mutate(rng, data), None) for _ in range(2)]


@pytest.mark.parametrize("hostile", [_extremes, _mutated], ids=["extremes", "mutated"])
def test_analyze_survives_hostile_messages(tmp_path, hostile, metrics_schema):
    path = tmp_path / "hostile.mcap"
    _write(path, 3.0, hostile, seed=1)
    run = read_run(path)
    assert run.undecodable > 0 and not run.truncated
    for r in CONFIG.robots:
        assert run.states[r.id].seq.max() < 2**63 and len(run.states[r.id]) >= 300
    r = run_swarm("analyze", str(path), "--json", "--out", str(tmp_path / "out"))
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    jsonschema.validate(doc, metrics_schema)
    assert len(doc["links"]) == 4 and "did not decode" in r.stderr
    assert doc["duration"] == pytest.approx(3.0, abs=0.02)  # no hostile stamp stretches it
    assert set(doc["loops"]) == {r.id for r in CONFIG.robots if r.follow is not None}
    assert (tmp_path / "out" / "report.md").exists()


def test_only_hostile_messages_fail_with_one_line(tmp_path):
    path = tmp_path / "only.mcap"
    _write(path, 1.0, lambda rng, k, n: _extremes(rng, k, n) + _mutated(rng, k, n), seed=2,
           valid=False)
    r = run_swarm("analyze", str(path), "--json")
    assert "Traceback" not in r.stderr, r.stderr
    if r.returncode != 0:  # states that survive the bounds can still be analysed
        assert r.returncode == 1 and r.stdout == ""
        assert r.stderr.startswith("swarm analyze: error: ") and r.stderr.count("\n") <= 5, r.stderr


def _sparse(path: Path, config_text: str, formation: str) -> None:
    from swarm.record.writer import RunWriter

    base = 1_800_000_000 * 10**9
    with RunWriter(path, fsync=False) as w:
        w.write_meta(formation, config_text, base)
        for k in range(500):  # one state every 200 s, up to 1e5 s
            for rid in ("r1", "r2"):
                t = k * 200.0
                w.write(f"swarm/{formation}/{rid}/state", schemas.STATE,
                        _state(rid, k, t=t) | {"formation": formation}, base + int(t * 1e9),
                        base + int(t * 1e9))


PAIR_TEXT = """name = "duo"
duration = 100000.0
rate = 100.0
d = 0.1
[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.5"
[[robots]]
id = "r2"
pose = [-1.0, 0.0, 0.0]
[robots.follow]
scheme = "l-phi"
leader = "r1"
l = 1.0
phi = 3.14
"""


def test_a_tiny_recording_cannot_make_the_analysis_fill_gigabytes(tmp_path):
    # 25 KB of states 200 s apart under a config of 1e5 s at 100 Hz (1e7 ticks): analysed
    # tick by tick it would take minutes and gigabytes. Refused at once, in one line.
    path = tmp_path / "sparse.mcap"
    _sparse(path, PAIR_TEXT, "duo")
    res = run_swarm("analyze", str(path), "--json", timeout=60)
    assert res.returncode == 1, res.stderr
    assert "not a recording of this run" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_a_recorded_config_of_another_formation_is_refused(tmp_path):
    path = tmp_path / "other.mcap"
    _sparse(path, PAIR_TEXT.replace('"duo"', '"other"'), "duo")
    res = run_swarm("analyze", str(path), "--json", timeout=60)
    assert res.returncode == 1 and "formation 'other'" in res.stderr, res.stderr
