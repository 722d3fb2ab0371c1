"""Config loading and validation (swarm.config): every error names the file and the key."""

from __future__ import annotations

import json
import math
from pathlib import Path

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.config import (
    DEFAULT_CONTROLLER,
    DEFAULT_LIMITS,
    DEFAULT_LINK,
    DEFAULT_OBSERVER,
    DEFAULT_SENSOR,
    EKF,
    FOLLOWER_DEFAULTS,
    IOL,
    LL,
    LQR,
    Config,
    ConfigError,
    GilbertElliott,
    Leader,
    Linearized,
    Link,
    LPhi,
    Luenberger,
    Robot,
    Sensor,
    from_builtins,
    load_config,
    parse_config,
    with_overrides,
    with_robot,
)
from swarm.model.expr import ExprError
from swarm.model.profile import LeaderProfile
from tests.conftest import ROOT

EXAMPLE = ROOT / "tests" / "data" / "exp1.example.toml"  # the config contract, as shown

HEAD = 'name = "t"\nduration = 10.0\nrate = 100.0\nd = 0.1\n'
LEADER = '[[robots]]\nid = "r1"\npose = [0.0, 0.0, 0.0]\n[robots.leader]\nv = "1"\n'


def follower(rid: str = "r2", leader: str = "r1", extra: str = "") -> str:
    return (f'[[robots]]\nid = "{rid}"\npose = [-1.0, 0.0, 0.0]\n[robots.follow]\n'
            f'scheme = "l-phi"\nleader = "{leader}"\nl = 1.0\nphi = 3.0\n{extra}')


def ll(rid: str, a: str, b: str, extra: str = "") -> str:
    return (f'[[robots]]\nid = "{rid}"\npose = [-1.0, 1.0, 0.0]\n[robots.follow]\n'
            f'scheme = "l-l"\nleaders = ["{a}", "{b}"]\nl = [1.0, 1.5]\n{extra}')


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def error(tmp_path: Path, text: str) -> str:
    """Load ``text`` from ``bad.toml``; return the one-line ConfigError message."""
    with pytest.raises(ConfigError) as info:
        load_config(write(tmp_path, text))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(tmp_path / "bad.toml") + ": ")
    assert isinstance(info.value, ValueError)
    return message


def test_minimal_config_and_defaults(tmp_path: Path) -> None:
    cfg = load_config(write(tmp_path, HEAD + LEADER + follower(), "ok.toml"))
    assert isinstance(cfg, Config)
    assert (cfg.name, cfg.duration, cfg.rate, cfg.d, cfg.seed) == ("t", 10.0, 100.0, 0.1, 0)
    assert cfg.description == "" and cfg.dt == pytest.approx(0.01)
    r1, r2 = cfg.robots
    assert r1.leader is not None and r2.leader is None
    assert r1.controller is r1.observer is r1.sensor is r1.limits is r1.link is None
    assert r2.controller == DEFAULT_CONTROLLER == IOL(k=(2.0, 2.0))
    assert r2.observer == DEFAULT_OBSERVER
    assert r2.sensor == DEFAULT_SENSOR and r2.sensor.range_noise_var == 0.0
    assert r2.limits == DEFAULT_LIMITS and math.isinf(r2.limits.v_max)
    assert r2.limits.saturation == "curvature"
    assert r2.link == DEFAULT_LINK and r2.link.latency == 0.0 and r2.link.predict
    assert r1.profile()(2.0) == (1.0, 0.0)
    with pytest.raises(ValueError):
        r2.profile()


def test_example_contract_loads() -> None:
    cfg = load_config(EXAMPLE)
    assert (cfg.name, cfg.duration, cfg.rate, cfg.d, cfg.seed) == ("paper-exp1", 30.0, 1000.0,
                                                                   0.1, 0)
    r1, r2 = cfg.robots
    assert r1.id == "r1" and r1.pose == pytest.approx((0.0, 0.0, math.pi / 2))
    assert r1.leader is not None and r1.leader.v == "sin(0.5*min(t, pi))"
    profile = r1.profile()
    assert isinstance(profile, LeaderProfile)
    v, w = profile(1.0)
    assert v == pytest.approx(math.sin(0.5)) and w == pytest.approx(v / 3)
    assert r2.pose == pytest.approx((-2.7, -0.5, math.pi / 3))
    assert r2.follow == LPhi(leader="r1", l=2.0, phi=pytest.approx(2 * math.pi / 3))
    assert r2.controller == Linearized(a=10.0)
    assert cfg.topological_order() == ["r1", "r2"]
    assert cfg.leaders_of(r2) == ["r1"] and cfg.leaders_of("r1") == []
    assert [r.id for r in cfg.followers()] == ["r2"]


