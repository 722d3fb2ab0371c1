"""Verdicts of the lab's scenarios: the bounds each must meet, a scenario's :class:`Result`, and the
checks shared by the scenarios (settled before the fault, unaffected followers, stale, stop,
resume and reconvergence around a fault, braking while unseen).
"""

from __future__ import annotations

import json
import math
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm import config as cfg
from swarm.lab import measure
from swarm.lab.lab import SwarmLab
from swarm.record.reader import read_run

# The recovery's bounds, and where they are measured from. A partition is marked once its
# filter is in place; the follower goes stale once its newest leader data is ``stale_after``
# old (:func:`stale_bound`).
# s from the heal (or the router's return) to the first tick on fresh data. After a cut,
# TCP retransmits on a doubling timer (0.2, 0.4, 0.8, 1.6 s... from the first loss), so data
# flows again up to about 1 s after a 2 s cut heals, plus the backlog.
RESUME_WITHIN = 2.5
# s from resuming to settled again: the control part of the recovery. Measured from the heal
# it is the sum (about 4.5 to 5.1 s for chain5's r5 after a 2 s cut, see docs/deploy.md).
RECONVERGE_WITHIN = 5.0


@dataclass
class Check:
    """One verdict: what was checked, whether it held, and the figure behind it."""

    what: str
    ok: bool
    detail: str = ""


@dataclass
class Result:
    """What a scenario measured (``figures``, JSON-ready) and its verdicts."""

    scenario: str
    out: Path
    figures: dict[str, Any] = field(default_factory=dict)
    checks: list[Check] = field(default_factory=list)
    wall_s: float = 0.0
    load: tuple[float, float, float] = (0.0, 0.0, 0.0)  # os.getloadavg() at the end

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def failed(self) -> list[str]:
        return [f"{c.what}: {c.detail}" for c in self.checks if not c.ok]

    def check(self, what: str, ok: bool, detail: str = "") -> bool:
        self.checks.append(Check(what, bool(ok), detail))
        return bool(ok)

    def to_json(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "ok": self.ok, "wall_s": self.wall_s,
                "load": list(self.load), "figures": self.figures,
                "checks": [{"what": c.what, "ok": c.ok, "detail": c.detail}
                           for c in self.checks]}


def rounded(x: float | None, nd: int = 3) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


def since(t: float | None, t0: float) -> float | None:
    return None if t is None else t - t0


def finish(lab: SwarmLab, result: Result):
    """Stop the processes, analyse the recording (``out/analysis``) and read it back; the
    common figures (settle times, divergence, loops, notes) go into ``result``."""
    lab.wait()
    result.figures["exits"] = lab.exits()
    result.figures["commands"] = {n: shlex.join(["swarm", *p.args])
                                  for n, p in lab.procs.items()}
    analysis = lab.analyze()
    run = read_run(lab.out / "run.mcap")
    doc = analysis.doc
    result.figures["settle_time"] = {k["follower"]: k["settle_time"] for k in doc["links"]}
    result.figures["loops"] = doc.get("loops", {})
    result.figures["notes"] = doc.get("notes", [])
    result.check("no process failed", all(c == 0 for n, c in lab.exits().items()
                                          if not n.endswith("-before-restart")),
                 json.dumps(lab.exits()))
    result.check("the formation did not diverge", not doc["diverged"])
    return analysis, run


def settled_before(result: Result, trace, followers, t_end: float) -> None:
    """Every follower settled before ``t_end`` (the fault), with its settle time."""
    first = {f: measure.settled(trace, f, 0.0, t_end) for f in followers}
    result.figures["settled_before_fault"] = {f: rounded(t) for f, t in first.items()}
    result.check("every link settled before the fault", all(t is not None for t in first.values()),
                 json.dumps(result.figures["settled_before_fault"]))


def unaffected(result: Result, analysis, followers, t_fault: float, end: float) -> None:
    """Followers with no braking episode that stay within tolerance from the fault on."""
    for f in followers:
        episodes = measure.braking_episodes(analysis.reports, f)
        held = measure.within(analysis.trace, f, t_fault, end)
        worst = [rounded(x, 4) for x in measure.max_error(analysis.trace, f, t_fault, end)]
        result.check(f"{f} unaffected (no braking, within tolerance)", not episodes and held,
                     f"episodes {episodes}, max |e| {worst}")


def stale_bound(stale_after: float, dt: float, held_up: float) -> float:
    """The latest (s after a cut) a follower may go stale: its ``stale_after``, plus a period
    for the age of its leaders' newest data at the cut and one for its tick's granularity,
    plus ``held_up``: how much longer than a period its loop went between two ticks meanwhile
    (:func:`swarm.lab.measure.longest_gap` less ``dt``), the scheduling delay it met. On an idle
    machine about ``stale_after + 2 dt``; on a busy one, what the machine cost it, measured."""
    return stale_after + 2.0 * dt + max(0.0, held_up)


