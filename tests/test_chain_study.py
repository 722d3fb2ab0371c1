"""tools/chain-study makes the same report wherever it runs: its quick variant, regenerated into
a temporary directory, is byte for byte the committed reference in tests/data/chain-quick/ (its
text, and the SHA-256 of each figure).

The reference is of the quick variant (2 seeds a scenario, every scenario and figure of the
full study), made by the study before it moved into swarm.study, through the same pinned code
paths (swarm.study.pinned). After a change that is meant to move the numbers,
``tools/chain-study --quick --out /tmp/c``, then copy /tmp/c/chain-study.md here and write
``(cd /tmp/c/figures && sha256sum chain-*.png) > tests/data/chain-quick/figures.sha256``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.test_reproduce import digests

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "chain-quick"


@pytest.mark.slow
def test_quick_chain_study_is_the_committed_reference(tmp_path: Path) -> None:
    # The command pins its own child's environment, whatever this one holds.
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "chain_study.py"), "--quick",
                          "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "MPLBACKEND": "Agg", "OPENBLAS_CORETYPE": "Haswell",
                              "OPENBLAS_NUM_THREADS": "2"}, timeout=1800)
    assert run.returncode == 0, run.stderr[-3000:]
    made = (tmp_path / "chain-study.md").read_text()
    assert made == (REFERENCE / "chain-study.md").read_text(), \
        "the quick chain study differs from tests/data/chain-quick"
    lines = (REFERENCE / "figures.sha256").read_text().splitlines()
    want = {name: digest for digest, name in (line.split() for line in lines if line)}
    got = digests(tmp_path / "figures")
    moved = sorted(n for n in got.keys() | want.keys() if got.get(n) != want.get(n))
    assert not moved, f"figures differ from tests/data/chain-quick: {moved}"