def test_all_tables_decode(tmp_path: Path) -> None:
    text = HEAD + 'seed = 7\ndescription = "all keys"\n' + LEADER + 'omega = "0.1*v"\n'
    text += follower("r2", extra='[robots.controller]\nkind = "lqr"\nq = [1.0, 2.0]\n'
                     'r = [3.0, 4.0]\ndiscrete = false\n[robots.observer]\nkind = "ekf"\n'
                     'q = [0.0, 1e-3]\np0 = [0.5, 0.5]\n[robots.sensor]\nrange_noise_var = 0.2\n'
                     '[robots.limits]\nv_max = 1.5\nomega_max = inf\nsaturation = "clip"\n'
                     '[robots.link]\nlatency = 0.05\njitter = 0.01\npredict = false\n'
                     'stale_after = 1.0\n[robots.link.burst]\np_gb = 0.01\np_bg = 0.3\n')
    text += follower("r3", "r2", '[robots.observer]\nkind = "luenberger"\nh1 = 12\n')
    text += ll("r4", "r2", "r3", '[robots.controller]\nkind = "iol"\nk = [1, 3]\n')
    cfg = parse_config(text, "all.toml")
    r2, r3, r4 = cfg.robot("r2"), cfg.robot("r3"), cfg.robot("r4")
    assert cfg.seed == 7 and cfg.description == "all keys"
    assert r2.controller == LQR(q=(1.0, 2.0), r=(3.0, 4.0), discrete=False)
    assert r2.observer == EKF(q=(0.0, 1e-3), p0=(0.5, 0.5))
    assert r2.sensor.range_noise_var == 0.2
    assert r2.limits.v_max == 1.5 and math.isinf(r2.limits.omega_max)
    assert r2.link.burst == GilbertElliott(p_gb=0.01, p_bg=0.3, loss_good=0.0, loss_bad=1.0)
    assert r2.link.latency == 0.05 and not r2.link.predict
    assert r3.observer == Luenberger(h1=12.0)
    assert r4.follow == LL(leaders=("r2", "r3"), l=(1.0, 1.5))
    assert r4.controller == IOL(k=(1.0, 3.0))
    assert cfg.leaders_of(r4) == ["r2", "r3"]
    assert cfg.robot("r1").profile()(0.0) == (1.0, pytest.approx(0.1))
    with pytest.raises(KeyError):
        cfg.robot("nobody")


def test_topological_order_is_stable(tmp_path: Path) -> None:
    text = HEAD + follower("c", "b") + follower("b", "a") + ll("x", "a", "c")
    text += LEADER.replace('"r1"', '"a"') + LEADER.replace('"r1"', '"z"')
    text += follower("y", "z")
    cfg = parse_config(text, "order.toml")
    assert cfg.topological_order() == ["a", "b", "c", "x", "z", "y"]
    assert [r.id for r in cfg.followers()] == ["c", "b", "x", "y"]


