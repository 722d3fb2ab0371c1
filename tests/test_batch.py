"""The batch simulator: held equal to the reference engine (the robots' role objects on
simulated time) run by run, whatever the batch, the laws, the observers or the links."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from swarm import config as cfg
from swarm.agent.phase import tick_offsets
from swarm.rundata.metrics import trace_document
from swarm.sim import formations, runs
from swarm.sim.batch import _Batch, documents, simulate_batch
from swarm.sim.engine import simulate
from swarm.sim.grid import with_values
from tests.conftest import ROOT

PAPER = ROOT / "configs" / "paper"


def load(name: str, duration: float, **values) -> cfg.Config:
    c = cfg.with_overrides(cfg.load_config(PAPER / name if "/" not in name else ROOT / name),
                           duration=duration)
    return with_values(c, values) if values else c


def assert_same(a, b, tol: float = 1e-9, path: str = "") -> None:
    """Two metrics documents equal: every number to ``tol``, everything else exactly."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            assert_same(a[k], b[k], tol, f"{path}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, tol, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert a == pytest.approx(b, rel=tol, abs=tol), path
    else:
        assert a == b, path


FOLLOWER = "robots.r2"
CASES = {
    "exp1 paper law": load("exp1.toml", 3.0),
    "exp2 iol": load("exp2.toml", 3.0),
    "exp3 luenberger, noisy range": load("exp3.toml", 3.0),
    "exp3 ekf": load("exp3-ekf.toml", 4.0),
    "exp1 discrete lqr": with_values(load("exp1.toml", 2.0), {
        f"{FOLLOWER}.controller.kind": "lqr", f"{FOLLOWER}.controller.q": [400.0, 400.0],
        f"{FOLLOWER}.controller.r": [1.0, 0.01]}),
    "exp1 clipped": load("exp1.toml", 2.0, **{f"{FOLLOWER}.limits.v_max": 0.8,
                                              f"{FOLLOWER}.limits.omega_max": 2.0,
                                              f"{FOLLOWER}.limits.saturation": "clip"}),
    "exp2 latency and jitter": load("exp2.toml", 3.0, **{f"{FOLLOWER}.link.latency": 0.02,
                                                         f"{FOLLOWER}.link.jitter": 0.01}),
    "exp2 loss, no prediction": load("exp2.toml", 3.0, **{f"{FOLLOWER}.link.loss": 0.3,
                                                          f"{FOLLOWER}.link.predict": False}),
    "exp3 bursts, going stale": load("exp3.toml", 3.0, **{
        f"{FOLLOWER}.link.burst.p_gb": 0.1, f"{FOLLOWER}.link.burst.p_bg": 0.2,
        f"{FOLLOWER}.link.stale_after": 0.02}),
    "chain5 phased, impaired": load("configs/chain5.toml", 4.0, **{
        f"robots.{r}.link.{k}": v for r in ("r2", "r3", "r4", "r5")
        for k, v in (("latency", 0.015), ("jitter", 0.004), ("loss", 0.1))}),
    "triangle strip 6": cfg.with_overrides(formations.triangle_strip(6), duration=3.0),
    "exp3 ekf, slipping noisy follower, noisy leader": with_values(load("exp3-ekf.toml", 4.0), {
        f"{FOLLOWER}.plant.scale": [0.9, 0.85], f"{FOLLOWER}.plant.noise": [0.05, 0.2],
        "robots.r1.plant.noise": [0.1, 0.0]}),
    "exp2 at 50 Hz diverges": cfg.with_overrides(cfg.load_config(PAPER / "exp2.toml"),
                                                 rate=50.0),
}


@pytest.mark.parametrize("name", CASES)
def test_a_run_alone_is_the_reference_engines_run(name):
    c = CASES[name]
    ref, got = trace_document(simulate(c)), simulate_batch([c])[0]
    if ref["diverged"]:
        # Growing without bound, the two engines' last-place differences (numpy's and math's
        # sin and cos) grow too: the verdict must agree, the numbers of a blow-up need not.
        assert got["diverged"]
        assert [x["settle_time"] for x in got["links"]] == [None] * len(ref["links"])
        return
    assert_same(ref, got)


