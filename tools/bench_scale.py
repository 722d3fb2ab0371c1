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

Usage: ``tools/bench --scale`` or ``.venv/bin/python tools/bench_scale.py [--part scale|soak]
[--robots 10,20] [--duration S] [--telemetry-batch TICKS] [--soak MINUTES]``. State the
machine's load beside figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import msgspec
import numpy as np
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _freezes import FreezeProbe, at_freezes, covered  # noqa: E402
from bench_net import _child_name, _proc_stat, config_toml  # noqa: E402

from swarm import config as cfg  # noqa: E402
from swarm.node.launch import launch  # noqa: E402
from swarm.record.reader import read_run  # noqa: E402
from swarm.sim.formations import triangle_strip  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RATE = 100.0
CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")
LAUNCHER = "launcher (router)"
console = Console(width=None if sys.stdout.isatty() else 150)


def _rss(pid: int) -> float | None:
    """Resident memory of ``pid`` in MiB (``/proc/<pid>/statm``), None if it is gone."""
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE / 2**20
    except (OSError, IndexError, ValueError):
        return None


def _within(samples: list, t0: float, t1: float) -> tuple:
    """The first sample at or after ``t0`` and the last at or before ``t1`` (each timed by
    its first field), None where there is none."""
    return (next((x for x in samples if x[0] >= t0), None),
            next((x for x in reversed(samples) if x[0] <= t1), None))


class ProcSampler(threading.Thread):
    """Samples CPU ticks and RSS of this process and of its ``swarm`` children."""

    def __init__(self, period: float) -> None:
        super().__init__(daemon=True)
        self.period = period
        self.stop = threading.Event()
        self.samples: dict[str, list[tuple[float, int, float]]] = {}  # name -> (t, ticks, MiB)
        self.machine: list[tuple[float, float, float]] = []  # (t, busy s, all s)
        self.me = os.getpid()

    def _take(self, name: str, pid: int, now: float) -> None:
        st, rss = _proc_stat(pid), _rss(pid)
        if st is not None and rss is not None:
            self.samples.setdefault(name, []).append((now, st[1], rss))

    def run(self) -> None:
        # Each pid is looked at once: a scan that read every process's stat and cmdline each
        # time took 6 ms of a core in one go at 40 robots, a burst the robots queued behind.
        known: dict[int, str] = {}
        foreign: set[int] = set()
        while not self.stop.is_set():
            now = time.time()
            self.machine.append((now, *_cpu_seconds()))
            self._take(LAUNCHER, self.me, now)
            for entry in os.scandir("/proc"):
                if entry.name.isdigit() and (pid := int(entry.name)) not in foreign:
                    if pid not in known:
                        st = _proc_stat(pid)
                        name = _child_name(pid) if st is not None and st[0] == self.me else None
                        if name is None:
                            foreign.add(pid)
                            continue
                        known[pid] = name
                    self._take(known[pid], pid, now)
            self.stop.wait(self.period)

    def busy(self, t0: float, t1: float) -> float:
        """Share of the machine's CPU time (all CPUs) not idle between the samples nearest
        ``[t0, t1]``, % (:func:`_cpu_seconds`)."""
        a, b = _within(self.machine, t0, t1)
        if a is None or b is None or b[2] <= a[2]:
            return math.nan
        return 100.0 * (b[1] - a[1]) / (b[2] - a[2])

    def cpu(self, name: str, t0: float, t1: float) -> float:
        """CPU % of one core of ``name`` between the samples nearest ``[t0, t1]``."""
        a, b = _within(self.samples.get(name, []), t0, t1)
        if a is None or b is None or b[0] - a[0] < 1.0:
            return math.nan
        return 100.0 * (b[1] - a[1]) / CLK_TCK / (b[0] - a[0])

    def rss(self, name: str) -> float:
        """The last RSS sample of ``name``, MiB."""
        s = self.samples.get(name)
        return s[-1][2] if s else math.nan

    def rss_between(self, name: str, t0: float, t1: float) -> list[float]:
        """RSS samples (MiB) of ``name`` taken between times ``t0`` and ``t1``."""
        return [m for t, _, m in self.samples.get(name, []) if t0 <= t <= t1]

    def growth_per_hour(self, name: str, after: float, before: float = math.inf) -> float:
        """Least-squares slope of RSS (MiB per hour) over the samples between times ``after``
        and ``before``."""
        s = [(t, m) for t, _, m in self.samples.get(name, []) if after <= t <= before]
        if len(s) < 3:
            return math.nan
        t, m = np.array(s).T
        return float(np.polyfit(t - t[0], m, 1)[0] * 3600.0)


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


