"""The studies' computing functions (swarm.study) on small cases, with real simulator runs.

The whole reproduction, byte for byte, is tests/test_reproduce.py; here each function that
computes a result is checked on a few short runs, made in this process by the batch engine
(what the pool's workers run), against what a run made alone says.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm import config as cfg
from swarm.cli import main
from swarm.rundata.outcome import kept
from swarm.sim.batch import documents
from swarm.study import pinned
from swarm.study.failures import best_by_median_range, limit_verdicts, slow_observer_pole
from swarm.study.keepmaps import keep_maps, reach
from swarm.study.likeforlike import at_peak, common_peaks, like_for_like
from swarm.study.markdown import fmt, keep_map_lines, row
from swarm.study.mismatch import mismatch
from swarm.study.paper import base, controllers, variant
from swarm.study.runner import Runner, run_together

SHORT = 12.0  # s: Exp 2 at 100 Hz settles within it, so some cells keep and some do not


def inline(configs: list, label: str, fn=None) -> list:
    """A study's ``run``: the same results as the pool's, made here, one engine call."""
    return [fn(c) for c in configs] if fn is not None else documents(configs)


def short_exp2() -> cfg.Config:
    return variant(2, rate=100.0, duration=SHORT)


def test_slow_observer_pole_is_a_root_of_the_error_polynomial():
    s = slow_observer_pole(10.0, 0.5)
    assert s**2 - 10.0 * s + 2 * 0.5**2 == pytest.approx(0.0, abs=1e-12)
    assert s < 10.0 - s  # the slow one of the two
    assert slow_observer_pole(1.0, 1.0) == 0.5  # complex pair: its real part, h1 / 2
    assert slow_observer_pole(10.0, 0.0) == 0.0  # omega1 = 0: unobservable, no decay
    with pytest.raises(ValueError, match="h1: must be > 0"):
        slow_observer_pole(0.0, 0.5)


def test_reach_is_the_last_value_of_the_first_ok_run():
    assert reach((1.0, 2.0, 3.0), (True, True, False)) == 2.0
    assert reach((1.0, 2.0, 3.0), (True, False, True)) == 1.0
    assert reach((1.0, 2.0), (True, True)) == 2.0
    assert reach((1.0, 2.0), (False, True)) is None


def test_at_peak_interpolates_between_settled_points_only():
    peak = np.array([4.0, 1.0, 2.0])
    st = np.array([1.0, 4.0, np.nan])  # the gain at peak 2 did not settle
    assert at_peak(peak, st, 2.5) == pytest.approx(4.0 - 3.0 * 1.5 / 3.0)
    assert at_peak(peak, st, 0.5) is None and at_peak(peak, st, 5.0) is None


def test_common_peaks_lie_in_every_curve_or_are_none():
    curves = {"a": (np.array([1.0, 10.0]), np.zeros(2)), "b": (np.array([2.0, 50.0]), np.zeros(2))}
    peaks = common_peaks(curves)
    assert peaks[0] == pytest.approx(2.0) and peaks[-1] == pytest.approx(10.0)
    assert len(peaks) == 4 and peaks == sorted(peaks)
    assert common_peaks({"a": curves["a"], "c": (np.array([20.0, 30.0]), np.zeros(2))}) == []


def test_keep_maps_cells_are_the_runs_made_alone():
    c = short_exp2()
    ctrl = {"iol": cfg.IOL(k=(2.0, 2.0))}
    maps = keep_maps(c, ctrl, 1, inline, latencies=(0.0, 0.2), losses=(0.0, 0.5))
    assert set(maps) == {("iol", False), ("iol", True)}
    for (_, predict), m in maps.items():
        assert m.shape == (2, 2)
        for (i, j), value in np.ndenumerate(m):
            alone = cfg.with_robot(c, "r2", controller=ctrl["iol"], link=cfg.Link(
                latency=(0.0, 0.2)[i], loss=(0.0, 0.5)[j], predict=predict))
            assert value == float(kept(documents([alone])[0])), (predict, i, j)
    lines = keep_map_lines({("iol", False): np.ones((6, 5))}, "k.png")
    assert lines[0] == "![keep probability over latency and loss](figures/k.png)\n"
    assert lines[3] == "| iol | off | 200 ms | 0.5 | 30 of 30 |"


def test_like_for_like_settles_what_the_documents_say():
    c = cfg.with_overrides(base(1), duration=4.0, rate=200.0)
    laws = {"iol": cfg.IOL(k=(2.0, 2.0))}
    gains = {"iol gains": [cfg.IOL(k=(1.0, 1.0)), cfg.IOL(k=(4.0, 4.0))]}
    found = like_for_like(c, laws, gains, inline, omega_limits=(0.5, 40.0))
    docs = found.limited["iol"]
    assert len(docs) == 2
    for d, s in zip(docs, found.settle["iol"], strict=True):
        assert s == (None if d["diverged"] else d["links"][0]["settle_time"])
    peak, st = found.curves["iol gains"]
    assert peak.shape == st.shape == (2,)
    assert peak[1] > peak[0] > 0  # a higher gain turns harder


def test_mismatch_cells_summarise_their_seeds():
    c = short_exp2()
    table = mismatch(c, {"none": cfg.NoObserver()}, 2, inline,
                     cases={"exact": {}, "slip": {"r2": cfg.Plant(scale=(0.8, 0.8))}})
    assert set(table) == {("none", "exact"), ("none", "slip")}
    for k, rms, est in table.values():
        assert 0.0 <= k <= 1.0 and rms >= 0.0
        assert math.isnan(est)  # the bearing is measured: nothing estimates it


def test_limit_verdicts_and_best_combination_from_documents():
    c = short_exp2()
    grid = [(label, "tight", 100.0) for label in controllers(2)]
    docs = documents([cfg.with_robot(c, "r2", controller=ctrl,
                                     limits=cfg.Limits(v_max=0.2, omega_max=0.2))
                      for ctrl in controllers(2).values()])
    verdicts, worst = limit_verdicts(grid, docs)
    assert {law: v["tight"] for law, v in verdicts.items()} == {
        law: [(100.0, kept(d))] for (law, _, _), d in zip(grid, docs, strict=True)}
    paper = docs[0]
    assert worst == (0.0 if kept(paper) else paper["links"][0]["max_abs"][1])
    by_law = dict(zip(controllers(2), ([d] for d in docs), strict=True))
    best = best_by_median_range(by_law)
    assert by_law[best][0]["links"][0]["rms_tail"][0] == min(
        d["links"][0]["rms_tail"][0] for d in docs)


def test_runner_answers_configs_run_ahead_without_a_stage():
    heard = []
    runner = Runner(lambda label, n: heard.append((label, n)))
    configs = [short_exp2(), variant(2, rate=50.0, duration=2.0)]
    runner.ahead([*configs, configs[0]], "ahead")  # a config given twice runs once
    assert heard == [("ahead", 2)]
    again = runner(configs[::-1], "tables")
    assert heard == [("ahead", 2)]  # no new stage: the documents were made
    assert again == documents(configs[::-1])
    split = run_together(inline, {"a": configs[:1], "b": configs}, "together")
    assert [len(v) for v in split.values()] == [1, 2] and split["b"][0] == split["a"][0]


def test_rows_format_a_document():
    doc = documents([variant(1, duration=2.0)])[0]
    assert row("x", doc).startswith("| x | ")
    assert row("x", doc).count("|") == 6
    assert (fmt(1.23456e-5), fmt(0.5), fmt(123.456)) == ("1.2e-05", "0.5000", "123")


def test_base_names_a_missing_experiment():
    with pytest.raises(FileNotFoundError, match=r"exp4\.toml: no such config"):
        base(4)


def test_pinned_environment_is_needed_until_every_variable_is_set():
    if not pinned.needed({}):
        pytest.skip("not x86-64: nothing is pinned")
    assert not pinned.needed(dict(pinned.PINNED))
    assert pinned.needed({**pinned.PINNED, "OPENBLAS_CORETYPE": "Haswell"})


@pytest.mark.parametrize(("argv", "message"), [
    (["--seeds", "0"], "--seeds: must be >= 1, got 0"),
    (["--map-seeds", "-1"], "--map-seeds: must be >= 1, got -1"),
])
def test_bad_seed_counts_are_one_line_errors(argv, message, capsys, tmp_path):
    assert main(["study", "reproduce", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == f"swarm study reproduce: error: {message}\n"


def test_an_out_that_is_a_file_is_refused(capsys, tmp_path):
    (tmp_path / "f").write_text("")
    assert main(["study", "reproduce", "--out", str(tmp_path / "f")]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err


# ---- the chain study ------------------------------------------------------------------------


def test_geo_amp_is_the_geometric_mean_of_consecutive_ratios():
    from swarm.study.chain import geo_amp

    assert geo_amp(np.array([1.0, 2.0, 8.0])) == pytest.approx(math.sqrt(2.0 * 4.0))
    assert geo_amp(np.array([3.0, 3.0])) == pytest.approx(1.0)
    for bad in ([1.0], [1.0, 0.0], [1.0, np.nan]):
        assert math.isnan(geo_amp(np.array(bad)))


def test_burst_has_the_stationary_loss_it_is_made_for():
    from swarm.study.chain import P_BG, burst

    assert burst(0.0) is None
    g = burst(0.2)
    assert g.p_bg == P_BG
    assert g.p_gb / (g.p_gb + g.p_bg) == pytest.approx(0.2)  # time in the bad state, loss 1


def test_records_and_scenario_of_short_chain_runs():
    from swarm.study.chain import Scenario, geo_amp, ripple, scenario_config, study_batch
    from swarm.study.chaintables import depth_table, link_table

    key = (5, 0.05, 0.2, True)
    configs = [cfg.with_overrides(scenario_config(*key, seed=s), duration=12.0) for s in (0, 1)]
    records = study_batch(configs)
    assert [r["depth"] for r in records[0]["robots"]] == [1, 2, 3, 4]
    assert [r["scheme"] for r in records[0]["robots"]] == ["l-phi", "l-l", "l-l", "l-l"]
    for robot in records[0]["robots"]:
        assert 0.05 < robot["loss"] < 0.5  # bursty 20 % over 1200 samples
        assert robot["max_age"] >= 0.05  # never fresher than the latency
        assert robot["peak"] >= robot["peak_tail"] and robot["rms"] <= robot["peak_tail"]
    s = Scenario(key, records)
    assert s.rms.shape == (2, 4) and list(s.depths) == [1, 2, 3, 4]
    assert s.amp[1] == geo_amp(s.rms[1])
    assert s.label == "chain 5, 50 ms, loss 20 %, prediction on"
    table = depth_table([s], "rms", "m")
    assert table[2].startswith("| 50 ms | 20 % | on | ")
    assert link_table([s])[2].startswith("| 5 | 50 ms | 20 % | on | ")
    from swarm.sim.engine import simulate

    fast = ripple(simulate(configs[0]))
    assert fast.shape == (4,) and np.all(fast >= 0)


def test_chain_words_and_formats():
    from swarm.study.chainfindings import ratio_word
    from swarm.study.chaintables import famp
    from swarm.study.chaintables import fmt as chain_fmt

    assert ratio_word(1.2) == "grow by a factor 1.200 per depth"
    assert ratio_word(1.001).startswith("stay about level")
    assert ratio_word(0.5).endswith("(grow by 2.000 towards the leader)")
    assert famp(np.array([1.1, 1.1])) == "1.100"
    assert famp(np.array([1.0, 1.2, np.nan])) == "1.100 [1.000, 1.200]"
    assert chain_fmt(np.nan) == "-" and chain_fmt(0.5) == "0.5000"


def test_chain_bad_counts_are_one_line_errors(capsys, tmp_path):
    assert main(["study", "chain", "--workers", "0", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err == "swarm study chain: error: --workers: must be >= 1, got 0\n"
