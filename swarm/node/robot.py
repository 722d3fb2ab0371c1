"""The robot process: one robot's loop, its clock, its role (leader or follower).

Each tick at run time ``t`` (``k / rate + offset`` on the shared epoch, monotonic clock;
the offset is the robot's phase in the follow graph, :func:`swarm.agent.phase.tick_offsets`:
a follower ticks a phase step after its leaders, so on a healthy link it uses the state they
published earlier in the same period rather than in the previous one):

1. integrate the robot's own model over the time since the last tick with the inputs held
   (exact zero-order hold, :func:`swarm.model.unicycle.step`);
2. take the leaders' samples that arrived since the last tick, each stamped with its arrival
   (:class:`swarm.node.intake.Intake`), into their inboxes;
3. decide the inputs: :meth:`swarm.agent.role.LeaderRole.tick` (profile of ``t``) or
   :meth:`swarm.agent.role.FollowerRole.tick` (newest leader data, predicted to ``t``, into
   the follower's brain; braking when the data is stale or the leader is gone), the same
   code the simulator runs;
4. publish the state, stamped as it leaves (its pose stepped to that moment with the new
   inputs), and the telemetry (stamped with the tick's time), which carries the loop's
   statistics (every robot's, a leader's too): its smoothed rate, ticks missed and ticks run
   late, and its faults.

Slots whose time has wholly passed when a tick starts are skipped and counted as missed;
ticks that start more than half a period after their slot run and are counted as late
(:class:`swarm.node.clock.Deadlines`). The model is still integrated over the real elapsed
time, so the physics stays in real time. Each tick's telemetry has the counts up to and
including that tick, so the last one recorded is the loop's account of the run; only slots
found missed when the loop ends (a robot stalled across the end of its run) are not in it,
but they are in :class:`LoopStats` and the exit line.

Nothing a message carries stops the loop: the start signal is taken only with an epoch near
this machine's clock (:func:`swarm.wire.bounds.epoch_problem`), a tick that fails or decides
inputs that are not finite brakes the robot and is counted as a fault
(:mod:`swarm.agent.role`), and a publication that fails is counted and skipped.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Any

import zenoh

from swarm import config as cfg
from swarm.agent.phase import tick_offsets
from swarm.agent.role import FollowerRole, LeaderRole, telemetry
from swarm.model.unicycle import Pose, step
from swarm.net import keys, teardown
from swarm.net.stop import StopFlag
from swarm.node.clock import Deadlines, RunClock
from swarm.node.intake import Intake
from swarm.wire.bounds import epoch_problem
from swarm.wire.messages import State, Telemetry, WireError, decode_start, encode


@dataclass
class LoopStats:
    """How the loop keeps time: ticks run, deadlines missed, ticks run late (see
    :class:`~swarm.node.clock.Deadlines`), smoothed rate (Hz); ticks that failed (``faults``,
    each one braked), start signals refused (``starts_refused``), publications that failed
    and ticks whose intake failed (the session closing under the loop)."""

    ticks: int = 0
    missed: int = 0
    late: int = 0
    rate: float = 0.0
    faults: int = 0
    starts_refused: int = 0
    publish_errors: int = 0
    intake_errors: int = 0


class RobotNode:
    """One robot on a Zenoh session.

    Parameters
    ----------
    config : Config
        The formation.
    robot_id : str
        Which robot this process is.
    session : zenoh.Session
        An open session (closed by the caller).
    clock : RunClock
        The run's clock.
    stop : StopFlag
        Ends the loop when set.
    duration : float, optional
        Run time (s) at which the loop ends; the config's duration by default.
    """

    def __init__(
        self, config: cfg.Config, robot_id: str, session: zenoh.Session, clock: RunClock,
        stop: StopFlag, duration: float | None = None,
    ) -> None:
        self.config, self.session, self.clock, self.stop = config, session, clock, stop
        self.robot = config.robot(robot_id)
        self.formation = config.name
        self.duration = config.duration if duration is None else duration
        self.dt, self.d = config.dt, config.d
        self.pose = Pose(*self.robot.pose)
        self.u = (0.0, 0.0)
        self.seq = 0
        self.loop = LoopStats()
        self.offset = tick_offsets(config)[robot_id]  # s within the period
        self.deadlines = Deadlines(self.dt, self.offset)
        self._period = 0.0
        self.role: LeaderRole | FollowerRole = (
            LeaderRole(self.robot, self.dt) if self.robot.leader is not None
            else FollowerRole(config, self.robot, clock)
        )
        self.inboxes = getattr(self.role, "inboxes", [])
        self._declared: list[tuple[str, Any]] = []  # (what, entity), undeclared at the end
        self._complained = 0.0  # monotonic time of the last fault written to stderr
        self._state_pub = session.declare_publisher(keys.state_key(self.formation, robot_id))
        # Every robot publishes telemetry: a leader's carries its loop statistics and faults.
        self._telemetry_pub = session.declare_publisher(
            keys.telemetry_key(self.formation, robot_id))
        self._batch = config.telemetry_batch
        self._pending: list[Telemetry] = []  # ticks' telemetry not yet published (a batch)
        self._intake: Intake | None = None  # the leaders' subscribers, once declared

    def _on_start(self, sample: zenoh.Sample) -> None:
        # A refused start signal is ignored (the starter repeats the real one) and counted.
        try:
            epoch = decode_start(sample.payload.to_bytes(), self.formation).epoch
            why = epoch_problem(epoch, time.time())
        except WireError as exc:
            why = str(exc)
        except Exception as exc:  # noqa: BLE001 - a callback must not raise
            why = f"{type(exc).__name__}: {exc}"
        if why is None:
            self.clock.start(epoch)
            return
        self.loop.starts_refused += 1
        if self.loop.starts_refused <= 3:
            self._complain(f"start signal refused: {why}")

    def _complain(self, what: str) -> None:
        """A line on stderr, at most once a second (a flood must not fill the log)."""
        now = time.monotonic()
        if now - self._complained >= 1.0:
            self._complained = now
            sys.stderr.write(f"swarm robot {self.robot.id}: {what[:300]}\n")

    def _subscribe(self) -> None:
        if not self.clock.started:
            self._declared.append(("start subscriber", self.session.declare_subscriber(
                keys.start_key(self.formation), self._on_start)))
        self._intake = Intake(self.session, [
            (keys.state_key(self.formation, box.leader), box) for box in self.inboxes],
            self.clock.now_and_wall_ns, self.dt)
        for box, sub in self._intake.subscribers:
            self._declared.append((f"{box.leader} state subscriber", sub))
        for box in self.inboxes:
            # Liveliness changes are rare: a direct callback on Zenoh's thread.
            self._declared.append((f"{box.leader} liveliness subscriber",
                                   self.session.liveliness().declare_subscriber(
                keys.alive_key(self.formation, box.leader), zenoh.handlers.Callback(
                    lambda s, box=box: box.on_liveliness(s.kind == zenoh.SampleKind.PUT),
                    indirect=False),
                history=True,
            )))
        # Declared last: once others see this robot alive, its subscribers already exist.
        self._declared.append(("liveliness token", self.session.liveliness().declare_token(
            keys.alive_key(self.formation, self.robot.id))))

    def run(self, start_timeout: float | None = None) -> LoopStats:
        """Run the loop until the duration is reached or ``stop`` is set.

        Without an epoch, first wait (at most ``start_timeout`` s, if given) for the start
        signal on ``swarm/<formation>/start``; ``TimeoutError`` if it does not come.
        """
        self._subscribe()
        try:
            waited = 0.0
            while not self.clock.started and not self.stop.is_set():
                self.stop.wait(0.01)
                waited += 0.01
                if start_timeout is not None and waited > start_timeout:
                    raise TimeoutError(f"no start signal on {keys.start_key(self.formation)}")
            slots, t_prev, t_model = self.deadlines, 0.0, 0.0
            self.clock.sleep_until(slots.slot(), self.stop)
            # The last slot is the one of period duration * rate, at duration + offset: every
            # robot runs as many ticks as without phases (the model starts at rest at t = 0).
            end = self.duration + self.offset + 1e-9
            while not self.stop.is_set():
                t = self.clock.now()
                slots.catch_up(t)
                self.loop.missed = slots.missed
                if t > end:
                    break
                slots.begin(t)
                self.loop.late = slots.late
                self.pose = step(self.pose, *self.u, t - t_model, self.d)
                t_model = self.tick(t)
                self.loop.faults = self.role.faults
                self._rate(t - t_prev)
                t_prev = t
                if t + self.dt > end:
                    # The last tick: its batch goes now, a period before the session closes
                    # (a batch put just before the close can be lost).
                    self._publish_pending()
                self.clock.sleep_until(slots.next(), self.stop)
        finally:
            if self._pending:  # stopped early: publish the rest, and let it leave
                self._publish_pending()
                time.sleep(0.02)
            teardown.undeclare(self._declared, f"robot {self.robot.id}")
        return self.loop

    def _rate(self, period: float) -> None:
        # Smooth the period, then invert: smoothing 1/period would let one short catch-up
        # tick after a late one read as a rate far above the real one.
        self.loop.ticks += 1
        if period > 0:
            self._period = period if self._period == 0 else 0.95 * self._period + 0.05 * period
            self.loop.rate = 1.0 / self._period

    # -- one control tick ---------------------------------------------------------------
    def tick(self, t: float) -> float:
        """Decide this tick's inputs (the role's job) and publish state and telemetry.

        The state is stamped when it is published, its pose stepped from ``t`` with the new
        inputs (held from ``t`` on, as in the model), so that its stamp says how old it is
        when it leaves rather than when the tick began. Returns that stamp (run time, s).
        """
        if self._intake is not None:
            try:  # the leaders' samples since the last tick, into the inboxes
                self._intake.drain()
            except Exception as exc:  # noqa: BLE001 - the session may be closing under us;
                # the inboxes then go stale and the follower brakes
                self.loop.intake_errors += 1
                self._complain(f"intake failed: {type(exc).__name__}: {exc}")
        role = self.role
        faults = role.faults
        decision = role.tick(t, self.pose)
        if not all(math.isfinite(x) for x in decision.u):
            decision = role.fault(f"inputs {decision.u} at t = {t:.3f} s are not finite")
        if role.faults > faults:
            self._complain(f"fault {role.faults}: {role.last_fault}")
        self.u = decision.u
        sent = max(t, self.clock.now())
        self.pose = step(self.pose, *self.u, sent - t, self.d)
        try:
            self._state_pub.put(encode(State(
                self.formation, self.robot.id, self.seq, sent, *self.pose, *self.u)))
        except Exception as exc:  # noqa: BLE001 - the session may be closing under us
            self._publish_failed(exc)
        tel = telemetry(self.formation, self.robot.id, self.seq, t, decision, self.inboxes,
                        self.loop.rate, self.loop.missed, role.faults, self.loop.late)
        if self._batch == 1:
            self._put_telemetry(tel)
        else:
            self._pending.append(tel)
            if len(self._pending) >= self._batch:
                self._publish_pending()
        self.seq += 1
        return sent

    def _publish_pending(self) -> None:
        """Publish the batch of telemetry collected so far, if any (also when the loop ends,
        so the last tick's account of the loop is always published)."""
        if self._pending:
            batch, self._pending = self._pending, []
            self._put_telemetry(batch)

    def _put_telemetry(self, msg: Telemetry | list[Telemetry]) -> None:
        try:
            self._telemetry_pub.put(encode(msg))
        except Exception as exc:  # noqa: BLE001 - the session may be closing under us
            self._publish_failed(exc)

    def _publish_failed(self, exc: Exception) -> None:
        self.loop.publish_errors += 1
        self._complain(f"publish failed: {type(exc).__name__}: {exc}")
