"""``swarm analyze``: metrics, link statistics, plots and a report from any recording."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from swarm.cli.common import CommandError, add_quiet, load, status

EPILOG = """\
exit status:
  0  metrics computed, the formation held
  1  the run diverged (the metrics document is still printed and written), or the file
     cannot give metrics (empty, not MCAP, no robot states, no follower)
  2  bad usage: a directory or missing file, an --out that cannot be a directory, a --config
     that is not the recording's formation (name, robot ids or roles differ)

A --config that is the recording's formation but differs from the recorded config (gains,
links, duration...) is analysed with a note listing the differences. Notes (cut short, ran
longer than the config, rate not kept: more than 1 % of a loop's slots missed, faults,
damage, filter inconsistency) go to stderr, to the document's "notes" and to report.md.
"""


def add_parser(sub) -> None:
    p = sub.add_parser("analyze", help="metrics and plots from a recording (sim or launch)",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("recording", type=Path, help="run.mcap")
    p.add_argument("--json", action="store_true", help="print the metrics document on stdout")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="write summary.json, links.json, plots, report.md")
    p.add_argument("--config", type=Path,
                   help="formation config (default: the one recorded in the file)")
    add_quiet(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm analyze`` from parsed arguments; returns the exit code."""
    from rich.console import Console

    from swarm.analysis.analyze import AnalysisError, analyze

    console = Console(stderr=True)
    config = None if args.config is None else load(args.config)
    try:
        result = analyze(args.recording, config, out=args.out,
                         progress=not (args.quiet or args.json), console=console,
                         config_name=None if args.config is None else str(args.config))
    except AnalysisError as exc:
        raise CommandError(str(exc), exc.code) from None
    for note in result.notes:
        console.print(f"[yellow]note:[/] {note}", soft_wrap=True, highlight=False)
    if args.json:
        sys.stdout.write(json.dumps(result.doc, indent=2) + "\n")
    else:
        from swarm.analysis.summary import print_summary

        print_summary(result.doc, Console())
    if args.out is not None:
        status(args, f"wrote {args.out}/: summary.json, links.json, report.md, plots")
    if result.doc["diverged"]:
        sys.stderr.write(f"swarm analyze: {result.doc['name']} diverged\n")
        return 1
    return 0
