"""A hand-written Zenoh subscriber: every robot's state of a live formation, once a second.

Shows the wire contract from outside the package's processes: keys from
:mod:`swarm.net.keys` (``swarm/<formation>/*/state``; :func:`~swarm.net.keys.parse` reads
the robot back), payloads checked by :func:`swarm.wire.messages.decode_state` (a
:class:`~swarm.wire.messages.WireError` for anything malformed or naming another robot than
its key: counted, never trusted). Prints per robot per second its newest state (run time s,
x y m, theta rad, v m/s, omega rad/s) and the states that arrived in that second::

    python examples/watch_states.py --connect tcp/127.0.0.1:7447 --formation chain5
"""

from __future__ import annotations

import argparse
import json
import threading
import time

import zenoh

from swarm.net import keys
from swarm.wire.messages import WireError, decode_state


def open_client(endpoint: str, zenoh_file: str | None) -> zenoh.Session:
    """A client session to the router at ``endpoint`` only; one line if it cannot be had."""
    if "/" not in endpoint:
        raise SystemExit(f"watch_states: --connect {endpoint}: write PROTO/HOST:PORT")
    try:
        conf = zenoh.Config.from_file(zenoh_file) if zenoh_file else zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")  # only the router given
        return zenoh.open(conf)
    except zenoh.ZError as exc:  # its text ends with a Rust source location: cut
        what = f"--zenoh-config {zenoh_file}" if "os error" in str(exc) else endpoint
        raise SystemExit(f"watch_states: {what}: {str(exc).split(' at /')[0].strip()}") from None


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True, help="router endpoint, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--formation", required=True, help="the config's name")
    p.add_argument("--duration", type=float, default=10.0, help="seconds to watch (default 10)")
    p.add_argument("--zenoh-config", help="a Zenoh JSON5 file loaded first (credentials, TLS)")
    args = p.parse_args(argv)
    lock, newest, counts, refused = threading.Lock(), {}, {}, [0]

    def on_state(sample: zenoh.Sample) -> None:  # on Zenoh's thread: keep it short
        _, robot, _ = keys.parse(str(sample.key_expr)) or ("", "?", "")
        try:
            state = decode_state(sample.payload.to_bytes(), args.formation, robot)
        except WireError:
            refused[0] += 1
            return
        with lock:
            newest[robot] = state
            counts[robot] = counts.get(robot, 0) + 1

    with open_client(args.connect, args.zenoh_config) as session:
        session.declare_subscriber(keys.states_glob(args.formation), on_state)
        end = time.monotonic() + args.duration
        while (left := end - time.monotonic()) > 0:
            time.sleep(min(1.0, left))
            with lock:
                seen, n = dict(newest), dict(counts)
                counts.clear()
            for robot, s in sorted(seen.items()):
                print(f"{robot}: t={s.t:8.2f} seq={s.seq:<7d} x={s.x:+8.3f} y={s.y:+8.3f} "
                      f"theta={s.theta:+6.3f} v={s.v:+6.3f} omega={s.omega:+6.3f} "
                      f"({n.get(robot, 0)} states)", flush=True)
    print(f"{args.formation}: {len(newest)} robots seen, {refused[0]} payloads refused")


if __name__ == "__main__":
    main()
