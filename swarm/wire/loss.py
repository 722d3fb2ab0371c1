"""Loss models of an emulated link: which offered samples are lost.

* :class:`Bernoulli` -- i.i.d. loss with probability ``p``.
* :class:`GilbertElliott` -- a two-state (good / bad) Markov chain advanced once per offered
  sample, for bursty loss.

Both draw only from the :class:`numpy.random.Generator` they are given (see
:mod:`swarm.wire.impairment` for the order of draws per sample).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np


def _prob(name: str, value: float) -> float:
    value = float(value)
    if not 0.0 <= value <= 1.0:  # also rejects NaN
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return value


@runtime_checkable
class LossModel(Protocol):
    """A per-sample loss process: :meth:`lost` is called once per offered sample."""

    def lost(self) -> bool:
        """Whether the sample now being offered is lost (advances the model's state)."""
        ...

    def lost_many(self, n: int) -> np.ndarray:
        """:meth:`lost` for the next ``n`` samples at once, as a bool array."""
        ...


class Bernoulli:
    """I.i.d. loss: every sample is lost with probability ``p``, independently.

    Parameters
    ----------
    p : float
        Loss probability in [0, 1].
    rng : numpy.random.Generator
        Source of randomness; one uniform draw per call of :meth:`lost`.
    """

    __slots__ = ("p", "rng")

    def __init__(self, p: float, rng: np.random.Generator) -> None:
        self.p = _prob("p", p)
        self.rng = rng

    def lost(self) -> bool:
        """Draw one uniform ``u``; the sample is lost iff ``u < p``."""
        return bool(self.rng.random() < self.p)

    def lost_many(self, n: int) -> np.ndarray:
        """:meth:`lost` for the next ``n`` samples at once (the same draws), as a bool array."""
        return self.rng.random(n) < self.p

    def __repr__(self) -> str:
        return f"Bernoulli(p={self.p!r})"


class GilbertElliott:
    """Bursty loss: the Gilbert-Elliott two-state Markov chain.

    The chain has a good state G and a bad state B and starts in G. It is advanced once per
    offered sample, in this order:

    1. **transition**: from G go to B with probability ``p_gb``; from B go to G with probability
       ``p_bg`` (one uniform draw);
    2. **loss**: the sample is lost with probability ``loss_good`` in G or ``loss_bad`` in B,
       using the state *after* the transition (one uniform draw).

    So even the first sample may fall in B. Two uniforms are drawn per sample whatever the
    parameters, so the stream's consumption does not depend on the state.

    With ``loss_good = 0`` and ``loss_bad = 1`` (the Gilbert model) losses come in runs whose
    length is geometric with mean :attr:`mean_burst` = ``1 / p_bg`` samples.

    Parameters
    ----------
    p_gb : float
        Per-sample transition probability good -> bad, in [0, 1].
    p_bg : float
        Per-sample transition probability bad -> good, in [0, 1].
    loss_good : float
        Loss probability in the good state, in [0, 1].
    loss_bad : float
        Loss probability in the bad state, in [0, 1].
    rng : numpy.random.Generator
        Source of randomness.
    """

    __slots__ = ("p_gb", "p_bg", "loss_good", "loss_bad", "rng", "bad")

    def __init__(
        self, p_gb: float, p_bg: float, loss_good: float, loss_bad: float,
        rng: np.random.Generator,
    ) -> None:
        self.p_gb = _prob("p_gb", p_gb)
        self.p_bg = _prob("p_bg", p_bg)
        self.loss_good = _prob("loss_good", loss_good)
        self.loss_bad = _prob("loss_bad", loss_bad)
        self.rng = rng
        self.bad = False
        """Whether the chain is in the bad state (after the last :meth:`lost`)."""

    @property
    def stationary_bad(self) -> float:
        """Long-run fraction of samples in the bad state, ``pi_b = p_gb / (p_gb + p_bg)``.

        ``0`` if ``p_gb = p_bg = 0`` (the chain then never leaves its initial good state).
        """
        total = self.p_gb + self.p_bg
        return self.p_gb / total if total > 0 else 0.0

    @property
    def stationary_loss(self) -> float:
        """Long-run loss probability ``pi_g * loss_good + pi_b * loss_bad`` (per sample)."""
        pi_b = self.stationary_bad
        return (1.0 - pi_b) * self.loss_good + pi_b * self.loss_bad

    @property
    def mean_burst(self) -> float:
        """Mean number of consecutive samples spent in the bad state, ``1 / p_bg``.

        ``inf`` if ``p_bg = 0``. Equals the mean loss-run length when ``loss_good = 0`` and
        ``loss_bad = 1``.
        """
        return 1.0 / self.p_bg if self.p_bg > 0 else math.inf

    def lost(self) -> bool:
        """Advance the chain one sample, then draw the loss in the new state."""
        u_transition = self.rng.random()
        u_loss = self.rng.random()
        if self.bad:
            if u_transition < self.p_bg:
                self.bad = False
        elif u_transition < self.p_gb:
            self.bad = True
        return bool(u_loss < (self.loss_bad if self.bad else self.loss_good))

    def lost_many(self, n: int) -> np.ndarray:
        """:meth:`lost` for the next ``n`` samples at once (the same draws), as a bool array.

        The chain is walked in Python over the pre-drawn pairs: its state is a recurrence.
        """
        draws = self.rng.random((n, 2)).tolist()
        out = np.empty(n, dtype=bool)
        bad, p_gb, p_bg = self.bad, self.p_gb, self.p_bg
        lg, lb = self.loss_good, self.loss_bad
        for i, (u_transition, u_loss) in enumerate(draws):
            bad = u_transition >= p_bg if bad else u_transition < p_gb
            out[i] = u_loss < (lb if bad else lg)
        self.bad = bad
        return out

    def __repr__(self) -> str:
        return (
            f"GilbertElliott(p_gb={self.p_gb!r}, p_bg={self.p_bg!r}, "
            f"loss_good={self.loss_good!r}, loss_bad={self.loss_bad!r})"
        )
