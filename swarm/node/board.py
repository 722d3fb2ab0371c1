"""The live board of ``swarm launch``: what its terminal status shows while the formation runs.

A :class:`Board` holds the newest telemetry of each robot, the events the launcher saw (deaths,
lost liveliness tokens, an interruption) and the run time at which a signal stopped the run.
The telemetry comes from one Zenoh subscriber per robot on the launcher's router session
(:func:`telemetry_feeds`), each a ring of one, decoded only when the board is drawn
(:func:`take_telemetry`); :func:`status_table` and :func:`render` draw it. After the run the
same board gives each robot's last loop statistics (:func:`swarm.node.outcome.board_loops`).

The Foxglove view (:mod:`swarm.node.live`) is another consumer of the same traffic: it relays
every message to a WebSocket from Zenoh's threads, while the board keeps only the newest.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import zenoh
from rich import box
from rich.console import Group, RenderableType
from rich.table import Table

from swarm import config as cfg
from swarm.net import keys
from swarm.wire.messages import Telemetry, WireError, decode_telemetry_batch
from swarm.wire.status import is_braking, label


@dataclass
class Board:
    """What the live status shows: newest telemetry per robot, deaths and lost tokens; the run
    time (s) at which a signal stopped the run, if one did."""

    telemetry: dict[str, Telemetry] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    stopped_at: float | None = None


def telemetry_feeds(router: zenoh.Session, config: cfg.Config) -> dict[str, zenoh.Subscriber]:
    """A subscriber to each robot's telemetry on ``router`` that holds its newest message."""
    # A ring of one, taken when the board is drawn: decoding every message in this process (the
    # router's) cost a tenth of a core at 40 robots. Only the formation's own robots have one:
    # made-up names cannot grow it.
    return {r.id: router.declare_subscriber(keys.telemetry_key(config.name, r.id),
                                            zenoh.handlers.RingChannel(1))
            for r in config.robots}


def take_telemetry(board: Board, feeds: dict, formation: str) -> None:
    """Decode the newest telemetry each robot's ring holds into the board (refused: skipped)."""
    for rid, feed in feeds.items():
        sample = feed.try_recv()
        if sample is None:
            continue
        try:
            board.telemetry[rid] = decode_telemetry_batch(
                sample.payload.to_bytes(), formation, rid)[-1]
        except WireError:
            pass


def status_table(config: cfg.Config, board: Board, codes: Mapping[str, int | None]) -> Table:
    """One row per robot: its status, errors, loop rate, missed ticks, leader data age, drops
    and rejections; ``codes`` are the exit codes of the processes so far (``None``: running)."""
    # Short headers and no vertical rules: nine columns fit in 80 (a pipe, a small terminal).
    table = Table(title=f"swarm launch: {config.name}", expand=False, box=box.SIMPLE_HEAD)
    for col in ("robot", "status", "e1", "e2", "loop Hz", "missed", "age ms", "drops", "rej"):
        table.add_column(col, justify="left" if col in ("robot", "status") else "right")
    for r in config.robots:
        code = codes.get(r.id)
        ended = "done" if code == 0 else "[red]exited[/]"
        tel = board.telemetry.get(r.id)
        if tel is None:
            table.add_row(r.id, "waiting" if code is None else ended, *[""] * 7)
            continue
        said = label(tel.status, tel.leader)
        status = ended if code is not None else "leader" if r.follow is None else said
        if code is None and is_braking(tel.status):
            status = f"[yellow]{said}[/]"
        loop = (f"{tel.loop_hz:.1f}", str(tel.missed))
        if r.follow is None:
            table.add_row(r.id, status, "", "", *loop, "", "", "")
            continue
        e = tel.errors or (float("nan"), float("nan"))
        ages = [s.age for s in tel.links.values() if s.age is not None]
        table.add_row(
            r.id, status, f"{e[0]:+.3f}", f"{e[1]:+.3f}", *loop,
            f"{1000 * max(ages):.0f}" if ages else "-",
            str(sum(s.dropped for s in tel.links.values())),
            str(sum(s.rejected for s in tel.links.values())),
        )
    return table


def render(config: cfg.Config, board: Board, codes: Mapping[str, int | None],
           progress: RenderableType) -> Group:
    """The whole board: the status table, ``progress`` (the run-time bar), the last five events."""
    return Group(status_table(config, board, codes), progress, *board.events[-5:])
