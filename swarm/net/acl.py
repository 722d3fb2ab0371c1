"""The router's access-control list for one formation (Zenoh 1.10 ``access_control``).

Least privilege, default deny. Who may do what (``f`` the formation, ``X`` a robot, ``L`` its
leaders):

- robot ``X``: put ``swarm/f/X/state`` and ``swarm/f/X/telemetry``; declare the liveliness
  token ``swarm/f/X/alive``; subscribe to ``swarm/f/L/state`` and ``swarm/f/start``; watch
  (subscribe, query) the liveliness of ``swarm/f/L/alive``;
- the recorder: subscribe to ``swarm/f/**``; watch ``swarm/f/*/alive``; declare its own token
  ``swarm/f/.recorder/alive``; put nothing;
- the starter: put ``swarm/f/start``; watch ``swarm/f/*/alive``.

Each permission is two rules: the client's message into the router (ingress) and, for what it
receives, the router's message out to it (egress), because the router filters both ways. The
messages needed were found by experiment with Zenoh 1.10 (tests/test_security.py keeps them
honest): a liveliness subscriber with ``history=True`` sends ``declare_liveliness_subscriber``
and is answered with ``liveliness_token`` declarations (no ``liveliness_query``); a declared
publisher stops sending unless the router may tell it of subscribers (egress
``declare_subscriber``). Rule ids read ``<client>:<what>``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from swarm.net import keys

RECORDER = "recorder"
STARTER = "start"
ROUTER = "router"
RESERVED = (RECORDER, STARTER, ROUTER)  # client names that are not robots

# Zenoh message kinds, grouped by what a client does with them.
_WATCH_IN = ["declare_liveliness_subscriber"]
_WATCH_OUT = ["liveliness_token"]


def robot_user(robot: str) -> str:
    """The Zenoh username (and certificate common name) of robot ``robot``."""
    return f"robot-{robot}"


def client_names(robots: Sequence[str]) -> dict[str, str]:
    """Client (file) name -> Zenoh username / certificate common name, robots first."""
    names = {r: robot_user(r) for r in robots}
    names[RECORDER] = f"swarm-{RECORDER}"
    names[STARTER] = f"swarm-{STARTER}"
    return names


def _rule(rid: str, flow: str, messages: list[str], key_exprs: list[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": [flow], "messages": messages,
            "key_exprs": key_exprs}


def _grants(formation: str, client: str, leaders: Sequence[str]) -> list[tuple]:
    """(name, flow, messages, key expressions) that ``client`` is allowed."""
    f = formation
    alive_all = keys.alive_glob(f)
    watch_all = [("watch-alive", "ingress", _WATCH_IN, [alive_all]),
                 ("see-alive", "egress", _WATCH_OUT, [alive_all])]
    if client == RECORDER:
        return [
            ("subscribe-all", "ingress", ["declare_subscriber"], [keys.formation_glob(f)]),
            ("hear-all", "egress", ["put"], [keys.formation_glob(f)]),
            *watch_all,
            ("own-token", "ingress", ["liveliness_token"], [keys.recorder_alive_key(f)]),
        ]
    # Declared publishers send only once they know of a matching subscriber, and the
    # recorder's is swarm/f/**: a publisher must be told of it (it learns no data by it).
    learn = ("learn-subscribers", "egress", ["declare_subscriber"], [keys.formation_glob(f)])
    if client == STARTER:
        return [("put-start", "ingress", ["put"], [keys.start_key(f)]), learn, *watch_all]
    grants = [
        ("put-own", "ingress", ["put"], [keys.state_key(f, client),
                                         keys.telemetry_key(f, client)]),
        learn,
        ("own-token", "ingress", ["liveliness_token"], [keys.alive_key(f, client)]),
        ("subscribe-start", "ingress", ["declare_subscriber"], [keys.start_key(f)]),
        ("hear-start", "egress", ["put"], [keys.start_key(f)]),
    ]
    if leaders:
        states = [keys.state_key(f, lead) for lead in leaders]
        alive = [keys.alive_key(f, lead) for lead in leaders]
        grants += [
            ("subscribe-leaders", "ingress", ["declare_subscriber"], states),
            ("hear-leaders", "egress", ["put"], states),
            ("watch-leaders", "ingress", _WATCH_IN, alive),
            ("see-leaders", "egress", _WATCH_OUT, alive),
        ]
    return grants


def access_control(formation: str, leaders: Mapping[str, Sequence[str]],
                   subject_field: str = "usernames") -> dict[str, Any]:
    """The ``access_control`` section of the router's config.

    Parameters
    ----------
    formation : str
        Formation name (``swarm/<formation>/...``).
    leaders : mapping of str to sequence of str
        Every robot id -> the ids of its leaders (empty for a leader).
    subject_field : str
        How the router recognises a client: ``"usernames"`` (user/password authentication)
        or ``"cert_common_names"`` (mutual TLS).
    """
    clients = {**{r: list(ls) for r, ls in leaders.items()}, RECORDER: [], STARTER: []}
    names = client_names(list(leaders))
    rules, subjects, policies = [], [], []
    for client, lead in clients.items():
        ids = []
        for name, flow, messages, key_exprs in _grants(formation, client, lead):
            ids.append(f"{client}:{name}")
            rules.append(_rule(ids[-1], flow, messages, key_exprs))
        subjects.append({"id": client, subject_field: [names[client]]})
        policies.append({"id": client, "rules": ids, "subjects": [client]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}