def _lqr_luenberger(rng) -> dict:
    return {f"{FOLLOWER}.controller.r": [float(rng.uniform(0.1, 10)), 0.01],
            f"{FOLLOWER}.observer.h1": float(rng.uniform(5, 20))}


@pytest.mark.parametrize("base, gains", [
    (lambda: load("exp3-ekf.toml", 3.0), lambda rng: {
        f"{FOLLOWER}.controller.k": [float(rng.uniform(1, 4)), float(rng.uniform(1, 4))]}),
    # The LQR's gain from scratch (the doubling) where runs lose their stabilising gain, and
    # the observer's ZOH summed to each run's own degree (7 to 10 levels here). At 200 Hz,
    # not Exp 3's 1000: the same paths, a fifth of the steps.
    (lambda: cfg.with_robot(cfg.with_overrides(load("exp3.toml", 3.0), rate=200.0), "r2",
                            controller=cfg.LQR()),
     _lqr_luenberger),
], ids=["iol+ekf", "lqr+luenberger"])
def test_each_run_of_a_batch_is_the_run_alone(base, gains):
    # Seeds, gains, noise, latency and loss differ from run to run; a run's result must not
    # depend on its neighbours, bit for bit.
    base = base()
    rng = np.random.default_rng(7)
    configs = [with_values(msgspec.structs.replace(base, seed=int(rng.integers(1000))), {
        **gains(rng),
        f"{FOLLOWER}.sensor.range_noise_var": float(rng.choice([0.0, 0.001, 0.01])),
        f"{FOLLOWER}.link.latency": float(rng.choice([0.0, 0.03])),
        f"{FOLLOWER}.link.loss": float(rng.choice([0.0, 0.2])),
    }) for _ in range(12)]
    together = simulate_batch(configs)
    # Other neighbours, other places in the batch, and three runs alone (a batch of one costs
    # as much as a batch of twelve, and the LQR with the observer is long on arrays).
    regrouped = simulate_batch(configs[6:][::-1]) + simulate_batch(configs[:6][::-1])
    assert regrouped == together[6:][::-1] + together[:6][::-1]
    for i in (0, 5, 11):
        assert simulate_batch([configs[i]])[0] == together[i]
    assert len({d["links"][0]["rms_tail"][0] for d in together}) == len(configs)


def test_a_diverging_run_leaves_its_batch_alone():
    # At 50 Hz the paper's a = 12 drives Exp 2 unstable; a = 2 holds it.
    wild = cfg.with_overrides(cfg.load_config(PAPER / "exp2.toml"), rate=50.0)
    calm = with_values(wild, {f"{FOLLOWER}.controller.a": 2.0})
    docs = documents([calm, wild, calm, load("exp2.toml", 3.0), calm])
    assert [d["diverged"] for d in docs] == [False, True, False, False, False]
    assert docs[0] == docs[2] == docs[4] == simulate_batch([calm])[0]
    assert_same(docs[0], trace_document(simulate(calm)))


def test_traces_carry_what_the_reference_engine_logs():
    c = CASES["exp3 bursts, going stale"]
    ref, got = simulate(c), simulate_batch([c], trace=True)[0]
    np.testing.assert_allclose(got.t, ref.t)
    for rid in ref.poses:
        np.testing.assert_allclose(got.poses[rid], ref.poses[rid], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(got.inputs[rid], ref.inputs[rid], rtol=1e-9, atol=1e-12)
    (a,), (b,) = ref.links, got.links
    assert [str(s) for s in a.status] == [str(s) for s in b.status]
    assert {"stale", "ok"} <= set(b.status)
    np.testing.assert_array_equal(a.saturated, b.saturated)
    np.testing.assert_allclose(b.est_errors, a.est_errors, rtol=1e-9, atol=1e-12)


def test_structure_groups_runs_that_differ_only_in_numbers():
    c = load("exp2.toml", 3.0)
    same = [c, msgspec.structs.replace(c, seed=5, name="other"),
            with_values(c, {f"{FOLLOWER}.link.latency": 0.05, "robots.r1.pose": [1.0, 2.0, 0.0]})]
    other = [cfg.with_overrides(c, rate=500.0),
             with_values(c, {f"{FOLLOWER}.controller.kind": "iol",
                             f"{FOLLOWER}.controller.k": [2.0, 2.0]}),
             with_values(c, {f"{FOLLOWER}.link.predict": False})]
    assert runs.group([*same, *other]) == [[0, 1, 2], [3], [4], [5]]
    with pytest.raises(ValueError, match="one structure"):
        simulate_batch([c, other[0]])


def test_a_plant_moves_the_body_and_not_what_the_robot_reports():
    # A leader whose wheels deliver half of what it commands covers half the path, on both
    # engines, while the inputs it logs (and publishes) stay its profile's.
    c = load("exp2.toml", 3.0)
    slow = with_values(c, {"robots.r1.plant.scale": [0.5, 0.5]})

    def path(trace) -> float:
        p = trace.poses["r1"][:, :2]
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))

    for engine in (simulate, lambda x: simulate_batch([x], trace=True)[0]):
        base, half = engine(c), engine(slow)
        assert path(half) / path(base) == pytest.approx(0.5, rel=1e-3)
        np.testing.assert_array_equal(half.inputs["r1"], base.inputs["r1"])


