"""A witness outside the swarm: a process that only sleeps, and notes when it woke late.

On this VM every process stops now and then for tens of milliseconds at once (the hypervisor
holding the virtual CPUs): a 60 ms stop in two minutes of an idle machine, seen by this probe
alone. One such stop makes every robot of a 40-robot run miss its next slots, 0.3 % of a 20 s
run's slots, three times the 0.1 % target. :class:`FreezeProbe` runs beside a benchmark
so that missed slots can be told apart: those at a moment the probe was stopped too, and the
rest, which are the swarm's own (a robot waiting for a core behind the others).

The probe asks for real-time scheduling (``SCHED_FIFO``), so that on a machine busy with the
swarm it still runs when it wants to: a late wake-up is then a stop of the machine, not a
queue for a core. Without the privilege it runs at normal priority and says so (its stops
then include waits for a core). There is one probe per CPU, each pinned to its own: a stop
of one virtual CPU holds the robots queued on it while the others run on (a single probe, free
to move, can miss the moments when half the robots miss a slot together). Each costs about
0.5 % of a core (500 wake-ups a second).

A stop is a wake-up over :data:`GAP` (3 ms) late. A real-time process alone on its CPU that
waits 3 ms could not have run: the CPU was not the guest's. Stops shorter than a period
matter: a robot already a few milliseconds behind its slot on a busy machine misses it when
the CPU then stops for 7 (the idle VM here stops about 25 times a minute for 3-31 ms, most of
them both CPUs at once; a 10 ms threshold sees only a few of them, and moments when half the
robots miss together then look like the swarm's own: docs/benchmarks.md).
"""

from __future__ import annotations

import os
import subprocess
import sys

PERIOD = 0.002  # s between the probe's wake-ups
GAP = 0.003  # s: a wake-up this much later than due is a stop

_PROBE = f"""
import os, sys, time
os.sched_setaffinity(0, {{int(sys.argv[1])}})
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    print("rt", flush=True)
except (OSError, AttributeError):
    print("normal", flush=True)
due = time.monotonic()
while True:
    due += {PERIOD}
    time.sleep(max(0.0, due - time.monotonic()))
    late = time.monotonic() - due
    if late > {GAP}:
        print(f"{{time.time() - late:.4f}} {{late:.4f}}", flush=True)  # wall start, length s
        due = time.monotonic()
"""


class FreezeProbe:
    """The probes as a context manager. Once the block ends, ``freezes`` holds the stops as
    ``(wall start s, length s)`` pairs, those of different CPUs that overlap merged into one
    (the whole machine stopped), and ``by_cpu`` how many stops each CPU's probe saw;
    ``realtime`` says whether every probe ran under ``SCHED_FIFO``."""

    def __init__(self) -> None:
        self.freezes: list[tuple[float, float]] = []
        self.by_cpu: dict[int, int] = {}
        self.realtime = False

    def __enter__(self) -> FreezeProbe:
        self._procs = {cpu: subprocess.Popen([sys.executable, "-c", _PROBE, str(cpu)],
                                             stdout=subprocess.PIPE, text=True)
                       for cpu in sorted(os.sched_getaffinity(0))}
        modes = [p.stdout.readline().strip() for p in self._procs.values()]
        self.realtime = all(m == "rt" for m in modes)
        return self

    def __exit__(self, *exc: object) -> None:
        found = []
        try:
            for proc in self._procs.values():
                proc.terminate()
            for cpu, proc in self._procs.items():
                proc.wait(10)
                # Read through the same buffered file as __enter__'s readline: a raw read (as
                # communicate with a timeout does) would lose lines already buffered.
                for line in proc.stdout.read().splitlines():
                    start, length = map(float, line.split())
                    found.append((start, length, cpu))
        finally:
            for proc in self._procs.values():
                if proc.poll() is None:
                    proc.kill()
                    proc.wait(5)
        self.freezes = merged([(start, length) for start, length, _ in found])
        self.by_cpu = {cpu: sum(1 for *_, c in found if c == cpu) for cpu in self._procs}



def windows(freezes: list[tuple[float, float]], dt: float) -> list[tuple[float, float]]:
    """``(start, length)`` of the moments a miss is laid at a stop's door: from a period
    before each stop to a period after it, overlapping ones joined."""
    return merged([(start - dt, length + 2 * dt) for start, length in freezes])


def covered(freezes: list[tuple[float, float]], t0: float, t1: float, dt: float) -> float:
    """Share of ``[t0, t1]`` (wall times, s) within the :func:`windows` of the stops: the
    share of misses that would fall there by chance, were they unrelated to the stops."""
    inside = sum(max(0.0, min(t1, a + n) - max(t0, a)) for a, n in windows(freezes, dt))
    return inside / (t1 - t0) if t1 > t0 else 0.0


def merged(stops: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """``(start, length)`` intervals (s), the overlapping ones joined, sorted by start."""
    out: list[tuple[float, float]] = []
    for start, length in sorted(stops):
        if out and start <= out[-1][0] + out[-1][1]:
            first, span = out[-1]
            out[-1] = (first, max(span, start + length - first))
        else:
            out.append((start, length))
    return out


def at_freezes(events: list[tuple[float, str, int]], freezes: list[tuple[float, float]],
               epoch: float, dt: float) -> int:
    """Missed slots of ``events`` (``(tick run time s, robot, slots)``: the tick that found
    them missed) whose tick came within the :func:`windows` of the freezes the probes saw
    (wall times; ``epoch`` maps run time to wall time). Which robots were queued on a stopped
    CPU is not known, so a stop of one CPU excuses every robot's misses at that moment."""
    near = windows(freezes, dt)
    return sum(n for t, _, n in events
               if any(a <= epoch + t <= a + span for a, span in near))
