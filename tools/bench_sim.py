"""Benchmark: simulator speed in robot-steps per second, printed, never asserted.

Runs chained triangle strips (configs like chain5.toml; 10 robots by default) and the paper's
experiments with each controller and estimator, and prints robot-steps per second, the wall
time, and the peak memory of the process. ``--smoke``: 3 robots, a tenth of each duration,
once (checks that the tool runs). Usage: tools/bench [--robots N] [--repeat K] [--smoke]
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import _report  # tools/, the script's own directory

from swarm import config as cfg
from swarm.sim.engine import simulate
from swarm.sim.formations import triangle_strip

ROOT = Path(__file__).resolve().parents[1]


def measure(config: cfg.Config, repeat: int) -> tuple[float, float]:
    """Best-of-``repeat`` wall time (s) and robot-steps per second of one run."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        trace = simulate(config)
        best = min(best, time.perf_counter() - t0)
    steps = len(trace.t) * len(config.robots)
    return best, steps / best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--robots", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--smoke", action="store_true",
                    help="3 robots, a tenth of each duration, once: checks that the tool runs")
    args = ap.parse_args()
    if args.smoke:
        args.robots, args.repeat = 3, 1
    if args.robots < 3 or args.repeat < 1:
        ap.error(f"--robots must be 3 or more and --repeat 1 or more, not {args.robots} and "
                 f"{args.repeat}")
    exp2 = cfg.load_config(ROOT / "configs/paper/exp2.toml")
    exp3 = cfg.load_config(ROOT / "configs/paper/exp3-ekf.toml")
    scale = 10 if args.smoke else 1
    strip = triangle_strip(args.robots, duration=60.0 / scale)
    cases = {
        f"chain of {args.robots} (iol, l-l), 100 Hz, {strip.duration:g} s": strip,
        "exp2, linearized, 100 Hz": cfg.with_overrides(exp2, rate=100.0),
        "exp2, iol, 100 Hz": cfg.with_overrides(cfg.with_robot(exp2, "r2", controller=cfg.IOL()),
                                                rate=100.0),
        "exp2, lqr (discrete), 100 Hz": cfg.with_overrides(
            cfg.with_robot(exp2, "r2", controller=cfg.LQR()), rate=100.0),
        "exp3, iol + ekf, 100 Hz": exp3,
        "exp3, iol + luenberger, 100 Hz": cfg.with_robot(exp3, "r2", observer=cfg.Luenberger()),
    }
    if args.smoke:
        cases = {label: c if c is strip else cfg.with_overrides(c, duration=c.duration / scale)
                 for label, c in cases.items()}
    table = _report.table(f"swarm simulator speed (best of {args.repeat})",
                          ("case", "robots", "ticks", "wall (s)", "robot-steps/s",
                           "x real time"), ["case"])
    for label, c in cases.items():
        wall, rate = measure(c, args.repeat)
        ticks = int(round(c.duration * c.rate)) + 1
        table.add_row(label, str(len(c.robots)), str(ticks), f"{wall:.3f}", f"{rate:,.0f}",
                      f"{c.duration / wall:,.1f}")
    _report.console(120).print(table)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory: {peak:.0f} MiB")


if __name__ == "__main__":
    main()
