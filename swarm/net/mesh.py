"""A mesh of routers for one formation (``swarm secrets --mesh NAME=HOST[:PORT] ...``).

Every router of a mesh is a router of the formation as :mod:`swarm.net.secrets` writes one:
the same clients, the same access-control list. On top of it each router knows the others as
subjects of their own, allowed to pass the formation's traffic (``swarm/<formation>/**``) both
ways, and nothing else. Router ``i`` of the list connects to every router before it (a full
mesh); the clients' files name every router, so a client reaches whichever answers first.

How a router knows another one:

- **mutual TLS** (``--tls``): each router holds a certificate of the formation's CA with its
  own common name (``swarm-router-<name>``), valid both to serve and to connect. A TLS link
  proves the certificate of the side across it to both ends, so each router's list names the
  others by common name, on the link it accepted as on the link it opened. This is exactly as
  authenticated as a client of one router: a router without a certificate of this CA cannot
  connect, and one holding a client's certificate gets that client's rights.
- **user/password**: the connecting router gives a user of its own (``swarm-router-<name>``,
  in the shared dictionary), and the router it reaches names it by that user and its Zenoh
  id (fixed in both files). Password authentication is one-way: the side that connects checks
  no password, and names the router it reached by its claimed Zenoh id alone. Use TLS
  between routers on any network you do not control.
"""

from __future__ import annotations

import re
import secrets as _random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from swarm.net import keys

# What routers exchange about a formation: data, declarations and liveliness, both ways.
MESH_MESSAGES = ["put", "delete", "declare_subscriber", "declare_queryable", "query", "reply",
                 "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]
_NAME = re.compile(r"[a-z0-9][a-z0-9_-]{0,31}")


@dataclass(frozen=True)
class MeshRouter:
    """One router of a mesh: its name and where the others and its clients reach it."""

    name: str
    host: str
    port: int

    @property
    def user(self) -> str:
        """Its Zenoh user name and certificate common name."""
        return f"swarm-router-{self.name}"

    @property
    def file(self) -> str:
        """Its files' stem in the secrets directory (``router-<name>``)."""
        return f"router-{self.name}"


def parse_router(text: str, default_port: int) -> MeshRouter:
    """``NAME=HOST`` or ``NAME=HOST:PORT`` (an IPv6 address in brackets) as a MeshRouter.

    Raises
    ------
    ValueError
        Naming what is wrong with ``text``.
    """
    name, sep, where = text.partition("=")
    if not sep or not where:
        raise ValueError(f"--mesh {text!r}: expected NAME=HOST or NAME=HOST:PORT")
    if not _NAME.fullmatch(name):
        raise ValueError(f"--mesh {text!r}: router name {name!r} must be 1-32 lowercase "
                         "letters, digits, '-' or '_', starting with a letter or digit")
    host, port = where, default_port
    m = re.fullmatch(r"\[([^\]]+)\](?::(\d+))?|([^:\[\]]+)(?::(\d+))?", where)
    if m is None:
        raise ValueError(f"--mesh {text!r}: {where!r} is not HOST or HOST:PORT")
    host = m[1] or m[3]
    digits = m[2] or m[4]
    if digits is not None:
        port = int(digits)
    if not 0 < port < 65536:
        raise ValueError(f"--mesh {text!r}: port {port} is not a TCP port (1-65535)")
    return MeshRouter(name, host, port)


def check_mesh(routers: Sequence[MeshRouter], robots: Sequence[str]) -> None:
    """Raise ``ValueError`` for a mesh that cannot be written: fewer than two routers, a name
    or an address twice, or a robot whose files would be a router's."""
    if len(routers) < 2:
        raise ValueError("--mesh: a mesh needs at least two routers")
    names = [r.name for r in routers]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"--mesh: router {twice[0]!r} named twice")
    places = [(r.host, r.port) for r in routers]
    shared = sorted({p for p in places if places.count(p) > 1})
    if shared:
        raise ValueError(f"--mesh: two routers at {shared[0][0]}:{shared[0][1]}")
    clash = sorted(set(robots) & {r.file for r in routers})
    if clash:
        raise ValueError(f"robot id {clash[0]!r} is the file name of a mesh router; rename "
                         "the robot or the router")


def zenoh_ids(routers: Sequence[MeshRouter]) -> dict[str, str]:
    """A fresh Zenoh id per router: 16 hex digits, the first not 0 (Zenoh refuses that)."""
    return {r.name: f"{1 + _random.randbelow(15):x}{_random.token_hex(8)[1:]}" for r in routers}


def mesh_access(formation: str, routers: Sequence[MeshRouter], me: MeshRouter,
                zids: dict[str, str], tls: bool) -> dict[str, list[dict[str, Any]]]:
    """The rules, subjects and policy that router ``me`` adds to the formation's list for
    the other routers of the mesh (see the module's docstring for how it knows them)."""
    rules = [{"id": f"mesh:{flow}", "permission": "allow", "flows": [flow],
              "messages": MESH_MESSAGES, "key_exprs": [keys.formation_glob(formation)]}
             for flow in ("ingress", "egress")]
    mine = routers.index(me)
    subjects = []
    for i, other in enumerate(routers):
        if other == me:
            continue
        if tls:
            subjects.append({"id": f"mesh-{other.name}", "cert_common_names": [other.user]})
        elif i > mine:  # it connects to me: its password proved its user, and its id
            subjects.append({"id": f"mesh-{other.name}", "usernames": [other.user],
                             "zids": [zids[other.name]]})
        else:  # I connect to it: the link has no user name on my side
            subjects.append({"id": f"mesh-{other.name}", "zids": [zids[other.name]]})
    policy = {"id": "mesh", "rules": [r["id"] for r in rules],
              "subjects": [s["id"] for s in subjects]}
    return {"rules": rules, "subjects": subjects, "policies": [policy]}


def connects_to(routers: Sequence[MeshRouter], me: MeshRouter) -> list[MeshRouter]:
    """The routers ``me`` connects to: every one listed before it."""
    return list(routers[:routers.index(me)])
