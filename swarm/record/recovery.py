"""The reading loop: every record of the data section in file order, skipping damage.

:func:`scan` walks the file with :class:`swarm.record.mcapscan.Scanner`, hands each record to
the reader's collector, skips damaged stretches (resynchronising on the next plausible record)
and writes down what was lost in the run's ``truncated``, ``error`` and ``damaged``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import BinaryIO

from swarm.record import mcapscan
from swarm.record.mcapscan import CHUNK, DATA_END, FOOTER, Broken, Scanner


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _describe(damage: list[tuple[int, int, bool]]) -> str:
    """``"2 damaged chunks skipped (at bytes 10, 99; 412 bytes)"`` from (start, end, chunk?)."""
    chunks = sum(1 for _, _, c in damage if c)
    parts = []
    if chunks:
        parts.append(_plural(chunks, "damaged chunk"))
    if len(damage) - chunks:
        parts.append(_plural(len(damage) - chunks, "damaged record"))
    at = ", ".join(str(a) for a, _, _ in damage[:5]) + (", ..." if len(damage) > 5 else "")
    lost = sum(b - a for a, b, _ in damage)
    where = "byte" if len(damage) == 1 else "bytes"
    return f"{' and '.join(parts)} skipped (at {where} {at}; {lost} bytes)"


def scan(f: BinaryIO, size: int, col, progress: Callable[[float], None] | None = None) -> None:
    """Read the data section of ``f`` (``size`` bytes, magic already checked) into ``col``."""
    summary = mcapscan.read_summary(f, size)
    if summary is not None:
        for rec in summary.schemas + summary.channels:
            col.record(rec)
    scanner = Scanner(f, size, summary.chunk_starts if summary is not None else None)
    run = col.run
    damage: list[tuple[int, int, bool]] = []  # start, end, was it (probably) a chunk
    ending: str | None = None
    pos, last_progress = len(mcapscan.MAGIC), 0
    while True:
        if pos >= size:
            ending = f"no footer (file ends after {size} bytes)"
            break
        found = scanner.record(pos)
        if found is None:
            claimed = scanner.claimed_end(pos)
            was_chunk = scanner.looks_like_chunk(pos)
            again = scanner.resync(pos, claimed)
            if again is None:
                ending = (f"file ends inside an incomplete record at byte {pos}" if claimed is None
                          else f"broken record at byte {pos}, nothing readable after it")
                break
            damage.append((pos, again[0], was_chunk))
            pos, found = again
        op, content, nxt = found
        if op == CHUNK:
            try:
                for rec in mcapscan.chunk_records(content):
                    col.record(rec)
            except Broken:
                damage.append((pos, nxt, True))  # only without a CRC: keep what came before
        elif op in (DATA_END, FOOTER):
            f.seek(size - len(mcapscan.MAGIC))
            if op == DATA_END and f.read(len(mcapscan.MAGIC)) != mcapscan.MAGIC:
                ending = (f"no footer (file ends after {size} bytes, "
                          "past the end of the data: no message lost)")
            break
        elif content is not None:
            col.record(content)
        pos = nxt
        if progress is not None and pos - last_progress > 1 << 20:
            progress(pos / size)
            last_progress = pos
    lost = []
    if damage:
        run.damaged = [a for a, _, _ in damage]
        lost.append(_describe(damage))
    if run.attributed:
        lost.append(f"{run.attributed} messages whose channel record was lost were attributed "
                    "by their content")
    if ending is not None:
        lost.append(ending)
    run.ending = ending
    if damage or ending is not None:
        run.truncated = True
        run.error = "; ".join(lost)
