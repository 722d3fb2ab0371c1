"""Benchmark: ``swarm analyze`` throughput on a 60 s, 10-robot, 100 Hz recording.

Records the 10-robot triangle strip with the simulator (the same topics and schemas as a
distributed run, Foxglove channels included), then times the analysis with and without
writing plots and the report. Prints messages per second, the ratio to real time and the
machine's load average; asserts nothing. Peak memory: tools/bench_analyze_memory.py.
``--smoke``: 3 robots for 2 s (checks that the tool runs; its figures mean nothing).
Usage: .venv/bin/python tools/bench_analyze.py [--robots N] [--duration S] [--smoke]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from swarm import config as cfg
from swarm.analysis.analyze import analyze
from swarm.cli.sim import record_simulation
from swarm.sim.formations import triangle_strip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--smoke", action="store_true",
                    help="3 robots for 2 s: checks that the tool runs")
    args = ap.parse_args()
    if args.smoke:
        args.robots, args.duration = 3, 2.0
    if args.robots < 3 or args.duration <= 0:
        ap.error(f"--robots must be 3 or more and --duration positive, not {args.robots} and "
                 f"{args.duration:g}")
    config = triangle_strip(args.robots, duration=args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        t0 = time.perf_counter()
        record_simulation(config, path, None)
        print(f"recorded {config.name}: {args.robots} robots, {args.duration:g} s at "
              f"{config.rate:g} Hz, {path.stat().st_size / 1e6:.1f} MB in "
              f"{time.perf_counter() - t0:.1f} s")
        for label, out in (("metrics and link statistics", None),
                           ("with plots and report.md", Path(tmp) / "out")):
            load = os.getloadavg()
            t0 = time.perf_counter()
            result = analyze(path, cfg.with_overrides(config), out=out)
            wall = time.perf_counter() - t0
            print(f"analyze, {label}: {wall:.2f} s for {result.messages:,} messages = "
                  f"{result.messages / wall:,.0f} msg/s, {args.duration / wall:.1f}x real time "
                  f"(load average {load[0]:.2f} on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
