"""Named lab scenarios: a formation in separate network stacks, a fault, and what it did.

Each scenario builds a :class:`~swarm.lab.netns.NetLab` (router, robots and operator each in
a namespace of its own, on one bridge), runs the formation as ``swarm`` processes
(:class:`~swarm.lab.lab.SwarmLab`, secure by default: ``swarm secrets`` credentials and ACL),
injects its fault with nftables on the bridge (:class:`~swarm.lab.filter.Filter`) or by
killing a process, then analyses the recording and returns a :class:`Result`: the figures
and the verdicts (:class:`Check`) that ``tools/netlab`` prints and the tests assert.

=================  ===========================================================================
``chain5``         chain5 across namespaces (every link settles), and a 2 s partition of its
                   last follower: stale within 0.6 s, brakes to a stop, resumes and
                   reconverges within 5 s of the heal, the others unaffected
``loss``           one leader and four identical followers: no loss, in-app loss P, nftables
                   loss P towards a follower over TCP, and over UDP; in-app and UDP give the
                   same verdicts and loss, set beside nftables' counters; TCP turns the drops
                   into retransmission delays (the data is older at use) and braking; its
                   loss and errors are figures only
``long-partition`` a 12 s partition of chain5's last follower: the router closes its session
                   (lease), which re-establishes itself after the heal; it resumes and
                   reconverges, the others unaffected
``router-restart`` chain5's router killed (SIGKILL) and restarted 1 s later: every client
                   reconnects by itself, every follower resumes and reconverges
``mesh``           two routers (B connects to A), robots split between them, a recorder on
                   each: the formation settles across the mesh, then a 2 s partition between
                   the routers: the followers of robots across it go stale, brake, resume
                   and reconverge, the others are unaffected; a third router with
                   credentials of its own hears nothing of the formation
``mesh-tls``       the same with mutual TLS between every router and client
=================  ===========================================================================
"""

from __future__ import annotations

import functools
import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from swarm import config as cfg
from swarm.lab import measure
from swarm.lab.filter import Filter
from swarm.lab.formations import twins
from swarm.lab.lab import SwarmLab
from swarm.lab.netns import NetLab
from swarm.lab.verdicts import (
    RECONVERGE_WITHIN,
    RESUME_WITHIN,
    Result,
    braked_unseen,
    finish,
    recovery,
    resumption,
    rounded,
    settled_before,
    since,
    unaffected,
)
from swarm.record.reader import read_run


def _scenario(name: str, out: Path, body: Callable[[NetLab, Result], None]) -> Result:
    result = Result(name, out)
    t0 = time.monotonic()
    with NetLab() as net:
        body(net, result)
    result.wall_s = round(time.monotonic() - t0, 1)
    result.load = os.getloadavg()
    (out / "result.json").write_text(json.dumps(result.to_json(), indent=2) + "\n")
    return result


# -- the scenarios -------------------------------------------------------------------------


def _one_router(net: NetLab, config: Path, out: Path, duration: float | None, secure: bool,
                listen: tuple[str, ...] = (),
                proto: dict[str, str] | None = None) -> tuple[SwarmLab, Filter]:
    """A router in node ``router``, the recorder, every robot its client, and the run
    started; with the filter of the lab's bridge ready before the start."""
    lab = SwarmLab(net, config, out, duration=duration, secure=secure)
    lab.node("router")
    lab.router(listen=listen)
    lab.recorder()
    lab.robots(proto=proto)
    nft = Filter(net)
    lab.start()
    return lab, nft


def _cut(lab: SwarmLab, nft: Filter, at: float, length: float, a: str,
         b: str | None = None) -> None:
    """Cut ``a`` off (from everyone, or from ``b``) at run time ``at`` for ``length`` s;
    marked ``"cut"`` and ``"heal"``."""
    lab.sleep_until(at)
    lab.mark("cut-asked")
    nft.cut(a, b)
    lab.mark("cut")  # once the filter is in: until then packets flow (nft takes a while)
    lab.sleep_until(at + length)
    nft.heal(a, b)
    lab.mark("heal")


