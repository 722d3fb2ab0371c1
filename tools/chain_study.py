"""Regenerate docs/chain-study.md and docs/figures/chain-*.png: ``swarm study chain --out docs``.

How formation errors grow with depth along the chained triangle strip of
:func:`swarm.sim.formations.triangle_strip`, with and without link impairment and leader
prediction (:mod:`swarm.study.chainstudy`). The study runs pinned (:mod:`swarm.study.pinned`).

Usage: tools/chain-study [--seeds N] [--workers N] [--quick] [--out DIR] [--unpinned]
"""

from __future__ import annotations

import sys
from pathlib import Path

from swarm.cli import main

DOCS = Path(__file__).resolve().parents[1] / "docs"


def argv(given: list[str]) -> list[str]:
    """``swarm`` arguments for ``given``: the study, into docs/ unless ``--out`` is given."""
    has_out = any(a == "--out" or a.startswith("--out=") for a in given)
    return ["study", "chain", *given, *([] if has_out else ["--out", str(DOCS)])]


if __name__ == "__main__":
    sys.exit(main(argv(sys.argv[1:])))
