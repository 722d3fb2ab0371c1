"""Benchmark of the distributed swarm over Zenoh: printed figures, never asserted.

Every part runs real processes on this machine, the way ``swarm launch`` does
(:func:`swarm.node.launch.launch`: an embedded Zenoh router in this process, one
``swarm robot`` client process per robot and one ``swarm record`` process, all on loopback),
then reads the MCAP recording back with :func:`swarm.record.reader.read_run` and the metrics
document ``summary.json``. Nothing passes or fails; targets are printed next to the figures.

Parts (``--part latency|chain10|impaired|agreement|security|all``, default ``all``, ~7 min in
total; every launch is secured as ``swarm launch`` is by default, except ``latency``'s, which is
insecure like the bare ping it is compared with):

latency
    Paper Exp 2 at 100 Hz with the follower on IOL k = (2, 2) and an ideal link, 20 s.
    *Latency* of a leader sample = its arrival as the follower knows it minus the leader's
    stamp ``t`` (taken when the state is published, after the leader's tick: its profile
    evaluation and integration are not in the figure, its encoding is). The follower drains
    its leaders' samples at its tick, and their arrival is the router's Zenoh timestamp
    (``swarm/node/intake.py``): this is leader -> router, one hop, the same path as the
    recorder's view below (a follower does not stamp its own receive: no Python runs on
    Zenoh's thread per sample). The follower publishes
    ``links[leader].latency`` of its newest sample in every telemetry message; consecutive
    ticks that still hold the same sample repeat the same value (and sample ``seq``, where
    telemetry carries it), so repeats are dropped to get one value per sample (a sample
    overtaken by the next one between two ticks is not seen). The recorder logs every state at
    the router's Zenoh timestamp (log time minus publish time = stamp): a second, complete,
    per-sample view, of leader -> router (one hop, not two). The two-hop figure, leader stamp
    to a follower's receive, comes from a *leader tap*: a fresh Python process, a Zenoh client
    of the swarm's router subscribed to the leader's states with a callback that notes
    ``time.time_ns()`` as the ping's subscriber does (the same client -> router -> client path
    as a follower's; the target is p50 <= 1.5x the ping). In the same run, at the same
    moment, a bare zenoh-python ping: two fresh Python processes (subprocess, not fork), both
    Zenoh *clients* of a router on loopback (a second embedded router in this process: the
    same client -> router -> client topology; both routers run on Zenoh's default runtime,
    started in this process before ``launch``), one publishing ``time.time_ns()`` in a payload
    as large as an encoded ``State`` at 100 Hz,
    the other recording ``receive time_ns - send time_ns`` in its callback. Only ping samples
    sent inside the swarm's run window count. *Age* of the leader's data at use (follower tick
    time minus the stamp of the newest sample it holds, at the first tick that uses it:
    ``delay_p50``/``delay_p99`` of ``links.json``) is reported separately, with its parts
    (:mod:`swarm.analysis.links`): network (receive minus stamp), queueing (the injected delay;
    none here) and phase (tick minus release). Ticks are phased (:mod:`swarm.agent.phase`):
    the follower ticks 2 ms after the leader, so a sample that arrives within 2 ms is used in
    the same period (age about 2 ms) and one that arrives later a period after (age about
    12 ms); the share of ticks that missed is printed. Before phases both ticked on one grid and the
    age was about one period (10 ms) whatever the latency.
chain10
    ``triangle_strip(10)`` at 100 Hz for 30 s. Each robot's loop (ticks, missed deadlines,
    late ticks, mean and smoothed rate) from its own telemetry as ``processes.json`` has it
    (the last message the launcher received), cross-checked with the last telemetry in the
    recording and with the recorded states' last sequence number versus ``duration * rate``.
    CPU per process from ``/proc/<pid>/stat`` (``utime + stime``; psutil is not in the venv) of
    this process's children, sampled every 0.5 s by a thread; the steady-state CPU is the
    difference between the samples nearest ``epoch + 1 s`` and ``epoch + duration - 0.5 s``, in
    % of one core. The launcher row is this process (embedded router, status polling, and this
    sampler).
impaired
    Exp 2 at 100 Hz, IOL k = (2, 2) (the paper's linearized law fails at 100 Hz, see
    docs/reproduction.md), 30 s, follower link ``latency = 0.1 s, loss = 0.2``, once with
    ``predict = true`` and once ``false``: tail RMS errors from ``summary.json`` side by side,
    and their ratio off / on. The simulator applies ``[robots.link]`` with the same code (on
    simulated time, the config's seed), so each impaired case has a simulated counterpart,
    printed under it, and the ideal-link simulation is printed as a reference. Simulation and
    processes draw different losses (a process's clock is not the simulator's), so they agree
    in distribution, not sample by sample.
agreement
    ``configs/chain5.toml`` (60 s, no impairment) launched as processes versus simulated
    (:func:`swarm.sim.engine.simulate` + :func:`swarm.rundata.metrics.trace_document`): per-link
    settle times, their relative difference (target within 5 %), and whether each link settled
    in both; then, per leader -> follower link down the chain, the follower's depth, the phase
    lag of its tick after the leader's, and the age of the leader's data at use with its parts
    (network, queueing, phase) and the share of ticks whose sample of this period had not
    arrived (the held sample older than the lag plus half a period).

security
    Exp 2 as in ``latency``, 10 s, launched without authentication (``--insecure``), with
    per-run user/password + access control (the default) and with mutual TLS + access control,
    interleaved over three rounds so that drifting machine load hits all three alike. The same
    latencies (follower's per-sample telemetry, recorder's stamps of every leader state) side
    by side, with ratios to the insecure setup.

Outputs go to ``out/bench/<part>/`` (``run.mcap``, ``summary.json``, logs, plots, the config);
the generated TOML configs are written to a temporary directory for ``launch``.

``--smoke`` runs every part for 2-3 s (the chain of 3 robots, one security round) to check
that the tool runs; its figures mean nothing.

Usage: ``.venv/bin/python tools/bench_net.py [--part PART] [--out DIR] [--smoke]``
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import _report  # tools/, the script's own directory
import msgspec
import numpy as np
from _configfile import config_toml
from _proc import CLK_TCK, ProcSampler
from rich.table import Table

from swarm import config as cfg
from swarm.agent.phase import tick_offsets
from swarm.analysis.links import follower_report
from swarm.net import keys
from swarm.net.session import free_port, zenoh_config
from swarm.node.launch import launch
from swarm.record.reader import read_run
from swarm.rundata.metrics import trace_document
from swarm.sim.engine import simulate
from swarm.sim.formations import triangle_strip
from swarm.wire.messages import State, encode
from swarm.wire.status import is_braking

ROOT = Path(__file__).resolve().parents[1]
RATE = 100.0
PARTS = ("latency", "chain10", "impaired", "agreement", "security")
LAUNCHER = "launcher (router, this process)"

console = _report.console(150)


@dataclass(frozen=True)
class Sizes:
    """How long (s) and how large each part's runs are."""

    latency: float = 20.0
    chain: int = 10  # robots
    chain_duration: float = 30.0
    impaired: float = 30.0
    agreement: float | None = None  # None: chain5.toml's own
    security: float = 10.0
    security_rounds: int = 3


