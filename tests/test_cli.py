"""The ``swarm sim`` command end to end: output contract, determinism, bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import pytest

from swarm.cli import main
from tests.conftest import ROOT, run_swarm

GOOD = """
name = "t"
duration = 4.0
rate = 100.0
d = 0.1
seed = 3

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.5"
omega = "0.1*sin(t)"

[[robots]]
id = "r2"
pose = [-1.2, 0.1, 0.0]
[robots.follow]
scheme = "l-phi"
leader = "r1"
l = 1.0
phi = 3.0
[robots.observer]
kind = "ekf"
[robots.sensor]
range_noise_var = 0.01
"""


def write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_json_document_matches_schema_and_is_deterministic(tmp_path, metrics_schema):
    cfg = write(tmp_path, GOOD)
    a = run_swarm("sim", str(cfg), "--json")
    b = run_swarm("sim", str(cfg), "--json")
    assert a.returncode == 0, a.stderr
    doc = json.loads(a.stdout)
    jsonschema.validate(doc, metrics_schema)
    assert a.stdout == b.stdout  # same seed, same bytes
    c = run_swarm("sim", str(cfg), "--json", "--seed", "4")
    assert json.loads(c.stdout)["links"][0]["rms_tail"] != doc["links"][0]["rms_tail"]
    link = doc["links"][0]
    assert link["follower"] == "r2" and link["leaders"] == ["r1"] and link["scheme"] == "l-phi"
    assert link["est_rms_tail"] is not None


def test_out_writes_metrics_and_plots(tmp_path):
    out = tmp_path / "run"
    r = run_swarm("sim", str(ROOT / "configs/chain5.toml"), "--out", str(out), "--duration",
                  "5", "--quiet")
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "metrics.json").read_text())
    assert [k["follower"] for k in doc["links"]] == ["r2", "r3", "r4", "r5"]
    for name in ("overview.png", "trajectories.png", "errors.png", "inputs.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert "chain5" in r.stdout  # the summary table


BAD = {
    "unknown top-level key": ("colour = 'red'\n" + GOOD, "colour"),
    "unknown nested key": (GOOD.replace('omega = "0.1*sin(t)"', 'omega = "0"\nw = 1'),
                           "robots[0].leader.w"),
    "wrong type": (GOOD.replace("rate = 100.0", 'rate = "fast"'), "rate"),
    "missing leader field": (GOOD.replace('leader = "r1"\n', ""), "robots[1].follow"),
    "unknown leader": (GOOD.replace('leader = "r1"', 'leader = "r9"'), "robots[1].follow.leader"),
    "self leader": (GOOD.replace('leader = "r1"', 'leader = "r2"'), "robots[1].follow.leader"),
    "unsafe expression": (GOOD.replace('v = "0.5"', 'v = "__import__(\'os\').system(\'true\')"'),
                          "robots[0].leader.v"),
    "attribute expression": (GOOD.replace('v = "0.5"', 'v = "t.real"'), "robots[0].leader.v"),
    "malformed expression": (GOOD.replace('v = "0.5"', 'v = "sin("'), "robots[0].leader.v"),
    "zero rate": (GOOD.replace("rate = 100.0", "rate = 0.0"), "rate"),
    "negative d": (GOOD.replace("d = 0.1", "d = -0.1"), "d"),
    "nan pose": (GOOD.replace("pose = [-1.2, 0.1, 0.0]", "pose = [nan, 0.1, 0.0]"),
                 "robots[1].pose"),
    "toml syntax": (GOOD.replace("rate = 100.0", "rate = = 1"), "line"),
}


def in_process(capsys, *args: str) -> tuple[int, str, str]:
    """Run ``swarm`` in this process: exit code, stdout, stderr."""
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_config_exits_2_with_one_line_naming_file_and_key(tmp_path, capsys, case):
    text, key = BAD[case]
    cfg = write(tmp_path, text, name="bad.toml")
    code, out, err = in_process(capsys, "sim", str(cfg), "--json")
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "bad.toml" in lines[0] and key in lines[0], lines[0]


def test_bad_config_from_a_real_process(tmp_path):
    cfg = write(tmp_path, BAD["unsafe expression"][0], name="bad.toml")
    r = run_swarm("sim", str(cfg))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "bad.toml" in r.stderr and "robots[0].leader.v" in r.stderr


def test_cycle_in_follow_graph(tmp_path, capsys):
    text = GOOD.replace('[robots.leader]\nv = "0.5"\nomega = "0.1*sin(t)"',
                        '[robots.follow]\nscheme = "l-phi"\nleader = "r2"\nl = 1.0\nphi = 3.0')
    code, _, err = in_process(capsys, "sim", str(write(tmp_path, text, "cyc.toml")))
    assert code == 2
    assert "cyc.toml" in err and "cycle" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("args", [["sim"], ["sim", "nope.toml"], ["frobnicate"],
                                  ["sim", "configs/chain5.toml", "--rate", "-5"]])
def test_bad_usage_exits_2_with_one_line(capsys, args):
    code, _, err = in_process(capsys, *args)
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err


def test_diverged_run_still_gives_valid_finite_json_and_exits_1(tmp_path, metrics_schema):
    # The paper's law at 50 Hz leaves its region of attraction on Exp 2 (docs/reproduction.md).
    r = run_swarm("sim", str(ROOT / "configs/paper/exp2.toml"), "--json", "--rate", "50")
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines()[-1] == "swarm sim: paper-exp2 diverged"
    doc = json.loads(r.stdout)
    jsonschema.validate(doc, metrics_schema)
    assert doc["diverged"] is True
    link = doc["links"][0]
    assert link["settle_time"] is None
    assert all(math.isfinite(x) for x in link["rms_tail"] + link["max_abs"] + link["final"])


def test_diverged_run_with_out_still_writes_everything_and_exits_1(tmp_path):
    out = tmp_path / "run"
    r = run_swarm("sim", str(ROOT / "configs/paper/exp2.toml"), "--rate", "50", "--quiet",
                  "--out", str(out))
    assert r.returncode == 1, r.stderr
    assert json.loads((out / "metrics.json").read_text())["diverged"] is True
    assert (out / "run.mcap").stat().st_size > 0 and (out / "errors.png").exists()
    assert "DIVERGED" in r.stdout


@pytest.mark.parametrize("where", ["file", "/proc/swarm-x", "/dev/null/x"])
def test_out_that_cannot_be_a_directory_is_one_line_and_exit_2(tmp_path, where):
    if where == "file":
        where = str(tmp_path / "a-file")
        Path(where).write_text("")
    cfg = write(tmp_path, GOOD)
    for command in (["sim", str(cfg), "--quiet"], ["launch", str(cfg), "--no-live"]):
        r = run_swarm(*command, "--out", where, timeout=60)
        assert r.returncode == 2, (command, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and f"--out {where}" in lines[0], r.stderr
        assert "Traceback" not in r.stderr and r.stdout == ""


def test_sim_out_says_where_it_wrote(tmp_path):
    out = tmp_path / "run"
    r = run_swarm("sim", str(write(tmp_path, GOOD)), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert f"swarm sim: wrote {out}/: run.mcap, metrics.json, plots" in r.stderr


def test_the_table_fits_80_columns_through_a_pipe():
    # run_swarm reads stdout through a pipe: no terminal, so rich assumes 80 columns.
    for args in (["configs/chain5.toml", "--duration", "3"],
                 ["configs/paper/exp3.toml", "--duration", "3"],  # estimates, not settled
                 ["configs/paper/exp2.toml", "--rate", "50"]):  # diverged: large errors
        r = run_swarm("sim", *args, "--quiet")
        lines = r.stdout.splitlines()
        assert max(len(line) for line in lines) <= 80, r.stdout
        rows = [line for line in lines if "<-" in line]
        # One line per link: no cell wrapped onto a second line, none cut short.
        assert len(rows) == (4 if "chain5" in args[0] else 1), r.stdout
        assert all("…" not in line for line in lines), r.stdout


def test_sim_and_analyze_load_neither_zenoh_nor_scipy(tmp_path):
    # An IOL/linearized run needs neither: importing scipy costs a process about 0.2 s, and
    # `swarm sim` has no use for Zenoh, not even to build its parser.
    import subprocess
    import sys

    out = tmp_path / "o"
    probe = (
        "import sys\n"
        "from swarm.cli import main\n"
        "code = main(sys.argv[1:])\n"
        "heavy = sorted(m for m in ('zenoh', 'scipy') if m in sys.modules)\n"
        "sys.stderr.write(f'HEAVY={heavy}\\n')\n"
        "raise SystemExit(code)\n"
    )
    runs = [["sim", str(ROOT / "configs" / "paper" / "exp1.toml"), "--duration", "0.5",
             "--out", str(out)],
            ["analyze", str(out / "run.mcap"), "--json"]]
    for args in runs:
        res = subprocess.run([sys.executable, "-c", probe, *args], capture_output=True,
                             text=True, cwd=ROOT, timeout=120)
        assert res.returncode == 0, res.stderr
        assert "HEAVY=[]" in res.stderr, (args[0], res.stderr[-300:])
