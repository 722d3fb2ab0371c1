"""Zenoh teardown within a deadline (swarm.net.teardown): a wedged step is reported with the
stacks and cut short, the process still exits with its code, and the recorder's file is
finished before anything of it is undeclared."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import zenoh
from mcap.reader import make_reader

from swarm.net import keys
from swarm.net.session import free_port, open_session, zenoh_config
from swarm.net.stop import StopFlag
from swarm.record.admission import BUDGET, BURST_S, DEFAULT_RATE
from swarm.record.recorder import record
from swarm.wire.messages import State, encode

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    # In a process of its own: a wedged teardown marks the whole process.
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, text=True,
                          capture_output=True, timeout=timeout)


def test_a_stuck_step_is_cut_short_with_its_stack_and_the_later_steps_are_skipped():
    out = _python("""
        import threading, time
        from swarm.net import teardown
        ran = []
        t0 = time.monotonic()
        print(teardown.within(lambda: ran.append(1), "a quick step"), teardown.wedged())
        print(teardown.within(lambda: threading.Event().wait(), "a stuck step", timeout=0.3),
              teardown.wedged(), round(time.monotonic() - t0, 1))
        print(teardown.within(lambda: ran.append(2), "a later step"), ran)
    """)
    lines = out.stdout.splitlines()
    assert lines[0] == "True False"
    stuck, wedged, took = lines[1].split()
    assert (stuck, wedged) == ("False", "True") and float(took) < 2.0, lines[1]
    assert lines[2] == "False [1]"  # skipped: it would wait on the same runtime
    assert "Zenoh did not finish a stuck step within 0.3 s" in out.stderr
    # The stacks name the stuck step's thread and where it waits.
    assert "threading.py" in out.stderr and "<string>" in out.stderr, out.stderr


def test_the_stacks_reach_a_stderr_without_a_file_descriptor():
    # As under a capturing test runner: faulthandler needs a descriptor, the fallback does not.
    out = _python("""
        import io, sys, threading
        from swarm.net import teardown
        sys.stderr = buf = io.StringIO()
        teardown.within(lambda: threading.Event().wait(), "a stuck step", timeout=0.2)
        sys.stderr = sys.__stderr__
        print(buf.getvalue())
    """)
    assert out.returncode == 0, out.stderr
    assert "did not finish a stuck step" in out.stdout and "Thread 0x" in out.stdout
    assert "threading.py" in out.stdout, out.stdout


def test_a_command_whose_teardown_wedged_still_exits_with_its_code():
    # A non-daemon thread that never ends stands for the wedged runtime: an orderly exit would
    # wait for it forever (the timeout below), os._exit does not.
    out = _python("""
        import threading
        from swarm.cli import main
        from swarm.net import teardown
        threading.Thread(target=threading.Event().wait).start()
        teardown.within(lambda: threading.Event().wait(), "closing the session", timeout=0.2)
        raise SystemExit(main(["analyze", "/nonexistent/run.mcap"]))
    """, timeout=20)
    assert out.returncode == 2, out.stderr
    assert "/nonexistent/run.mcap" in out.stderr and "did not finish closing" in out.stderr


class _Gate(StopFlag):
    """A stop flag whose ``wait`` the test can hold shut: the recorder's loop then stands
    still while its queue fills, as a recorder short of CPU does."""

    def __init__(self) -> None:
        super().__init__(install=False)
        self.open = threading.Event()
        self.open.set()

    def wait(self, timeout: float | None) -> bool:
        self.open.wait()
        return super().wait(timeout)


# A backlog one source may send at once and have recorded whole: what its budget holds
# (swarm.record.admission; more would be a flood, rate-limited by design).
BURST = int(0.9 * BUDGET * DEFAULT_RATE * BURST_S)


def test_the_recording_is_finished_before_the_recorders_token_goes(tmp_path):
    """With a backlog queued at the stop, others see the recorder's token go only once its
    file has its summary and footer, and the backlog is in it."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "run.mcap"
    epoch = time.time_ns()
    seen: dict[str, object] = {}
    gone = threading.Event()

    def on_token(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE and "footer" not in seen:
            try:  # the file as it is at that moment
                with open(out, "rb") as f:
                    seen["footer"] = make_reader(f).get_summary() is not None
            except Exception as exc:  # noqa: BLE001 - reported by the assertion
                seen["footer"] = repr(exc)
            gone.set()

    with open_session(zenoh_config("router", listen=[ep])) as _router, \
            open_session(zenoh_config("client", connect=[ep])) as pub, \
            open_session(zenoh_config("client", connect=[ep])) as rec_session:
        key = keys.recorder_alive_key("td")
        watch = pub.liveliness().declare_subscriber(key, on_token)
        stop = _Gate()
        result: dict = {}
        th = threading.Thread(target=lambda: result.update(stats=record(
            rec_session, "td", out, stop, epoch_ns=epoch)), daemon=True)
        th.start()
        t0 = time.monotonic()
        while not any(r.ok for r in pub.liveliness().get(key, timeout=1.0)):
            assert time.monotonic() - t0 < 10, "the recorder's token never came"
            time.sleep(0.05)
        p = pub.declare_publisher(keys.state_key("td", "A"),
                                  congestion_control=zenoh.CongestionControl.BLOCK)
        stop.open.clear()
        time.sleep(0.2)  # the loop is held at its next wait
        for seq in range(BURST):
            t = (time.time_ns() - epoch) / 1e9
            p.put(encode(State("td", "A", seq, t, 0.001 * seq, 0.0, 0.0, 0.5, 0.0)))
        time.sleep(1.0)  # queued in the recorder's session
        stop.set()
        stop.open.set()
        th.join(30)
        assert gone.wait(10), "the recorder's token never went"
        watch.undeclare()
    assert not th.is_alive() and result["stats"].counts.get("swarm/td/A/state") == BURST, result
    assert seen["footer"] is True, seen
