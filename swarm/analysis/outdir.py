"""The output directory of an analysis, checked before anything is read.

An analysis can take minutes; finding only at the end that ``--out`` is a file, or sits
under ``/proc`` or ``/dev/null``, would throw that work away with a traceback. So the
directory is created first (one-line :class:`~swarm.analysis.errors.AnalysisError`, code 2,
if it cannot be) and removed again, when this analysis created it and it is still empty, if
the analysis fails.
"""

from __future__ import annotations

import os
from pathlib import Path

from swarm.analysis.errors import AnalysisError


def prepare_out(out: Path) -> Path | None:
    """Create ``out`` (and its parents); the topmost directory created, ``None`` if none.

    Raises ``AnalysisError`` (code 2) if ``out`` cannot be a writable directory.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise AnalysisError(f"--out {out}: exists and is not a directory", 2)
    top = next((p for p in [out, *out.parents][::-1] if not p.exists()), None)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AnalysisError(f"--out {out}: cannot create the directory: "
                            f"{exc.strerror or exc}", 2) from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise AnalysisError(f"--out {out}: directory is not writable", 2)
    probe = out / ".swarm-write-test"
    try:  # os.access says yes to root everywhere; a real write says what the filesystem does
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise AnalysisError(f"--out {out}: cannot write into the directory: "
                            f"{exc.strerror or exc}", 2) from None
    return top


def undo_out(out: Path, top: Path) -> None:
    """Remove the empty directories from ``out`` up to ``top`` (what :func:`prepare_out` made)."""
    p = Path(out)
    while True:
        try:
            p.rmdir()
        except OSError:
            return
        if p == top or p.parent == p:
            return
        p = p.parent
