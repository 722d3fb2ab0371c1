"""``swarm sweep``: axes and config paths, the sweep document, outputs, determinism, Dask."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import jsonschema
import numpy as np
import pytest

from swarm import config as cfg
from swarm.analysis.sweepreport import _rms_scale, rms_scales
from swarm.rundata.outcome import kept, worst_rms_tail
from swarm.sim import sweep
from swarm.sim.execute import chunk_size, plan_tasks
from swarm.sim.grid import Axis, GridError, make_grid, parse_axis, parse_values, with_values
from tests.conftest import ROOT
from tests.test_batch import assert_same
from tests.test_cli import in_process

EXP2 = ROOT / "configs" / "paper" / "exp2.toml"
EXP3 = ROOT / "configs" / "paper" / "exp3-ekf.toml"  # noisy range: seeds differ
SHORT = "duration=3"


def sweep_json(capsys, *args: str) -> dict:
    code, out, err = in_process(capsys, "sweep", *args, "--json")
    assert code == 0, err
    return json.loads(out)


# ---- PATH=VALUES ------------------------------------------------------------------------------


@pytest.mark.parametrize("text, values", [
    ("0,0.05,0.1", (0, 0.05, 0.1)),
    ("50,100", (50, 100)),
    ("0:0.2:9", (0.0, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2)),
    ("50:200:4", (50, 100, 150, 200)),
    ("1:2:3", (1.0, 1.5, 2.0)),
    ("-1:1:1", (-1,)),
    ("iol,lqr", ("iol", "lqr")),
    ("[2, 2],[4,4]", ([2, 2], [4, 4])),
    ("true,false", (True, False)),
    ("max(0.2, t),1", ("max(0.2, t)", 1)),
    ('"0",0', ("0", 0)),
])
def test_values_are_lists_or_ranges_and_ints_stay_ints(text, values):
    got = parse_values(text)
    assert got == values
    assert [type(v) for v in got] == [type(v) for v in values]


@pytest.mark.parametrize("text, words", [
    ("rate", ["PATH=VALUES"]),
    ("=1,2", ["PATH=VALUES"]),
    ("robots..link=1", ["empty key"]),
    ("seed=1,2", ["seed", "--seeds"]),
    ("rate=1,,2", ["rate", "empty value"]),
    ("rate=50,50", ["rate", "twice"]),
    ("rate=0:1:0", ["rate", "count"]),
    ("rate=a:1:3", ["rate", "start and stop"]),
])
def test_bad_axes_name_the_path_or_the_problem(text, words):
    with pytest.raises(GridError) as err:
        parse_axis(text)
    assert all(w in str(err.value) for w in words), str(err.value)


# ---- setting paths --------------------------------------------------------------------------


def test_setting_nested_paths_and_creating_a_missing_table():
    base = cfg.load_config(EXP2)
    assert base.robot("r2").link.burst is None
    c = with_values(base, {"rate": 100, "robots.r2.link.latency": 0.05,
                           "robots.r2.link.burst.p_gb": 0.1, "robots.r2.link.burst.p_bg": 0.5,
                           "robots.r2.pose.1": 0.5})
    r2 = c.robot("r2")
    assert c.rate == 100.0 and r2.link.latency == 0.05 and r2.pose[1] == 0.5
    assert r2.link.burst == cfg.GilbertElliott(p_gb=0.1, p_bg=0.5)
    assert base.rate == 1000.0  # the config given is left alone


def test_another_kind_starts_from_its_own_defaults():
    base = cfg.load_config(EXP2)  # linearized, a = 12
    assert with_values(base, {"robots.r2.controller.kind": "iol"}).robot("r2").controller == \
        cfg.IOL()
    same = with_values(base, {"robots.r2.controller.kind": "linearized"})
    assert same.robot("r2").controller == cfg.Linearized(a=12.0)
    lqr = with_values(base, {"robots.r2.controller.kind": "lqr", "robots.r2.controller.q": [9, 9]})
    assert lqr.robot("r2").controller == cfg.LQR(q=(9.0, 9.0))


@pytest.mark.parametrize("params, words", [
    ({"robots.r9.link.latency": 0.1}, ["robots.r9", "no robot 'r9'", "r1, r2"]),
    ({"robots.r2.link.latncy": 0.1}, ["latncy", "did you mean 'latency'"]),
    ({"raet": 100}, ["raet", "did you mean 'rate'"]),
    ({"robots.r2.link.loss": 1.5}, ["robots.r2.link.loss=1.5", "link.loss", "1.5"]),
    ({"robots.r2.controller.kind": "pid"}, ["pid", "'iol'"]),
    ({"robots.r1.link.latency": 0.1}, ["robots.r1.link.latency", "follower setting"]),
    ({"rate.x": 1}, ["rate.x", "not a table"]),
    ({"robots.r2": 1}, ["robots.r2", "robot"]),
    ({"robots.r2.pose.3": 1.0}, ["robots.r2.pose.3", "index"]),
    ({"rate": "fast"}, ["rate=fast", "expected float"]),
])
def test_bad_paths_and_values_are_named(params, words):
    with pytest.raises(GridError) as err:
        with_values(cfg.load_config(EXP2), params)
    assert all(w in str(err.value) for w in words), str(err.value)


def test_grid_order_is_the_product_last_axis_fastest():
    grid = make_grid(cfg.load_config(EXP2), [Axis("rate", (50, 100)),
                                             Axis("robots.r2.controller.kind", ("iol", "lqr"))])
    assert [tuple(c.values()) for c in grid.cells] == [(50, "iol"), (50, "lqr"), (100, "iol"),
                                                       (100, "lqr")]
    assert [c.rate for c in grid.configs] == [50, 50, 100, 100]


# ---- the CLI's errors -----------------------------------------------------------------------


@pytest.mark.parametrize("args, words", [
    (["--set", "robots.r9.link.latency=0,0.1"], ["robots.r9"]),
    (["--set", "rate=100,200,-5"], ["rate=-5"]),  # the last cell: refused before any run
    (["--set", "robots.r2.link.latncy=0"], ["latncy", "latency"]),
    (["--set", "rate=50", "--set", "rate=100"], ["rate", "twice"]),
    (["--set", "rate"], ["PATH=VALUES"]),
    (["--seeds", "0"], ["--seeds"]),
    (["--workers", "0"], ["--workers"]),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], ["--scheduler"]),
    (["--scheduler", "nonsense://x"], ["nonsense://x"]),
])
def test_bad_usage_exits_2_before_any_run_naming_the_problem(capsys, monkeypatch, args, words):
    def no_run(*a, **k):
        raise AssertionError("a run was started")

    monkeypatch.setattr(sweep, "execute", no_run)
    code, out, err = in_process(capsys, "sweep", str(EXP2), *args)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), err


def test_a_bad_config_exits_2(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n')
    code, _, err = in_process(capsys, "sweep", str(bad), "--set", "rate=1,2")
    assert code == 2 and "bad.toml" in err


# ---- the sweep document ---------------------------------------------------------------------


def test_document_shape_and_order(capsys, metrics_schema):
    doc = sweep_json(capsys, str(EXP3), "--set", SHORT, "--set", "robots.r2.link.latency=0,0.05",
                     "--seeds", "3", "--workers", "1")
    assert set(doc) == {"runs", "cells"}
    assert [(r["params"]["robots.r2.link.latency"], r["seed"]) for r in doc["runs"]] == \
        [(0, 0), (0, 1), (0, 2), (0.05, 0), (0.05, 1), (0.05, 2)]
    for r in doc["runs"]:
        assert set(r) == {"params", "seed", "metrics"}
        jsonschema.validate(r["metrics"], metrics_schema)
    assert len(doc["cells"]) == 2
    for c in doc["cells"]:
        assert set(c) == {"params", "runs", "kept", "rms_tail_median", "rms_tail_p90"}
        assert c["runs"] == 3 and 0 <= c["kept"] <= 3
        assert all(m <= p for m, p in zip(c["rms_tail_median"], c["rms_tail_p90"], strict=True))
    # noise drawn from the seed: the seeds of a cell are different runs
    assert len({json.dumps(r["metrics"]) for r in doc["runs"][:3]}) == 3


def test_a_run_equals_swarm_sim_with_those_values_and_that_seed(capsys, tmp_path):
    doc = sweep_json(capsys, str(EXP3), "--set", SHORT, "--set", "robots.r2.link.latency=0.05",
                     "--set", "robots.r2.controller.kind=iol,lqr", "--seeds", "2",
                     "--workers", "1")
    run = doc["runs"][3]  # lqr, the second seed
    assert run["params"]["robots.r2.controller.kind"] == "lqr" and run["seed"] == 1
    # The same config written by other means: swarm sim of it must give the same document
    # (swarm sim runs the reference engine, the sweep the batch engine: equal to rounding).
    base = cfg.load_config(EXP3)
    c = cfg.with_robot(base, "r2", link=cfg.Link(latency=0.05), controller=cfg.LQR())
    path = tmp_path / "one.toml"
    path.write_text(cfg.dumps(c))
    code, out, err = in_process(capsys, "sim", str(path), "--json", "--duration", "3",
                                "--seed", "1")
    assert code == 0, err
    assert_same(json.loads(out), run["metrics"])


def test_a_sweep_without_axes_is_one_cell_of_seeds(capsys):
    doc = sweep_json(capsys, str(EXP3), "--set", SHORT, "--seeds", "2", "--workers", "1")
    assert [r["seed"] for r in doc["runs"]] == [0, 1] and len(doc["cells"]) == 1


def _doc(diverged: bool, links: list[tuple[float | None, list[float]]]) -> dict:
    return {"diverged": diverged, "links": [{"settle_time": s, "rms_tail": rms}
                                            for s, rms in links]}


def test_kept_and_the_worst_link_of_a_run():
    assert kept(_doc(False, [(1.0, [0, 0]), (2.0, [0, 0])]))
    assert not kept(_doc(False, [(1.0, [0, 0]), (None, [0, 0])]))  # every link settles
    assert not kept(_doc(True, [(1.0, [0, 0])]))
    assert worst_rms_tail(_doc(False, [(1.0, [0.1, 0.5]), (1.0, [0.3, 0.2])])) == [0.3, 0.5]


def test_cell_statistics_over_runs():
    docs = [_doc(False, [(1.0, [x, 10 * x])]) for x in (0.1, 0.2, 0.3, 0.4)]
    docs.append(_doc(True, [(None, [5.0, 50.0])]))  # a diverged run counts in the spread
    c = sweep.cell({"rate": 1}, docs)
    assert c["runs"] == 5 and c["kept"] == 4
    assert c["rms_tail_median"] == pytest.approx([0.3, 3.0])
    assert c["rms_tail_p90"] == pytest.approx([0.4 + 0.6 * 4.6, 4.0 + 0.6 * 46.0])


def fake_engine(configs):
    """An engine that is not the simulator: the sweep must not care."""
    return [{"name": c.name, "duration": c.duration, "diverged": c.rate > 150,
             "links": [{"follower": "r2", "settle_time": 1.0, "rms_tail": [c.seed, c.rate]}]}
            for c in configs]


def test_the_engine_is_one_function_and_chunking_does_not_change_the_result():
    plan = sweep.plan(cfg.load_config(EXP2), [parse_axis("rate=100,200")], n_seeds=3)
    done: list[int] = []
    a = sweep.run_sweep(plan, engine=fake_engine, workers=1, chunk=1, on_done=done.append)
    b = sweep.run_sweep(plan, engine=fake_engine, workers=1, chunk=4)
    assert a == b and sum(done) == 6 and done == [1] * 6
    assert [c["kept"] for c in a["cells"]] == [3, 0]
    assert a["cells"][1]["rms_tail_median"] == [1.0, 200.0]



def test_tasks_hold_one_structure_each_and_the_dearest_start_first():
    exp3 = cfg.load_config(EXP3)
    lqr = cfg.with_robot(exp3, "r2", controller=cfg.LQR())
    iol = cfg.with_robot(exp3, "r2", controller=cfg.IOL())
    lu = cfg.with_robot(iol, "r2", observer=cfg.Luenberger())
    kinds = [iol, lu, lqr, cfg.with_robot(lqr, "r2", observer=cfg.Luenberger())]
    # Interleaved, so that consecutive runs are never of one structure.
    configs = [cfg.with_overrides(kinds[i % 4], seed=i) for i in range(400)]
    tasks = plan_tasks(configs, slots=2)
    assert sorted(i for t in tasks for i in t) == list(range(400))
    # Two structures or more per slot: one whole structure a task, the LQR's first.
    assert [len(t) for t in tasks] == [100] * 4
    assert [t[0] % 4 for t in tasks] == [3, 2, 1, 0]
    assert all(len({i % 4 for i in t}) == 1 for t in tasks)
    # Fewer: each structure spread evenly over the slots, none mixing two.
    two = [cfg.with_overrides(kinds[i % 2], seed=i) for i in range(200)]
    tasks = plan_tasks(two, slots=2)
    assert all(len({two[i].robot("r2").observer is None for i in t}) == 1 for t in tasks)
    assert sorted(i for t in tasks for i in t) == list(range(200))
    assert [len(t) for t in tasks] == [50] * 4
    # On a cluster, up to per_slot tasks a slot, none much under BATCH_MIN runs.
    assert chunk_size(300, 2, 4) == 38 and chunk_size(100, 2, 4) == 50  # 100 // 32: 2 tasks
    assert chunk_size(40, 2, 4) == 20 and chunk_size(300, 2) == 150
    four = [cfg.with_overrides(kinds[i % 2], seed=i) for i in range(600)]
    assert sorted(len(t) for t in plan_tasks(four, slots=2, per_slot=4)) == [37] * 8 + [38] * 8
    # A fixed chunk: consecutive runs in structure order.
    assert [len(t) for t in plan_tasks(configs, slots=2, chunk=150)] == [150, 150, 100]
    assert plan_tasks(configs, slots=2, chunk=0) == plan_tasks(configs, slots=2)
    with pytest.raises(ValueError, match="chunk"):
        plan_tasks(configs, slots=2, chunk=-1)
    assert plan_tasks([], slots=2) == []


@pytest.mark.parametrize("runs, slots", [(1000, 1), (1000, 2), (999, 2), (1000, 3), (5, 8)])
def test_one_config_with_many_seeds_is_one_batch_per_slot(runs, slots):
    exp2 = cfg.load_config(EXP2)
    tasks = plan_tasks([cfg.with_overrides(exp2, seed=s) for s in range(runs)], slots)
    assert len(tasks) == min(slots, runs)
    assert sorted(i for t in tasks for i in t) == list(range(runs))
    assert max(map(len, tasks)) - min(map(len, tasks)) <= 1 or runs < slots
    assert all(t == list(range(t[0], t[-1] + 1)) for t in tasks)  # consecutive seeds


# ---- progress and imports -------------------------------------------------------------------

LONG = [parse_axis(a) for a in ("robots.r2.controller.kind=iol", "rate=100", "duration=20")]


def test_progress_comes_from_inside_the_batches_in_process_and_from_workers():
    plan = sweep.plan(cfg.load_config(EXP2), LONG, n_seeds=16)
    one: list[int] = []
    alone = sweep.run_sweep(plan, workers=1, on_done=one.append)
    # One batch of 16 runs, reporting each 1 % of its steps: each whole run as it is done.
    assert len(plan_tasks(plan.configs(), 1)) == 1 and one == [1] * 16
    two: list[int] = []
    spread = sweep.run_sweep(plan, workers=2, on_done=two.append)
    # Two batches of 8 in two processes: more counts than batches, so most came from inside.
    assert len(plan_tasks(plan.configs(), 2)) == 2 and sum(two) == 16
    assert len(two) > 2 + 2 and min(two) >= 1
    assert spread == alone


IMPORTS = """
import sys
from swarm.cli import main
code = main(sys.argv[1:])
heavy = ("matplotlib", "distributed", "dask", "scipy", "filterpy", "zenoh", "mcap")
print(sorted({m.split(".")[0] for m in sys.modules if m.split(".")[0] in heavy}),
      any(m == "rich" or m.startswith("rich.") for m in sys.modules))
