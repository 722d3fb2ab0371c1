"""docs/cli.md is what ``python -m swarm.cli.docs`` prints from the argument parsers: every
command, argument and option with its help. Regenerate it when a parser changes:

    python -m swarm.cli.docs > docs/cli.md
"""

from __future__ import annotations

import os
import subprocess
import sys

from swarm.cli import COMMANDS, parser
from swarm.cli.docs import _documented, _help, commands, markdown
from tests.conftest import ROOT

DOC = ROOT / "docs" / "cli.md"


def test_docs_cli_md_is_not_stale():
    assert DOC.read_text() == markdown(), \
        "docs/cli.md is stale: python -m swarm.cli.docs > docs/cli.md"


def test_every_command_option_and_help_text_is_in_it():
    text = markdown()
    flat = " ".join(text.split())
    subs = commands(parser())
    assert len(subs) == len(COMMANDS)
    for name, (summary, p) in subs.items():
        assert f"## swarm {name}\n" in text and " ".join(summary.split()) in flat
        for action in _documented(p):
            for flag in action.option_strings:
                assert f"`{flag}" in text or f", {flag}" in text, (name, flag)
            assert " ".join(_help(f"swarm {name}", action).split()) in flat, (name, action.dest)


def test_the_module_prints_it_whatever_the_terminal_width():
    env = dict(os.environ, PYTHONPATH=str(ROOT), COLUMNS="40")
    r = subprocess.run([sys.executable, "-m", "swarm.cli.docs"], capture_output=True,
                       text=True, timeout=60, cwd=ROOT, env=env)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert r.stdout == markdown()
