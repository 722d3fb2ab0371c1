"""Run lab scenarios (swarm.lab.scenarios) and print their verdicts and figures.

Each scenario puts the router, the robots and the operator (recorder, starter) in network
namespaces of their own on one bridge, runs the formation as `swarm` processes, injects a
fault with nftables or a signal, and analyses the recording. Needs root (network
namespaces); installs nftables with apt-get if `nft` is missing.

Usage: tools/netlab [SCENARIO ...] [--out DIR] [--insecure] [--loss P] [--json]
       tools/netlab --list
SCENARIO is one of chain5, loss, long-partition, router-restart, mesh, loopback (the
baseline: swarm launch on loopback), or all (the default: every one). Outputs go to
DIR/<scenario>/ (run.mcap, logs/, analysis/, result.json). Exit 0 when every verdict holds,
1 when one does not, 2 on bad usage or when namespaces cannot be made here.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path

from swarm.lab import scenarios
from swarm.lab.netns import LabUnavailable

ROOT = Path(__file__).resolve().parents[1]
CHAIN5 = ROOT / "configs" / "chain5.toml"


def _figures(fig: dict, indent: str = "  ") -> list[str]:
    """The figures, one line each; the bulky ones (loops, exits, notes) left to result.json."""
    lines = []
    for key, value in fig.items():
        if key in ("loops", "exits", "notes", "recording_gaps", "commands"):
            continue
        if isinstance(value, dict) and all(isinstance(v, dict) for v in value.values()):
            lines.append(f"{indent}{key}:")
            lines += [f"{indent}  {k}: {json.dumps(v)}" for k, v in value.items()]
        else:
            lines.append(f"{indent}{key}: {json.dumps(value)}")
    return lines


def _print(result: scenarios.Result) -> None:
    load = ", ".join(f"{x:.2f}" for x in result.load)
    print(f"== {result.scenario}: {'PASS' if result.ok else 'FAIL'} in {result.wall_s:.0f} s "
          f"(load average {load}; outputs in {result.out})")
    for c in result.checks:
        print(f"  [{'ok' if c.ok else 'FAIL'}] {c.what}" + (f": {c.detail}" if c.detail else ""))
    print("\n".join(_figures(result.figures)))


def _terminate(signum: int, _frame: object) -> None:
    # SIGINT and SIGTERM alike: the lab's finally blocks stop the processes and delete the
    # namespaces on the way out.
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: list[str] | None = None) -> int:
    names = list(scenarios.SCENARIOS)
    p = argparse.ArgumentParser(prog="tools/netlab", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", nargs="*", default=["all"], help=f"{', '.join(names)} or all")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "netlab", metavar="DIR")
    p.add_argument("--insecure", action="store_true",
                   help="no credentials or access control (default: swarm secrets)")
    p.add_argument("--loss", type=float, default=0.2, metavar="P",
                   help="the loss scenario's probability (default 0.2)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--list", action="store_true", help="list the scenarios and exit")
    args = p.parse_args(argv)
    if args.list:
        print(scenarios.__doc__.split("\n\n", 2)[2].strip())
        return 0
    chosen = names if args.scenario == ["all"] else args.scenario
    unknown = [s for s in chosen if s not in names]
    if unknown:
        p.error(f"unknown scenario {unknown[0]!r}: choose from {', '.join(names)} or all")
    if not 0.0 <= args.loss <= 1.0:
        p.error(f"--loss must be in [0, 1], got {args.loss}")
    # Explicitly: a job started in the background of a script inherits SIGINT ignored.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _terminate)
    results = []
    try:
        for name in chosen:
            extra = {"p": args.loss} if name == "loss" else {}
            result = scenarios.SCENARIOS[name](CHAIN5, args.out / name,
                                               secure=not args.insecure, **extra)
            results.append(result)
            if not args.json:
                _print(result)
    except LabUnavailable as exc:
        print(f"tools/netlab: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tools/netlab: interrupted; the lab's namespaces are removed", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps([r.to_json() for r in results], indent=2))
    return 0 if all(r.ok for r in results) else 1


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
