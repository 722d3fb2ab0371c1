"""Wait (at most ``--within`` s) until this machine is quiet: less than ``--busy`` of its CPU
time in use over one second, after ``sync`` has written back the dirty pages.

tools/test runs it between its parallel run and the serial tests, whose real-time figures
(loop rates under a flood, missed ticks) must not be measured against what the parallel run
left behind: write-back of the recordings it wrote, containers being cleaned up. It says what
it saw, so that a serial test that fails in CI can be read against it. Linux (/proc/stat).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from _proc import jiffies  # tools/, the script's own directory


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--busy", type=float, default=0.15, help="share of CPU time (0-1)")
    ap.add_argument("--within", type=float, default=20.0, help="longest wait, s")
    ap.add_argument("--expect", type=int, default=0, metavar="N",
                    help="CPU-bound processes meant to run beside the tests (tools/test "
                         "--under-load): their share of the CPUs does not count as busy")
    args = ap.parse_args()
    limit = args.busy + args.expect / (os.cpu_count() or 1)
    t0 = time.monotonic()
    os.sync()
    while True:
        idle0, total0 = jiffies()
        time.sleep(1.0)
        idle1, total1 = jiffies()
        busy = 1.0 - (idle1 - idle0) / max(total1 - total0, 1)
        if busy < limit or time.monotonic() - t0 >= args.within:
            break
    load = os.getloadavg()[0]
    meant = f"; {args.expect} CPU-bound processes meant to run" if args.expect else ""
    sys.stderr.write(f"settle: {busy:.0%} of the CPUs busy after {time.monotonic() - t0:.1f} s "
                     f"(load average {load:.2f}{meant})\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