def chain5(config: Path, out: Path, duration: float = 20.0, victim: str = "r5",
           cut_at: float = 10.0, cut_for: float = 2.0, secure: bool = True) -> Result:
    """chain5 across namespaces, then ``victim`` cut off for ``cut_for`` s (see module)."""
    def body(net: NetLab, result: Result) -> None:
        lab, nft = _one_router(net, config, out, duration, secure)
        _cut(lab, nft, cut_at, cut_for, victim)
        analysis, run = finish(lab, result)
        t_cut, t_heal = lab.at("cut"), lab.at("heal")
        followers = [r.id for r in lab.config.followers()]
        result.figures.update(secure=secure, cut=[rounded(t_cut), rounded(t_heal)],
                              cut_took_s=rounded(t_cut - lab.at("cut-asked")),
                              cut_packets=nft.counters()[f"cut_{victim}"].packets)
        settled_before(result, analysis.trace, followers, t_cut)
        result.figures[victim] = recovery(result, run, analysis.trace, victim, t_cut, t_heal,
                                            lab.config)
        unaffected(result, analysis, [f for f in followers if f != victim], t_cut, duration)

    return _scenario("chain5", out, body)


def loss(config: Path, out: Path, p: float = 0.2, duration: float = 20.0,
         secure: bool = True) -> Result:
    """The loss comparison: four copies of ``config``'s first follower (see module)."""
    base = cfg.load_config(config)
    first = base.followers()[0].id
    formation = twins(base, first, 4, "loss", duration, link={"r3": {"loss": p}})
    out.mkdir(parents=True, exist_ok=True)
    path = out / "loss.toml"
    path.write_text(f"# r2: no loss; r3: in-app loss {p}; r4: nftables loss {p} towards it "
                    f"over TCP; r5: the same over UDP\n" + cfg.dumps(formation))
    roles = {"r2": "none", "r3": f"in-app {p}", "r4": f"nftables {p}, tcp",
             "r5": f"nftables {p}, udp"}

    def body(net: NetLab, result: Result) -> None:
        lab, nft = _one_router(net, path, out, None, secure,
                               listen=("tcp/0.0.0.0:7447", "udp/0.0.0.0:7447"),
                               proto={"r5": "udp"})
        # After the start: over UDP a lost declaration is never sent again, so the loss
        # begins once every subscription is in place (about 2 s into the run).
        lab.mark("loss")
        nft.loss("r4", p)
        nft.loss("r5", p)
        analysis, run = finish(lab, result)
        t_loss = lab.at("loss")
        window = t_loss + 1.0  # whole one-second bins after the loss began
        counters = nft.counters()
        reports = {r.follower: r for r in analysis.reports}
        links = {}
        for f, role in roles.items():
            rep = reports[f]
            k = rep.summary()["links"][0]
            doc = next(x for x in analysis.doc["links"] if x["follower"] == f)
            links[f] = {
                "loss": role, "settle_time": doc["settle_time"],
                "rms_tail": [rounded(x, 5) for x in doc["rms_tail"]],
                "max_after_loss": [rounded(x, 4) for x in
                                   measure.max_error(analysis.trace, f, window, duration)],
                "recorded_loss": rounded(k["loss"], 4),
                "recorded_loss_after": rounded(measure.loss_between(rep, "r1", window), 4),
                "dropped_in_app": k["dropped"], "sent": k["sent"], "delivered": k["delivered"],
                "latency_p99_ms": rounded(1000 * (k["latency_p99"] or math.nan), 2),
                "delay_p99_ms": rounded(1000 * (k["delay_p99"] or math.nan), 2),
                "episodes": len(rep.episodes), "rejected": k["rejected"],
                "braking": [[rounded(a, 2), rounded(b - a, 2)] for a, b, _ in rep.episodes],
            }
            if f in ("r4", "r5"):
                seen, lost = counters[f"to_{f}_seen"], counters[f"to_{f}_lost"]
                links[f]["nft_packets"] = seen.packets
                links[f]["nft_dropped"] = lost.packets
                links[f]["nft_share"] = rounded(lost.packets / max(seen.packets, 1), 4)
        result.figures.update(p=p, secure=secure, loss_from=rounded(t_loss), links=links)

        def near(x: float | None, n: int) -> bool:
            # 4 standard deviations of a binomial share of n draws
            return x is not None and abs(x - p) <= 4 * math.sqrt(p * (1 - p) / max(n, 1))

        # The same verdicts where the loss is the same kind: samples lost (in-app, and
        # datagrams over UDP). Over TCP the loss is retransmitted, and a run of losses backs
        # the retransmission timer off past stale_after: the follower brakes now and then,
        # and strays (figures only: from nothing to metres, run to run).
        for f in ("r2", "r3", "r5"):
            k = links[f]
            result.check(f"{f} ({k['loss']}): settled, no braking, within tolerance under loss",
                         k["settle_time"] is not None and not k["episodes"]
                         and measure.within(analysis.trace, f, window, duration),
                         f"settle {k['settle_time']} s, max |e| after {k['max_after_loss']}")
        r3, r4, r5 = links["r3"], links["r4"], links["r5"]
        result.check(f"in-app loss recorded near {p}", near(r3["recorded_loss"], r3["sent"]),
                     f"{r3['recorded_loss']} ({r3['dropped_in_app']} of {r3['sent']})")
        for f in ("r4", "r5"):
            k = links[f]
            result.check(f"nftables dropped near {p} of the packets to {f}",
                         near(k["nft_share"], k["nft_packets"]),
                         f"{k['nft_dropped']} of {k['nft_packets']}")
        result.check("over UDP the recorded loss is nftables' loss",
                     near(r5["recorded_loss_after"], r5["sent"]),
                     f"recorded {r5['recorded_loss_after']}, nftables {r5['nft_share']}")
        # Over TCP a dropped packet is sent again, and the samples behind it wait for it
        # (head-of-line blocking): the leader's data is older at use than on the lossless
        # link. How many samples are lost besides is chance, a figure and not a verdict: none
        # while the retransmissions keep up, those the router's queue sheds while TCP backs
        # off (0.009-0.04 in most runs; 0.19 and 0.71 once each, docs/deploy.md).
        result.check("over TCP nftables' drops are retransmitted: the data is late",
                     None not in (r4["delay_p99_ms"], links["r2"]["delay_p99_ms"])
                     and r4["delay_p99_ms"] > links["r2"]["delay_p99_ms"],
                     f"age at use p99 {r4['delay_p99_ms']} ms vs {links['r2']['delay_p99_ms']} "
                     f"ms without loss (latency p99 {r4['latency_p99_ms']} vs "
                     f"{links['r2']['latency_p99_ms']} ms); recorded loss "
                     f"{r4['recorded_loss_after']} of {r4['nft_share']} dropped, "
                     f"{r4['rejected']} refused; braking {r4['braking']}; max |e| after "
                     f"{r4['max_after_loss']}")

    return _scenario("loss", out, body)