def test_plant_settings_are_checked():
    c = load("exp2.toml", 3.0)
    with pytest.raises(Exception, match="plant"):
        with_values(c, {"robots.r1.plant.scale": [0.0, 1.0]})
    with pytest.raises(Exception, match="plant"):
        with_values(c, {"robots.r2.plant.noise": [-0.1, 0.0]})


def _observed_chain(n: int, observer: dict, rate: float = 100.0) -> cfg.Config:
    """An ``l-phi`` chain of ``n`` robots, each follower estimating its leader's bearing. At
    100 Hz the phase steps of 2 ms wrap past the period at the sixth robot, which then ticks
    before its leader within a period (and reads the previous one)."""
    robots = [{"id": "r1", "pose": [0.0, 0.0, 0.0],
               "leader": {"v": "0.6", "omega": "0.3*sin(0.4*t)"}}]
    for i in range(2, n + 1):
        robots.append({
            "id": f"r{i}", "pose": [-1.0 * (i - 1) - 0.15, 0.1 * (-1) ** i, 0.05 * (-1) ** i],
            "follow": {"scheme": "l-phi", "leader": f"r{i - 1}", "l": 1.0, "phi": math.pi},
            "controller": {"kind": "iol", "k": [1.5, 1.5]}, "observer": observer,
            "limits": {"v_max": 2.0, "omega_max": 3.0}, "sensor": {"range_noise_var": 0.0004}})
    return cfg.from_builtins({"name": f"observed-chain{n}", "duration": 3.0, "rate": rate,
                              "d": 0.1, "seed": 3, "robots": robots}, "<observed chain>")


@pytest.mark.parametrize("observer", [{"kind": "luenberger", "h1": 10.0},
                                      {"kind": "ekf", "q": [0.01, 0.01], "p0": [0.1, 0.1]}],
                         ids=["luenberger", "ekf"])
