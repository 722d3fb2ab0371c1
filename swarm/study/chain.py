"""The chain study's runs and what is computed from them: how formation errors grow with
depth along :func:`swarm.sim.formations.triangle_strip` (``r1`` leads, ``r2`` keeps ``l-phi``
to ``r1``, every later ``r{i}`` keeps ``l-l`` to the two robots before it), with and without
link impairment (latency, bursty loss) and with leader prediction on and off.

:func:`scenario_config` makes a scenario's config, :func:`study_batch` a run's per-follower
:func:`record` (from the batch engine's traces, in a worker), :class:`Scenario` the per-depth
arrays of one scenario's seeds; :func:`geo_amp` and :func:`ripple` are the measures the
report quotes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from swarm import config as cfg
from swarm.rundata.metrics import tail_mask, trace_document
from swarm.sim import runs
from swarm.sim.batch import simulate_batch
from swarm.sim.execute import run_many
from swarm.sim.formations import triangle_strip
from swarm.wire.status import Status, is_episode

CHAINS = (5, 10)
LATENCIES = (0.0, 0.05, 0.1)  # s, one-way, on every link
LOSSES = (0.0, 0.1, 0.2)  # stationary loss of the Gilbert-Elliott chain
PREDICT = (False, True)
P_BG = 0.2  # bad -> good per sample: mean burst 1 / P_BG = 5 samples
STALE_AFTER = 1.0  # s
RATE, DURATION = 100.0, 60.0  # Hz, s (tail = last 10 s, swarm.rundata.metrics.tail_mask)
FIG_CHAIN = 10  # the chain the figures show
FIG_LATENCY = 0.05  # s, latency of the loss figure


def burst(loss: float) -> cfg.GilbertElliott | None:
    """Gilbert model with mean burst ``1 / P_BG`` samples and stationary loss ``loss``."""
    if loss == 0:
        return None
    return cfg.GilbertElliott(p_gb=P_BG * loss / (1.0 - loss), p_bg=P_BG, loss_good=0.0,
                              loss_bad=1.0)


def link(latency: float, loss: float, predict: bool) -> cfg.Link:
    """The link of every follower: ``latency`` (s), stationary bursty ``loss``, ``predict``."""
    return cfg.Link(latency=latency, burst=burst(loss), predict=predict, stale_after=STALE_AFTER)


def scenario_config(n: int, latency: float, loss: float, predict: bool, seed: int) -> cfg.Config:
    """``triangle_strip(n)`` at ``RATE``/``DURATION`` with the same link on every follower."""
    c = triangle_strip(n, rate=RATE, duration=DURATION, seed=seed)
    lk = link(latency, loss, predict)
    for r in c.followers():
        c = cfg.with_robot(c, r.id, link=lk)
    return c


def study_batch(configs: Sequence[cfg.Config]) -> list[dict[str, Any]]:
    """The batch engine's traces of ``configs`` (each structure's runs together), each made
    into :func:`record`. A top-level function: the sweep library hands it chunks of runs in
    worker processes."""
    out: list = [None] * len(configs)
    for members in runs.group(configs):
        traces = simulate_batch([configs[i] for i in members], trace=True)
        for i, trace in zip(members, traces, strict=True):
            out[i] = record(configs[i], trace)
    return out


def record(config: cfg.Config, trace) -> dict[str, Any]:
    """One run's per-follower scalar distance-error measures and link record.

    Distance errors only: ``l - l_d`` for the ``l-phi`` follower, the two ``l_i - l_i_d`` for
    the ``l-l`` ones (the larger of the two per measure). Also counted from the trace: braking
    ticks (``stale``), start-up ``waiting`` ticks, ``near-singular`` ticks, saturated ticks,
    the loss the links actually applied and the oldest leader data used.
    """
    index = {r.id: i for i, r in enumerate(config.robots)}
    doc = trace_document(trace)
    robots = []
    for lt, lm in zip(trace.links, doc["links"], strict=True):
        cols = [0] if lt.scheme == "l-phi" else [0, 1]
        finite = np.all(np.isfinite(lt.errors), axis=1)
        t, e = trace.t[finite], lt.errors[finite]
        tail = tail_mask(t, trace.duration)
        if len(t) and not tail.any():
            tail = tail_mask(t, float(t[-1]))
        st = lt.status
        age = lt.age[np.isfinite(lt.age)] if lt.age is not None else np.array([])
        robots.append({
            "id": lt.follower,
            "depth": index[lt.follower],
            "scheme": lt.scheme,
            "rms": max(lm["rms_tail"][j] for j in cols),
            "peak": max(lm["max_abs"][j] for j in cols),
            "peak_tail": float(np.max(np.abs(e[tail][:, cols]))) if tail.any() else math.nan,
            "initial": float(np.max(np.abs(lt.errors[0, cols]))),
            "bearing_rms": lm["rms_tail"][1] if lt.scheme == "l-phi" else None,
            "settle": lm["settle_time"],
            "braking": sum(is_episode(s) for s in st),
            "waiting": sum(s == Status.WAITING for s in st),
            "near_singular": sum(s == Status.NEAR_SINGULAR for s in st),
            "saturated": int(np.sum(lt.saturated)),
            "loss": lt.loss if lt.loss is not None else math.nan,
            "max_age": float(age.max()) if len(age) else math.nan,
        })
    return {"diverged": doc["diverged"], "t_end": float(trace.t[-1]), "robots": robots}


def run_all(configs: Sequence[cfg.Config], workers: int, label: str) -> list[dict[str, Any]]:
    """:func:`study_batch` over ``configs`` in ``workers`` spawned processes, in order.

    Each run returns the per-robot record above, which needs the trace's per-tick statuses,
    ages and link losses that a metrics document does not carry.
    """
    return run_many(configs, workers, label, engine=study_batch)


def geo_amp(values: np.ndarray) -> float:
    """Geometric mean of consecutive ratios ``values[k+1] / values[k]``."""
    v = np.asarray(values, dtype=float)
    if len(v) < 2 or np.any(~np.isfinite(v)) or np.any(v <= 0):
        return math.nan
    return float(np.exp(np.mean(np.log(v[1:] / v[:-1]))))


class Scenario:
    """All seeds of one (chain, latency, loss, predict): per-depth arrays of shape (seeds, D)."""

    def __init__(self, key: tuple, runs: list[dict[str, Any]]) -> None:
        self.n, self.latency, self.loss, self.predict = key
        self.runs = runs
        self.depths = np.array([r["depth"] for r in runs[0]["robots"]])

        def arr(name: str) -> np.ndarray:
            return np.array([[r[name] for r in run["robots"]] for run in runs], dtype=float)

        self.rms, self.peak, self.peak_tail = arr("rms"), arr("peak"), arr("peak_tail")
        self.initial = arr("initial")
        self.braking, self.waiting = arr("braking"), arr("waiting")
        self.near_singular, self.saturated = arr("near_singular"), arr("saturated")
        self.loss_real, self.max_age = arr("loss"), arr("max_age")
        self.diverged = sum(run["diverged"] for run in runs)
        self.unsettled = int(sum(r["settle"] is None for run in runs for r in run["robots"]))
        # per seed: amplification over all depth steps, and over the l-l steps only (depth >= 2)
        self.amp = np.array([geo_amp(row) for row in self.rms])
        self.amp_ll = np.array([geo_amp(row[1:]) for row in self.rms])
        self.amp_peak = np.array([geo_amp(row) for row in self.peak])
        self.amp_peak_tail = np.array([geo_amp(row) for row in self.peak_tail])
        self.steps = self.rms[:, 1:] / self.rms[:, :-1]  # (seeds, D - 1) per-step ratios

    @property
    def label(self) -> str:
        """The scenario's name in the report: chain, latency, loss, prediction."""
        return (f"chain {self.n}, {ms(self.latency)}, loss {pct(self.loss)}, "
                f"prediction {'on' if self.predict else 'off'}")

    def med(self, a: np.ndarray) -> np.ndarray:
        """Median over seeds (axis 0)."""
        return np.median(a, axis=0)


def ms(s: float) -> str:
    """Seconds ``s`` in milliseconds, as a scenario is named: ``"50 ms"``."""
    return f"{s * 1000:g} ms"


def pct(x: float) -> str:
    """A fraction ``x`` in per cent, as a scenario is named: ``"10 %"``."""
    return f"{x * 100:g} %"


def ripple(trace, window: float = 0.5) -> np.ndarray:
    """Per follower: RMS over the tail of the distance error minus its ``window`` s moving
    average (the fast part of the error), the larger of an l-l robot's two; m."""
    k = max(1, int(round(window * RATE)))
    kernel = np.ones(k) / k
    tail = tail_mask(trace.t, trace.duration)
    out = []
    for lt in trace.links:
        cols = [0] if lt.scheme == "l-phi" else [0, 1]
        vals = []
        for j in cols:
            e = lt.errors[:, j]
            fast = e - np.convolve(e, kernel, mode="same")
            ok = tail & (np.arange(len(e)) < len(e) - k)  # keep clear of the edge effect
            vals.append(float(np.sqrt(np.mean(fast[ok] ** 2))))
        out.append(max(vals))
    return np.array(out)
