"""Regenerate docs/reproduction.md and its figures: ``swarm study reproduce --out docs``.

Every number and figure in the report comes from runs made now (:mod:`swarm.study.reproduce`);
nothing is typed in by hand. The study runs pinned (:mod:`swarm.study.pinned`).
Usage: tools/reproduce [--seeds N] [--map-seeds N] [--quick] [--out DIR] [--unpinned]
"""

from __future__ import annotations

import sys
from pathlib import Path

from swarm.cli import main

DOCS = Path(__file__).resolve().parents[1] / "docs"


def argv(given: list[str]) -> list[str]:
    """``swarm`` arguments for ``given``: the study, into docs/ unless ``--out`` is given."""
    has_out = any(a == "--out" or a.startswith("--out=") for a in given)
    return ["study", "reproduce", *given, *([] if has_out else ["--out", str(DOCS)])]


if __name__ == "__main__":
    sys.exit(main(argv(sys.argv[1:])))
