"""Filter consistency of an EKF follower from its recorded NIS (normalized innovation squared).

A consistent filter's NIS ``y^2 / S`` (one range measurement per tick) is chi-square with one
degree of freedom: mean 1, and 5 % of samples above :data:`CHI2_1_95`. Over ``N`` independent
samples the mean lies in ``1 +/- 1.96 sqrt(2 / N)`` with 95 % probability and the share above
the bound in ``0.05 +/- 1.96 sqrt(0.05 * 0.95 / N)``.

Decisions
---------
- Samples: those after the filter's start-up, ``t > duration / 4`` (the initial covariance
  ``p0`` is deliberately loose, so the first NIS values say little about the tuning).
- Verdict from the mean: above the band, **overconfident** (the filter's innovation variance
  ``S`` is too small: it trusts its estimate or the sensor more than it should); below,
  **underconfident**; inside, **consistent**. The band narrows as ``1 / sqrt(N)``: over
  thousands of samples it would condemn a filter whose ``S`` is off by 5 %, which the
  linearisation and discretisation of the model alone cause. So the band used for the verdict
  is at least ``1 +/- 0.1`` (:data:`MIN_HALF_WIDTH`); the statistical band is reported beside
  it. Fewer than :data:`MIN_SAMPLES` samples give no verdict.
- The share above the bound and its band are reported, not used for the verdict (a share off
  its band with a consistent mean points to heavy tails: outliers in the measurements).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CHI2_1_95 = 3.841  # 95 % quantile of chi-square with one degree of freedom
MIN_HALF_WIDTH = 0.1  # smallest half-width of the band on the mean NIS used for the verdict
MIN_SAMPLES = 30


@dataclass
class FilterConsistency:
    """NIS statistics of one follower's filter (times in s)."""

    follower: str
    start: float  # s: samples with t > start count
    samples: int
    mean_nis: float
    share_above: float  # share of samples above CHI2_1_95
    band: tuple[float, float]  # 95 % band of the mean for a consistent filter
    share_band: tuple[float, float]  # 95 % band of the share
    tolerance: float  # half-width of the band around 1 the verdict used
    verdict: str  # consistent | overconfident | underconfident | too few samples
    t: np.ndarray  # s, every NIS sample (for the plot)
    nis: np.ndarray

    def summary(self) -> dict:
        """The JSON form (``links.json``; ``None`` for what no sample gave)."""
        def opt(x: float) -> float | None:
            return None if math.isnan(x) else x

        return {"samples": self.samples, "after_s": self.start, "mean_nis": opt(self.mean_nis),
                "mean_band": [opt(x) for x in self.band],
                "share_above_3.841": opt(self.share_above),
                "share_band": [opt(x) for x in self.share_band],
                "verdict_tolerance": opt(self.tolerance), "verdict": self.verdict}

    def line(self) -> str:
        """One line for the report and the notes."""
        if not self.samples:
            return f"no NIS samples after t = {self.start:.3g} s: {self.verdict}"
        return (f"{self.verdict}: mean NIS {self.mean_nis:.3f} (consistent: 95 % band "
                f"{self.band[0]:.3f}-{self.band[1]:.3f}; verdict tolerance 1 +/- "
                f"{self.tolerance:.3g}), {100 * self.share_above:.1f} % above {CHI2_1_95} "
                f"(band {100 * self.share_band[0]:.1f}-{100 * self.share_band[1]:.1f} %); "
                f"{self.samples} samples after t = {self.start:.3g} s")


def filter_consistency(tel, follower: str, duration: float) -> FilterConsistency | None:
    """NIS consistency of ``follower`` from its :class:`~swarm.record.columns.TelemetryLog`.

    ``duration`` (s) is the analysed duration. ``None`` if the telemetry has no NIS (no
    observer, or a Luenberger observer, which has no covariance).
    """
    if tel is None or not len(tel):
        return None
    has = np.isfinite(tel.nis)
    if not has.any():
        return None
    t, nis = tel.t[has], tel.nis[has]
    start = duration / 4
    tail = nis[t > start]
    n = len(tail)
    if n == 0:
        return FilterConsistency(follower, start, 0, math.nan, math.nan, (math.nan, math.nan),
                                 (math.nan, math.nan), math.nan, "too few samples", t, nis)
    mean, share = float(np.mean(tail)), float(np.mean(tail > CHI2_1_95))
    half = 1.96 * math.sqrt(2.0 / n)
    s_half = 1.96 * math.sqrt(0.05 * 0.95 / n)
    wide = max(half, MIN_HALF_WIDTH)
    if n < MIN_SAMPLES:
        verdict = "too few samples"
    elif mean > 1 + wide:
        verdict = "overconfident"
    elif mean < 1 - wide:
        verdict = "underconfident"
    else:
        verdict = "consistent"
    return FilterConsistency(follower, start, n, mean, share, (1 - half, 1 + half),
                             (max(0.05 - s_half, 0.0), 0.05 + s_half), wide, verdict, t, nis)