@pytest.mark.parametrize(
    ("text", "key", "fragment"),
    [
        # unknown keys, top level and nested
        (HEAD + "colour = 1\n" + LEADER, ": colour: ", "unknown key"),
        (HEAD + LEADER + 'speed = "1"\n', "robots[0].leader.speed",
         "unknown key (allowed: v, omega)"),
        (HEAD + LEADER + follower(extra='[robots.controller]\nkind = "iol"\na = 1.0\n'),
         "robots[1].controller.a", "unknown key (allowed: kind, k)"),
        (HEAD + LEADER + follower(extra="[robots.link]\nlatnecy = 0.1\n"),
         "robots[1].link.latnecy", "unknown key"),
        (HEAD + LEADER + follower(extra="colour = 2\n"), "robots[1].follow.colour", "unknown key"),
        # wrong types and values
        (HEAD + LEADER + follower(extra='[robots.controller]\nkind = "linearized"\na = "abc"\n'),
         "robots[1].controller.a", "expected float > 0, got 'abc'"),
        (HEAD.replace("10.0", '"ten"') + LEADER, ": duration: ", "expected float > 0, got 'ten'"),
        (HEAD + 'seed = 1.5\n' + LEADER, ": seed: ", "expected int >= 0"),
        (HEAD + LEADER + follower(extra='[robots.controller]\nkind = "pid"\n'),
         "robots[1].controller.kind", "expected one of 'iol', 'linearized', 'lqr', got 'pid'"),
        (HEAD + LEADER + follower(extra='[robots.limits]\nsaturation = "wrap"\n'),
         "robots[1].limits.saturation", "expected one of 'clip', 'curvature', got 'wrap'"),
        (HEAD + LEADER + follower(extra="[robots.link]\nloss = 1.5\n"),
         "robots[1].link.loss", "expected float in [0, 1], got 1.5"),
        (HEAD + LEADER.replace("[0.0, 0.0, 0.0]", "[0.0, 0.0]"), "robots[0].pose",
         "expected an array of 3 floats, got [0.0, 0.0]"),
        (HEAD + LEADER.replace('"r1"', '"r 1"') + follower(leader="r 1"), "robots[0].id",
         "matching [A-Za-z0-9_-]+"),
        (HEAD.replace('"t"', '""') + LEADER, ": name: ", "expected string"),
        (HEAD + "robots = []\n", ": robots: ", "expected an array"),
        (HEAD, ": robots: ", "missing required key"),
        # missing leader field / missing required keys
        (HEAD + LEADER.replace('v = "1"\n', 'omega = "1"\n'), "robots[0].leader.v",
         "missing required key"),
        (HEAD + LEADER + follower().replace("phi = 3.0\n", ""), "robots[1].follow.phi",
         "missing required key"),
        (HEAD + LEADER + follower().replace('scheme = "l-phi"\n', ""), "robots[1].follow.scheme",
         "missing required key"),
        # non-positive rate and d, NaN and inf
        (HEAD.replace("rate = 100.0", "rate = 0") + LEADER, ": rate: ",
         "expected float > 0, got 0"),
        (HEAD.replace("rate = 100.0", "rate = -5.0") + LEADER, ": rate: ", "> 0"),
        (HEAD.replace("d = 0.1", "d = 0.0") + LEADER, ": d: ", "expected float > 0, got 0.0"),
        (HEAD.replace("d = 0.1", "d = nan") + LEADER, ": d: ", "got nan"),
        (HEAD + LEADER.replace("[0.0, 0.0, 0.0]", "[0.0, nan, 0.0]"), "robots[0].pose[1]",
         "finite"),
        (HEAD + LEADER.replace("[0.0, 0.0, 0.0]", "[inf, 0.0, 0.0]"), "robots[0].pose[0]",
         "finite"),
        (HEAD + LEADER + follower().replace("phi = 3.0", "phi = nan"), "robots[1].follow.phi",
         "finite"),
        (HEAD.replace("10.0", "inf") + LEADER, ": duration: ", "finite"),
        # unknown leader id, self leader, l-l leader twice, cycles
        (HEAD + LEADER + follower(leader="r9"), "robots[1].follow.leader",
         "unknown robot id 'r9' (known: r1, r2)"),
        (HEAD + LEADER + ll("r3", "r1", "rx"), "robots[1].follow.leaders[1]", "unknown robot id"),
        (HEAD + LEADER + follower("r2", "r2"), "robots[1].follow.leader", "cannot follow itself"),
        (HEAD + LEADER + ll("r3", "r1", "r1"), "robots[1].follow: ",
         "the two leaders must differ, got 'r1' twice"),
        (HEAD + LEADER + follower("r2", "r3") + follower("r3", "r2"), "robots[1].follow",
         "follow graph has a cycle: r2 -> r3 -> r2"),
        (HEAD + LEADER + follower("r5", "r2") + follower("r2", "r4") + follower("r3", "r2")
         + follower("r4", "r3"), "robots[2].follow", "cycle: r2 -> r4 -> r3 -> r2"),
        (HEAD + LEADER + ll("r2", "r1", "r3") + follower("r3", "r2"), "robots[1].follow",
         "cycle: r2 -> r3 -> r2"),
        # duplicate id, both/neither leader and follow
        (HEAD + LEADER + follower() + follower("r2"), "robots[2].id", "duplicate robot id 'r2'"),
        (HEAD + LEADER + follower("r1"), "robots[1].id", "duplicate robot id 'r1'"),
        (HEAD + LEADER + '[robots.follow]\nscheme = "l-phi"\nleader = "r2"\nl = 1.0\nphi = 1.0\n'
         + LEADER.replace('"r1"', '"r2"'), "robots[0]: ", "both [robots.leader] and"),
        (HEAD + LEADER + '[[robots]]\nid = "r2"\npose = [0.0, 0.0, 0.0]\n', "robots[1]: ",
         "neither"),
        # follower settings on a leader; l-l restrictions; link
        (HEAD + LEADER + '[robots.controller]\nkind = "iol"\n', "robots[0]: ",
         "controller is a follower setting; a leader takes none"),
        (HEAD + LEADER + "[robots.link]\nlatency = 0.1\n", "robots[0]: ",
         "link is a follower setting"),
        (HEAD + LEADER + follower() + ll("r3", "r1", "r2", '[robots.controller]\nkind = "lqr"\n'),
         "robots[2].controller.kind", "'lqr' is not defined for l-l"),
        (HEAD + LEADER + follower() + ll("r3", "r1", "r2", '[robots.observer]\nkind = "ekf"\n'),
         "robots[2].observer.kind", "l-phi"),
        (HEAD + LEADER + follower(extra="[robots.link]\nloss = 0.1\n[robots.link.burst]\n"
                                  "p_gb = 0.1\np_bg = 0.5\n"), "robots[1].link: ",
         "set either loss (0.1) or burst, not both"),
        (HEAD + LEADER + follower(extra="[robots.link.burst]\np_gb = 0.1\n"),
         "robots[1].link.burst.p_bg", "missing required key"),
        # what cannot be run, said before running
        (HEAD.replace("rate = 100.0", "rate = 1e9") + LEADER, ": rate: ", "beyond 10000 Hz"),
        (HEAD.replace("10.0", "1e12") + LEADER, ": duration: ", "more than 1e+07"),
        (HEAD + LEADER + follower().replace("l = 1.0", "l = 0.03"), "robots[1].follow: ",
         "target distance l = 0.03 m is below 0.1 m"),
        (HEAD + LEADER + ll("r3", "r1", "r2").replace("[1.0, 1.5]", "[1.0, 0.001]")
         + follower(), "robots[1].follow: ", "target distance l[1] = 0.001 m is below 0.1 m"),
        (HEAD + LEADER + follower().replace("[-1.0, 0.0, 0.0]", "[-30.0, 0.0, 0.0]"),
         "robots[1].pose", "would count as diverged at t = 0"),
    ],
)
def test_errors_name_file_and_key(tmp_path: Path, text: str, key: str, fragment: str) -> None:
    message = error(tmp_path, text)
    assert key in message
    assert fragment in message


