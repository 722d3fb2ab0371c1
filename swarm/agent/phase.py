"""Phased ticks: when, within the control period, each robot runs its tick.

If every robot ticked on one grid ``k * dt``, a leader's state of tick ``k`` would reach its
follower just after the follower's own tick ``k``, so every follower would act on its leader's
previous tick (about one period old on an ideal link) and the staleness would add up one
period per depth down a chain. Instead each robot ticks at ``k * dt + offset``, its offset
following the follow graph: a follower ticks :func:`phase_step` after its leaders, so on a
healthy link it uses the state its leader produced ``delta`` earlier, in the same period.

The rule (:func:`tick_offsets`), in integer nanoseconds so that wrapping is exact:

- a leader (no leaders of its own) ticks at offset 0;
- a follower's offset is ``delta`` after one of its leaders, modulo the period ``T``. The
  *lag* of a leader seen from offset ``p`` is ``(p - offset(leader)) mod T``; a lag shorter
  than ``delta`` (a leader ticking at the same moment or just before) cannot have delivered
  yet, so its data is a period older: ``lag + T``. Among the candidates
  ``offset(leader) + delta`` the follower takes the one with the smallest largest lag (the
  first leader in its list on a tie). For an ``l-phi`` chain this is ``depth * delta mod T``;
  for an ``l-l`` follower whose leaders sit at different depths, it is ``delta`` after the
  deeper one (the other leader's data is then older by their phase difference, still in the
  same period) unless the two phases are more than half a period apart around the circle.
- deep chains wrap modulo the period: a follower whose offset wraps ticks early in the next
  period and uses its leader's state from the previous one, which is still only ``delta``
  old. The offsets are phases, not a schedule that must fit in one period.

``delta`` is ``min(PHASE_STEP, T / 2)``. :data:`PHASE_STEP` (2 ms) has to cover a leader's
tick (its stamp is taken at the top of the tick, before integration, profile and encoding),
its publication and one hop through the router: on loopback that path measured 0.8 ms p50,
1.3 ms p90 and 2.6 ms p99 (``tools/bench_net.py --part latency``, load 2.1 on 2 cores, when
the follower still stamped its own receive; it now sees the router's stamp), so a
sample misses its follower's tick (and is used one period later) in a few per cent of ticks
only, while the age of the data at use is about 2 ms instead of a period (10 ms at 100 Hz).
A longer step would miss less but make every use older, on every link, by the same amount.
The cap at half a period keeps the step below the period at fast rates (at 250 Hz and above
the step shrinks with the period; no phase then beats the network, and the half period is
the point where a miss and a hit cost the same on average).

The simulator ticks every robot at the same offsets (:mod:`swarm.sim.engine`), so
``swarm sim`` and ``swarm launch`` see the same phase.
"""

from __future__ import annotations

from swarm import config as cfg

__all__ = ["PHASE_STEP", "phase_step", "tick_offsets"]

PHASE_STEP = cfg.PHASE_STEP  # s: the config's default phase_step (why 2 ms: see above)


def phase_step(dt: float, step: float = PHASE_STEP) -> float:
    """The phase step ``delta`` (s) for the control period ``dt`` (s): ``min(step, dt / 2)``."""
    return min(step, dt / 2.0)


def tick_offsets(config: cfg.Config, step: float | None = None) -> dict[str, float]:
    """Each robot's tick offset within the period (s, in ``[0, dt)``), from the follow graph.

    Parameters
    ----------
    config : Config
        The formation (its follow graph and rate).
    step : float, optional
        The phase step before the cap at half a period (s); the config's ``phase_step``
        (default :data:`PHASE_STEP`) if not given. 0 puts every robot on one grid (leaders
        first within the same instant, in the simulator).

    Returns
    -------
    dict
        Robot id -> offset (s): 0 for leaders, ``delta`` after a leader for followers (see
        the module docstring), so ``offset(follower) - offset(leader)`` is, modulo the period,
        the age of the leader's data at the follower's tick on an ideal, instant link.
    """
    step = config.phase_step if step is None else step
    period = round(config.dt * 1e9)  # ns
    delta = round(phase_step(config.dt, step) * 1e9)
    ns: dict[str, int] = {}
    for rid in config.topological_order():
        leaders = config.leaders_of(rid)
        if not leaders:
            ns[rid] = 0
            continue

        def worst(p: int, leaders=leaders) -> int:
            lags = ((p - ns[lid]) % period for lid in leaders)
            return max(lag + period if lag < delta else lag for lag in lags)

        candidates = [(ns[lid] + delta) % period for lid in leaders]
        ns[rid] = min(candidates, key=worst)  # min keeps the first of equals
    return {rid: p / 1e9 for rid, p in ns.items()}
