"""The launch's progress as plain lines, for a log, a pipe or a terminal without the live board.

Every few seconds (:func:`interval`) one line from what the board (:mod:`swarm.node.board`)
already holds: the run time, the worst distance error the followers report now and the worst
seen so far, and the ticks missed so far; the board's events (deaths, lost tokens, the
interruption) each on a line of their own as they come. Each line ends with a newline, so a
log read while the run goes on, or cut by a kill, holds whole lines.
"""

from __future__ import annotations

import math

from rich.console import Console

from swarm import config as cfg
from swarm.node.board import Board
from swarm.wire.messages import Telemetry


def interval(duration: float) -> float:
    """Seconds between two progress lines: a tenth of the run, within 1 to 10 s."""
    return min(10.0, max(1.0, duration / 10.0))


def distance_error(robot: cfg.Robot, tel: Telemetry) -> float | None:
    """The follower's largest distance error (m): ``l-phi``'s first, either of ``l-l``'s."""
    if robot.follow is None or tel.errors is None:
        return None
    errors = tel.errors if isinstance(robot.follow, cfg.LL) else tel.errors[:1]
    return max(abs(e) for e in errors)


class ProgressLines:
    """Prints the progress of one launch on ``console``, a line every ``every`` s at most."""

    def __init__(self, config: cfg.Config, console: Console, every: float) -> None:
        self.config, self.console, self.every = config, console, every
        self.worst = (0.0, "")  # the largest distance error seen so far (m) and whose
        self._next = -math.inf  # run time of the next line
        self._shown = 0  # events already printed

    def say(self, text: str) -> None:
        self.console.print(f"swarm launch: {text}", markup=False, highlight=False,
                           soft_wrap=True)

    def events(self, board: Board) -> None:
        """Print the board's events not printed yet."""
        for event in board.events[self._shown:]:
            self.say(event)
        self._shown = len(board.events)

    def update(self, t: float, board: Board, final: bool = False) -> None:
        """Note the board at run time ``t`` (s); print its new events, and a line if due (or
        ``final``: the run's last)."""
        self.events(board)
        now = self._now_worst(board)
        if now is not None and now[0] > self.worst[0]:
            self.worst = now
        if t >= self._next or final:
            self._next = t + self.every
            self.say(self.line(t, board, now))

    def line(self, t: float, board: Board, now: tuple[float, str] | None) -> str:
        """``t = 12.0 of 60 s; worst error 0.021 m now (r3), 0.412 m so far (r2); ...``."""
        config = self.config
        parts = [f"t = {max(t, 0.0):.1f} of {config.duration:g} s"]
        if now is not None:
            parts.append(f"worst error {now[0]:.3f} m now ({now[1]}), {self.worst[0]:.3f} m "
                         f"so far ({self.worst[1]})")
        missed = {rid: tel.missed for rid, tel in board.telemetry.items()}
        if missed:
            most = max(missed, key=missed.__getitem__)
            parts.append(f"missed ticks {sum(missed.values())}"
                         + (f" (most {most}: {missed[most]})" if missed[most] else ""))
        heard = len(board.telemetry)
        if heard < len(config.robots):
            parts.append(f"{len(config.robots) - heard} robots not heard yet")
        return "; ".join(parts)

    def _now_worst(self, board: Board) -> tuple[float, str] | None:
        errors = [(e, r.id) for r in self.config.robots
                  if (tel := board.telemetry.get(r.id)) is not None
                  and (e := distance_error(r, tel)) is not None and math.isfinite(e)]
        return max(errors) if errors else None
