"""tools/reproduce makes the same report wherever it runs: its quick variant, regenerated into a
temporary directory, is byte for byte the committed reference in tests/data/reproduction-quick/
(its text, and the SHA-256 of each figure).

The reference is of the quick variant (20 Monte-Carlo seeds, 2 per keep-map cell), not of
docs/reproduction.md: the full report takes minutes, the quick one under a minute on 2 cores,
and it runs every study and figure the full one does, through the same pinned code paths
(tools/_pinned.py), so a bit that moves on a machine moves it too. It lives beside the tests,
not in docs/, because it is a fixture, not something to read. After a change that is meant to
move the numbers, ``tools/reproduce --quick --out /tmp/q``, then copy /tmp/q/reproduction.md
here and write ``(cd /tmp/q/figures && sha256sum *.png) > tests/data/reproduction-quick/
figures.sha256`` (the PNGs themselves are not kept).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "reproduction-quick"


def digests(figures: Path) -> dict[str, str]:
    """``name -> SHA-256`` of each PNG under ``figures``."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(figures.glob("*.png"))}


def committed_digests() -> dict[str, str]:
    lines = (REFERENCE / "figures.sha256").read_text().splitlines()
    return {name: digest for digest, name in (line.split() for line in lines if line)}


@pytest.mark.slow
def test_quick_reproduction_is_the_committed_reference(tmp_path: Path) -> None:
    # The tool pins its own environment (it re-executes itself), whatever this one holds.
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "reproduce.py"), "--quick",
                          "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "MPLBACKEND": "Agg", "OPENBLAS_CORETYPE": "Haswell",
                              "OPENBLAS_NUM_THREADS": "2"}, timeout=1800)
    assert run.returncode == 0, run.stderr[-3000:]
    made = (tmp_path / "reproduction.md").read_text()
    want = (REFERENCE / "reproduction.md").read_text()
    assert made == want, "the quick report differs from tests/data/reproduction-quick"
    got = digests(tmp_path / "figures")
    moved = {n for n in got.keys() | committed_digests().keys()
             if got.get(n) != committed_digests().get(n)}
    assert not moved, f"figures differ from tests/data/reproduction-quick: {sorted(moved)}"