FULL = Sizes()
SMOKE = Sizes(latency=2.0, chain=3, chain_duration=3.0, impaired=2.0, agreement=2.0,
              security=2.0, security_rounds=1)


def renamed(config: cfg.Config, name: str, description: str = "") -> cfg.Config:
    return msgspec.structs.replace(config, name=name, description=description or
                                   f"tools/bench_net.py: {name}")


def exp2_iol(duration: float) -> cfg.Config:
    """Exp 2 at 100 Hz, follower on IOL k = (2, 2), ideal link."""
    base = cfg.load_config(ROOT / "configs/paper/exp2.toml")
    base = cfg.with_overrides(base, rate=RATE, duration=duration)
    # The paper's file puts every robot on one grid (phase_step = 0); a distributed run phases.
    base = msgspec.structs.replace(base, phase_step=cfg.PHASE_STEP)
    return cfg.with_robot(base, "r2", controller=cfg.IOL(k=(2.0, 2.0)))


def run_launch(config: cfg.Config, out: Path, cfgdir: Path, path: Path | None = None,
               security: str = "auth", port: int | None = None) -> dict:
    """``launch`` ``config`` (written as TOML unless ``path`` is its file) into ``out``.

    ``security``: ``"auth"`` (launch's default: per-run user/password and access control),
    ``"tls"`` or ``"insecure"``."""
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    if path is None:
        path = cfgdir / f"{config.name}.toml"
        path.write_text(config_toml(config))
    shutil.copy(path, out / "config.toml")
    t0 = time.monotonic()
    console.print(f"[cyan]launching {config.name}: {len(config.robots)} robots, "
                  f"{config.rate:g} Hz, {config.duration:g} s, security {security} -> {out}[/]")
    result = launch(config, path, out, duration=config.duration, live=False, security=security,
                    port=port)
    console.print(f"[cyan]{config.name} done in {time.monotonic() - t0:.1f} s wall[/]")
    for problem in result.problems:  # a benchmark of a run that was not as asked says so
        console.print(f"[red]{config.name}: {problem}[/]")
    if result.doc is None:
        raise SystemExit(f"{config.name}: no metrics document; see {out / 'processes.json'}")
    return result.doc


# ---- small statistics helpers ----------------------------------------------------------------


