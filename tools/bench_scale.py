"""Scale and soak benchmarks of the distributed swarm: printed figures, never asserted.

Both parts launch real processes the way ``swarm launch`` does (secured, as by default) and
read the outcome back from ``processes.json`` (each robot's own loop statistics), the MCAP
recording and ``/proc`` (CPU and resident memory of every process, sampled by a thread).

scale
    ``triangle_strip(n)`` at 100 Hz for ``--duration`` s (default 20) for each ``n`` of
    ``--robots`` (default 10, 20, 30, 40, 60): missed ticks in % of all slots, late ticks, the
    rate of the slowest robot, CPU (% of a core, steady window) and RSS (MiB, at the end) per
    robot process, of the recorder and of the launcher (the embedded router), and the
    recording's completeness (the last recorded state of every robot against the duration).
    Targets: < 0.1 % missed and slowest robot >= 99 Hz at 40 robots, recording
    complete to the end. A real-time probe process per CPU outside the swarm
    (``tools/_freezes.py``) notes when a CPU stopped (a wake-up over 3 ms late), so that the
    slots missed then are told apart; the same probes run alone for as long just before each
    launch, and the machine's own stops are printed beside the run's (``--no-baseline`` skips
    that). The share of both CPUs busy over the run comes from ``/proc/uptime``.
soak
    ``configs/chain5.toml`` for ``--soak`` minutes: RSS and CPU of every process every 10 s,
    missed ticks over time from the recorded telemetry, and each process's RSS growth per hour
    (least-squares slope after the first minute). Target: < 5 MB per hour of chain5.

``--smoke`` runs 3 robots for 3 s (scale, without the probes' idle run) or chain5 for 3 s
(soak) to check that the tool runs; its figures mean nothing.

Usage: ``.venv/bin/python tools/bench_scale.py [--part scale|soak] [--robots 10,20]
[--duration S] [--telemetry-batch TICKS] [--soak MINUTES] [--smoke]``. State the machine's
load beside figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

import _report  # tools/, the script's own directory
import msgspec
import numpy as np
from _configfile import config_toml
from _freezes import FreezeProbe, at_freezes, covered
from _proc import ProcSampler, steal

from swarm import config as cfg
from swarm.node.launch import launch
from swarm.record.reader import read_run
from swarm.sim.formations import triangle_strip

ROOT = Path(__file__).resolve().parents[1]
RATE = 100.0
LAUNCHER = "launcher (router)"
SMOKE_SECONDS = 3.0  # --smoke: each run's duration
console = _report.console(150)


def miss_events(run, robots: list[str]) -> list[tuple[float, str, int]]:
    """``(tick time, robot, slots missed)`` for every tick that followed missed slots, from
    each robot's recorded telemetry (its running count of missed slots)."""
    events = []
    for rid in robots:
        tel = run.telemetry.get(rid)
        if tel is None or not len(tel.t):
            continue
        jumps = np.diff(np.concatenate([[0], np.asarray(tel.missed)]))
        events += [(float(t), rid, int(d)) for t, d in zip(tel.t, jumps, strict=True) if d > 0]
    return sorted(events)


def in_stalls(events: list[tuple[float, str, int]], n_robots: int, dt: float) -> int:
    """Missed slots in machine-wide stalls: events within a period of which half the robots or
    more also missed slots. A robot's own lateness (it waited for a core behind the others)
    misses alone or with a few; a stall of the whole machine (every process held at once: the
    hypervisor taking the virtual CPUs, or the kernel) makes every robot miss at its next tick,
    within one period of the others."""
    times = np.array([e[0] for e in events])
    total = 0
    for t, _, d in events:
        lo, hi = np.searchsorted(times, [t - dt, t + dt], side="left")
        if len({events[j][1] for j in range(lo, hi)}) * 2 >= n_robots:
            total += d
    return total


def _stops_text(stops: list[tuple[float, float]]) -> str:
    """``(start, length)`` stops as "N >= 10 ms (longest), M of 3-10 ms"."""
    long = [n for _, n in stops if n >= 0.010]
    return (f"{len(long)} (longest {1e3 * max((n for _, n in stops), default=0):.0f} ms), "
            f"{len(stops) - len(long)}")


def _idle_stops(seconds: float) -> list[tuple[float, float]]:
    """The machine's own stops: the probes alone, with nothing of the swarm running, for
    ``seconds`` (the baseline printed beside each run's stops)."""
    console.print(f"[cyan]the probes alone for {seconds:g} s (the machine's own stops)[/]")
    with FreezeProbe() as probe:
        time.sleep(seconds)
    return probe.freezes