def _cpu_seconds() -> tuple[float, float]:
    """(busy, all) CPU seconds of every CPU since boot: ``/proc/uptime`` times the CPU count,
    less its idle time. The idle time is measured (the kernel's tickless idle accounting);
    the user and system ticks of ``/proc/stat`` are sampled at the timer tick, and here they
    showed 10 robots (29 % of the machine by their own accounting) as 7 %: loops that wake
    on a fixed grid hide between the ticks."""
    with open("/proc/uptime") as f:
        up, idle = map(float, f.read().split())
    total = up * (os.cpu_count() or 1)
    return total - idle, total


def _steal() -> float:
    """CPU time the hypervisor took from this machine so far, s (all CPUs, /proc/stat)."""
    with open("/proc/stat") as f:
        return int(f.readline().split()[8]) / CLK_TCK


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
        sampler = ProcSampler(period)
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
    slots = Table(title=f"Deadlines: {title}")
    for col in ("robots", "missed %", "of which in stalls", "machine stops >= 10 ms, 3-10",
                "idle machine's stops", "missed at stops (their share of the run)",
                "missed outside stops %", "late", "slowest Hz", "recording ends at (s)",
                "recorded % of ticks"):
        slots.add_column(col, justify="right")
    cost = Table(title="Cost: % of a core over the steady window, MiB at the end")
    for col in ("robots", "machine busy %", "robot CPU % (mean, max)", "robot RSS MiB",
                "recorder CPU %", "recorder RSS", "router CPU %"):
        cost.add_column(col, justify="right")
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


def part_soak(out: Path, minutes: float) -> None:
    base = cfg.load_config(ROOT / "configs" / "chain5.toml")
    config = cfg.with_overrides(msgspec.structs.replace(base, name="soak"),
                                duration=minutes * 60.0)
    steal0 = _steal()
    sampler, procs = _launch(config, out / "soak", 10.0)
    stolen = _steal() - steal0
    run = read_run(out / "soak" / "run.mcap")
    # The run's own window: from a minute after the epoch (start-up and the first allocations
    # done) to its end, before the launcher reads the recording back for its analysis (which
    # holds the whole file's columns: a memory peak after the run, not growth during it).
    start, end = run.epoch_ns / 1e9 + 60.0, run.epoch_ns / 1e9 + config.duration
    table = Table(title=f"chain5 for {minutes:g} min (samples every 10 s; load now "
                        f"{os.getloadavg()[0]:.2f})")
    for col in ("process", "RSS at 1 min MiB", "RSS at end MiB", "grew MiB", "growth MiB/h",
                "CPU % (mean)", "missed", "late", "RSS after analysis"):
        table.add_column(col, justify="right")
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("scale", "soak"), default="scale")
    ap.add_argument("--robots", default="10,20,30,40,60", help="sizes, comma-separated")
    ap.add_argument("--duration", type=float, default=20.0, help="s per scale run")
    ap.add_argument("--soak", type=float, default=10.0, metavar="MINUTES")
    ap.add_argument("--telemetry-batch", type=int, default=1, metavar="TICKS",
                    help="the configs' telemetry_batch (scale part; 1: every tick, as by default)")
    ap.add_argument("--no-baseline", action="store_true",
                    help="scale part: skip the probes' idle run before each size")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench")
    args = ap.parse_args()
    if args.part == "scale":
        part_scale(args.out, [int(n) for n in args.robots.split(",")], args.duration,
                   args.telemetry_batch, not args.no_baseline)
    else:
        part_soak(args.out, args.soak)


if __name__ == "__main__":
    main()
