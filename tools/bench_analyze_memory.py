"""Benchmark: peak memory and speed of ``swarm analyze`` on a 10-minute, 5-robot recording.

Records ``configs/chain5.toml`` for 600 s at 100 Hz with the simulator (``swarm sim --out``:
states, telemetry and Foxglove channels, like a distributed run), then runs ``swarm analyze
--json`` on it in a fresh interpreter and reports that process's peak RSS
(``getrusage(RUSAGE_CHILDREN).ru_maxrss``, measured from a separate parent per run so runs do
not mask each other), wall time and messages per second, with the machine's load average.
``--old DIR`` measures another checkout too (``git worktree add /tmp/old REV``), for a
before/after figure. Asserts nothing.

``--smoke``: a 5 s recording (checks that the tool runs; its figures mean nothing).

Usage: .venv/bin/python tools/bench_analyze_memory.py [--recording RUN.mcap] [--old DIR]
[--duration S] [--smoke]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import _report  # tools/, the script's own directory
from mcap.reader import make_reader

ROOT = Path(__file__).resolve().parents[1]

# Runs one `swarm analyze` as its child and reports the child's peak RSS and wall time.
PROBE = """
import json, os, resource, subprocess, sys, time
root, path = sys.argv[1], sys.argv[2]
t0 = time.perf_counter()
r = subprocess.run([sys.executable, "-m", "swarm", "analyze", path, "--json", "--quiet"],
                   cwd=root, env=dict(os.environ, PYTHONPATH=root), capture_output=True)
print(json.dumps({"rc": r.returncode, "wall": time.perf_counter() - t0,
                  "rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))
"""


def measure(root: Path, path: Path) -> dict:
    """Peak RSS (MB), wall time (s) and exit code of ``swarm analyze`` from checkout ``root``."""
    out = subprocess.run([sys.executable, "-c", PROBE, str(root), str(path)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recording", type=Path, help="analyse this file instead of recording one")
    ap.add_argument("--old", type=Path, help="another checkout to measure (before)")
    ap.add_argument("--duration", type=float, default=600.0, help="s recorded (default 600)")
    ap.add_argument("--smoke", action="store_true",
                    help="a 5 s recording: checks that the tool runs")
    args = ap.parse_args()
    if args.smoke:
        args.duration = 5.0
    if args.duration <= 0:
        ap.error(f"--duration must be positive, not {args.duration:g}")
    if args.recording is not None and not args.recording.is_file():
        ap.error(f"--recording: no such file: {args.recording}")
    with tempfile.TemporaryDirectory() as tmp:
        path = args.recording
        if path is None:
            path = Path(tmp) / "run.mcap"
            subprocess.run([sys.executable, "-m", "swarm", "sim", str(ROOT / "configs" /
                            "chain5.toml"), "--duration", str(args.duration), "--out", tmp,
                            "--quiet"], cwd=ROOT, check=True, capture_output=True,
                           env=dict(os.environ, PYTHONPATH=str(ROOT)))
        with open(path, "rb") as f:
            stats = make_reader(f).get_summary().statistics
        n = stats.message_count
        print(f"recording {path.name}: {path.stat().st_size / 1e6:.1f} MB, {n:,} messages, "
              f"{(stats.message_end_time - stats.message_start_time) / 1e9:.0f} s")
        for label, root in (("before", args.old), ("after", ROOT)):
            if root is None:
                continue
            load = _report.load()
            m = measure(root, path)
            print(f"{label:6s} ({root}): peak RSS {m['rss_mb']:.0f} MB, {m['wall']:.2f} s = "
                  f"{n / m['wall']:,.0f} msg/s (exit {m['rc']}; load average {load} on "
                  f"{os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
