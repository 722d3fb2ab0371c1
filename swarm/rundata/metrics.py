"""The metrics document of docs/design.md section 5, from per-tick true errors.

Pure numpy over arrays, shared by the simulators and by the analysis of recordings; what a
document says about its run (kept the formation, worst tail) is :mod:`swarm.rundata.outcome`.

Conventions
-----------
- Errors are ``[l - l_d, wrap(phi - phi_d)]`` (m, rad) for ``l-phi`` and
  ``[l13 - l13_d, l23 - l23_d]`` (m, m) for ``l-l``, one row per control tick.
- ``settle_time``: the earliest tick time after which every later tick has each error within
  tolerance (0.05 m for distances, 0.05 rad for angles); ``None`` if the last tick is outside.
- ``rms_tail``: RMS over ticks with ``t >= duration - 10`` (the second half if
  ``duration < 20``); ``est_rms_tail`` likewise for estimate minus truth of ``[l, phi]``.
- ``max_abs``: largest absolute error over all ticks; ``final``: errors at the last tick.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from swarm.rundata.trace import Trace

__all__ = [
    "DIST_TOL",
    "ANGLE_TOL",
    "tolerances",
    "tail_mask",
    "settle_time",
    "link_metrics",
    "document",
    "trace_document",
]

DIST_TOL = 0.05  # m
ANGLE_TOL = 0.05  # rad


def tolerances(scheme: str) -> np.ndarray:
    """Per-component tolerance for a link's errors: (m, rad) for l-phi, (m, m) for l-l."""
    return np.array([DIST_TOL, ANGLE_TOL if scheme == "l-phi" else DIST_TOL])


def tail_mask(t: np.ndarray, duration: float) -> np.ndarray:
    """Mask of the tail ticks: ``t >= duration - 10`` s, or the second half if ``duration < 20``."""
    start = duration - 10.0 if duration >= 20.0 else duration / 2.0
    return t >= start - 1e-9


def _outside(errors: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """Ticks with any error component outside its tolerance (NaN counts as outside)."""
    # Column by column: numpy's reductions over a row of two cost 20 times the elementwise
    # operations (a 30 s run at 1000 Hz: 0.5 ms against 25 us), and the batch simulator
    # computes a document for every one of thousands of runs.
    out = ~(np.abs(errors[:, 0]) <= tol[0])
    for j in range(1, errors.shape[1]):
        out |= ~(np.abs(errors[:, j]) <= tol[j])
    return out


def _finite(errors: np.ndarray) -> np.ndarray:
    """Ticks whose error components are all finite."""
    out = np.isfinite(errors[:, 0])
    for j in range(1, errors.shape[1]):
        out &= np.isfinite(errors[:, j])
    return out


def settle_time(t: np.ndarray, errors: np.ndarray, tol: np.ndarray) -> float | None:
    """Earliest tick time after which all later ticks are within ``tol``; ``None`` if never."""
    if len(t) == 0:
        return None
    outside = _outside(errors, tol)
    if not outside.any():
        return float(t[0])
    last = int(np.flatnonzero(outside)[-1])
    return None if last == len(t) - 1 else float(t[last + 1])


def _rms(x: np.ndarray, mask: np.ndarray) -> list[float]:
    """Root mean square of each column of ``x`` over the rows of ``mask`` (NaN if none)."""
    if not mask.any():
        return [float("nan")] * x.shape[1]
    return [float(np.sqrt(np.mean(np.square(x[:, j][mask])))) for j in range(x.shape[1])]


def link_metrics(
    t: np.ndarray,
    errors: np.ndarray,
    scheme: str,
    duration: float,
    est_errors: np.ndarray | None = None,
) -> dict[str, Any]:
    """Metrics of one link (without its identity fields), all plain Python numbers.

    Ticks whose errors are not finite (a diverged run's last tick) are left out; the document's
    ``diverged`` flag reports them. When a run ended before the tail window (it diverged), the
    tail is taken over the last 10 s (or half) of what ran.
    """
    finite = _finite(errors)
    # Data that stops before the run does (a robot that died or froze in a recording) leaves
    # the link's end unknown: it cannot be called settled.
    ended_early = bool(len(t)) and not finite[-1]
    if not finite.all():
        t, errors = t[finite], errors[finite]
        if est_errors is not None:
            est_errors = est_errors[finite]
    tail = tail_mask(t, duration)
    if len(t) and not tail.any():
        tail = tail_mask(t, float(t[-1]))
    est = None
    if est_errors is not None:
        est = _rms(est_errors, tail & _finite(est_errors))
    n = errors.shape[1]
    return {
        "settle_time": None if ended_early else settle_time(t, errors, tolerances(scheme)),
        "rms_tail": _rms(errors, tail),
        "max_abs": [float(np.max(np.abs(errors[:, j]))) for j in range(n)]
        if len(errors)
        else [0.0] * n,
        "final": [float(v) for v in errors[-1]] if len(errors) else [0.0] * n,
        "est_rms_tail": est,
    }


def document(name: str, duration: float, diverged: bool, links: list[dict]) -> dict[str, Any]:
    """Assemble the metrics document; non-finite numbers become ``None``-free finite JSON.

    A run that diverged keeps its numbers up to the divergence, which are finite by
    construction; any non-finite number left is replaced by ``1e300`` so the document stays
    valid JSON with ``diverged`` telling why.
    """

    def clean(v):
        if isinstance(v, float) and not np.isfinite(v):
            return 1e300
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v

    out_links = [{k: clean(v) for k, v in link.items()} for link in links]
    return {
        "name": name,
        "duration": float(duration),
        "diverged": bool(diverged),
        "links": out_links,
    }


def trace_document(trace: Trace) -> dict[str, Any]:
    """The metrics document of a :class:`~swarm.rundata.trace.Trace`."""
    links = []
    for link in trace.links:
        m = link_metrics(trace.t, link.errors, link.scheme, trace.duration, link.est_errors)
        links.append(
            {"follower": link.follower, "leaders": list(link.leaders), "scheme": link.scheme, **m}
        )
    return document(trace.name, trace.duration, trace.diverged, links)