sys.exit(code)
"""


@pytest.mark.parametrize("flags, rich", [(["--json", "--quiet"], False), ([], True)])
def test_a_sweep_imports_no_plotting_cluster_or_network_library(tmp_path, flags, rich):
    r = subprocess.run([sys.executable, "-c", IMPORTS, "sweep", str(EXP2), "--set", "duration=1",
                        "--seeds", "4", "--workers", "1", *flags],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == f"[] {rich}"  # the table is printed with rich


# ---- outputs --------------------------------------------------------------------------------


def test_out_writes_csv_figures_and_report_for_a_2d_grid(capsys, tmp_path):
    out = tmp_path / "sw"
    code, stdout, err = in_process(capsys, "sweep", str(EXP3), "--set", SHORT,
                                   "--set", "rate=50,100", "--set",
                                   "robots.r2.controller.kind=iol,lqr,linearized",
                                   "--seeds", "2", "--workers", "1", "--out", str(out))
    assert code == 0, err
    assert {p.name for p in out.iterdir()} == {"sweep.json", "runs.csv", "cells.csv",
                                                "heatmap.png", "report.md"}
    doc = json.loads((out / "sweep.json").read_text())
    runs = list(csv.DictReader((out / "runs.csv").open()))
    cells = list(csv.DictReader((out / "cells.csv").open()))
    assert len(runs) == 12 and len(cells) == 6
    assert {"rate", "robots.r2.controller.kind", "seed", "diverged", "kept", "r2.settle_time",
            "r2.rms_tail_e0", "r2.rms_tail_e1", "r2.max_abs_e0", "r2.max_abs_e1"} <= set(runs[0])
    assert float(runs[0]["r2.rms_tail_e0"]) == doc["runs"][0]["metrics"]["links"][0]["rms_tail"][0]
    assert float(cells[5]["keep_fraction"]) == doc["cells"][5]["kept"] / 2
    report = (out / "report.md").read_text()
    assert "robots.r2.controller.kind" in report and "](heatmap.png)" in report
    assert "seeds 0..1" in report
    assert (out / "heatmap.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "kind" in stdout  # the cells table, without --json
    assert "wrote" in err


def test_three_axes_draw_one_heatmap_per_value_of_the_third_on_one_colour_scale(
        capsys, tmp_path):
    out = tmp_path / "sw"
    code, _, err = in_process(capsys, "sweep", str(EXP2), "--set", "duration=2",
                              "--set", "rate=100,200", "--set", "d=0.1,0.2",
                              "--set", "robots.r2.controller.a=2,8", "--quiet",
                              "--workers", "1", "--out", str(out))
    assert code == 0, err
    assert {p.name for p in out.glob("heatmap-*.png")} == {"heatmap-1.png", "heatmap-2.png"}
    doc = json.loads((out / "sweep.json").read_text())
    med = np.array([c["rms_tail_median"] for c in doc["cells"]])
    for j, scale in enumerate(rms_scales(doc)):  # every facet's colours span the whole sweep
        lo, hi = (scale["norm"].vmin, scale["norm"].vmax) if "norm" in scale else \
            (scale["vmin"], scale["vmax"])
        assert (lo, hi) == (med[:, j].min(), med[:, j].max())


def test_rms_colour_scale_is_log_over_a_decade_and_linear_within_one():
    log = _rms_scale(np.array([0.01, 0.5, np.nan]))["norm"]
    assert (log.vmin, log.vmax) == (0.01, 0.5)
    lin = _rms_scale(np.array([0.2, 0.5]))
    assert "norm" not in lin and (lin["vmin"], lin["vmax"]) == (0.2, 0.5)
    assert _rms_scale(np.array([np.nan])) == {"cmap": "viridis_r"}


def test_one_axis_draws_curves(capsys, tmp_path):
    out = tmp_path / "sw"
    code, _, err = in_process(capsys, "sweep", str(EXP2), "--set", "duration=2",
                              "--set", "rate=100,200,400", "--quiet", "--workers", "1",
                              "--out", str(out))
    assert code == 0, err
    assert (out / "curves.png").exists() and not (out / "heatmap.png").exists()


# ---- determinism and clusters ---------------------------------------------------------------

ARGS = [str(EXP3), "--set", SHORT, "--set", "robots.r2.link.loss=0,0.3", "--seeds", "3"]


@pytest.mark.slow
def test_same_document_on_one_and_two_workers(capsys):
    one = sweep_json(capsys, *ARGS, "--workers", "1")
    two = sweep_json(capsys, *ARGS, "--workers", "2")
    assert one == two


@pytest.mark.slow
def test_a_real_dask_cluster_gives_the_rows_of_the_local_run(capsys):
    distributed = pytest.importorskip("distributed")
    local = sweep_json(capsys, *ARGS, "--workers", "1")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        # as a user would: the command in its own process, the cluster's workers in theirs
        r = subprocess.run([sys.executable, "-m", "swarm", "sweep", *ARGS, "--json",
                            "--scheduler", cluster.scheduler_address],
                           capture_output=True, text=True, timeout=300, cwd=ROOT)
        assert r.returncode == 0, r.stderr
        assert len(cluster.scheduler_info["workers"]) == 2
    assert json.loads(r.stdout) == local


def test_an_unreachable_scheduler_exits_1(capsys, monkeypatch):
    monkeypatch.setattr("swarm.sim.execute.CONNECT_TIMEOUT", 0.5)
    code, out, err = in_process(capsys, "sweep", str(EXP2), "--set", "duration=1",
                                "--scheduler", "tcp://127.0.0.1:9", "--quiet")
    assert code == 1 and out == "" and "cannot connect" in err