def recovery(result: Result, run, trace, follower: str, t_cut: float, t_heal: float,
             config: cfg.Config) -> dict[str, Any]:
    """Stale detection, stop, resume and reconvergence of ``follower`` (of ``config``) around
    a cut."""
    fig: dict[str, Any] = {}
    first = measure.first_episode(run, follower, t_cut)
    fig["stale_after_s"] = rounded(since(first and first[0], t_cut))
    fig["stale_status"] = first and first[1]
    robot, dt = config.robot(follower), config.dt
    held_up = measure.longest_gap(run, follower, t_cut, first[0] if first else t_heal) - dt
    fig["stale_bound_s"] = rounded(stale_bound(robot.link.stale_after, dt, held_up))
    result.check(f"{follower} stale within {fig['stale_bound_s']} s of the cut "
                 f"(stale_after {robot.link.stale_after:g} s)",
                 first is not None and first[0] - t_cut <= fig["stale_bound_s"],
                 f"{fig['stale_after_s']} s ({fig['stale_status']})")
    # Seen at rest before it resumed: during the cut, or (where the recorder was cut off
    # too) on the first ticks it received after the heal.
    until = measure.resumed(run, follower, t_heal)
    stop = measure.stopped(run, follower, t_cut, t_heal if until is None else until)
    fig["stopped_after_s"] = rounded(since(stop, t_cut))
    result.check(f"{follower} braked to a stop", stop is not None,
                 f"first seen at rest {fig['stopped_after_s']} s after the cut")
    fig.update(resumption(result, run, trace, follower, t_heal, "the heal"))
    return fig


def resumption(result: Result, run, trace, follower: str, t_back: float,
                what: str) -> dict[str, Any]:
    """When ``follower`` ran on fresh data again after ``t_back`` (the heal, the router
    listening again) and when it had reconverged; checked against :data:`RESUME_WITHIN` and
    :data:`RECONVERGE_WITHIN`."""
    back = measure.resumed(run, follower, t_back)
    again = measure.settled(trace, follower, t_back)
    fig = {"resumed_after_s": rounded(since(back, t_back)),
           "reconverged_after_s": rounded(since(again, t_back)),
           "reconverged_after_resume_s": rounded(None if back is None or again is None
                                            else again - back)}
    result.check(f"{follower} resumed within {RESUME_WITHIN} s of {what}",
                 back is not None and back - t_back <= RESUME_WITHIN,
                 f"{fig['resumed_after_s']} s")
    result.check(f"{follower} reconverged within {RECONVERGE_WITHIN} s of resuming",
                 fig["reconverged_after_resume_s"] is not None
                 and fig["reconverged_after_resume_s"] <= RECONVERGE_WITHIN,
                 f"settled {fig['reconverged_after_s']} s after {what}, "
                 f"{fig['reconverged_after_resume_s']} s after resuming")
    return fig


def braked_unseen(result: Result, run, lab: SwarmLab, follower: str, t: float, what: str,
                   of_coasting: float | None = None) -> dict[str, Any]:
    """Whether ``follower`` braked to a stop while the recorder did not hear from it (from
    run time ``t`` on): how far it got against its braking distance and against where its
    speed would have taken it. Its first ticks back (a session that reopens, a router that
    returns) may be dropped before the recorder hears it again, so its first recorded tick
    need not show it at rest; where it got to does.

    The bound is its braking distance plus 0.1 m (50 ms at 2 m/s, for ticks it ran again
    before the recorder heard it: the recorder reconnects with it, as after a router
    restart), or ``of_coasting`` times the coasting distance where it may have run unseen
    for longer (a session reopened: its data flows to it before its own reaches others).
    """
    seen = measure.across_gap(run, follower, t)
    if seen is None:
        result.check(f"{follower} braked to a stop {what}", False, "no state after the gap")
        return {}
    decel = lab.config.robot(follower).limits.brake_decel
    fig = {"unseen_s": rounded(seen["t1"] - seen["t0"]), "travel_m": rounded(seen["travel"]),
           "braking_distance_m": rounded(seen["v0"] ** 2 / (2 * decel)),
           "coasting_distance_m": rounded(seen["v0"] * (seen["t1"] - seen["t0"]))}
    bound = (fig["braking_distance_m"] + 0.1 if of_coasting is None
             else of_coasting * fig["coasting_distance_m"])
    result.check(f"{follower} braked to a stop {what}", fig["travel_m"] <= bound,
                 f"moved {fig['travel_m']} m in {fig['unseen_s']} s unseen (braking distance "
                 f"{fig['braking_distance_m']} m, {fig['coasting_distance_m']} m at its speed)")
    return fig
