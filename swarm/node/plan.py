"""The process plan of one run: which processes it needs, derived once from the config.

A run is a router, the recorder, one robot per robot of the config and the starter (the start
protocol of :mod:`swarm.node.start`). For each the plan says its name, its role, its ``swarm``
arguments, the credential file of ``swarm secrets`` it uses, whom it waits for, and when it
stops. Three renderers turn the plan into processes: ``swarm launch``
(:mod:`swarm.node.launch`: the recorder and the robots as children, the router and the
starter in-process), ``swarm compose`` (:mod:`swarm.node.compose`: one service each) and the
network lab (:class:`swarm.lab.lab.SwarmLab`: each in a namespace). The connection options
(the ``--connect`` endpoint, where the credential file is) are the renderer's: it puts them
between a process's head and tail arguments (:meth:`Process.argv`).

Pure: no Zenoh, no processes, no files.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TypeVar

from swarm import config as cfg
from swarm.net.acl import RECORDER, ROUTER, STARTER

__all__ = ["ROBOT", "RECORDER_ROLE", "STARTER_ROLE", "ROUTER_ROLE", "STOP_RANK", "STOP_GRACE",
           "Process", "router", "recorder", "robot", "starter",
           "plan", "stop_groups"]

ROBOT, RECORDER_ROLE, STARTER_ROLE, ROUTER_ROLE = "robot", "recorder", "starter", "router"
# The stop policy: robots first, so the recorder records their ends; then the recorder and
# the starter; the routers last, so every client leaves while its router is still there.
STOP_RANK = {ROBOT: 0, RECORDER_ROLE: 1, STARTER_ROLE: 1, ROUTER_ROLE: 2}
STOP_GRACE = 10.0  # s a stop group has between SIGINT and SIGKILL

T = TypeVar("T")


@dataclass(frozen=True)
class Process:
    """One process of a run.

    Attributes
    ----------
    name : str
        Its name: a robot's id, ``recorder``, ``start`` or ``router`` (a log's, a service's).
    role : str
        :data:`ROBOT`, :data:`RECORDER_ROLE`, :data:`STARTER_ROLE` or :data:`ROUTER_ROLE`.
    head, tail : tuple of str
        Its ``swarm`` arguments before and after the connection options.
    credential : str
        The file of ``swarm secrets`` it connects with (``r1.json5``).
    waits_for : tuple of str
        The processes that must be up before it is of use: the router, for its clients;
        every robot and the recorder, for the starter (it waits for their liveliness).
    """

    name: str
    role: str
    head: tuple[str, ...]
    tail: tuple[str, ...] = ()
    credential: str = ""
    waits_for: tuple[str, ...] = ()

    @property
    def stop_rank(self) -> int:
        """Its place in the stop order (:data:`STOP_RANK`): lower stops first."""
        return STOP_RANK[self.role]

    def argv(self, connection: Sequence[str] = ()) -> list[str]:
        """Its ``swarm`` arguments with the renderer's ``connection`` options in place."""
        return [*self.head, *connection, *self.tail]


def router(credential: str = f"{ROUTER}.json5") -> Process:
    """The router: ``swarm router`` (its listen and mesh options are the renderer's)."""
    return Process(ROUTER, ROUTER_ROLE, ("router",), credential=credential)


def recorder(config: cfg.Config, config_file: str, recording: str,
             until: float | None = None, bound: float | None = None) -> Process:
    """``swarm record`` of the formation into ``recording``, with the config ``config_file``.

    A recorder that nobody stops ends by itself: ``until`` s of run time after the epoch
    (``--until``), and ``bound`` s after its own start (``--duration``) if the run never
    starts. Stopped by a signal otherwise.
    """
    tail: tuple[str, ...] = ("--config", config_file, "--out", recording)
    if until is not None:
        tail += ("--until", f"{until:g}")
    if bound is not None:
        tail += ("--duration", f"{bound:g}")
    return Process(RECORDER, RECORDER_ROLE, ("record", "--formation", config.name), tail,
                   f"{RECORDER}.json5", (ROUTER,))


def robot(config: cfg.Config, rid: str, config_file: str,
          duration: float | None = None) -> Process:
    """``swarm robot`` of robot ``rid``; ``duration`` (s): its run time if not the file's.

    ``ValueError`` if the config has no robot ``rid``.
    """
    if rid not in {r.id for r in config.robots}:
        raise ValueError(f"plan: formation {config.name!r} has no robot {rid!r}")
    tail = ("--duration", repr(duration)) if duration is not None else ()
    return Process(rid, ROBOT, ("robot", config_file, "--id", rid), tail, f"{rid}.json5",
                   (ROUTER,))


def starter(config: cfg.Config, config_file: str) -> Process:
    """``swarm start``: waits for every robot and the recorder, then sends the epoch."""
    return Process(STARTER, STARTER_ROLE, ("start", config_file), (), f"{STARTER}.json5",
                   (RECORDER, *(r.id for r in config.robots)))


def plan(config: cfg.Config, config_file: str, recording: str, duration: float | None = None,
         record_until: float | None = None,
         record_bound: float | None = None) -> tuple[Process, ...]:
    """Every process of a run of ``config``, in start order.

    Parameters
    ----------
    config : Config
        The formation.
    config_file : str
        The config file as the processes see it (they read it).
    recording : str
        The recording's path as the recorder sees it.
    duration : float, optional
        The robots' run time (s), if not the file's.
    record_until, record_bound : float, optional
        When the recorder stops by itself (s): run time after the epoch, and time after its
        own start if the run never starts (:func:`recorder`). Nobody stops a compose service.

    Returns
    -------
    tuple of Process
        The router, the recorder, the robots in config order, the starter: each after those
        it waits for.
    """
    return (router(), recorder(config, config_file, recording, record_until, record_bound),
            *(robot(config, r.id, config_file, duration) for r in config.robots),
            starter(config, config_file))


def stop_groups(items: Iterable[T], role: Callable[[T], str] = operator.attrgetter("role")) \
        -> list[list[T]]:
    """``items`` (processes, or anything with a ``role``) grouped by stop order, first first:
    robots, then the recorder and the starter, then the routers; empty groups left out.

    ``ValueError`` for an item whose role is not one of :data:`STOP_RANK`.
    """
    ranked: dict[int, list[T]] = {}
    for item in items:
        r = role(item)
        if r not in STOP_RANK:
            raise ValueError(f"stop_groups: unknown role {r!r} (one of {', '.join(STOP_RANK)})")
        ranked.setdefault(STOP_RANK[r], []).append(item)
    return [ranked[k] for k in sorted(ranked)]