def long_partition(config: Path, out: Path, duration: float = 30.0, victim: str = "r5",
                   cut_at: float = 2.0, cut_for: float = 12.0, secure: bool = True) -> Result:
    """``victim`` cut off for 12 s, longer than Zenoh's 10 s lease (see module)."""
    def body(net: NetLab, result: Result) -> None:
        lab, nft = _one_router(net, config, out, duration, secure)
        _cut(lab, nft, cut_at, cut_for, victim)
        analysis, run = finish(lab, result)
        t_cut, t_heal = lab.at("cut"), lab.at("heal")
        events = measure.alive_events(run, victim)
        back = [t for t, e in events if e == "alive" and t >= t_heal]
        gone = [t for t, e in events if e == "gone" and t_cut <= t <= (back or [duration])[0]]
        first = measure.tick_after(run, victim, t_heal)
        fig: dict[str, Any] = {
            "cut": [rounded(t_cut), rounded(t_heal)],
            "session_closed_after_cut_s": rounded(since(gone[0], t_cut)) if gone else None,
            "session_back_after_heal_s": rounded(since(back[0], t_heal)) if back else None,
            "first_tick_back": {k: first[k] for k in ("t", "status", "leader")}
                               | {"speed": first["applied"][0]},
            "recording_gaps": [[rounded(a), rounded(b)] for a, b in measure.gaps(run, victim)],
        }
        # The lease (10 s) runs out about 12.5 s after the cut: TCP's retransmission timer,
        # doubled since the cut, gets nothing through in between, even after a 12 s heal.
        result.check(f"the router closed {victim}'s session (its lease ran out)", bool(gone),
                     f"{fig['session_closed_after_cut_s']} s after the cut")
        result.check(f"{victim}'s session re-established itself after the heal", bool(back),
                     f"{fig['session_back_after_heal_s']} s after the heal")
        fig.update(braked_unseen(result, run, lab, victim, t_cut, "while it was cut off",
                                  of_coasting=0.1))
        back_t = measure.resumed(run, victim, t_heal)
        again = measure.settled(analysis.trace, victim, t_heal)
        fig["resumed_after_heal_s"] = rounded(since(back_t, t_heal))
        fig["reconverged_after_heal_s"] = rounded(since(again, t_heal))
        result.check(f"{victim} resumed and reconverged before the end of the run",
                     back_t is not None and again is not None,
                     f"resumed {fig['resumed_after_heal_s']} s, settled "
                     f"{fig['reconverged_after_heal_s']} s after the heal")
        result.figures.update(secure=secure, **{victim: fig})
        followers = [r.id for r in lab.config.followers()]
        settled_before(result, analysis.trace, followers, t_cut)
        unaffected(result, analysis, [f for f in followers if f != victim], t_cut, duration)

    return _scenario("long-partition", out, body)


