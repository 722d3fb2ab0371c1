"""The recorder under a flood on one robot's key: the share of each robot's ticks recorded.

Runs the scenario of :mod:`tests.flooding` (a three-robot chain, its recorder, and a client
with r2's credentials publishing copies of r2's state as fast as it can) and prints the flood's
rate, each robot's recorded share of its states and telemetry, the holes in them and what
``swarm analyze`` notes. Usage: ``python tools/bench_flood.py [seconds [router limit in
Hz (0: none)]] [--baseline]`` (15 s and no router limit by default; ``--baseline``: the same
run without the flood).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from swarm.analysis.analyze import analyze  # noqa: E402
from swarm.record.reader import read_run  # noqa: E402
from tests.flooding import run_flood, shares  # noqa: E402


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 15.0
    limit = float(sys.argv[2]) if len(sys.argv) > 2 and float(sys.argv[2]) > 0 else None
    baseline = "--baseline" in sys.argv
    with tempfile.TemporaryDirectory() as tmp:
        flood = run_flood(Path(tmp), seconds, limit=limit, flood=not baseline)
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