@pytest.mark.parametrize(
    ("v", "omega", "key", "fragment"),
    [
        ("__import__('os')", "0", "robots[0].leader.v", "name '__import__' is not allowed"),
        ("1", "os.system('ls')", "robots[0].leader.omega", "attribute access is not allowed"),
        ("().__class__", "0", "robots[0].leader.v", "attribute access is not allowed"),
        ("os", "0", "robots[0].leader.v", "name 'os' is not allowed (allowed: t, pi"),
        ("sin(", "0", "robots[0].leader.v", "invalid expression"),
        ("1", "sin(t", "robots[0].leader.omega", "invalid expression"),
        ("v", "0", "robots[0].leader.v", "name 'v' is not allowed"),
        ("1", "w", "robots[0].leader.omega", "name 'w' is not allowed (allowed: t, v, pi"),
        ("1/(t - 5)", "0", "robots[0].leader.v", "not finite at t = 5"),
        ("2**2**2**99", "0", "robots[0].leader.v", "not finite"),
    ],
)
def test_unsafe_or_bad_expressions(tmp_path: Path, v: str, omega: str, key: str,
                                   fragment: str) -> None:
    leader = LEADER.replace('v = "1"\n', f"v = {json.dumps(v)}\nomega = {json.dumps(omega)}\n")
    message = error(tmp_path, HEAD + leader)
    assert key + ": " in message and fragment in message


def test_numeric_leader_profile(tmp_path: Path) -> None:
    cfg = parse_config(HEAD + LEADER.replace('v = "1"', "v = 0.5\nomega = 1"), "num.toml")
    assert cfg.robots[0].profile()(3.0) == (0.5, 1.0)


def test_toml_syntax_error_names_file_and_line(tmp_path: Path) -> None:
    message = error(tmp_path, HEAD + "[[robots]]\nid = = 3\n")
    assert "line 6" in message and "TOML" in message


