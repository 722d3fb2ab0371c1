"""The recorder under a flood on one robot's key: the share of each robot's ticks recorded.

Runs the scenario of ``tools/_flood.py`` (a three-robot chain, its recorder, and a client
with r2's credentials publishing copies of r2's state as fast as it can) and prints the flood's
rate, each robot's recorded share of its states and telemetry, the holes in them and what
``swarm analyze`` notes. Usage: ``python tools/bench_flood.py [seconds [router limit in
Hz (0: none)]] [--baseline] [--smoke]`` (15 s and no router limit by default; ``--baseline``:
the same run without the flood; ``--smoke``: a 1 s flood, to check that the tool runs).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from _flood import run_flood, shares  # tools/, the script's own directory

from swarm.analysis.analyze import analyze
from swarm.record.reader import read_run

SMOKE_SECONDS = 1.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seconds", nargs="?", type=float, default=15.0, help="flood, s")
    ap.add_argument("limit", nargs="?", type=float, default=0.0,
                    help="the router's per-client limit, Hz (0: none)")
    ap.add_argument("--baseline", action="store_true", help="the same run without the flood")
    ap.add_argument("--smoke", action="store_true",
                    help=f"a {SMOKE_SECONDS:g} s flood: checks that the tool runs")
    args = ap.parse_args()
    seconds = SMOKE_SECONDS if args.smoke else args.seconds
    if seconds <= 0:
        ap.error(f"seconds must be positive, not {seconds:g}")
    limit = args.limit if args.limit > 0 else None
    with tempfile.TemporaryDirectory() as tmp:
        flood = run_flood(Path(tmp), seconds, limit=limit, flood=not args.baseline)
        print(f"flood: {flood.sent:,} payloads in {seconds:g} s "
              f"({flood.sent / seconds:,.0f} a second); exit codes {flood.codes}")
        for rid, s in sorted(shares(read_run(flood.path)).items()):
            print(f"{rid}: states {100 * s.get('states', 0):.2f} %, telemetry "
                  f"{100 * s.get('telemetry', 0):.2f} % of its ticks recorded")
        for note in analyze(flood.path).notes:
            print(f"note: {note}")
        print(flood.logs["recorder"].strip().splitlines()[-1])


if __name__ == "__main__":
    main()
