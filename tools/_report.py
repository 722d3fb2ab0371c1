"""How a benchmark prints its figures: rich tables that keep their rows whole through a pipe,
and the machine's load beside the figures (a timing means little without it)."""

from __future__ import annotations

import os
import sys
from collections.abc import Collection, Sequence

from rich.console import Console
from rich.table import Table


def console(width: int) -> Console:
    """A console as wide as the terminal, or through a pipe ``$COLUMNS`` columns if set, else
    ``width`` (rich assumes 80 there and would fold every row of a wide table)."""
    return Console(width=None if sys.stdout.isatty() or "COLUMNS" in os.environ else width)


def table(title: str, columns: Sequence[str], left: Collection[str] = ()) -> Table:
    """A table of ``columns``, figures right-aligned, the columns named in ``left`` (labels)
    left-aligned."""
    t = Table(title=title)
    for col in columns:
        t.add_column(col, justify="left" if col in left else "right")
    return t


def load() -> str:
    """The load average over 1, 5 and 15 min, as ``"0.52, 0.61, 0.70"``."""
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def machine() -> str:
    """The cores and load average, as ``"2 cores, load average 0.52, 0.61, 0.70 (1, 5, 15
    min)"``, the line printed before and after a benchmark's runs."""
    return f"{os.cpu_count()} cores, load average {load()} (1, 5, 15 min)"