def _launch(config: cfg.Config, out: Path, period: float) -> tuple[ProcSampler, dict]:
    """Launch ``config`` into ``out`` with a sampler; returns it and ``processes.json``."""
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{config.name}.toml"
        path.write_text(config_toml(config))
        sampler = ProcSampler(period, LAUNCHER)
        sampler.start()
        t0 = time.monotonic()
        console.print(f"[cyan]launching {config.name}: {len(config.robots)} robots, "
                      f"{config.rate:g} Hz, {config.duration:g} s -> {out}[/]")
        try:
            result = launch(config, path, out, live=False)
        finally:
            sampler.stop.set()
            sampler.join()
        console.print(f"[cyan]{config.name} done in {time.monotonic() - t0:.1f} s wall[/]")
    for problem in result.problems:
        console.print(f"[yellow]{config.name}: {problem}[/]")
    return sampler, json.loads((out / "processes.json").read_text())


def part_scale(out: Path, sizes: list[int], duration: float, batch: int = 1,
               baseline: bool = True) -> None:
    title = (f"triangle_strip(n) at {RATE:g} Hz for {duration:g} s, telemetry_batch {batch}, "
             f"real processes on {os.cpu_count()} cores (load before: "
             f"{os.getloadavg()[0]:.2f})")
    slots = _report.table(
        f"Deadlines: {title}",
        ("robots", "missed %", "of which in stalls", "machine stops >= 10 ms, 3-10",
         "idle machine's stops", "missed at stops (their share of the run)",
         "missed outside stops %", "late", "slowest Hz", "recording ends at (s)",
         "recorded % of ticks"))
    cost = _report.table(
        "Cost: % of a core over the steady window, MiB at the end",
        ("robots", "machine busy %", "robot CPU % (mean, max)", "robot RSS MiB",
         "recorder CPU %", "recorder RSS", "router CPU %"))
    for n in sizes:
        config = msgspec.structs.replace(
            triangle_strip(n, rate=RATE, duration=duration, name=f"scale{n}"),
            telemetry_batch=batch)
        idle = _idle_stops(duration) if baseline else None
        with FreezeProbe() as probe:
            sampler, procs = _launch(config, out / f"scale{n}", 0.5)
        loops = procs.get("loops", {})
        ticks = sum(lp["ticks"] for lp in loops.values())
        missed = sum(lp["missed"] for lp in loops.values())
        late = sum(lp.get("late", 0) for lp in loops.values())
        slowest = min((lp["rate_hz"] for lp in loops.values()), default=math.nan)
        run = read_run(out / f"scale{n}" / "run.mcap")
        epoch = run.epoch_ns / 1e9
        t0, t1 = epoch + 1.0, epoch + duration - 0.5
        cpus = [sampler.cpu(r.id, t0, t1) for r in config.robots]
        rss = [sampler.rss(r.id) for r in config.robots]
        ends = [float(run.states[r.id].t[-1]) if r.id in run.states and len(run.states[r.id])
                else math.nan for r in config.robots]
        kept = [(len(run.states.get(r.id, ())), len(run.telemetry.get(r.id, ())))
                for r in config.robots]
        events = miss_events(run, [r.id for r in config.robots])
        stalled = in_stalls(events, n, config.dt)
        stops = [(a, span) for a, span in probe.freezes if epoch <= a <= epoch + duration]
        frozen = at_freezes(events, stops, epoch, config.dt)
        slots.add_row(
            str(n), f"{100 * missed / max(ticks + missed, 1):.3f}",
            f"{100 * stalled / max(missed, 1):.0f} %",
            _stops_text(stops) + ("" if probe.realtime else " (not real-time)"),
            "-" if idle is None else _stops_text(idle),
            f"{100 * frozen / max(missed, 1):.0f} % "
            f"({100 * covered(stops, epoch, epoch + duration, config.dt):.1f} %)",
            f"{100 * max(missed - frozen, 0) / max(ticks + missed, 1):.3f}",
            str(late), f"{slowest:.1f}", f"{np.nanmin(ends):.2f} of {duration:g}",
            f"{100 * sum(k[0] for k in kept) / max(ticks, 1):.2f}, "
            f"{100 * sum(k[1] for k in kept) / max(ticks, 1):.2f}")
        cost.add_row(
            str(n), f"{sampler.busy(t0, t1):.1f}",
            f"{np.nanmean(cpus):.1f}, {np.nanmax(cpus):.1f}", f"{np.nanmean(rss):.0f}",
            f"{sampler.cpu('recorder', t0, t1):.1f}", f"{sampler.rss('recorder'):.0f}",
            f"{sampler.cpu(LAUNCHER, t0, t1):.1f}")
        if probe.freezes:
            console.print(f"  {n} robots: stops each CPU's probe saw (the whole launch): "
                          + ", ".join(f"CPU {c}: {k}" for c, k in probe.by_cpu.items()))
        console.print(slots)  # each size as soon as it is measured: the sweep takes minutes
        console.print(cost)
    console.print("  missed % = missed / (ticks + missed) slots over all robots (each robot's own"
                  " telemetry, processes.json); 'of which in stalls': the share of them missed "
                  "within a period of half the robots or more missing too (the whole machine "
                  "stopped: see in_stalls); 'machine stops': wake-ups of real-time processes "
                  "outside the swarm, one pinned to each CPU, that came over 3 ms late during the "
                  "run (10 ms or more, with the longest; and 3-10 ms; stops of several CPUs at "
                  "once count once;"
                  " tools/_freezes.py); 'idle machine's stops': the same probes alone for as"
                  " long just before the launch (the baseline); 'missed at stops': the share "
                  "of the missed slots missed "
                  "within a period of one, beside the share of the run within a period of one "
                  "(what chance alone would put there); 'missed outside stops': the rest; "
                  "'machine busy': the share of both CPUs not idle (/proc/uptime); "
                  "CPU over the steady window epoch+1 s .. end-0.5 s; RSS at the "
                  "last sample; 'recording ends at': the earliest robot's last recorded state; "
                  "'recorded': states, telemetry messages in the file per tick the robots ran.")


