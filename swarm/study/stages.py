"""What a long study says on stderr, a line at a time so that a pipe or a log shows it too:
at the start, what it writes and about how long it takes; then each stage as
it begins, with the time so far; at the end, what it wrote and how long it took."""

from __future__ import annotations

import sys
import time


class Stages:
    """Announce a tool's run, then its stages.

    Parameters
    ----------
    tool : str
        The command, e.g. ``"swarm study reproduce"``.
    writes : str
        What it writes, e.g. ``"/tmp/q/reproduction.md and /tmp/q/figures/*.png"``.
    about : str
        How long a full run takes here, e.g. ``"about 4 min on 2 cores"``.
    """

    def __init__(self, tool: str, writes: str, about: str) -> None:
        self.tool = tool
        self.t0 = time.monotonic()
        self.n = 0
        self._say(f"writes {writes}; {about}")

    def _say(self, line: str) -> None:
        sys.stderr.write(f"{self.tool}: {line}\n")
        sys.stderr.flush()

    def __call__(self, label: str, runs: int | None = None) -> None:
        """A stage begins: ``label``, with ``runs`` simulations if given."""
        self.n += 1
        what = label if runs is None else f"{label} ({runs} run{'' if runs == 1 else 's'})"
        self._say(f"[{self.n}] {what}, {time.monotonic() - self.t0:.0f} s so far")

    def done(self, wrote: str) -> None:
        """The end: what was written, in how long."""
        self._say(f"wrote {wrote}; {time.monotonic() - self.t0:.0f} s in all")
