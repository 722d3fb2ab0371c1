"""Benchmark: ``swarm sweep`` end to end against the batch engine alone, in robot-steps/s.

One config with many seeds, as a Monte Carlo is made: the paper's Exp 2 with IOL at 100 Hz for
120 s (``--set robots.r2.controller.kind=iol --set rate=100 --set duration=120``: IOL from its
own defaults, nothing else of Exp 2 changed), 1,000 seeds. Each round times

- the engine: :func:`swarm.sim.batch.simulate_batch` on one batch of all the sweep's runs, in
  this process (its configs are the sweep's own, from :func:`swarm.sim.sweep.plan`);
- ``swarm sweep ... --quiet --json --workers W`` as a user runs it: the installed command in a
  subprocess, its start-up, imports, worker processes and JSON output included;

and prints each one's rate, its ratio to the engine's (in total, and per worker), its CPU time
(all the command's processes), and the load average beside it. Rounds interleave the three,
so that the machine's load falls on all of them alike; the spread over rounds is printed.
Printed, never asserted. ``--smoke``: 4 seeds for 12 s, one worker, one round (checks that the
tool runs; its figures mean nothing).
Usage: .venv/bin/python tools/bench_sweep.py [--seeds N] [--workers 1,2] [--rounds K] [--smoke]
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import _report  # tools/, the script's own directory

from swarm import config as cfg
from swarm.sim import sweep
from swarm.sim.batch import simulate_batch
from swarm.sim.grid import parse_axis

ROOT = Path(__file__).resolve().parents[1]
CONFIG = "configs/paper/exp2.toml"
AXES = ("robots.r2.controller.kind=iol", "rate=100", "duration=120")
SMOKE_AXES = (*AXES[:2], "duration=12")
SWARM = Path(sys.executable).with_name("swarm")  # the console script of this environment


def engine(configs: list[cfg.Config]) -> tuple[float, float, bool]:
    """Wall and CPU time (s) of one batch of ``configs`` here, and whether every run kept
    on."""
    t0, c0 = time.perf_counter(), time.process_time()
    docs = simulate_batch(configs)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return wall, cpu, not any(d["diverged"] for d in docs)


def children_cpu() -> float:
    """CPU time (s) of the finished child processes and of theirs (the sweep's workers)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def command(seeds: int, workers: int, axes: tuple[str, ...] = AXES) -> tuple[float, float, bool]:
    """Wall and CPU time (s) of the real ``swarm sweep`` in a subprocess, its workers
    included, and whether every run kept on (a diverged run stops early, which would
    overstate the rate)."""
    args = [str(SWARM), "sweep", CONFIG, *(x for a in axes for x in ("--set", a)),
            "--seeds", str(seeds), "--quiet", "--json", "--workers", str(workers)]
    t0, c0 = time.perf_counter(), children_cpu()
    r = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    wall, cpu = time.perf_counter() - t0, children_cpu() - c0
    if r.returncode != 0:
        sys.exit(f"bench_sweep: {' '.join(args)} failed: {r.stderr.strip()}")
    doc = json.loads(r.stdout)
    return wall, cpu, len(doc["runs"]) == seeds and not any(x["metrics"]["diverged"]
                                                       for x in doc["runs"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=1000, help="runs (seeds) (default 1000)")
    ap.add_argument("--workers", default="1,2", help="worker counts of the command (default 1,2)")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of all three (default 2)")
    ap.add_argument("--smoke", action="store_true",
                    help="4 seeds for 12 s, one worker, one round: checks that the tool runs")
    args = ap.parse_args()
    axes = SMOKE_AXES if args.smoke else AXES
    if args.smoke:
        args.seeds, args.workers, args.rounds = 4, "1", 1
    try:
        workers = [int(w) for w in args.workers.split(",")]
    except ValueError:
        ap.error(f"--workers: not comma-separated integers: {args.workers!r}")
    plan = sweep.plan(cfg.load_config(ROOT / CONFIG), [parse_axis(a) for a in axes], args.seeds)
    configs = plan.configs()
    c0 = configs[0]
    steps = len(configs) * (int(round(c0.duration * c0.rate)) + 1) * len(c0.robots)
    print(f"{_report.machine()} at the start")
    cases = [("engine: one batch, here", 1, lambda: engine(configs))]
    cases += [(f"swarm sweep --workers {w}", w, lambda w=w: command(args.seeds, w, axes))
              for w in workers]
    walls: dict[str, list[float]] = {name: [] for name, _, _ in cases}
    cpus: dict[str, list[float]] = {name: [] for name, _, _ in cases}
    loads: dict[str, list[str]] = {name: [] for name, _, _ in cases}
    kept = True
    for _ in range(args.rounds):
        for name, _, run in cases:
            wall, cpu, ok = run()
            walls[name].append(wall)
            cpus[name].append(cpu)
            loads[name].append(_report.load().split(",")[0])
            kept &= ok
    table = _report.table(
        f"Exp 2, IOL at {c0.rate:g} Hz for {c0.duration:g} s, {len(configs)} seeds: "
        f"{steps / 1e6:.1f} M robot-steps; {args.rounds} round(s)",
        ("case", "wall s, each round", "M steps/s best", "worst", "/ engine",
         "/ engine / worker", "CPU s, least", "1-min load, each"))
    table.columns[0].no_wrap = True
    best_engine = steps / min(walls[cases[0][0]])
    for name, w, _ in cases:
        best = steps / min(walls[name])
        table.add_row(name, ", ".join(f"{x:.2f}" for x in walls[name]), f"{best / 1e6:.2f}",
                      f"{steps / max(walls[name]) / 1e6:.2f}",
                      f"{best / best_engine:.2f}", f"{best / best_engine / w:.2f}",
                      f"{min(cpus[name]):.2f}", ", ".join(loads[name]))
    _report.console(140).print(table)
    med = {name: statistics.median(v) for name, v in walls.items()}
    print("median wall (s): " + "; ".join(f"{k}: {v:.2f}" for k, v in med.items()))
    print("/ engine: the best rate over the engine's best (in total, and per worker); CPU: "
          "all the command's processes (start-up, imports, workers), which the load does not "
          "inflate as it does the wall time")
    if not kept:
        print("note: some runs diverged (they stop early, so the rates are overstated)")
    print(f"{_report.machine()} at the end")


if __name__ == "__main__":
    main()
