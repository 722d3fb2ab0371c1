"""Benchmark: ``swarm sweep``'s throughput on Exp 2, in runs and robot-steps per second.

The baseline a batch engine is to be compared with: the paper's Exp 2 as configured (1000 Hz,
30 s, two robots) over four gains of its law times ``--seeds`` seeds, on each worker count of
``--workers``, through the library the command uses (process start-up included). Printed,
never asserted. Usage: .venv/bin/python tools/bench_sweep.py [--seeds N] [--workers 1,2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from swarm import config as cfg
from swarm.sim import sweep
from swarm.sim.grid import parse_axis

ROOT = Path(__file__).resolve().parents[1]
AXIS = "robots.r2.controller.a=6,8,10,12"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=2, help="seeds per cell (default 2)")
    ap.add_argument("--workers", default="1,2", help="worker counts to time (default 1,2)")
    args = ap.parse_args()
    config = cfg.load_config(ROOT / "configs/paper/exp2.toml")
    plan = sweep.plan(config, [parse_axis(AXIS)], args.seeds)
    runs = len(plan.runs)
    steps = runs * (int(round(config.duration * config.rate)) + 1) * len(config.robots)
    table = Table(title=f"swarm sweep on Exp 2 ({config.rate:g} Hz, {config.duration:g} s): "
                        f"{AXIS} x {args.seeds} seeds = {runs} runs")
    for col in ("workers", "wall (s)", "runs/s", "robot-steps/s", "all kept"):
        table.add_column(col, justify="right")
    for workers in (int(w) for w in args.workers.split(",")):
        t0 = time.perf_counter()
        doc = sweep.run_sweep(plan, workers=workers)
        wall = time.perf_counter() - t0
        # A diverged run stops early, which would make robot-steps/s an overestimate.
        kept = all(sweep.kept(r["metrics"]) for r in doc["runs"])
        table.add_row(str(workers), f"{wall:.2f}", f"{runs / wall:.2f}", f"{steps / wall:,.0f}",
                      "yes" if kept else "no")
    Console(width=None if sys.stdout.isatty() else 120).print(table)
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"{os.cpu_count()} cores, load average {load} (1, 5, 15 min) at the end")


if __name__ == "__main__":
    main()
