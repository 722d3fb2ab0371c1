"""``swarm sweep``: a config over a grid of values and seeds, on local cores or a Dask cluster."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from swarm.cli.common import CommandError, add_quiet, load, out_problem, status

DESCRIPTION = (
    "Run CONFIG once per cell of the grid of --set values and per seed (the config's seed "
    "onward), in local processes or on a Dask cluster, and report per cell how many runs kept "
    "the formation (no divergence, every link settled) and the tail RMS of the worst link. "
    "Exit code 0 when every run was made, whatever the formation did in it (diverged runs are "
    "results); 1 when the runs could not be made (scheduler unreachable, a worker died); 2 on "
    "bad usage, a bad config, or a path or value the config refuses (before any run)."
)


def add_parser(sub) -> None:
    s = sub.add_parser("sweep", help="run a config over a grid of values and seeds",
                       description=DESCRIPTION)
    s.add_argument("config", type=Path, help="formation config (TOML)")
    s.add_argument("--set", dest="axes", action="append", default=[], metavar="PATH=VALUES",
                   help="a swept value: PATH a dotted config key (rate, robots.r2.link.latency, "
                        "robots.r2.controller.kind), VALUES a list a,b,c or a range "
                        "start:stop:count; repeat for more axes (their product is the grid)")
    s.add_argument("--seeds", type=int, default=1, help="seeds per cell (default 1)")
    s.add_argument("--workers", type=int, help="local processes (default: one per core)")
    s.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask cluster of this scheduler (tcp://HOST:PORT); its "
                        "workers must have this swarm installed")
    s.add_argument("--out", type=Path, metavar="DIR",
                   help="write sweep.json, runs.csv, cells.csv, figures and report.md into "
                        "this directory")
    s.add_argument("--json", action="store_true", help="print the sweep document on stdout")
    add_quiet(s)
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm sweep`` from parsed arguments; returns the exit code."""
    from swarm.sim import sweep
    from swarm.sim.execute import ClusterError, check_scheduler
    from swarm.sim.grid import parse_axis

    config = load(args.config)
    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers: must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise CommandError("--workers and --scheduler: give one (a cluster has its own workers)")
    try:
        plan = sweep.plan(config, [parse_axis(text) for text in args.axes], args.seeds)
        if args.scheduler is not None:
            check_scheduler(args.scheduler)
    except ValueError as exc:  # GridError too: a path or value, named
        raise CommandError(str(exc)) from None
    if args.out is not None and (problem := out_problem(args.out)):
        raise CommandError(problem)
    with progress_bar(f"sweep {config.name}", len(plan.runs),
                      not (args.quiet or args.json)) as on_done:
        try:
            doc = sweep.run_sweep(plan, workers=args.workers, scheduler=args.scheduler,
                                  on_done=on_done)
        except ClusterError as exc:
            raise CommandError(str(exc), 1) from None
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        from swarm.analysis.sweepreport import print_cells

        print_cells(doc, f"{config.name}: {len(plan.runs)} runs")
    if args.out is not None:
        from swarm.analysis.sweepreport import write_outputs

        names = write_outputs(doc, args.out, config.name, command_line(args))
        status(args, f"wrote {args.out}/: {', '.join(names)}")
    return 0


def command_line(args: argparse.Namespace) -> str:
    """The sweep's command, for the report (what makes its runs, not how they were spread)."""
    parts = ["swarm", "sweep", str(args.config)]
    for text in args.axes:
        parts += ["--set", text]
    return shlex.join([*parts, "--seeds", str(args.seeds)])


@contextmanager
def progress_bar(label: str, total: int, enabled: bool) -> Iterator[Callable[[int], None]]:
    """A progress bar on stderr with runs per second and time left; yields ``advance(n)``
    (which does nothing, and no part of rich is imported, when not ``enabled``)."""
    if not enabled:
        yield lambda n: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        ProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.text import Text

    class RunsPerSecond(ProgressColumn):
        def render(self, task) -> Text:
            speed = task.finished_speed or task.speed
            return Text("-.-- runs/s" if speed is None else f"{speed:.2f} runs/s")

    with Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), RunsPerSecond(),
                  TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(),
                  console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(label, total=total)
        yield lambda n: bar.advance(task, n)
