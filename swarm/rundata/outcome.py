"""What a metrics document (:mod:`swarm.rundata.metrics`) says about its run as a whole.

One definition each, used by the sweeps' cells, the sweep report and ``tools/reproduce``:
whether the run kept the formation, and its tail RMS by its worst link.
"""

from __future__ import annotations

from typing import Any

__all__ = ["kept", "worst_rms_tail"]


def kept(doc: dict[str, Any]) -> bool:
    """Whether a run kept the formation: it did not diverge and every link settled."""
    return not doc["diverged"] and all(k["settle_time"] is not None for k in doc["links"])


def worst_rms_tail(doc: dict[str, Any]) -> list[float]:
    """The run's tail RMS ``[e0, e1]``: the largest of its links', component by component.

    ``e0`` in m; ``e1`` in rad for ``l-phi`` links, m for ``l-l`` (a mixed formation mixes
    units there).
    """
    return [max(k["rms_tail"][j] for k in doc["links"]) for j in (0, 1)]
