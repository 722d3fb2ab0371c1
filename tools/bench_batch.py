"""Benchmark: the batch simulator against the reference engine, in robot-steps per second.

Each case times the batch engine (:func:`swarm.sim.batch.simulate_batch`, all runs in one
batch, one process) and, in the same run, the reference engine (:func:`swarm.sim.engine.
simulate`: the robots' role objects, one run at a time, as ``swarm sim`` runs) on one of those
runs, and prints both rates and their ratio:

- Exp 2 with IOL (1000 Hz, 30 s, two robots), 1,000 runs (seeds);
- the 10-robot chain ``triangle_strip(10)`` (100 Hz, 60 s), 100 runs;
- Exp 3 with IOL + EKF (100 Hz, 40 s, noisy range), 1,000 seeds in one batch against the
  reference engine's 100 seeds on all cores (today's Monte Carlo): wall time, runs that keep
  the formation, and median tail RMS and settle time (same within Monte-Carlo error).

Printed, never asserted. ``--quick``: a tenth of the runs and durations; ``--smoke``: a
hundredth, the Monte Carlo's durations too (checks that the tool runs; its figures mean nothing).
Usage: .venv/bin/python tools/bench_batch.py [--quick | --smoke]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import _report  # tools/, the script's own directory
import msgspec
from rich.console import Console
from rich.table import Table

from swarm import config as cfg
from swarm.sim.batch import simulate_batch
from swarm.sim.engine import simulate
from swarm.sim.execute import run_many
from swarm.sim.formations import triangle_strip
from swarm.sim.grid import with_values
from swarm.sim.sweep import Distribution, one_by_one

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper"


def seeded(config: cfg.Config, n: int) -> list[cfg.Config]:
    return [msgspec.structs.replace(config, seed=config.seed + i) for i in range(n)]


def steps(config: cfg.Config, runs: int) -> int:
    return runs * (int(round(config.duration * config.rate)) + 1) * len(config.robots)


def timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


# A fixed yardstick for Exp 2 with IOL: a run-by-run simulator's robot-steps/s on this machine
# (one interleaved run, low load). The reference engine measured in the same run is faster
# than it, so the ratio to the reference engine is the smaller one.
FILED_EXP2 = (22e3, 28e3)


def throughput(table: Table, label: str, config: cfg.Config, runs: int,
               filed: tuple[float, float] | None = None) -> None:
    _, alone = timed(simulate, config)
    docs, wall = timed(simulate_batch, seeded(config, runs))
    ref_rate, rate = steps(config, 1) / alone, steps(config, runs) / wall
    diverged = sum(d["diverged"] for d in docs)  # a diverged run stops early: rate overstated
    table.add_row(label, f"{runs}", f"{ref_rate / 1e6:.3f}", f"{rate / 1e6:.2f}",
                  f"{rate / ref_rate:.0f}x",
                  "-" if filed is None else f"{rate / filed[1]:.0f}-{rate / filed[0]:.0f}x",
                  f"{wall:.1f}", f"{diverged}", _report.load())


def monte_carlo(console: Console, runs: int, ref_runs: int, scale: float = 1.0) -> None:
    """Exp 3 with the EKF over ``runs`` seeds in one batch against ``ref_runs`` on the
    reference engine, for its duration divided by ``scale``."""
    config = cfg.load_config(PAPER / "exp3-ekf.toml")
    config = cfg.with_overrides(config, duration=config.duration / scale)
    docs, wall = timed(simulate_batch, seeded(config, runs))
    # The reference engine run by run on every core: the Monte Carlo as it was made before.
    ref_docs, ref_wall = timed(lambda: run_many(seeded(config, ref_runs), progress=False,
                                                engine=one_by_one))
    table = _report.table(
        f"Exp 3, IOL + EKF ({config.rate:g} Hz, {config.duration:g} s), Monte Carlo over seeds",
        ("engine", "seeds", "wall (s)", "kept", "median tail RMS (m, rad)", "p90 tail RMS",
         "median settle (s)", "load (1, 5, 15 min)"))
    for name, ds, w in (("reference, all cores", ref_docs, ref_wall),
                        ("batch, one process", docs, wall)):
        d = Distribution.of(ds, "r2")
        table.add_row(name, f"{d.runs}", f"{w:.1f}", f"{d.kept} ({100 * d.kept / d.runs:.1f} %)",
                      f"{d.rms_median[0]:.4f}, {d.rms_median[1]:.4f}",
                      f"{d.rms_p90[0]:.4f}, {d.rms_p90[1]:.4f}",
                      f"{d.settle_median:.2f}" if d.settle_median is not None else "-",
                      _report.load())
    console.print(table)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    size = ap.add_mutually_exclusive_group()
    size.add_argument("--quick", action="store_true", help="a tenth of the runs and durations")
    size.add_argument("--smoke", action="store_true",
                      help="a hundredth of the runs and durations: checks that the tool runs")
    args = ap.parse_args()
    scale = 100 if args.smoke else 10 if args.quick else 1
    console = _report.console(140)
    print(f"{_report.machine()} at the start")
    table = _report.table(
        "Batch engine against the reference engine (one process each)",
        ("case", "runs", "reference M steps/s", "batch M steps/s", "ratio",
         "ratio to the filed 22-28k", "batch wall (s)", "diverged", "load (1, 5, 15 min)"))
    exp2 = with_values(cfg.load_config(PAPER / "exp2.toml"),
                       {"robots.r2.controller.kind": "iol"})
    exp2 = cfg.with_overrides(exp2, duration=exp2.duration / scale)
    throughput(table, "Exp 2, IOL", exp2, 1000 // scale, FILED_EXP2)
    strip = triangle_strip(10, duration=60.0 / scale)
    throughput(table, "triangle_strip(10)", strip, 100 // scale)
    console.print(table)
    monte_carlo(console, 1000 // scale, 100 // scale, 10 if args.smoke else 1)
    print(f"load average {_report.load()} (1, 5, 15 min) at the end")


if __name__ == "__main__":
    main()
