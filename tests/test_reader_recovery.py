"""The reader on damaged recordings: one flipped bit costs at most one chunk, with or without a
summary; a damaged summary costs nothing."""

from __future__ import annotations

import random
import struct
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from swarm import config as cfg
from swarm.cli.sim import record_simulation
from swarm.record.reader import read_run
from tests.conftest import ROOT

FLIPS = 120  # seeded random single-bit flips per variant, each in a fresh copy


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A 5 s chain5 simulation: states, telemetry, events-free, Foxglove channels, ~0.6 MB in
    twelve chunks (each flip is a whole read of it: the file is kept small)."""
    config = cfg.with_overrides(cfg.load_config(ROOT / "configs" / "chain5.toml"), duration=5.0)
    path = tmp_path_factory.mktemp("flip") / "run.mcap"
    record_simulation(config, path, (ROOT / "configs" / "chain5.toml").read_text())
    return path


def chunk_sizes(path: Path) -> tuple[list[int], int]:
    """Messages per chunk (by the ``mcap`` library) and the byte offset of the data end."""
    with open(path, "rb") as f:
        sizes = [sum(isinstance(r, Message) for r in breakup_chunk(rec))
                 for rec in StreamReader(f, emit_chunks=True).records if isinstance(rec, Chunk)]
    data = path.read_bytes()
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]
    data_end = summary_start - 13  # the data end record (9 + 4 bytes) precedes the summary
    assert data[data_end] == 0x0F
    return sizes, data_end


def _rows(run) -> dict[tuple[str, int], tuple[float, ...]]:
    return {(r, int(s.seq[i])): (s.t[i], s.x[i], s.y[i], s.theta[i], s.v[i], s.omega[i])
            for r, s in run.states.items() for i in range(len(s))}


def flip_losses(data: bytes, work: Path, flips: int, seed: int) -> list[tuple[int, int, object]]:
    """``(position, messages lost, run)`` for ``flips`` single-bit flips of ``data``."""
    clean_path = work / "clean.mcap"
    clean_path.write_bytes(data)
    total = read_run(clean_path).messages
    rng = random.Random(seed)
    out = []
    for _ in range(flips):
        pos, bit = rng.randrange(len(data)), rng.randrange(8)
        damaged = bytearray(data)
        damaged[pos] ^= 1 << bit
        p = work / "flipped.mcap"
        p.write_bytes(bytes(damaged))
        run = read_run(p)
        out.append((pos, total - run.messages, run))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("footer", [True, False], ids=["summary", "no-footer"])
def test_one_flipped_bit_loses_at_most_one_chunk(recording, tmp_path, footer):
    sizes, data_end = chunk_sizes(recording)
    assert len(sizes) >= 10, "the recording should span many chunks"
    data = recording.read_bytes()
    if not footer:
        data = data[:data_end]  # what a recorder killed right after a flush leaves
    clean = _rows(read_run(recording))
    results = flip_losses(data, tmp_path, FLIPS, seed=7 if footer else 8)
    total = sum(sizes)
    for pos, lost, run in results:
        assert lost <= max(sizes), (pos, lost, run.error)
        got = _rows(run)
        assert all(clean[k] == v for k, v in got.items()), f"altered states after flip at {pos}"
        assert (lost > 0) <= bool(run.damaged), (pos, run.error)  # a loss is always reported
    losses = np.array([lost for _, lost, _ in results]) / total
    print(f"\n{len(results)} single-bit flips ({'with' if footer else 'without'} summary), "
          f"{len(sizes)} chunks of up to {max(sizes)} messages: mean loss "
          f"{100 * losses.mean():.2f} %, max {100 * losses.max():.2f} % "
          f"(one chunk is {100 * max(sizes) / total:.2f} %)")


def test_a_damaged_summary_costs_nothing(recording, tmp_path):
    sizes, data_end = chunk_sizes(recording)
    data = bytearray(recording.read_bytes())
    rng = random.Random(3)
    for _ in range(20):
        damaged = bytearray(data)
        damaged[rng.randrange(data_end + 13, len(data))] ^= 1 << rng.randrange(8)
        p = tmp_path / "s.mcap"
        p.write_bytes(bytes(damaged))
        run = read_run(p)
        assert run.messages == sum(sizes) and not run.damaged, run.error


@pytest.mark.slow
def test_a_flipped_bit_in_a_chunk_header_costs_nothing(recording, tmp_path):
    """Opcode, length and records-length fields: a chunk carries its own lengths and CRC."""
    sizes, _ = chunk_sizes(recording)
    data = recording.read_bytes()
    with open(recording, "rb") as f:
        starts = [c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes]
    for start in starts[1:3]:
        (n,) = struct.unpack_from("<I", data, start + 9 + 28)
        records_length = start + 9 + 32 + n  # offset of the chunk's records length field
        for byte in [*range(start, start + 9), *range(records_length, records_length + 8)]:
            for bit in range(8):
                damaged = bytearray(data)
                damaged[byte] ^= 1 << bit
                p = tmp_path / "h.mcap"
                p.write_bytes(bytes(damaged))
                run = read_run(p)
                assert run.messages == sum(sizes), (byte - start, bit, run.error)


def test_channels_lost_with_the_first_chunk_are_recovered_by_content(recording, tmp_path):
    """Without a summary the channel records exist only in the chunk that first used them."""
    sizes, data_end = chunk_sizes(recording)
    data = bytearray(recording.read_bytes()[:data_end])
    with open(recording, "rb") as f:
        first = make_reader(f).get_summary().chunk_indexes[0]
    data[first.chunk_start_offset + first.chunk_length // 2] ^= 0x10
    p = tmp_path / "first.mcap"
    p.write_bytes(bytes(data))
    run = read_run(p)
    assert sum(sizes) - run.messages == sizes[0]
    assert run.attributed > 0 and "attributed by their content" in run.error
    clean = read_run(recording)
    for robot, states in run.states.items():  # every state after the first chunk, unaltered
        ref = clean.states[robot]
        assert list(states.seq) == list(ref.seq[-len(states):])
        assert list(states.x) == list(ref.x[-len(states):])
    assert set(run.telemetry) == set(clean.telemetry)
    # Foxglove messages do not name their topic: they are counted, not attributed.
    assert run.other_topics and all(t.startswith("(lost channel") for t in run.other_topics)


@pytest.mark.slow
def test_a_flipped_bit_in_the_magic_or_header_costs_nothing(recording, tmp_path):
    sizes, _ = chunk_sizes(recording)
    data = recording.read_bytes()
    for byte in range(8 + 9):
        for bit in range(8):
            damaged = bytearray(data)
            damaged[byte] ^= 1 << bit
            p = tmp_path / "m.mcap"
            p.write_bytes(bytes(damaged))
            assert read_run(p).messages == sum(sizes), (byte, bit)