def part_soak(out: Path, minutes: float, period: float = 10.0) -> None:
    base = cfg.load_config(ROOT / "configs" / "chain5.toml")
    config = cfg.with_overrides(msgspec.structs.replace(base, name="soak"),
                                duration=minutes * 60.0)
    steal0 = steal()
    sampler, procs = _launch(config, out / "soak", period)
    stolen = steal() - steal0
    run = read_run(out / "soak" / "run.mcap")
    # The run's own window: from a minute after the epoch (start-up and the first allocations
    # done) to its end, before the launcher reads the recording back for its analysis (which
    # holds the whole file's columns: a memory peak after the run, not growth during it).
    start, end = run.epoch_ns / 1e9 + 60.0, run.epoch_ns / 1e9 + config.duration
    table = _report.table(
        f"chain5 for {minutes:g} min (samples every {period:g} s; load now "
        f"{os.getloadavg()[0]:.2f})",
        ("process", "RSS at 1 min MiB", "RSS at end MiB", "grew MiB", "growth MiB/h",
         "CPU % (mean)", "missed", "late", "RSS after analysis"))
    for name in [r.id for r in config.robots] + ["recorder", LAUNCHER]:
        s = sampler.rss_between(name, start, end)
        loop = procs.get("loops", {}).get(name, {})
        table.add_row(name, f"{s[0]:.1f}" if s else "-", f"{s[-1]:.1f}" if s else "-",
                      f"{s[-1] - s[0]:+.2f}" if s else "-",
                      f"{sampler.growth_per_hour(name, start, end):+.2f}",
                      f"{sampler.cpu(name, start, end):.1f}", str(loop.get("missed", "")),
                      str(loop.get("late", "")),
                      f"{sampler.rss(name):.1f}" if name == LAUNCHER else "")
    console.print(table)
    for r in config.followers():
        tel = run.telemetry.get(r.id)
        if tel is not None and len(tel):
            marks = [f"{t:.0f} s: {m}" for t, m in
                     zip(tel.t[::max(1, len(tel) // 6)], tel.missed[::max(1, len(tel) // 6)],
                         strict=True)]
            console.print(f"  {r.id} missed ticks over time: {', '.join(marks)}")
    robots = [r.id for r in config.robots]
    events = miss_events(run, robots)
    console.print(f"  missed slots in all: {sum(e[2] for e in events)}, of which in machine-wide "
                  f"stalls: {in_stalls(events, len(robots), config.dt)}; CPU time the "
                  f"hypervisor took during the launch: {stolen:.1f} s")


def robot_counts(text: str) -> list[int]:
    """``"10,20"`` -> ``[10, 20]``: formation sizes of 3 robots or more (argparse type)."""
    try:
        counts = [int(n) for n in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not comma-separated integers: {text!r}") from None
    if min(counts) < 3:
        raise argparse.ArgumentTypeError(f"a triangle strip needs 3 robots or more: {text!r}")
    return counts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("scale", "soak"), default="scale")
    ap.add_argument("--robots", type=robot_counts, default="10,20,30,40,60",
                    help="sizes, comma-separated")
    ap.add_argument("--duration", type=float, default=20.0, help="s per scale run")
    ap.add_argument("--soak", type=float, default=10.0, metavar="MINUTES")
    ap.add_argument("--telemetry-batch", type=int, default=1, metavar="TICKS",
                    help="the configs' telemetry_batch (scale part; 1: every tick, as by default)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="scale part: skip the probes' idle run before each size")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench")
    ap.add_argument("--smoke", action="store_true",
                    help=f"{SMOKE_SECONDS:g} s runs, 3 robots: checks that the tool runs")
    args = ap.parse_args()
    if args.part == "scale" and args.smoke:
        part_scale(args.out, [3], SMOKE_SECONDS, args.telemetry_batch, baseline=False)
    elif args.part == "scale":
        part_scale(args.out, args.robots, args.duration, args.telemetry_batch,
                   not args.no_baseline)
    elif args.smoke:
        part_soak(args.out, SMOKE_SECONDS / 60.0, period=1.0)
    else:
        part_soak(args.out, args.soak)


if __name__ == "__main__":
    main()