def router_restart(config: Path, out: Path, duration: float = 15.0, at: float = 6.0,
                   down: float = 1.0, secure: bool = True) -> Result:
    """The router killed with SIGKILL at ``at`` s and started again ``down`` s later."""
    def body(net: NetLab, result: Result) -> None:
        lab, _ = _one_router(net, config, out, duration, secure)
        lab.sleep_until(at)
        lab.restart_router(down=down)
        analysis, run = finish(lab, result)
        t_down, t_start = lab.at("router down"), lab.at("router started")
        t_up = lab.at("router up")  # its port listens again
        robots = [r.id for r in lab.config.robots]
        followers = [r.id for r in lab.config.followers()]
        back = {}
        for rid in robots:
            alive = [t for t, e in measure.alive_events(run, rid)
                     if e == "alive" and t >= t_start]
            back[rid] = rounded(since(alive[0], t_up)) if alive else None
        result.check("every robot's session re-established itself",
                     all(v is not None for v in back.values()),
                     f"{json.dumps(back)} s after the router listened again")
        per = {}
        for f in followers:
            # The recorder was down too: what the follower did shows in how far it got.
            first = measure.tick_after(run, f, t_down)
            per[f] = {**braked_unseen(result, run, lab, f, t_down,
                                       "while the router was down"),
                      "first_tick_back": {k: first[k] for k in ("t", "status", "leader")}
                      | {"speed": first["applied"][0]},
                      **resumption(result, run, analysis.trace, f, t_up,
                                    "the router listening again")}
        gap = {rid: [[rounded(a), rounded(b)] for a, b in measure.gaps(run, rid)] for rid in robots}
        result.check("the recorder recorded on after the restart",
                     all(run.states[r].t[-1] > duration - 1.0 for r in robots),
                     json.dumps({r: rounded(run.states[r].t[-1]) for r in robots}))
        result.figures.update(secure=secure, router_down=rounded(t_down),
                              router_started=rounded(t_start), router_listening=rounded(t_up),
                              session_back_after_listening_s=back, followers=per,
                              recording_gaps=gap)
        settled_before(result, analysis.trace, followers, t_down)

    return _scenario("router-restart", out, body)


