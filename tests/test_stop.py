"""The stop flag (swarm.net.stop): SIGTERM, SIGINT and SIGHUP end a waiting loop, whenever
they come; a SIGHUP ignored at start (nohup) stays ignored."""

from __future__ import annotations

import os
import random
import select
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

from swarm.net.stop import StopFlag

ROOT = Path(__file__).resolve().parents[1]

ROUNDS = 1000


def test_a_signal_at_any_moment_of_a_tight_wait_loop_stops_it():
    """A handler that calls threading.Event.set can deadlock when the signal comes as
    Event.wait returns holding its lock; over these 1,000 rounds such a flag hangs in most
    runs. The signals come from this process,
    at random moments, to a child that waits 0.5 ms at a time beside four idle threads (as
    Zenoh's are)."""
    code = textwrap.dedent("""
        import threading, time
        from swarm.net.stop import StopFlag
        for _ in range(4):
            threading.Thread(target=time.sleep, args=(1000,), daemon=True).start()
        while True:
            stop = StopFlag()
            print("ready", flush=True)
            while not stop.wait(0.0005):
                pass
            print(stop.signal, flush=True)
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE)
    rng = random.Random(7)
    poller = select.poll()
    poller.register(p.stdout, select.POLLIN)
    pending = b""

    def line() -> str:
        # Unbuffered: a line already read ahead into a buffer would not wake poll.
        nonlocal pending
        while b"\n" not in pending:
            assert poller.poll(10_000), f"the child no longer answers (round {i} of {ROUNDS})"
            chunk = os.read(p.stdout.fileno(), 4096)
            assert chunk, f"the child ended (round {i} of {ROUNDS})"
            pending += chunk
        first, pending = pending.split(b"\n", 1)
        return first.decode().strip()

    try:
        for i in range(ROUNDS):
            assert line() == "ready", i
            time.sleep(rng.uniform(0.0, 0.003))
            sig = rng.choice([signal.SIGTERM, signal.SIGINT])
            p.send_signal(sig)
            assert line() == str(int(sig)), i
    finally:
        p.kill()
        p.wait(10)


def test_set_from_another_thread_wakes_a_waiter_at_once():
    stop = StopFlag(install=False)
    assert not stop.is_set() and not stop.wait(0.01)
    threading.Timer(0.05, stop.set).start()
    t0 = time.monotonic()
    assert stop.wait(10.0)
    assert time.monotonic() - t0 < 5.0 and stop.is_set() and stop.signal is None


def _waiter(**popen) -> subprocess.Popen:
    code = textwrap.dedent("""
        from swarm.net.stop import StopFlag
        stop = StopFlag()
        print("ready", flush=True)
        print(stop.wait(None), stop.signal, flush=True)
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE,
                         text=True, **popen)
    assert p.stdout.readline().strip() == "ready"
    return p


def test_sigterm_to_a_process_waiting_without_limit_ends_it():
    p = _waiter()
    p.send_signal(signal.SIGTERM)
    assert p.communicate(timeout=10)[0].split() == ["True", str(int(signal.SIGTERM))]
    assert p.returncode == 0


def test_sighup_stops_a_process_as_sigterm_does():
    p = _waiter()
    p.send_signal(signal.SIGHUP)  # its terminal closed
    assert p.communicate(timeout=10)[0].split() == ["True", str(int(signal.SIGHUP))]
    assert p.returncode == 0


def test_a_process_started_with_sighup_ignored_keeps_it_ignored():
    # What nohup does: the process must outlive its terminal, and a hang-up must not stop it.
    p = _waiter(preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN))
    p.send_signal(signal.SIGHUP)
    time.sleep(0.5)
    assert p.poll() is None
    p.send_signal(signal.SIGTERM)
    assert p.communicate(timeout=10)[0].split() == ["True", str(int(signal.SIGTERM))]
