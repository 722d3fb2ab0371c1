"""One writer per recording (swarm.net.claim), with real processes holding the locks: a second
recorder of one file is refused and the first is unharmed; the launch's secrets directories
left by dead launchers are removed, those of live ones kept (swarm.node.secretsdir)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from swarm.net import claim
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.node import secretsdir
from swarm.record.reader import read_run
from tests.conftest import ROOT

ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def _holder(path: Path) -> subprocess.Popen:
    """A process that claims ``path``, says ``ready`` and waits for its stdin to close."""
    code = textwrap.dedent(f"""
        import sys
        from swarm.net.claim import claim
        held = claim({str(path)!r})
        print("ready", flush=True)
        sys.stdin.read()
    """)
    p = subprocess.Popen([sys.executable, "-c", code], env=ENV, stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    return p


def test_a_claimed_file_is_refused_untouched_and_freed_when_its_holder_is_killed(tmp_path):
    path = tmp_path / "run.mcap"
    path.write_bytes(b"a recording being written")
    p = _holder(path)
    try:
        with pytest.raises(claim.Claimed) as exc:
            claim.claim(path)
        assert exc.value.pid == p.pid and f"pid {p.pid}" in str(exc.value)
        assert path.read_bytes() == b"a recording being written"  # never truncated
        os.kill(p.pid, signal.SIGKILL)  # no clean-up: the kernel lets go
        p.wait(10)
    finally:
        p.kill()
        p.wait(10)
    with claim.claim(path) as held:
        assert held.fd >= 0
    assert path.read_bytes() == b"a recording being written"


def test_an_inherited_claim_counts_only_if_it_locks_that_very_file(tmp_path, monkeypatch):
    path, other = tmp_path / "run.mcap", tmp_path / "other.mcap"
    with claim.claim(path) as held:
        monkeypatch.setenv(claim.ENV, str(held.fd))
        assert claim.inherited(path) is not None  # the launcher's own descriptor
        other.write_bytes(b"")
        assert claim.inherited(other) is None  # a lock on another file
        with open(path, "rb") as plain:  # the right file, but a descriptor holding no lock
            monkeypatch.setenv(claim.ENV, str(plain.fileno()))
            assert claim.inherited(path) is None
        monkeypatch.setenv(claim.ENV, "not a number")
        assert claim.inherited(path) is None


def _recorder(out: Path, ep: str, **env: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "swarm", "record", "--formation", "rec", "--connect", ep,
         "--out", str(out)], env={**ENV, **env}, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)


def _wait_alive(path: Path, p: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until ``p`` has written the header of ``path`` (it holds the file and is recording)."""
    t0 = time.monotonic()
    while not (path.exists() and path.stat().st_size > 0):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() - t0 < timeout, "the recorder did not start"
        time.sleep(0.05)


def test_a_second_recorder_of_one_file_is_refused_at_once_and_the_first_finishes(tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "compose" / "run.mcap"
    out.parent.mkdir()
    with open_session(zenoh_config("router", listen=[ep])):
        first = _recorder(out, ep)
        beside = None
        try:
            _wait_alive(out, first)
            # A stray variable naming a descriptor does not pass for a launcher's claim.
            second = _recorder(out, ep, **{claim.ENV: "2"})
            _, err = second.communicate(timeout=60)
            assert second.returncode == 2, err
            assert err.splitlines() == [
                f"swarm record: error: --out {out}: being written by another recorder or "
                f"launch (pid {first.pid})"]
            # Another file of the same directory is another recording: accepted.
            beside = _recorder(out.parent / "other-side.mcap", ep)
            _wait_alive(out.parent / "other-side.mcap", beside)
            for p in (first, beside):
                p.send_signal(signal.SIGTERM)
            _, err = first.communicate(timeout=30)
            assert beside.wait(30) == 0
        finally:
            for p in (first, beside):
                if p is not None and p.poll() is None:
                    p.kill()
                    p.wait(10)
    assert first.returncode == 0, err
    assert not read_run(out).truncated  # the first finished its file, unharmed


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait(30)
    return p.pid


def test_stale_secrets_are_removed_only_when_their_launcher_is_gone(tmp_path):
    dead = _dead_pid()
    stale = tmp_path / f"swarm-chain-5-secrets-{dead}-abc_1234"
    alive = tmp_path / f"swarm-chain5-secrets-{os.getpid()}-abcd1234"
    unheld = tmp_path / f"swarm-chain5-secrets-{dead}-being_made"  # no lock file yet
    elsewhere = tmp_path / f"swarm-chain5-secrets-{dead}-otherpid"  # its lock is held
    for d in (stale, alive, unheld, elsewhere):
        d.mkdir(mode=0o700)
        (d / "r1.json5").write_text("{}")
    for d in (stale, alive, elsewhere):
        (d / secretsdir.HELD).write_bytes(b"")
    holder = _holder(elsewhere / secretsdir.HELD)  # a launcher in another pid namespace
    try:
        assert secretsdir.remove_stale(tmp_path) == [stale]
    finally:
        holder.stdin.close()
        holder.wait(10)
    assert not stale.exists() and alive.exists() and unheld.exists() and elsewhere.exists()
