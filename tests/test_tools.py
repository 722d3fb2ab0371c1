"""The benchmark tools run: each script's ``--smoke`` mode (tiny sizes) as a user runs it, in
a fresh interpreter, checked for its exit status and for the tables and figure lines it prints
(their headers and labels, never the values, which depend on the machine and its load). Bad
input gets a one-line error. And the tools share their pieces through public names only."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

TOOLS = ROOT / "tools"
# A bound that only catches a hung tool: the smoke runs take seconds to a minute or two on a
# busy two-core machine (bench_net's, the longest, launches eight formations).
TIMEOUT = 900


def run_tool(*args: str) -> subprocess.CompletedProcess:
    """``tools/<args>`` from the checkout, as a user runs it (``.py`` scripts by this venv's
    Python), with tables wide enough not to fold their headers."""
    cmd = [sys.executable, str(TOOLS / args[0])] if args[0].endswith(".py") else \
        [str(TOOLS / args[0])]
    env = dict(os.environ, COLUMNS="400", MPLBACKEND="Agg", SWARM_VENV=str(Path(sys.prefix)))
    return subprocess.run([*cmd, *args[1:]], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=TIMEOUT)


def assert_prints(r: subprocess.CompletedProcess, *expected: str) -> None:
    assert r.returncode == 0, f"exit {r.returncode}; stderr ends:\n{r.stderr[-3000:]}"
    missing = [e for e in expected if e not in r.stdout]
    assert not missing, f"not printed: {missing}; stdout:\n{r.stdout[-3000:]}"


SIM = ("swarm simulator speed (best of 1)", "robot-steps/s", "x real time",
       "chain of 3 (iol, l-l), 100 Hz, 6 s", "exp3, iol + ekf", "peak resident memory:")
BATCH = ("Batch engine against the reference engine", "reference M steps/s", "batch M steps/s",
         "Exp 2, IOL", "triangle_strip(10)", "Monte Carlo over seeds", "median tail RMS (m, rad)",
         "load average")
SWEEP = ("4 seeds:", "M robot-steps", "M steps/s best", "engine: one batch, here",
         "swarm sweep --workers 1", "median wall (s):")


@pytest.mark.slow
def test_bench_sim_smoke():
    assert_prints(run_tool("bench_sim.py", "--smoke"), *SIM)


@pytest.mark.slow
def test_bench_batch_smoke():
    assert_prints(run_tool("bench_batch.py", "--smoke"), *BATCH)


def test_bench_sweep_smoke():
    assert_prints(run_tool("bench_sweep.py", "--smoke"), *SWEEP)


@pytest.mark.slow
def test_tools_bench_passes_smoke_to_all_three():
    assert_prints(run_tool("bench", "--smoke"), *SIM, *BATCH, *SWEEP)


@pytest.mark.slow
def test_bench_analyze_smoke():
    assert_prints(run_tool("bench_analyze.py", "--smoke"), "recorded chain3: 3 robots, 2 s",
                  "analyze, metrics and link statistics:", "analyze, with plots and report.md:",
                  "msg/s", "x real time")


@pytest.mark.slow
def test_bench_analyze_memory_smoke():
    assert_prints(run_tool("bench_analyze_memory.py", "--smoke"), "recording run.mcap:",
                  "messages, 5 s", "after ", "peak RSS", "msg/s", "(exit 0;")


# A flood of a second, beside the other tests (which stand a busy machine); it asserts no
# real-time figure, so unlike tests/test_recorder_flood.py it need not run alone.
@pytest.mark.slow
def test_bench_flood_smoke():
    assert_prints(run_tool("bench_flood.py", "--smoke"), "flood:", "payloads in 1 s",
                  "r1: states", "r2: states", "r3: states", "% of its ticks recorded")


NET = {
    "latency": ("End-to-end state latency", "bare zenoh-python ping", "Ours / bare ping",
                "subscriber's / bare", "Age of r1's data at r2's use", "Target: age p50"),
    "chain10": ("3-robot chain (bench-chain3: triangle_strip(3)", "CPU % of a core",
                "all robots", "recorder", "launcher (router, this process)", "formation:"),
    "impaired": ("follower link latency 0.1 s, loss 0.2", "predict = true",
                 "simulator, same link", "ratio off / on", "targets:"),
    "agreement": ("swarm launch vs swarm sim", "settle launch (s)",
                  "age of leader data at use, down the chain"),
    "security": ("Leader -> follower latency by security setup", "tls: leader stamp -> follower",
                 "Cost of security", "converged (settled) per run"),
}


@pytest.mark.slow
@pytest.mark.parametrize("part", list(NET))
def test_bench_net_smoke(part, tmp_path):
    r = run_tool("bench_net.py", "--smoke", "--part", part, "--out", str(tmp_path))
    assert_prints(r, f"part 1/1: {part}", *NET[part])
    assert "failed" not in r.stdout
    assert (tmp_path / part).is_dir()


@pytest.mark.slow
@pytest.mark.parametrize(("part", "expected"), [
    ("scale", ("Deadlines: triangle_strip(n) at 100 Hz for 3 s", "missed %", "slowest Hz",
               "Cost: % of a core", "robot CPU % (mean, max)", "missed outside stops")),
    ("soak", ("chain5 for 0.05 min (samples every 1 s", "growth MiB/h", "recorder",
              "launcher (router)", "missed slots in all:")),
])
def test_bench_scale_smoke(part, expected, tmp_path):
    r = run_tool("bench_scale.py", "--smoke", "--part", part, "--out", str(tmp_path))
    assert_prints(r, *expected)


def test_settle_reports_what_it_saw():
    r = run_tool("settle.py", "--within", "0")
    assert r.returncode == 0, r.stderr
    assert "of the CPUs busy after" in r.stderr and "load average" in r.stderr, r.stderr


@pytest.mark.parametrize(("args", "error"), [
    (("bench_scale.py", "--robots", "10,x"), "not comma-separated integers: '10,x'"),
    (("bench_scale.py", "--robots", "2"), "a triangle strip needs 3 robots or more"),
    (("bench_sim.py", "--robots", "2"), "--robots must be 3 or more"),
    (("bench_analyze.py", "--duration", "0"), "--duration positive"),
    (("bench_analyze_memory.py", "--recording", "nowhere.mcap"), "no such file: nowhere.mcap"),
    (("bench_sweep.py", "--workers", "one"), "not comma-separated integers: 'one'"),
    (("bench_batch.py", "--quick", "--smoke"), "not allowed with argument"),
    (("bench_flood.py", "0"), "seconds must be positive, not 0"),
])
def test_bad_input_gets_a_one_line_error(args, error):
    r = run_tool(*args)
    assert r.returncode == 2, (r.returncode, r.stderr)
    last = r.stderr.strip().splitlines()[-1]
    assert error in last and "Traceback" not in r.stderr, r.stderr


def _imports(path: Path) -> list[tuple[str, str]]:
    """``(module, name)`` of every ``from module import name`` and ``import module`` in
    ``path`` (name empty for the latter)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module:
            out += [(node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, "") for a in node.names]
    return out


TOOL_MODULES = {p.stem for p in TOOLS.glob("*.py")}


@pytest.mark.parametrize("path", sorted(TOOLS.glob("*.py")) + sorted(
    (ROOT / "tests").glob("*.py")), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_tools_share_their_pieces_publicly(path):
    """A tool imports no test module, no other benchmark script (what two share lives in a
    tools/_*.py module), and no private name of a tool; nor does a test."""
    bad = []
    for module, name in _imports(path):
        top = module.split(".")[0]
        if path.parent == TOOLS and top == "tests":
            bad.append(f"{module} (a tool imports a test module)")
        elif path.parent == TOOLS and top in TOOL_MODULES and top.startswith("bench_"):
            bad.append(f"{module} (a benchmark script: share through a tools/_*.py module)")
        elif top in TOOL_MODULES and name.startswith("_"):
            bad.append(f"{module}.{name} (private)")
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"
