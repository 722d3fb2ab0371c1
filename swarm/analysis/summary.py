"""The metrics document as a table on the terminal: what ``swarm sim``, ``swarm analyze`` and
``swarm launch`` print when they are done."""

from __future__ import annotations

from typing import Any

from rich import box
from rich.console import Console
from rich.table import Table


def _num(x: float) -> str:
    return f"{x:.4f}" if abs(x) < 100 else f"{x:.3g}"


def _fmt_pair(p: list[float] | None) -> str:
    return "-" if p is None else f"{_num(p[0])}, {_num(p[1])}"


def print_summary(doc: dict[str, Any], console: Console | None = None) -> None:
    """A table of the metrics document, one row per link; then its notes, if it has any.

    Narrow enough for 80 columns (units in the caption, no vertical rules), so a pipe or a
    small terminal gets whole rows instead of cells wrapped over several lines.
    """
    console = console or Console()
    title = f"{doc['name']}: {doc['duration']:g} s" + (
        "  [bold red]DIVERGED[/]" if doc["diverged"] else ""
    )
    table = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False,
                  caption="l-phi errors and estimates in m, rad; l-l errors in m, m")
    for col in ("link", "settle s", "tail RMS", "max |e|", "est tail RMS"):
        table.add_column(col, justify="left" if col == "link" else "right", no_wrap=True)
    for link in doc["links"]:
        st = link["settle_time"]
        table.add_row(
            f"{link['follower']} <- {','.join(link['leaders'])}",
            "[red]unsettled[/]" if st is None else f"{st:.2f}",
            _fmt_pair(link["rms_tail"]),
            _fmt_pair(link["max_abs"]),
            _fmt_pair(link["est_rms_tail"]),
        )
    console.print(table)
