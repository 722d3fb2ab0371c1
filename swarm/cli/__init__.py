"""The ``swarm`` command: one module per subcommand, each with ``add_parser`` and ``run``.

A subcommand's module imports what its run needs when it runs, so ``swarm sim`` and
``swarm analyze`` load neither Zenoh nor scipy unless the config needs them.
"""

from __future__ import annotations

import argparse
import os
import sys

from swarm import __version__
from swarm.cli import (
    analyze,
    compose,
    launch,
    record,
    robot,
    router,
    secrets,
    sim,
    start,
    study,
    sweep,
)
from swarm.cli.common import CommandError, Parser, fail
from swarm.cli.stdio import forgive_lost_output
from swarm.net import teardown  # no Zenoh in it

COMMANDS = (sim, sweep, study, launch, robot, record, router, start, analyze, secrets, compose)


def parser() -> argparse.ArgumentParser:
    """The ``swarm`` command line, every subcommand's ``func`` set."""
    p = Parser(
        prog="swarm", description="Leader-follower formation control: simulate, run, analyse."
    )
    p.add_argument("--version", action="version", version=f"swarm {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return p


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    """``argv`` parsed; arguments no parser knows are the subcommand's usage error (argparse
    leaves them to the top-level parser, whose message would not name the command)."""
    p = parser()
    args, extra = p.parse_known_args(argv)
    if extra:
        sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        sub.choices[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    return args


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``swarm`` console script; returns the exit code.

    Output that cannot be written (a hung-up terminal, a pipe whose reader left) is dropped
    (:mod:`swarm.cli.stdio`). A command whose Zenoh teardown wedged
    (:mod:`swarm.net.teardown`; its own work is done by then) ends the process here with
    ``os._exit``: the interpreter's orderly exit would wait for the wedged runtime.
    """
    forgive_lost_output()  # a terminal closed or a reader gone must not stop the work
    args = parse(argv)
    try:
        code = args.func(args)
        code = code if isinstance(code, int) else 0
    except CommandError as exc:
        code = fail(str(exc), exc.code, exc.who or f"swarm {args.command}")
    except KeyboardInterrupt:
        sys.stderr.write(f"swarm {args.command}: interrupted\n")
        code = 130
    if teardown.wedged():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


if __name__ == "__main__":
    raise SystemExit(main())
