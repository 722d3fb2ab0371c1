"""``swarm analyze``: metrics, link statistics, plots and a report from any recording."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("analyze", help="metrics and plots from a recording (sim or launch)")
    p.add_argument("recording", type=Path, help="run.mcap")
    p.add_argument("--json", action="store_true", help="print the metrics document on stdout")
    p.add_argument("--out", type=Path, help="write summary.json, links.json, plots, report.md")
    p.add_argument("--config", type=Path,
                   help="formation config (default: the one recorded in the file)")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=main)


def _fail(message: str, code: int = 1) -> int:
    sys.stderr.write(f"swarm: error: {message}\n")
    return code


def main(args: argparse.Namespace) -> int:
    from rich.console import Console

    from swarm import config as cfg
    from swarm.analysis.analyze import AnalysisError, analyze

    console = Console(stderr=True)
    config = None
    if args.config is not None:
        try:
            config = cfg.load_config(args.config)
        except cfg.ConfigError as exc:
            return _fail(str(exc), 2)
    if not args.recording.is_file():
        return _fail(f"{args.recording}: no such file", 2)
    try:
        result = analyze(args.recording, config, out=args.out,
                         progress=not (args.quiet or args.json), console=console)
    except AnalysisError as exc:
        return _fail(str(exc))
    for note in result.notes:
        console.print(f"[yellow]note:[/] {note}", soft_wrap=True)
    if args.json:
        sys.stdout.write(json.dumps(result.doc, indent=2) + "\n")
    else:
        from swarm.sim.run import print_summary

        print_summary(result.doc, Console())
        if args.out is not None:
            console.print(f"wrote {args.out / 'report.md'}")
    return 0
