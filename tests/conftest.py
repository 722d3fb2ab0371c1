"""Shared test helpers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# The tools' shared modules (tools/_*.py: the process harness, the flood rig, the benchmarks'
# samplers) import as top-level modules, as the tools import them from their own directory.
sys.path.insert(0, str(ROOT / "tools"))
SCHEMA = ROOT / "docs" / "metrics.schema.json"
IN_CI = os.environ.get("CI", "").strip().lower() in {"true", "1", "yes"}
# tools/test --system: the tests that install packages or change the machine's network may run.
SYSTEM = os.environ.get("SWARM_TEST_SYSTEM") == "1"


def require_system(what: str) -> None:
    """Skip a test that changes this machine (``what`` it does), unless ``tools/test --system``
    asked for such tests; under CI=true, where every test must run, fail instead."""
    if SYSTEM:
        return
    why = f"changes this machine ({what}): run it with tools/test --system"
    if IN_CI:
        pytest.fail(f"{why} (CI=true: every test must run)", pytrace=False)
    pytest.skip(why)


def run_swarm(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run the ``swarm`` command as a user would, in a fresh interpreter."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "swarm", *args], capture_output=True, text=True,
        timeout=timeout, cwd=ROOT, env=env,
    )


def pytest_addoption(parser) -> None:
    parser.addoption("--serial", choices=("with", "skip", "only"), default="with",
                     help="tests marked serial: run them with the others (default), leave "
                          "them out, or run only them (tools/test runs them after the others)")


def pytest_collection_modifyitems(config, items) -> None:
    mode = config.getoption("--serial")
    if mode == "with":
        return
    serial = [i.get_closest_marker("serial") is not None for i in items]
    keep = [i for i, s in zip(items, serial, strict=True) if s == (mode == "only")]
    if len(keep) != len(items):
        config.hook.pytest_deselected(
            items=[i for i, s in zip(items, serial, strict=True) if s != (mode == "only")])
        items[:] = keep


@pytest.fixture(scope="session")
def metrics_schema() -> dict:
    """The metrics document's JSON schema (docs/metrics.schema.json)."""
    return json.loads(SCHEMA.read_text())