def test_a_deep_chain_of_observers_is_the_reference_engines_run(observer):
    # Seven followers of one brain structure run stacked, at seven skews. From r6 on the
    # phases wrap: r6 ticks at the period's start, before its leader r5. The estimate errors
    # need each leader's true pose at its follower's tick, from either side of its own tick.
    c = _observed_chain(8, observer)
    offsets = tick_offsets(c)
    assert offsets["r6"] < offsets["r5"]  # the wrap this test is about
    ref, got = simulate(c), simulate_batch([c], trace=True)[0]
    for rid in ref.poses:
        np.testing.assert_allclose(got.poses[rid], ref.poses[rid], rtol=1e-9, atol=1e-12)
    for a, b in zip(ref.links, got.links, strict=True):
        assert a.follower == b.follower
        np.testing.assert_allclose(b.errors, a.errors, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(b.est_errors, a.est_errors, rtol=1e-9, atol=1e-12)
        assert [str(s) for s in a.status] == [str(s) for s in b.status]
    assert_same(trace_document(ref), simulate_batch([c])[0])


def test_stacked_followers_with_their_own_links_are_each_run_alone():
    # The strip's five l-l followers share one stacked brain; every run and every follower
    # has its own latency, jitter and loss, so each column reads its own schedule.
    base = cfg.with_overrides(formations.triangle_strip(7), duration=2.0)
    rng = np.random.default_rng(11)
    configs = [with_values(msgspec.structs.replace(base, seed=int(rng.integers(1000))), {
        f"robots.r{i}.link.{k}": v for i in range(2, 8) for k, v in (
            ("latency", float(rng.choice([0.0, 0.012]))),
            ("jitter", float(rng.choice([0.0, 0.004]))),
            ("loss", float(rng.choice([0.0, 0.15]))))}) for _ in range(6)]
    together = simulate_batch(configs)
    for c, doc in zip(configs, together, strict=True):
        assert simulate_batch([c])[0] == doc
    assert_same(trace_document(simulate(configs[0])), together[0])


def test_squads_of_different_kinds_at_different_depths_are_each_the_reference_run():
    # An l-phi chain whose followers alternate law and observer: three squads of two members
    # at different depths, some links impaired; one run against the reference engine
    # (traces), and four seeds as one batch against each run alone.
    kinds = [({"kind": "iol", "k": [1.5, 1.5]}, {"kind": "ekf", "q": [0.01, 0.01],
                                                 "p0": [0.1, 0.1]}),
             ({"kind": "linearized", "a": 4.0}, None),
             ({"kind": "iol", "k": [1.5, 1.5]}, {"kind": "ekf", "q": [0.02, 0.01],
                                                 "p0": [0.1, 0.1]}),
             ({"kind": "lqr"}, {"kind": "luenberger", "h1": 8.0}),
             ({"kind": "linearized", "a": 5.0}, None),
             ({"kind": "lqr"}, {"kind": "luenberger", "h1": 10.0})]
    c = _observed_chain(len(kinds) + 1, {"kind": "none"})
    values = {}
    for i, (controller, observer) in enumerate(kinds, start=2):
        values[f"robots.r{i}.controller.kind"] = controller["kind"]
        for key, value in controller.items():
            if key != "kind":
                values[f"robots.r{i}.controller.{key}"] = value
        values[f"robots.r{i}.observer.kind"] = observer["kind"] if observer else "none"
        for key, value in (observer or {}).items():
            if key != "kind":
                values[f"robots.r{i}.observer.{key}"] = value
    values |= {"robots.r3.link.latency": 0.012, "robots.r4.link.loss": 0.2,
               "robots.r6.link.jitter": 0.004, "robots.r6.link.latency": 0.006}
    c = with_values(c, values)
    assert sorted(len(sq.members) for sq in _Batch([c], False).squads) == [2, 2, 2]
    ref, got = simulate(c), simulate_batch([c], trace=True)[0]
    for a, b in zip(ref.links, got.links, strict=True):
        np.testing.assert_allclose(b.errors, a.errors, rtol=1e-9, atol=1e-9)
        if a.est_errors is not None:
            np.testing.assert_allclose(b.est_errors, a.est_errors, rtol=1e-9, atol=1e-9)
        assert [str(s) for s in a.status] == [str(s) for s in b.status]
    configs = [msgspec.structs.replace(c, seed=s) for s in (1, 2, 3, 4)]
    together = simulate_batch(configs)
    assert [simulate_batch([x])[0] for x in configs] == together
    assert_same(trace_document(simulate(configs[2])), together[2])


def test_a_phased_run_is_the_same_beside_neighbours_that_take_other_paths():
    # chain5's 2 ms phases give every follower a sample age that is not a round number. A
    # neighbour with an impaired link, or with a stale_after shorter than a phase, makes its
    # batch compute ages run by run; the ideal run must come out bit for bit as it does alone.
    c = cfg.with_overrides(cfg.load_config(ROOT / "configs" / "chain5.toml"), duration=3.0)
    assert len(set(tick_offsets(c).values())) == 5
    alone = simulate_batch([c])[0]
    for values in ({"robots.r3.link.latency": 0.02}, {"robots.r3.link.stale_after": 0.001}):
        assert simulate_batch([c, with_values(c, values)])[0] == alone
