"""``swarm study``: a study's many simulator runs made into a report (Markdown and figures)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from swarm.cli.common import CommandError, Parser, add_quiet, out_problem

DESCRIPTION = (
    "Run one of the project's studies on local cores and write its report: Markdown and PNG "
    "figures, every number computed from runs made now. A study runs in a child process with "
    "the floating-point code paths pinned (swarm.study.pinned), so that its report is the "
    "same bits on every x86-64 machine with the same packages. Exit code 0 when the report is "
    "written; 2 on bad usage or an output directory that cannot be made."
)
WHO = "swarm study reproduce"  # the prefix of its errors (the command alone is "study")
CHAIN = (
    "How formation errors grow with depth along a chained triangle strip (5 and 10 robots), "
    "over latency, bursty loss and leader prediction on and off: DIR/chain-study.md and "
    "DIR/figures/chain-*.png (tools/chain-study writes them to docs/). About a minute with 2 "
    "workers."
)
REPRODUCE = (
    "The paper's three experiments, the control rate and input limits, where the formation "
    "holds under latency and loss, the laws compared like for like, Exp 3's Monte Carlo over "
    "controller + estimator pairs and the estimators under model mismatch: DIR/reproduction.md "
    "and DIR/figures/*.png (tools/reproduce writes them to docs/). About a minute on 2 cores "
    "(--quick: about 40 s)."
)


def add_parser(sub) -> None:
    s = sub.add_parser("study", help="run a study and write its report", description=DESCRIPTION)
    studies = s.add_subparsers(dest="study", required=True, parser_class=Parser)
    r = studies.add_parser("reproduce", help="reproduce the paper's experiments",
                           description=REPRODUCE)
    r.add_argument("--quick", action="store_true",
                   help="a smoke run: 20 Monte-Carlo seeds and 2 per keep-map cell")
    r.add_argument("--seeds", type=int, default=1000, metavar="N",
                   help="Monte-Carlo seeds per controller + estimator pair of Exp 3 "
                        "(default 1000; --quick: 20)")
    r.add_argument("--map-seeds", type=int, default=10, metavar="N",
                   help="seeds per latency x loss cell of the keep maps (default 10; "
                        "--quick: 2)")
    r.add_argument("--out", type=Path, default=Path("reproduction"), metavar="DIR",
                   help="directory for reproduction.md and figures/ (default: ./reproduction)")
    r.add_argument("--unpinned", action="store_true",
                   help="keep this shell's libm, numpy and BLAS code paths (to see what moves "
                        "on a machine)")
    add_quiet(r)
    r.set_defaults(func=run_reproduce)
    c = studies.add_parser("chain", help="how formation errors grow along a chain",
                           description=CHAIN)
    c.add_argument("--quick", action="store_true", help="a smoke run: 2 seeds a scenario")
    c.add_argument("--seeds", type=int, default=5, metavar="N",
                   help="seeds per scenario (default 5; --quick: 2)")
    c.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), metavar="N",
                   help="local processes for the runs (default: 2, or 1 on one core)")
    c.add_argument("--out", type=Path, default=Path("chain-study"), metavar="DIR",
                   help="directory for chain-study.md and figures/ (default: ./chain-study)")
    c.add_argument("--unpinned", action="store_true",
                   help="keep this shell's libm, numpy and BLAS code paths")
    add_quiet(c)
    c.set_defaults(func=run_chain)


def run_reproduce(args: argparse.Namespace) -> int:
    """Execute ``swarm study reproduce`` from parsed arguments; returns the exit code."""
    if (code := _checked(args, WHO, "reproduce", "--seeds", "--map-seeds")) is not None:
        return code
    from swarm.study.reproduce import QUICK_MAP_SEEDS, QUICK_SEEDS, reproduce

    n_seeds = QUICK_SEEDS if args.quick else args.seeds
    map_seeds = QUICK_MAP_SEEDS if args.quick else args.map_seeds
    if args.quiet:
        reproduce(args.out, n_seeds, map_seeds)
        return 0
    stage = _stages(args, WHO, f"{args.out}/reproduction.md and {args.out}/figures/*.png",
                    "about 1 min on 2 cores (--quick: about 40 s)")
    report = reproduce(args.out, n_seeds, map_seeds, stage)
    stage.done(f"{report} and {len(list((args.out / 'figures').glob('*.png')))} figures")
    return 0


def run_chain(args: argparse.Namespace) -> int:
    """Execute ``swarm study chain`` from parsed arguments; returns the exit code."""
    who = "swarm study chain"
    if (code := _checked(args, who, "chain", "--seeds", "--workers")) is not None:
        return code
    from swarm.study.chainstudy import QUICK_SEEDS, chain_study

    n_seeds = QUICK_SEEDS if args.quick else args.seeds
    if args.quiet:
        chain_study(args.out, n_seeds, args.workers)
        return 0
    stage = _stages(args, who, f"{args.out}/chain-study.md and {args.out}/figures/chain-*.png",
                    "about 1 min with 2 workers (--quick: 2 seeds a scenario)")
    ran = chain_study(args.out, n_seeds, args.workers, stage)
    # Times go to stderr, not into the report, which would change with the load.
    stage.done(f"{ran.report} and 5 figures ({args.out}/figures/chain-*.png); {ran.runs} runs "
               f"in {ran.seconds:.0f} s with {args.workers} worker(s); one 10-robot run alone "
               f"{ran.single:.1f} s")
    return 0


def _checked(args: argparse.Namespace, who: str, study: str, *counts: str) -> int | None:
    """Check the ``counts`` options (each >= 1) and ``--out``; run the study again in a pinned
    child when it must be pinned (its exit code), else ``None``: run it here."""
    from swarm.study import pinned

    for option in counts:
        value = getattr(args, option[2:].replace("-", "_"))
        if value < 1:
            raise CommandError(f"{option}: must be >= 1, got {value}", who=who)
    if problem := out_problem(args.out):
        raise CommandError(problem, who=who)
    if not args.unpinned and pinned.needed():
        return pinned.in_child(_argv(args, study, *counts))
    return None


def _stages(args: argparse.Namespace, who: str, writes: str, takes: str):
    """The study's progress lines; where ``--out`` is the repository's docs/, it says the
    files written are tracked ones."""
    from swarm.study.reproduce import DOCS
    from swarm.study.stages import Stages

    tracked = args.out.resolve() == DOCS  # tools/reproduce and tools/chain-study
    return Stages(who, writes + (
        " (tracked files: `git diff` shows what changed, `git checkout -- docs` undoes it)"
        if tracked else ""), takes)


def _argv(args: argparse.Namespace, study: str, *counts: str) -> list[str]:
    """The command line of ``args`` again, for the pinned child: the ``study``, its options
    ``counts`` (``--seeds``), ``--out``, ``--quick`` and ``--quiet``."""
    argv = ["study", study]
    for option in counts:
        argv += [option, str(getattr(args, option[2:].replace("-", "_")))]
    argv += ["--out", str(args.out)]
    return argv + [flag for flag, on in (("--quick", args.quick), ("--quiet", args.quiet)) if on]
