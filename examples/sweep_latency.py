"""A small Monte-Carlo sweep from Python: a config over a grid of values and seeds.

Shows the sweep API that ``swarm sweep`` uses: :func:`swarm.sim.grid.parse_axis` reads a
``PATH=VALUES`` axis, :func:`swarm.sim.sweep.plan` checks the grid against the config before
any run, :func:`swarm.sim.sweep.run_sweep` makes every (cell, seed) run on local processes
(the batch simulator) and returns the sweep document; each cell counts the runs that kept
the formation and the median and 90th percentile of the worst link's tail RMS::

    python examples/sweep_latency.py configs/paper/exp1.toml \\
        --set robots.r2.link.latency=0,0.1,0.2 --seeds 10
"""

from __future__ import annotations

import argparse
from pathlib import Path

from swarm.config import ConfigError, load_config, with_overrides
from swarm.sim import sweep
from swarm.sim.grid import parse_axis


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", type=Path, help="formation config (TOML)")
    p.add_argument("--set", dest="axes", action="append", metavar="PATH=VALUES",
                   help="a swept value (default robots.r2.link.latency=0,0.05,0.1,0.2)")
    p.add_argument("--seeds", type=int, default=4, help="runs per cell (default 4)")
    p.add_argument("--duration", type=float, help="run this many seconds instead")
    p.add_argument("--workers", type=int, help="local processes (default: one per core)")
    args = p.parse_args(argv)
    try:
        config = with_overrides(load_config(args.config), duration=args.duration)
        axes = [parse_axis(a) for a in args.axes or ["robots.r2.link.latency=0,0.05,0.1,0.2"]]
        plan = sweep.plan(config, axes, args.seeds)  # refuses a bad path or value here
    except (ConfigError, ValueError) as exc:  # GridError is a ValueError
        p.error(str(exc))
    doc = sweep.run_sweep(plan, workers=args.workers)
    paths = [a.path for a in axes]
    header = [*paths, "kept/runs", "rms e0 median", "rms e0 p90", "rms e1 median"]
    widths = [max(len(h), 10) for h in header]
    print("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
    for c in doc["cells"]:
        row = [*(str(c["params"][q]) for q in paths), f"{c['kept']}/{c['runs']}",
               f"{c['rms_tail_median'][0]:.4f}", f"{c['rms_tail_p90'][0]:.4f}",
               f"{c['rms_tail_median'][1]:.4f}"]
        print("  ".join(v.rjust(w) for v, w in zip(row, widths, strict=True)))


if __name__ == "__main__":
    main()