def ms(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{1e3 * x:.3f}"


def pct(a: np.ndarray) -> dict[str, float]:
    a = np.asarray(a, dtype=float)
    if len(a) == 0:
        return {k: math.nan for k in ("n", "min", "p50", "p90", "p99", "max", "mean")}
    return {
        "n": len(a), "min": float(a.min()), "p50": float(np.percentile(a, 50)),
        "p90": float(np.percentile(a, 90)), "p99": float(np.percentile(a, 99)),
        "max": float(a.max()), "mean": float(a.mean()),
    }


def dist_table(title: str, rows: list[tuple[str, dict]]) -> Table:
    t = _report.table(title, ["path", "samples", *(f"{k} (ms)" for k in ("min", "p50", "p90", "p99",
                                                                 "max", "mean"))], ["path"])
    for label, s in rows:
        t.add_row(label, str(s["n"]), *(ms(s[k]) for k in ("min", "p50", "p90", "p99", "max",
                                                           "mean")))
    return t


# ---- part 1: latency --------------------------------------------------------------------------

PING_PUB = textwrap.dedent("""
    import signal, struct, sys, time, zenoh
    endpoint, size, rate = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    stop = []  # a handler that takes a lock can deadlock (swarm/net/stop.py): a list, sleeps
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.append(1))
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", '["%s"]' % endpoint)
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    pub = session.declare_publisher("bench/ping")
    pad = b"\\0" * (size - 12)
    period, k, t0 = 1.0 / rate, 0, time.monotonic() + 0.1
    print("ready", flush=True)
    while not stop:
        delay = t0 + k * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        pub.put(struct.pack("<qI", time.time_ns(), k) + pad)
        k += 1
    pub.undeclare()
    session.close()
""")

PING_SUB = textwrap.dedent("""
    import signal, struct, sys, time, zenoh
    endpoint, out = sys.argv[1], sys.argv[2]
    stop = []  # a handler that takes a lock can deadlock (swarm/net/stop.py): a list, sleeps
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.append(1))
    rows = []
    def on_sample(sample):
        now = time.time_ns()
        sent, seq = struct.unpack_from("<qI", sample.payload.to_bytes())
        rows.append((sent, now, seq))
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", '["%s"]' % endpoint)
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    sub = session.declare_subscriber("bench/ping", on_sample)
    print("ready", flush=True)
    while not stop:
        time.sleep(0.1)
    sub.undeclare()
    session.close()
    with open(out, "w") as f:
        for r in list(rows):
            f.write("%d %d %d\\n" % r)
""")


LEADER_TAP = textwrap.dedent("""
    import signal, sys, time, zenoh
    endpoint, key, out = sys.argv[1], sys.argv[2], sys.argv[3]
    stop = []  # a handler that takes a lock can deadlock (swarm/net/stop.py): a list, sleeps
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.append(1))
    rows = []
    def on_sample(sample):  # as little as the ping's subscriber does: decoded afterwards
        rows.append((time.time_ns(), sample.payload.to_bytes()))
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", '["%s"]' % endpoint)
    conf.insert_json5("scouting/multicast/enabled", "false")
    print("ready", flush=True)
    session = None
    while session is None and not stop:  # the swarm's router comes up after this process
        try:
            session = zenoh.open(conf)
        except Exception:
            time.sleep(0.05)
    if session is not None:
        sub = session.declare_subscriber(key, on_sample)
        while not stop:
            time.sleep(0.1)
        sub.undeclare()
        session.close()
    import msgspec
    with open(out, "w") as f:
        for now, payload in list(rows):
            f.write("%d %r\\n" % (now, msgspec.msgpack.decode(payload)["t"]))
""")


def tap_latency(path: Path, epoch_ns: int, duration: float) -> np.ndarray:
    """Leader stamp -> the tap's receive (s) of every state it received in the run window;
    empty, with a warning, if the tap wrote nothing (it never connected, or was killed)."""
    if not path.exists() or not path.stat().st_size:
        console.print(f"[red]leader tap: no samples in {path}; its row stays empty[/]")
        return np.empty(0)
    rows = np.loadtxt(path, dtype=[("ns", np.int64), ("t", float)], ndmin=1)  # ns exact
    keep = (rows["t"] >= 0) & (rows["t"] <= duration)
    return (rows["ns"][keep] - epoch_ns) / 1e9 - rows["t"][keep]


def state_size(formation: str) -> int:
    """Bytes of a typical encoded State of this formation's leader."""
    return len(encode(State(formation, "r1", 1234, 12.34, 5.678, -1.234, 0.789, 1.2, 0.3)))


def _wait_ready(proc: subprocess.Popen, what: str, timeout: float = 30.0) -> None:
    line = [None]
    th = threading.Thread(target=lambda: line.__setitem__(0, proc.stdout.readline()), daemon=True)
    th.start()
    th.join(timeout)
    if not line[0] or b"ready" not in line[0]:
        raise RuntimeError(f"{what} did not come up (exit {proc.poll()})")


def follower_latency(run) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """r2's latency of r1's samples, one value per sample; every tick's latency and age; how
    repeats were removed."""
    # Follower telemetry: latency / age of its newest leader sample, every tick.
    tel = [m for m in run.telemetry.get("r2", []) if m["links"].get("r1", {}).get("latency")
           is not None]
    lat_all = np.array([m["links"]["r1"]["latency"] for m in tel])
    age_all = np.array([m["links"]["r1"]["age"] for m in tel])
    seqs = [m["links"]["r1"].get("seq") for m in tel]
    keep = np.ones(len(lat_all), dtype=bool)
    if seqs and all(q is not None for q in seqs):  # LinkStats.seq: the held sample's number
        q = np.array(seqs)
        keep[1:] = q[1:] != q[:-1]
        dedupe = "by LinkStats.seq"
    else:  # older telemetry: the same sample held over ticks repeats its latency value
        keep[1:] = lat_all[1:] != lat_all[:-1]
        dedupe = "by repeated latency value"
    return lat_all[keep], lat_all, age_all, dedupe


def part_latency(out: Path, cfgdir: Path, sizes: Sizes) -> None:
    import zenoh

    config = renamed(exp2_iol(sizes.latency), "bench-latency")
    size = state_size(config.name)
    out.mkdir(parents=True, exist_ok=True)
    ping_file, tap_file = out / "ping.txt", out / "tap.txt"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    console.print(f"[cyan]bare ping: router {endpoint}, {size}-byte payload at {RATE:g} Hz "
                  f"(2 client processes), running alongside the swarm[/]")
    router = zenoh.open(zenoh_config("router", listen=[endpoint]))
    procs: list[subprocess.Popen] = []
    try:
        sub = subprocess.Popen([sys.executable, "-c", PING_SUB, endpoint, str(ping_file)],
                               stdout=subprocess.PIPE, stdin=subprocess.DEVNULL)
        procs.append(sub)
        _wait_ready(sub, "ping subscriber")
        pub = subprocess.Popen([sys.executable, "-c", PING_PUB, endpoint, str(size), str(RATE)],
                               stdout=subprocess.PIPE, stdin=subprocess.DEVNULL)
        procs.append(pub)
        _wait_ready(pub, "ping publisher")
        # A subscriber to the leader's states on the swarm's router, in its own process: the
        # follower drains its samples at its tick and does not know when each came in.
        swarm_port = free_port()
        tap = subprocess.Popen([sys.executable, "-c", LEADER_TAP, f"tcp/127.0.0.1:{swarm_port}",
                                keys.state_key(config.name, "r1"), str(tap_file)],
                               stdout=subprocess.PIPE, stdin=subprocess.DEVNULL)
        procs.append(tap)
        _wait_ready(tap, "leader tap")
        # Insecure, like the bare ping it is compared with (part security prices the rest).
        run_launch(config, out / "swarm", cfgdir, security="insecure", port=swarm_port)
    finally:
        for p in reversed(procs):  # publisher first, then the subscriber writes its file
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
            try:
                p.wait(15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)
        router.close()

    run = read_run(out / "swarm" / "run.mcap")
    epoch_ns = run.epoch_ns
    duration = config.duration
    lat, lat_all, age_all, dedupe = follower_latency(run)
    # Recorder's view of every leader state: receive time minus stamp.
    st = run.states["r1"]
    rec = (st.log_time - st.publish_time) / 1e9
    # Bare ping, restricted to the swarm's run window.
    rows = np.loadtxt(ping_file, dtype=np.int64, ndmin=2) if ping_file.stat().st_size else \
        np.zeros((0, 3), dtype=np.int64)
    sent, recv = rows[:, 0], rows[:, 1]
    window = (sent >= epoch_ns) & (sent <= epoch_ns + int(duration * 1e9))
    bare = (recv[window] - sent[window]) / 1e9
    ping_sent = int(rows[:, 2].max()) + 1 if len(rows) else 0

    s_ours, s_rec, s_bare = pct(lat), pct(rec), pct(bare)
    s_tap = pct(tap_latency(tap_file, epoch_ns, duration))
    console.print(dist_table(
        f"End-to-end state latency, no impairment ({config.name}: exp2, {RATE:g} Hz, "
        f"{duration:g} s, IOL; {size}-byte State)", [
            ("swarm: leader stamp -> router, as the follower has it (telemetry)", s_ours),
            ("swarm: leader stamp -> router (recorder's log time, all states)", s_rec),
            ("swarm: leader stamp -> a subscriber's receive (client-router-client)", s_tap),
            ("bare zenoh-python ping (client-router-client)", s_bare),
        ]))
    console.print(
        f"  follower telemetry ticks with a sample: {len(lat_all)}, distinct samples seen: "
        f"{len(lat)} (deduplicated {dedupe});\n  leader states recorded: {len(st)}; ping "
        f"samples in the run window: {len(bare)} (received {len(rows)} of {ping_sent} sent "
        "overall)")
    # The subscriber's is two hops like the ping's (the target: p50 <= 1.5x); the follower's
    # and the recorder's are one (leader -> router).
    rt = _report.table("Ours / bare ping (same machine, same moment)",
               ("statistic", "ours: subscriber's (ms)", "ours: follower's (ms)",
                "ours: recorder's (ms)", "bare (ms)", "subscriber's / bare",
                "follower's / bare", "recorder's / bare"), ["statistic"])
    for k in ("p50", "p99", "max"):
        rt.add_row(k, ms(s_tap[k]), ms(s_ours[k]), ms(s_rec[k]), ms(s_bare[k]),
                   *(f"{s[k] / s_bare[k]:.2f}x" if s_bare[k] > 0 and math.isfinite(s[k])
                     else "-" for s in (s_tap, s_ours, s_rec)))
    console.print(rt)
    s_age = pct(age_all)
    use = follower_report(run, "r2", ["r1"], config.dt).links[0]
    s_use, s_net, s_queue, s_phase = (pct(a) for a in (use.delays, use.latencies,
                                                        use.queueing, use.phase))
    lag = tick_offsets(config)["r2"] - tick_offsets(config)["r1"]
    console.print(dist_table(
        f"Age of r1's data at r2's use and its parts (r2 ticks {1e3 * lag:g} ms after r1)", [
            ("age at use (links.json delay), one per sample", s_use),
            ("  network: arrival (router's stamp) - stamp", s_net),
            ("  queueing: injected delay", s_queue),
            ("  phase: tick - release", s_phase),
            ("age at every tick (held samples repeat)", s_age)]))
    missed = float(np.mean(age_all > lag + 0.5 / RATE)) if len(age_all) else math.nan
    console.print(
        f"  Target: age p50 <= 2 ms (was ~{1e3 / RATE:.0f} ms, one period, on one grid). A "
        f"sample that arrives within the {1e3 * lag:g} ms phase is used in the same period;\n"
        f"  at {100 * missed:.1f} % of ticks it had not, and the tick used the previous one "
        "(age beyond the lag + half a period).\n  Such a late sample is then mostly overtaken"
        " before the next tick, so the age at use (one per sample) hardly shows it; the age"
        " at every tick does.")
    (out / "figures.json").write_text(json.dumps(
        {"follower": s_ours, "recorder": s_rec, "subscriber": s_tap, "bare": s_bare,
         "age": s_age,
         "age_at_use": s_use, "network": s_net, "queueing": s_queue, "phase": s_phase,
         "missed_share": missed, "payload_bytes": size}, indent=2) + "\n")


# ---- part 2: chain10 ----------------------------------------------------------------------------


CHECK = "recorded ticks/missed/late"


def recorded_loop(run, rid: str) -> dict | None:
    """The loop statistics in the last telemetry of ``rid`` recorded in ``run``, or None."""
    tel = run.telemetry.get(rid)
    if not tel:
        return None
    last = tel[-1]
    return {"ticks": last["seq"] + 1, "missed": last["missed"], "late": last["late"],
            "loop_hz": last["loop_hz"]}


def part_chain10(out: Path, cfgdir: Path, sizes: Sizes) -> None:
    n = sizes.chain
    config = triangle_strip(n, rate=RATE, duration=sizes.chain_duration, name=f"bench-chain{n}")
    sampler = ProcSampler(0.5, LAUNCHER)
    sampler.start()
    try:
        run_launch(config, out, cfgdir)
    finally:
        sampler.stop.set()
        sampler.join()
    run = read_run(out / "run.mcap")
    loops = json.loads((out / "processes.json").read_text())["loops"]
    epoch = run.epoch_ns / 1e9
    duration = config.duration
    t0, t1 = epoch + 1.0, epoch + duration - 0.5
    expected = int(round(duration * config.rate))
    table = _report.table(
        f"{n}-robot chain ({config.name}: triangle_strip({n}), {RATE:g} Hz, {duration:g} s), "
        f"real processes on {os.cpu_count()} cores",
        ("process", "role", "ticks", "missed", "missed %", "late", "mean Hz", "loop Hz (EWMA)",
         CHECK, "CPU % of a core", "CPU s total"), ("process", "role", CHECK))
    tot_ticks = tot_missed = tot_late = 0
    for r in config.robots:
        role = "leader" if r.relation is None else r.relation.scheme
        loop, recorded = loops.get(r.id), recorded_loop(run, r.id)
        states = run.states.get(r.id)
        last_seq = int(states.seq[-1]) + 1 if states is not None and len(states) else 0
        check = ("no telemetry" if recorded is None else
                 f"{recorded['ticks']}/{recorded['missed']}/{recorded['late']}")
        check += f"; states {last_seq} of {expected}"
        if loop is None:  # the launcher got no telemetry of it: what was recorded, if any
            loop = recorded or {"ticks": 0, "missed": 0, "late": 0, "loop_hz": math.nan}
            check += " (not in processes.json)"
        ticks, missed, late = loop["ticks"], loop["missed"], loop["late"]
        tot_ticks, tot_missed, tot_late = tot_ticks + ticks, tot_missed + missed, tot_late + late
        slots = ticks + missed
        cpu, total = sampler.cpu(r.id, t0, t1), sampler.total(r.id)
        table.add_row(
            r.id, role, str(ticks), str(missed),
            f"{100 * missed / slots:.2f}" if slots else "-", str(late),
            f"{loop['rate_hz']:.1f}" if "rate_hz" in loop else "-", f"{loop['loop_hz']:.1f}",
            check, f"{cpu:.1f}", f"{total:.1f}")
    slots = tot_ticks + tot_missed
    table.add_row("all robots", "", str(tot_ticks), str(tot_missed),
                  f"{100 * tot_missed / slots:.2f}" if slots else "-", str(tot_late),
                  f"{tot_ticks / duration / len(config.robots):.1f} (mean)", "", "",
                  f"{sum(sampler.cpu(r.id, t0, t1) for r in config.robots):.1f} (sum)", "")
    for name in ("recorder", LAUNCHER):
        table.add_row(name, "", "", "", "", "", "", "", "", f"{sampler.cpu(name, t0, t1):.1f}",
                      f"{sampler.total(name):.1f}")
    console.print(table)
    console.print(
        f"  CPU % over the steady window epoch+1 s .. epoch+{duration - 0.5:g} s from "
        f"/proc/<pid>/stat (clock tick {1e3 / CLK_TCK:.0f} ms); 'CPU s total' includes start-up "
        "(imports) up to the last sample.\n  ticks, missed, late (started more than half a "
        "period after their slot) and rates: each robot's own last telemetry, as processes.json "
        "has it; missed % = missed / (ticks + missed) slots.")
    doc = json.loads((out / "summary.json").read_text())
    settled = sum(1 for l in doc["links"] if l["settle_time"] is not None)
    console.print(f"  formation: {settled}/{len(doc['links'])} links settled, diverged="
                  f"{doc['diverged']}")


# ---- part 3: impaired -------------------------------------------------------------------------


def part_impaired(out: Path, cfgdir: Path, sizes: Sizes) -> None:
    base = exp2_iol(sizes.impaired)
    docs, sims = {}, {}
    impaired_stats = {}
    for predict in (True, False):
        label = "on" if predict else "off"
        c = cfg.with_robot(base, "r2", link=cfg.Link(latency=0.1, loss=0.2, predict=predict))
        c = renamed(c, f"bench-impaired-predict-{label}")
        sims[label] = trace_document(simulate(c))["links"][0]
        docs[label] = run_launch(c, out / f"predict-{label}", cfgdir)
        run = read_run(out / f"predict-{label}" / "run.mcap")
        tel = run.telemetry.get("r2", [])
        if tel:
            last = tel[-1]["links"]["r1"]
            ages = np.array([m["links"]["r1"]["age"] for m in tel
                             if m["links"]["r1"]["age"] is not None])
            stale = sum(1 for m in tel if is_braking(m["status"]))
            impaired_stats[label] = (
                last["dropped"] / max(1, last["received"]), float(np.median(ages)), stale,
                len(tel))
    ref = trace_document(simulate(base))["links"][0]
    table = _report.table(
        f"Exp 2 at {RATE:g} Hz, IOL k=(2,2), {base.duration:g} s, follower link latency 0.1 s, "
        "loss 0.2 (distributed run)",
        ("case", "settle (s)", "tail RMS l (m)", "tail RMS phi (rad)", "max |e| l, phi",
         "measured loss", "median age (ms)", "braking ticks"), ["case"])

    def row(label, link, extra=("", "", "")):
        st = link["settle_time"]
        table.add_row(label, "not settled" if st is None else f"{st:.2f}",
                      f"{link['rms_tail'][0]:.3g}", f"{link['rms_tail'][1]:.3g}",
                      f"{link['max_abs'][0]:.3g}, {link['max_abs'][1]:.3g}", *extra)

    for label in ("on", "off"):
        s = impaired_stats.get(label)
        extra = (f"{100 * s[0]:.1f} %", f"{1e3 * s[1]:.0f}", f"{s[2]} / {s[3]}") if s else \
            ("", "", "")
        row(f"predict = {'true' if label == 'on' else 'false'}", docs[label]["links"][0], extra)
        row("  simulator, same link", sims[label])
    row("simulator, ideal link (reference only)", ref)
    on, off = docs["on"]["links"][0]["rms_tail"], docs["off"]["links"][0]["rms_tail"]
    table.add_row("ratio off / on", "", f"{off[0] / on[0]:.1f}x" if on[0] else "-",
                  f"{off[1] / on[1]:.1f}x" if on[1] else "-", "", "", "", "")
    table.add_row("[dim]target[/]", "", "[dim]on <= 0.01; ratio >= 5x[/]",
                  "[dim]on <= 0.02; ratio >= 5x[/]", "", "", "", "")
    console.print(table)
    hit = [on[0] <= 0.01, on[1] <= 0.02, off[0] >= 5 * on[0], off[1] >= 5 * on[1]]
    sim_ratio = [o / n if n else math.nan
                 for o, n in zip(sims["off"]["rms_tail"], sims["on"]["rms_tail"], strict=True)]
    console.print(
        f"  targets: RMS l with prediction {on[0]:.4g} m vs <= 0.01 m "
        f"({'met' if hit[0] else 'MISSED'}); RMS phi {on[1]:.4g} rad vs <= 0.02 rad "
        f"({'met' if hit[1] else 'MISSED'}); off/on {off[0] / on[0]:.1f}x, "
        f"{off[1] / on[1]:.1f}x vs >= 5x "
        f"({'met' if hit[2] and hit[3] else 'MISSED'}).\n"
        f"  Simulated with the same impaired link: off/on {sim_ratio[0]:.1f}x, "
        f"{sim_ratio[1]:.1f}x (the simulator "
        "applies \\[robots.link] with the processes' code; its losses are drawn on simulated "
        "time, so the two agree in distribution, not sample by sample).")


# ---- part 4: agreement ------------------------------------------------------------------------


def part_agreement(out: Path, cfgdir: Path, sizes: Sizes) -> None:
    path: Path | None = ROOT / "configs/chain5.toml"
    config = cfg.load_config(path)
    if sizes.agreement is not None:  # the file's config for another duration: written anew
        config, path = cfg.with_overrides(config, duration=sizes.agreement), None
    t0 = time.monotonic()
    sim = trace_document(simulate(config))
    console.print(f"[cyan]simulated {config.name} in {time.monotonic() - t0:.1f} s[/]")
    dist = run_launch(config, out, cfgdir, path=path)
    table = _report.table(
        f"{config.name}: swarm launch vs swarm sim ({config.rate:g} Hz, {config.duration:g} s, "
        "no impairment)",
        ("link", "scheme", "settle launch (s)", "settle sim (s)", "rel. diff", "within 5 %",
         "settled in both", "tail RMS launch", "tail RMS sim"), ("link", "scheme"))
    sims = {l["follower"]: l for l in sim["links"]}
    for l in dist["links"]:
        s = sims.get(l["follower"])
        a, b = l["settle_time"], s["settle_time"] if s else None
        rel = abs(a - b) / b if a is not None and b else None
        table.add_row(
            f"{'+'.join(l['leaders'])} -> {l['follower']}", l["scheme"],
            "not settled" if a is None else f"{a:.2f}",
            "not settled" if b is None else f"{b:.2f}",
            "-" if rel is None else f"{100 * rel:.1f} %",
            "-" if rel is None else ("yes" if rel <= 0.05 else "NO"),
            "yes" if a is not None and b is not None else "NO",
            ", ".join(f"{x:.2g}" for x in l["rms_tail"]),
            ", ".join(f"{x:.2g}" for x in s["rms_tail"]) if s else "-")
    console.print(table)
    console.print(f"  diverged: launch={dist['diverged']}, sim={sim['diverged']}; tolerance "
                  "0.05 m / 0.05 rad (swarm.rundata.metrics)")
    console.print(chain_ages(config, read_run(out / "run.mcap")))


def chain_ages(config: cfg.Config, run) -> Table:
    """Per link down the chain: depth, phase lag, age of the leader's data at use and parts."""
    offsets = tick_offsets(config)
    depth: dict[str, int] = {}
    for rid in config.topological_order():
        depth[rid] = 1 + max((depth[lid] for lid in config.leaders_of(rid)), default=-1)
    table = _report.table(
        f"{config.name}: age of leader data at use, down the chain (ms)",
        ("link", "depth", "lag", "age p50", "age p99", "network p50", "network p99",
         "queueing p50", "phase p50", "phase p99", "missed"), ["link"])
    for r in config.followers():
        for k in follower_report(run, r.id, config.leaders_of(r), config.dt).links:
            lag = (offsets[r.id] - offsets[k.leader]) % config.dt
            s_age, s_net, s_queue, s_phase = (pct(a) for a in (k.delays, k.latencies,
                                                               k.queueing, k.phase))
            held = run.telemetry[r.id].links[k.leader].age  # every tick's, held ones too
            held = held[np.isfinite(held)]
            missed = float(np.mean(held > lag + config.dt / 2)) if len(held) else math.nan
            table.add_row(f"{k.leader} -> {r.id}", str(depth[r.id]), ms(lag), ms(s_age["p50"]),
                          ms(s_age["p99"]), ms(s_net["p50"]), ms(s_net["p99"]),
                          ms(s_queue["p50"]), ms(s_phase["p50"]), ms(s_phase["p99"]),
                          f"{100 * missed:.1f} %")
    return table


# ---- part 5: security -------------------------------------------------------------------------


def part_security(out: Path, cfgdir: Path, sizes: Sizes) -> None:
    """Leader -> follower latency without authentication, with user/password + access control
    (launch's default) and with mutual TLS + access control, interleaved in rounds."""
    config = renamed(exp2_iol(sizes.security), "bench-security")
    modes = ("insecure", "auth", "tls")
    follower: dict[str, list[np.ndarray]] = {m: [] for m in modes}
    recorder: dict[str, list[np.ndarray]] = {m: [] for m in modes}
    settled: dict[str, list[bool]] = {m: [] for m in modes}
    for k in range(sizes.security_rounds):  # interleaved, so drifting machine load hits all alike
        for mode in modes:
            doc = run_launch(config, out / f"{mode}-{k}", cfgdir, security=mode)
            run = read_run(out / f"{mode}-{k}" / "run.mcap")
            follower[mode].append(follower_latency(run)[0])
            st = run.states["r1"]
            recorder[mode].append((st.log_time - st.publish_time) / 1e9)
            settled[mode].append(doc["links"][0]["settle_time"] is not None)
    stats = {m: (pct(np.concatenate(follower[m])), pct(np.concatenate(recorder[m])))
             for m in modes}
    console.print(dist_table(
        f"Leader -> follower latency by security setup ({config.name}: exp2, {RATE:g} Hz, "
        f"{sizes.security_rounds} x {config.duration:g} s each, interleaved)",
        [(f"{m}: leader stamp -> {who}", stats[m][i]) for m in modes
         for i, who in enumerate(("follower", "recorder"))]))
    t = _report.table("Cost of security: ratio to the insecure setup (same bench run)",
                      ("statistic", "insecure (ms)", "auth+ACL (ms)", "TLS+ACL (ms)",
                       "auth / insecure", "TLS / insecure"), ["statistic"])
    for path, i in (("follower", 0), ("recorder", 1)):
        for key in ("p50", "p90", "p99", "mean"):
            base, auth, tls = (stats[m][i][key] for m in modes)
            t.add_row(f"{path} {key}", ms(base), ms(auth), ms(tls),
                      f"{auth / base:.2f}x" if base > 0 else "-",
                      f"{tls / base:.2f}x" if base > 0 else "-")
    console.print(t)
    console.print("  converged (settled) per run: " + ", ".join(
        f"{m} {sum(settled[m])}/{len(settled[m])}" for m in modes)
        + f"; load: {_report.load()} (1, 5, 15 min)")
    (out / "figures.json").write_text(json.dumps(
        {m: {"follower": stats[m][0], "recorder": stats[m][1], "settled": settled[m]}
         for m in modes}, indent=2) + "\n")


# ---- main -------------------------------------------------------------------------------------


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=(*PARTS, "all"), default="all")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench")
    ap.add_argument("--smoke", action="store_true",
                    help="every part for 2-3 s: checks that the tool runs (figures mean nothing)")
    args = ap.parse_args()
    parts = PARTS if args.part == "all" else (args.part,)
    sizes = SMOKE if args.smoke else FULL
    failed = []
    funcs = {"latency": part_latency, "chain10": part_chain10, "impaired": part_impaired,
             "agreement": part_agreement, "security": part_security}
    t_all = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench_net_") as tmp:
        for i, name in enumerate(parts, 1):
            console.rule(f"[bold]part {i}/{len(parts)}: {name}")
            t0 = time.monotonic()
            try:
                funcs[name](args.out / name, Path(tmp), sizes)
            except Exception as exc:  # noqa: BLE001 - report and go on with the next part
                console.print_exception()
                console.print(f"[red]part {name} failed: {exc}[/]")
                failed.append(name)
            console.print(f"[dim]part {name}: {time.monotonic() - t0:.1f} s wall[/]")
    console.print(f"[bold]bench_net: {', '.join(parts)} in {time.monotonic() - t_all:.1f} s "
                  f"wall; outputs in {args.out}[/]")
    if failed:  # the other parts' figures stand; the exit status says the run was not whole
        console.print(f"[red]bench_net: {', '.join(failed)} failed[/]")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
