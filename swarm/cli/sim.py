"""``swarm sim``: run a formation in the in-process simulator, with progress; write outputs."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm.cli.common import CommandError, add_quiet, load, out_problem, status

if TYPE_CHECKING:
    from swarm import config as cfg
    from swarm.rundata.trace import Trace


def add_parser(sub) -> None:
    s = sub.add_parser("sim", help="run a formation in the in-process deterministic simulator",
                       description="Simulate a formation in this process. Exit code 0, or 1 "
                                   "if the formation diverged (the metrics are still printed "
                                   "and written), 2 on bad usage or a bad config.")
    s.add_argument("config", type=Path, help="formation config (TOML)")
    s.add_argument("--json", action="store_true", help="print the metrics document on stdout")
    s.add_argument("--out", type=Path, metavar="DIR",
                   help="write run.mcap (as a distributed run records), metrics.json and plots")
    s.add_argument("--duration", type=float, help="override the config's duration, s")
    s.add_argument("--rate", type=float, help="override the config's control rate, Hz")
    s.add_argument("--seed", type=int, help="override the config's seed")
    add_quiet(s)
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm sim`` from parsed arguments; returns the exit code."""
    from swarm.analysis.summary import print_summary
    from swarm.sim.engine import simulate

    config = load(args.config, duration=args.duration, rate=args.rate, seed=args.seed)
    if args.out is not None and (problem := out_problem(args.out)):
        raise CommandError(problem)
    runner: Callable[..., Any] = simulate
    if args.out is not None:
        text = args.config.read_text()

        def runner(c, progress=None):
            return record_simulation(c, args.out / "run.mcap", text, progress=progress)

    trace, doc = run_sim(config, progress=not (args.quiet or args.json), out=args.out,
                         runner=runner)
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        print_summary(doc)
    if args.out is not None:
        status(args, f"wrote {args.out}/: run.mcap, metrics.json, plots")
    if doc["diverged"]:  # the run cannot give what was asked; its document stands
        sys.stderr.write(f"swarm sim: {config.name} diverged\n")
        return 1
    return 0


def record_simulation(
    config: cfg.Config, path: Path, config_text: str | None = None,
    progress: Callable[[float], None] | None = None,
) -> Trace:
    """Simulate ``config`` and record it to ``path`` (MCAP) as a distributed run would be.

    ``config_text`` (the config file's text) goes into the recording's metadata; ``progress``
    is called with the fraction of the run done. Returns the run's trace.
    """
    from swarm.record.simrun import simulation_sink
    from swarm.sim.engine import simulate

    with simulation_sink(config, path, config_text) as sink:
        return simulate(config, progress=progress, sink=sink)


def run_sim(
    config: cfg.Config, progress: bool = False, out: Path | None = None,
    runner: Callable[..., Trace] | None = None,
) -> tuple[Trace, dict[str, Any]]:
    """Simulate ``config`` with ``runner``; with ``out``, write ``metrics.json`` and plots.

    ``runner(config, progress=callback)`` is :func:`swarm.sim.engine.simulate` or a wrapper
    of it (the command line passes one that also records the run to MCAP).
    """
    from swarm.rundata.metrics import trace_document
    from swarm.sim.engine import simulate

    runner = runner or simulate
    if progress:
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

        with Progress(
            TextColumn(f"sim {config.name}"),
            BarColumn(),
            TextColumn("{task.percentage:>3.0f}%"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=True,
        ) as bar:
            task = bar.add_task("sim", total=1.0)
            trace = runner(config, progress=lambda f: bar.update(task, completed=f))
    else:
        trace = runner(config)
    doc = trace_document(trace)
    if out is not None:
        from swarm.analysis.plots import plot_trace

        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
        plot_trace(trace, out)
    return trace, doc
