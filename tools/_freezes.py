"""A witness outside the swarm: a process that only sleeps, and notes when it woke late.

On this VM every process stops now and then for tens of milliseconds at once (the hypervisor
holding the virtual CPUs): a 60 ms stop in two minutes of an idle machine, seen by this probe
alone. One such stop makes every robot of a 40-robot run miss its next slots, 0.3 % of a 20 s
run's slots, three times the target of issue 11. :class:`FreezeProbe` runs beside a benchmark
so that missed slots can be told apart: those at a moment the probe was stopped too, and the
rest, which are the swarm's own (a robot waiting for a core behind the others).

The probe asks for real-time scheduling (``SCHED_FIFO``), so that on a machine busy with the
swarm it still runs when it wants to: a late wake-up is then a stop of the machine, not a
queue for a core. Without the privilege it runs at normal priority and says so (its stops
then include waits for a core). It costs about 0.5 % of a core (500 wake-ups a second).
"""

from __future__ import annotations

import subprocess
import sys

PERIOD = 0.002  # s between the probe's wake-ups
GAP = 0.010  # s: a wake-up this much later than due is a stop (a period at 100 Hz)

_PROBE = f"""
import os, sys, time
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
    """The probe as a context manager: ``freezes`` holds ``(wall start s, length s)`` pairs
    once the block ends, and ``realtime`` whether it ran under ``SCHED_FIFO``."""

    def __init__(self) -> None:
        self.freezes: list[tuple[float, float]] = []
        self.realtime = False

    def __enter__(self) -> FreezeProbe:
        self._proc = subprocess.Popen([sys.executable, "-c", _PROBE], stdout=subprocess.PIPE,
                                      text=True)
        self.realtime = self._proc.stdout.readline().strip() == "rt"
        return self

    def __exit__(self, *exc: object) -> None:
        self._proc.terminate()
        out, _ = self._proc.communicate(timeout=10)
        for line in out.splitlines():
            start, length = map(float, line.split())
            self.freezes.append((start, length))

    def longest_ms(self) -> float:
        return 1e3 * max((f[1] for f in self.freezes), default=0.0)


def at_freezes(events: list[tuple[float, str, int]], freezes: list[tuple[float, float]],
               epoch: float, dt: float) -> int:
    """Missed slots of ``events`` (``(tick run time s, robot, slots)``: the tick that found
    them missed) whose tick came within a period after a freeze the probe saw (wall times;
    ``epoch`` maps run time to wall time), or during it."""
    total = 0
    for t, _, n in events:
        wall = epoch + t
        if any(start - dt <= wall <= start + length + dt for start, length in freezes):
            total += n
    return total
