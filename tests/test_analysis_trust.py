"""``swarm analyze`` results you can trust and errors you can read:
the config must be the recording's formation, the analysed span is what was recorded, every
failure is one line with the documented exit code."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from swarm import config as cfg
from swarm.cli import main
from swarm.cli.sim import record_simulation
from tests.conftest import ROOT

DUO = """
name = "duo"
duration = {duration}
rate = 100.0
d = 0.1
seed = 1

[[robots]]
id = "r1"
pose = [0.0, 0.0, 0.0]
[robots.leader]
v = "0.5"
omega = "0.15*sin(0.4*t)"

[[robots]]
id = "r2"
pose = [-1.2, -0.3, 0.0]
[robots.follow]
scheme = "l-phi"
leader = "r1"
l = 1.0
phi = 3.0
[robots.link]
latency = {latency}
"""


def duo(duration: float = 4.0, latency: float = 0.0) -> str:
    return DUO.format(duration=duration, latency=latency)


def record(tmp_path: Path, text: str, ran: float | None = None, name: str = "run.mcap") -> Path:
    """A simulated recording of ``text``'s formation (run for ``ran`` s if given), holding
    ``text`` as its recorded config."""
    config = cfg.parse_config(text, "duo")
    if ran is not None:
        config = cfg.with_overrides(config, duration=ran)
    path = tmp_path / name
    record_simulation(config, path, text)
    return path


def swarm(capsys, *args: str) -> tuple[int, str, str]:
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def one_line_error(err: str) -> str:
    assert err.startswith("swarm analyze: error: "), repr(err)  # no blank line before it
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def short(tmp_path_factory) -> Path:
    return record(tmp_path_factory.mktemp("duo"), duo())


def test_config_of_another_formation_is_an_error_naming_both(capsys, tmp_path):
    chain5 = record(tmp_path, (ROOT / "configs" / "chain5.toml").read_text(), ran=1.0)
    exp1 = ROOT / "configs" / "paper" / "exp1.toml"
    code, out, err = swarm(capsys, "analyze", str(chain5), "--config", str(exp1), "--json")
    assert code == 2 and out == ""
    one_line_error(err)
    assert "exp1.toml" in err and "'paper-exp1'" in err and str(chain5) in err
    assert "'chain5'" in err


def test_config_whose_roles_differ_is_an_error(capsys, tmp_path, short):
    text = duo().replace('[robots.follow]\nscheme = "l-phi"\nleader = "r1"\nl = 1.0\nphi = 3.0',
                         '[robots.leader]\nv = "0.5"\nomega = "0.0"')
    text = text.replace("[robots.link]\nlatency = 0.0\n", "")
    given = tmp_path / "roles.toml"
    given.write_text(text)
    code, _, err = swarm(capsys, "analyze", str(short), "--config", str(given), "--json")
    assert code == 2
    one_line_error(err)
    assert "r2" in err and "leader" in err and "follower of r1" in err


def test_config_that_differs_otherwise_is_analysed_with_a_note(capsys, tmp_path, short,
                                                               metrics_schema):
    given = tmp_path / "other.toml"
    given.write_text(duo(latency=0.02).replace("seed = 1", "seed = 7"))
    code, out, err = swarm(capsys, "analyze", str(short), "--config", str(given), "--json")
    assert code == 0, err
    doc = json.loads(out)
    jsonschema.validate(doc, metrics_schema)
    note = next(n for n in doc["notes"] if n.startswith("analysed against"))
    assert str(given) in note and "differs from the recorded config in" in note
    assert "seed (recorded 1, given 7)" in note and "robots.r2.link.latency" in note
    assert note in err
    # The recorded config itself, given explicitly, is no difference at all.
    same = tmp_path / "same.toml"
    same.write_text(duo())
    code, out, _ = swarm(capsys, "analyze", str(short), "--config", str(same), "--json")
    assert code == 0 and json.loads(out)["notes"] == []


def test_robots_that_ran_longer_than_their_config_are_analysed_as_recorded(capsys, tmp_path,
                                                                          metrics_schema):
    path = record(tmp_path, duo(duration=3.0), ran=5.0)  # swarm robot --duration 5, 3 s config
    code, out, err = swarm(capsys, "analyze", str(path), "--json")
    assert code == 0, err
    doc = json.loads(out)
    jsonschema.validate(doc, metrics_schema)
    assert doc["duration"] == pytest.approx(5.0)
    assert any("ran to 5.00 s, past the 3 s of the config" in n for n in doc["notes"])
    assert doc["loops"]["r2"]["ticks"] == 501


def test_recording_cut_short_is_analysed_with_a_note(capsys, tmp_path):
    path = record(tmp_path, duo(duration=5.0), ran=3.0)
    code, out, _ = swarm(capsys, "analyze", str(path), "--json")
    doc = json.loads(out)
    assert code == 0 and doc["duration"] == pytest.approx(3.0)
    assert any("before the 5 s" in n and "cut short" in n for n in doc["notes"])


def test_duration_hint_names_the_duration_the_run_was_given(tmp_path):
    from swarm.analysis.analyze import analyze

    path = record(tmp_path, duo(duration=5.0), ran=3.0)
    result = analyze(path, duration_hint=3.0)
    assert result.doc["duration"] == pytest.approx(3.0)
    assert result.notes == ["the run was given 3 s (its config says 5 s)"]


@pytest.mark.parametrize("cut, needle", [(0, "empty file (0 bytes)"),
                                         (100, "not a complete MCAP recording"),
                                         (8, "not a complete MCAP recording")])
def test_empty_or_cut_file_says_so(capsys, tmp_path, short, cut, needle):
    p = tmp_path / "cut.mcap"
    p.write_bytes(short.read_bytes()[:cut])
    code, _, err = swarm(capsys, "analyze", str(p))  # progress display on: no blank line
    assert code == 1
    assert needle in one_line_error(err) and "config" not in err


def test_directory_says_it_is_one(capsys, short):
    code, _, err = swarm(capsys, "analyze", str(short.parent))
    assert code == 2
    assert "is a directory" in one_line_error(err) and str(short) in err  # the hint


@pytest.mark.parametrize("where", ["file", "/proc/swarm-x", "/dev/null/x"])
def test_out_that_cannot_be_a_directory_fails_first(capsys, tmp_path, short, where):
    if where == "file":
        where = str(tmp_path / "a-file")
        Path(where).write_text("x")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")  # checked before the file is read: the --out error comes first
    for rec in (short, empty):
        code, out, err = swarm(capsys, "analyze", str(rec), "--out", where, "--json")
        assert code == 2 and out == ""
        assert "--out" in one_line_error(err) and where in err


def test_failed_analysis_leaves_no_empty_out_directory(capsys, tmp_path):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    code, _, _ = swarm(capsys, "analyze", str(empty), "--out", str(tmp_path / "a" / "b"))
    assert code == 1 and not (tmp_path / "a").exists()


def test_diverged_recording_exits_1_and_still_prints_the_document(capsys, tmp_path,
                                                                  metrics_schema):
    # The paper's law at 50 Hz leaves its region of attraction on Exp 2 (docs/reproduction.md).
    text = (ROOT / "configs" / "paper" / "exp2.toml").read_text()
    text = text.replace("rate = 1000.0", "rate = 50.0")
    assert "rate = 50.0" in text
    path = record(tmp_path, text)
    code, out, err = swarm(capsys, "analyze", str(path), "--json", "--out",
                           str(tmp_path / "out"))
    assert code == 1, err
    doc = json.loads(out)
    jsonschema.validate(doc, metrics_schema)
    assert doc["diverged"] is True and err.strip().splitlines()[-1].endswith("diverged")
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["diverged"] is True


def test_help_documents_the_exit_codes(capsys):
    code, out, _ = swarm(capsys, "analyze", "--help")
    assert code == 0
    assert "exit status" in out and "diverged" in out and "1 % of a loop's slots" in out