def mesh(config: Path, out: Path, duration: float = 20.0, cut_at: float = 10.0,
         cut_for: float = 2.0, secure: bool = True, tls: bool = False,
         on_b: tuple[str, ...] = ("r3", "r4", "r5")) -> Result:
    """Two routers, robots split between them, then a partition between the routers; when
    secure, a third router with credentials of its own (``swarm secrets`` for the same
    names, another CA or other passwords) tries to join router A, with a recorder of its own."""
    def body(net: NetLab, result: Result) -> None:
        lab = SwarmLab(net, config, out, duration=duration, secure=secure, tls=tls)
        if secure:
            lab.write_mesh_secrets(["router", "router-b"])
        lab.router()
        lab.router("router-b", connect=["router"])
        lab.recorder()
        # B's own view: across the cut, the recorder on A hears nothing of B's robots.
        lab.recorder("router-b", "recorder-b", "ops-b", "run-b.mcap")
        if secure:
            outsider = lab.write_mesh_secrets(["router", "router-c"], out="outsider")
            lab.router("router-c", connect=["router"],
                       zenoh_file=outsider / "router-router-c.json5")
            lab.recorder("router-c", "recorder-c", "ops-c", "run-c.mcap", secrets=outsider)
        lab.robots(where={rid: "router-b" for rid in on_b})
        nft = Filter(net)
        lab.start()
        _cut(lab, nft, cut_at, cut_for, "router", "router-b")
        analysis, run = finish(lab, result)
        run_b = read_run(lab.out / "run-b.mcap")
        if secure:
            heard = measure.states_in(lab.out / "run-c.mcap")
            result.figures["outsider_heard"] = heard
            result.check("a router without the mesh's credentials heard nothing of the "
                         "formation", sum(heard.values()) == 0, json.dumps(heard))
        t_cut, t_heal = lab.at("cut"), lab.at("heal")
        followers = [r.id for r in lab.config.followers()]
        # Followers on B with a leader on A lose their data; the rest keep theirs.
        across = [f for f in followers if f in on_b
                  and any(lead not in on_b for lead in lab.config.leaders_of(f))]
        result.figures.update(secure=secure, tls=tls, on_b=list(on_b), across=across,
                              cut=[rounded(t_cut), rounded(t_heal)],
                              cut_packets=nft.counters()["cut_router_router_b"].packets)
        settled_before(result, analysis.trace, followers, t_cut)
        for f in across:  # their statuses as B recorded them, their errors from A's record
            result.figures[f] = recovery(result, run_b, analysis.trace, f, t_cut, t_heal,
                                         lab.config)
        on_a = [f for f in followers if f not in on_b]
        unaffected(result, analysis, on_a, t_cut, duration)
        # On B, the followers of B's own robots keep their data: they follow their leaders
        # as those brake, and as they catch up after the heal. What they did is in B's own
        # recording.
        view_b = lab.analyze("analysis-b", "run-b.mcap")
        for f in followers:
            if f in on_b and f not in across:
                again = measure.settled(view_b.trace, f, t_heal)
                fig = {"braking_on_b": measure.first_episode(run_b, f, 0.0),
                       "max_during_cut_on_b": [rounded(x, 4) for x in measure.max_error(
                           view_b.trace, f, t_cut, t_heal)],
                       "reconverged_after_s": rounded(since(again, t_heal))}
                result.figures[f] = fig
                result.check(f"{f} (leaders on B) never braked, stayed within tolerance "
                             "through the cut", fig["braking_on_b"] is None
                             and measure.within(view_b.trace, f, t_cut, t_heal), json.dumps(fig))
                result.check(f"{f} settled again within {RESUME_WITHIN + RECONVERGE_WITHIN} s "
                             "of the heal (its leaders catch up)", again is not None
                             and again - t_heal <= RESUME_WITHIN + RECONVERGE_WITHIN,
                             f"{fig['reconverged_after_s']} s")

    return _scenario("mesh", out, body)


def loopback(config: Path, out: Path, duration: float = 20.0, secure: bool = True) -> Result:
    """The baseline: ``swarm launch`` of ``config`` on this machine's loopback (no namespace),
    for the settle times across namespaces to be set beside."""
    import subprocess
    import sys

    result = Result("loopback", out)
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "swarm", "launch", str(config), "--duration", repr(duration),
         "--out", str(out), "--no-live", *([] if secure else ["--insecure"])],
        capture_output=True, text=True, timeout=duration + 180)
    result.check("swarm launch exited 0", proc.returncode == 0,
                 proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "")
    doc = json.loads((out / "summary.json").read_text())
    result.figures.update(secure=secure,
                          settle_time={k["follower"]: k["settle_time"] for k in doc["links"]},
                          loops=doc.get("loops", {}))
    result.check("every link settled", all(k["settle_time"] is not None for k in doc["links"]),
                 json.dumps(result.figures["settle_time"]))
    result.wall_s = round(time.monotonic() - t0, 1)
    result.load = os.getloadavg()
    (out / "result.json").write_text(json.dumps(result.to_json(), indent=2) + "\n")
    return result


SCENARIOS: dict[str, Callable[..., Result]] = {
    "chain5": chain5, "loss": loss, "long-partition": long_partition,
    "router-restart": router_restart, "mesh": mesh, "loopback": loopback,
    "mesh-tls": functools.partial(mesh, tls=True),
}
