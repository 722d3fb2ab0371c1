"""Shared test helpers."""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT.parent / "shared" / "contracts" / "metrics.schema.json"
LOCAL_SCHEMA = ROOT / "docs" / "metrics.schema.json"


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


@pytest.fixture(autouse=True)
def _alone_when_serial(request):
    """Under pytest-xdist (tools/test), a test marked ``serial`` runs with no other test
    running: it asserts what a real process achieves in real time while it floods the machine,
    so it neither may share the cores nor should it slow the others' real-time runs.

    A readers-writer lock across the workers, on two files of this test run: every test holds
    the lock shared; a serial test takes it exclusively, first closing a gate that keeps new
    tests from starting, so that it waits only for the running ones to end.
    """
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    if run is None:  # one process: the tests run one at a time anyway
        yield
        return
    base = Path(tempfile.gettempdir()) / f"swarm-tests-{run}"
    serial = request.node.get_closest_marker("serial") is not None
    with open(f"{base}.gate", "a") as gate, open(f"{base}.lock", "a") as lock:
        fcntl.flock(gate, fcntl.LOCK_EX)
        if serial:
            fcntl.flock(lock, fcntl.LOCK_EX)
        else:
            fcntl.flock(gate, fcntl.LOCK_UN)
            fcntl.flock(lock, fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
            if serial:
                fcntl.flock(gate, fcntl.LOCK_UN)


@pytest.fixture(scope="session")
def metrics_schema() -> dict:
    """The metrics document's JSON schema (the shared contract, or the repository's copy)."""
    path = SCHEMA if SCHEMA.exists() else LOCAL_SCHEMA
    return json.loads(path.read_text())
