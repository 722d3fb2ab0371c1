"""What ``/proc`` says of this machine and of the ``swarm`` processes a benchmark started.

Per process: CPU time and resident memory (psutil is not in the venv). For the machine: its
busy CPU time, the time the hypervisor took from it, its idle share. :class:`ProcSampler`
samples them on a thread while a swarm runs, and gives each process's CPU over a window, its
memory and the growth of that memory. Linux only.
"""

from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path

CLK_TCK = os.sysconf("SC_CLK_TCK")  # /proc's CPU time unit, per second
PAGE = os.sysconf("SC_PAGE_SIZE")  # bytes


def stat(pid: int) -> tuple[int, int] | None:
    """(parent pid, utime + stime in clock ticks) of ``pid``, or None if it is gone."""
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = raw[raw.rindex(")") + 2:].split()  # the command name may hold spaces
    return int(fields[1]), int(fields[11]) + int(fields[12])


def rss(pid: int) -> float | None:
    """Resident memory of ``pid`` in MiB (``/proc/<pid>/statm``), None if it is gone."""
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE / 2**20
    except (OSError, IndexError, ValueError):
        return None


def swarm_role(pid: int) -> str | None:
    """The robot id of a ``swarm robot ... --id ID`` process, ``"recorder"`` for ``swarm
    record``, None for any other (or one gone)."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    args = [a.decode(errors="replace") for a in argv]
    if "robot" in args and "--id" in args[:-1]:
        return args[args.index("--id") + 1]
    if "record" in args:
        return "recorder"
    return None


def cpu_seconds() -> tuple[float, float]:
    """(busy, all) CPU seconds of every CPU since boot: ``/proc/uptime`` times the CPU count,
    less its idle time. The idle time is measured (the kernel's tickless idle accounting);
    the user and system ticks of ``/proc/stat`` are sampled at the timer tick, and here they
    showed 10 robots (29 % of the machine by their own accounting) as 7 %: loops that wake
    on a fixed grid hide between the ticks."""
    with open("/proc/uptime") as f:
        up, idle = map(float, f.read().split())
    total = up * (os.cpu_count() or 1)
    return total - idle, total


def jiffies() -> tuple[int, int]:
    """(idle, total) clock ticks of all CPUs so far (``/proc/stat``; idle includes iowait)."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    return fields[3] + fields[4], sum(fields)


def steal() -> float:
    """CPU time the hypervisor took from this machine so far, s (all CPUs, /proc/stat)."""
    with open("/proc/stat") as f:
        return int(f.readline().split()[8]) / CLK_TCK


def within(samples: list, t0: float, t1: float) -> tuple:
    """The first sample at or after ``t0`` and the last at or before ``t1`` (each timed by
    its first field), None where there is none."""
    return (next((x for x in samples if x[0] >= t0), None),
            next((x for x in reversed(samples) if x[0] <= t1), None))


class ProcSampler(threading.Thread):
    """Samples CPU ticks and RSS of this process (as ``me``) and of its ``swarm`` children
    (by :func:`swarm_role`) every ``period`` s, and the machine's :func:`cpu_seconds`.

    ``start()`` it before the launch; set ``stop`` and ``join()`` after."""

    def __init__(self, period: float, me: str = "launcher (router)") -> None:
        super().__init__(daemon=True)
        self.period, self.me = period, me
        self.stop = threading.Event()
        self.samples: dict[str, list[tuple[float, int, float]]] = {}  # name -> (t, ticks, MiB)
        self.machine: list[tuple[float, float, float]] = []  # (t, busy s, all s)
        self.pid = os.getpid()

    def _take(self, name: str, pid: int, now: float) -> None:
        st, mib = stat(pid), rss(pid)
        if st is not None and mib is not None:
            self.samples.setdefault(name, []).append((now, st[1], mib))

    def run(self) -> None:
        # Each pid is looked at once: a scan that read every process's stat and cmdline each
        # time took 6 ms of a core in one go at 40 robots, a burst the robots queued behind.
        known: dict[int, str] = {}
        foreign: set[int] = set()
        while not self.stop.is_set():
            now = time.time()
            self.machine.append((now, *cpu_seconds()))
            self._take(self.me, self.pid, now)
            for entry in os.scandir("/proc"):
                if entry.name.isdigit() and (pid := int(entry.name)) not in foreign:
                    if pid not in known:
                        st = stat(pid)
                        if st is None or st[0] != self.pid:
                            foreign.add(pid)
                            continue
                        name = swarm_role(pid)
                        if name is None:  # a child between fork and exec: named next time
                            continue
                        known[pid] = name
                    self._take(known[pid], pid, now)
            self.stop.wait(self.period)

    def busy(self, t0: float, t1: float) -> float:
        """Share of the machine's CPU time (all CPUs) not idle between the samples nearest
        ``[t0, t1]``, % (:func:`cpu_seconds`)."""
        a, b = within(self.machine, t0, t1)
        if a is None or b is None or b[2] <= a[2]:
            return math.nan
        return 100.0 * (b[1] - a[1]) / (b[2] - a[2])

    def cpu(self, name: str, t0: float, t1: float) -> float:
        """CPU % of one core of ``name`` between the samples nearest ``[t0, t1]``."""
        a, b = within(self.samples.get(name, []), t0, t1)
        if a is None or b is None or b[0] - a[0] < 1.0:
            return math.nan
        return 100.0 * (b[1] - a[1]) / CLK_TCK / (b[0] - a[0])

    def total(self, name: str) -> float:
        """CPU s of ``name`` at its last sample (start-up included)."""
        s = self.samples.get(name)
        return s[-1][1] / CLK_TCK if s else math.nan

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
        import numpy as np  # here: settle.py imports this module and wants a quick start

        s = [(t, m) for t, _, m in self.samples.get(name, []) if after <= t <= before]
        if len(s) < 3:
            return math.nan
        t, m = np.array(s).T
        return float(np.polyfit(t - t[0], m, 1)[0] * 3600.0)
