"""``swarm launch``: a formation as real processes over Zenoh, recorded and analysed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swarm.cli.common import CommandError, load, out_problem, port


def add_parser(sub) -> None:
    la = sub.add_parser(
        "launch", help="run a formation as real processes over Zenoh",
        description="Run a formation as one process per robot, a recorder and an embedded "
                    "router; write run.mcap, summary.json, links.json, report.md, plots, "
                    "processes.json and logs/ into --out. Exit code 0 if the run is as asked; "
                    "1 if it diverged or a robot did not keep its control rate (more than "
                    "1 % of its ticks missed); 128 + the signal if interrupted (130 Ctrl-C, "
                    "143 SIGTERM, 129 hang-up); 2 on bad usage, a bad config or an --out "
                    "directory another run is using. The outputs are written in every case. "
                    "Off a terminal (or with --no-live) a progress line every few seconds "
                    "replaces the live board; the last line is the verdict.")
    la.add_argument("config", type=Path, help="formation config (TOML)")
    la.add_argument("--duration", type=float, help="override the config's duration, s")
    la.add_argument("--out", type=Path, metavar="DIR",
                    help="output directory (default out/<name>)")
    la.add_argument("--no-live", action="store_true",
                    help="plain progress lines instead of the live board (the default off a "
                         "terminal)")
    la.add_argument("--foxglove", action="store_true",
                    help="serve a live Foxglove WebSocket view (ws://127.0.0.1:PORT)")
    la.add_argument("--foxglove-port", type=port, default=8765, metavar="PORT",
                    help="port of the Foxglove WebSocket server (default 8765)")
    sec = la.add_mutually_exclusive_group()
    sec.add_argument("--insecure", action="store_true",
                     help="no authentication or access control (default: per-run "
                          "user/password secrets and the formation's access control)")
    sec.add_argument("--tls", action="store_true",
                     help="per-run CA and mutual TLS instead of user/password")
    la.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm launch`` from parsed arguments; returns the exit code."""
    from swarm.node.launch import claim_out, launch
    from swarm.node.outcome import verdict_line

    config = load(args.config, duration=args.duration)
    out = args.out or Path("out") / config.name
    if problem := out_problem(out):
        raise CommandError(problem)
    try:  # before anything is said or started: a second run into one directory is refused
        held = claim_out(out)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    with held:
        sys.stderr.write(f"swarm launch: {config.name}, {len(config.robots)} robots at "
                         f"{config.rate:g} Hz for {config.duration:g} s; writing {out}/\n")
        try:
            result = launch(config, args.config, out, live=not args.no_live,
                            foxglove_port=args.foxglove_port if args.foxglove else None,
                            security="insecure" if args.insecure else "tls" if args.tls else
                            "auth", claimed=held)
        except ValueError as exc:
            raise CommandError(str(exc)) from None
        except RuntimeError as exc:  # the processes did not come up
            raise CommandError(f"{exc}; logs in {out / 'logs'}", 1) from None
    wrote = ("run.mcap, summary.json, links.json, report.md, plots, " if result.doc else
             "run.mcap, ")
    sys.stderr.write(f"swarm launch: wrote {out}/: {wrote}processes.json, logs/\n")
    sys.stderr.write(f"swarm launch: {verdict_line(result.verdict)}\n")
    return result.exit_code