def test_missing_file_is_named(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    with pytest.raises(ConfigError, match="nope.toml"):
        load_config(path)


def test_parse_config_uses_source_name() -> None:
    with pytest.raises(ConfigError, match=r"^configs/x\.toml: rate: "):
        parse_config(HEAD.replace("100.0", '"fast"') + LEADER, "configs/x.toml")


def test_expr_error_is_not_leaked() -> None:
    with pytest.raises(ConfigError) as info:
        parse_config(HEAD + LEADER.replace('"1"', '"os"'), "x.toml")
    assert not isinstance(info.value, ExprError)


# ---- property: any single bad value gives a ConfigError, never another exception -----------

_VALID = (HEAD + LEADER + 'omega = "0"\n'
          + follower(extra='[robots.controller]\nkind = "iol"\nk = [1.0, 2.0]\n'
                     '[robots.limits]\nv_max = 1.0\n[robots.link]\nlatency = 0.1\n')
          + ll("r3", "r1", "r2"))
_LINES = [i for i, line in enumerate(_VALID.splitlines()) if " = " in line]


def _toml(value: object) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(
            value) else repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    return json.dumps(value) if isinstance(value, str) else str(value)


_values = st.recursive(
    st.one_of(st.booleans(), st.integers(-10, 10), st.floats(), st.text(max_size=8),
              st.sampled_from(["r1", "r2", "r3", "iol", "lqr", "l-l", "l-phi", "sin(t)"])),
    lambda c: st.one_of(st.lists(c, max_size=3), st.dictionaries(
        st.sampled_from(["a", "k", "kind", "v"]), c, max_size=2)),
    max_leaves=5,
)


@settings(max_examples=300, deadline=None)
@given(line=st.sampled_from(_LINES), value=_values)
def test_any_bad_value_is_a_config_error(line: int, value: object) -> None:
    lines = _VALID.splitlines()
    key = lines[line].split(" = ")[0]
    lines[line] = f"{key} = {_toml(value)}"
    try:
        cfg = parse_config("\n".join(lines) + "\n", "fuzz.toml")
    except ConfigError as exc:
        message = str(exc)
        assert message.startswith("fuzz.toml: ") and "\n" not in message
    else:
        assert isinstance(cfg, Config)


@pytest.mark.parametrize("old, new, stray", [
    ('kind = "linearized"', 'knd = "linearized"', "knd"),
    ('scheme = "l-phi"', 'schema = "l-phi"', "schema"),
])
def test_misspelt_tag_names_the_stray_key(old, new, stray):
    """msgspec reports a misspelt tag (kind, scheme) as missing; the message names the typo."""
    text = (Path(__file__).parents[1] / "configs" / "paper" / "exp1.toml").read_text()
    with pytest.raises(ConfigError) as exc:
        parse_config(text.replace(old, new), "typo.toml")
    msg = str(exc.value)
    assert msg.startswith("typo.toml: robots[1].") and "missing required key" in msg
    assert f"`{stray}`" in msg


def test_dumps_round_trips_every_shipped_config_and_a_generated_formation() -> None:
    from swarm.config import dumps, parse_config
    from swarm.sim.formations import triangle_strip

    configs = [load_config(p) for p in sorted((ROOT / "configs").rglob("*.toml"))]
    configs.append(triangle_strip(9))
    for c in configs:
        text = dumps(c)
        assert parse_config(text, "dumped") == c, c.name
        assert "[[robots]]" in text and "None" not in text


# ---- the package's own rules: one validation path, checks in msgspec, one defaults table -----

def test_from_builtins_validates_like_a_file() -> None:
    import tomllib

    text = HEAD + LEADER + follower()
    assert from_builtins(tomllib.loads(text), "data") == parse_config(text, "file")
    raw = tomllib.loads(HEAD + LEADER + follower(extra="[robots.link]\nloss = 2.0\n"))
    with pytest.raises(ConfigError, match=r"^data: robots\[1\]\.link\.loss: expected float in"):
        from_builtins(raw, "data")


def test_follower_defaults_are_one_table() -> None:
    cfg = parse_config(HEAD + LEADER + follower(), "ok.toml")
    r2 = cfg.robot("r2")
    assert set(FOLLOWER_DEFAULTS) == {"controller", "observer", "sensor", "limits", "link"}
    assert {k: getattr(r2, k) for k in FOLLOWER_DEFAULTS} == dict(FOLLOWER_DEFAULTS)
    assert DEFAULT_CONTROLLER is FOLLOWER_DEFAULTS["controller"]
    assert DEFAULT_LINK is FOLLOWER_DEFAULTS["link"]


def test_table_rules_hold_for_structs_built_in_code() -> None:
    """``__post_init__`` runs on construction too: a bad table cannot be built at all."""
    with pytest.raises(ValueError, match="either loss"):
        Link(loss=0.1, burst=GilbertElliott(p_gb=0.1, p_bg=0.5))
    with pytest.raises(ValueError, match="must differ"):
        LL(leaders=("a", "a"), l=(1.0, 1.0))
    with pytest.raises(ValueError, match=r"l = 0.01 m is below"):
        LPhi(leader="a", l=0.01, phi=0.0)
    with pytest.raises(ValueError, match="neither"):
        Robot(id="x", pose=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="sensor is a follower setting"):
        Robot(id="x", pose=(0.0, 0.0, 0.0), leader=Leader(v="1"), sensor=Sensor())


def test_with_robot_and_overrides_validate_through_msgspec() -> None:
    cfg = parse_config(HEAD + LEADER + follower(), "ok.toml")
    # Field bounds are msgspec's: a Struct built in code is checked when it joins a config.
    with pytest.raises(ConfigError, match=r"^with_robot\('r2'\): robots\[1\]\.controller\.q\[0\]: "
                                          r"expected float > 0, got -1\.0$"):
        with_robot(cfg, "r2", controller=LQR(q=(-1.0, 1.0)))
    with pytest.raises(ConfigError, match=r"^with_robot\('r1'\): robots\[0\]: link is a follower"):
        with_robot(cfg, "r1", link=Link())
    assert with_robot(cfg, "r2", controller=LQR()).robot("r2").controller == LQR()
    assert with_overrides(cfg, rate=50.0, seed=3) == msgspec.structs.replace(cfg, rate=50.0, seed=3)
    # A seed alone takes a shortcut past the checks (none depends on it): the same config,
    # and the same refusals, as the full path.
    for seed in (0, 7, 2**62):
        fast = with_overrides(cfg, seed=seed)
        full = from_builtins({**msgspec.to_builtins(cfg), "seed": seed}, "full")
        assert fast == full and msgspec.json.encode(fast) == msgspec.json.encode(full)
    with pytest.raises(ConfigError, match=r"^--seed: must be >= 0, got -1$"):
        with_overrides(cfg, seed=-1)
    for bad in (1.5, True):
        with pytest.raises(ConfigError, match=r"seed: expected int >= 0"):
            with_overrides(cfg, seed=bad)


def test_translator_keeps_the_words_of_a_table_check() -> None:
    """A ``__post_init__`` message is the user's wording: the key is added, nothing else."""
    with pytest.raises(ConfigError) as info:
        parse_config(HEAD + LEADER + follower(extra="[robots.link]\nloss = 0.1\n"
                                              "[robots.link.burst]\np_gb = 0.1\np_bg = 0.5\n"),
                     "x.toml")
    assert str(info.value) == "x.toml: robots[1].link: set either loss (0.1) or burst, not both"


@pytest.mark.parametrize("lines, key", [
    ("v = nan\n", "robots[0].leader.v"),
    ('v = "1"\nomega = -inf\n', "robots[0].leader.omega"),
])
def test_numeric_leader_profile_must_be_finite(tmp_path: Path, lines: str, key: str) -> None:
    message = error(tmp_path, HEAD + LEADER.replace('v = "1"\n', lines))
    assert f"{key}: expected string or finite float, got " in message


def test_triangle_strip_is_pinned() -> None:
    """docs/chain-study.md's figures come from these exact configs."""
    from swarm.sim.formations import triangle_strip

    c = triangle_strip(4)
    assert (c.name, c.duration, c.rate, c.d, c.seed) == ("chain4", 60.0, 100.0, 0.1, 0)
    assert [r.pose for r in c.robots] == [(0.0, 0.0, 0.0), (-1.05, -1.449038105676658, 0.1),
                                          (-1.8, 0.15, -0.1), (-2.55, -1.449038105676658, 0.1)]
    assert [r.follow for r in c.robots[1:]] == [
        LPhi(leader="r1", l=1.5, phi=-2.0943951023931953),
        LL(leaders=("r1", "r2"), l=(1.5, 1.5)), LL(leaders=("r2", "r3"), l=(1.5, 1.5))]
    assert {r.controller for r in c.robots[1:]} == {IOL(k=(1.5, 1.5))}
    assert {(r.limits.v_max, r.limits.omega_max) for r in c.robots[1:]} == {(2.0, 3.0)}
    assert c.robots[0].leader == Leader(v="0.8", omega="0.2*sin(0.25*t)")
