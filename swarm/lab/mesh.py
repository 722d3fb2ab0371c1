"""Credentials and access control for a mesh of routers, on top of ``swarm secrets``.

``swarm secrets`` writes one router's file: a user/password dictionary and an ACL that names
clients only. Two routers started with that same file (``swarm router --connect`` on one)
pass each other nothing: the one that connects has no password to give, and even with one
(a user the other's ACL allows) the formation's traffic does not cross, because the
connecting router's own ACL denies by default what it does not name, and the other router is
none of its clients. What works (found in this lab with Zenoh 1.10; see :func:`mesh_files`):

- the connecting router authenticates with a user of its own (``swarm-mesh-<name>``, added to
  the shared dictionary);
- the router it connects to recognises it by that user name *and* its Zenoh id (fixed in
  both files), and lets it put, subscribe and declare liveliness on ``swarm/<formation>/**``
  both ways;
- the connecting router recognises the other by its Zenoh id alone: user/password
  authentication is one-way (only the side that accepts checks a password), so on the side
  that connects the link has no user name to match.

So router B trusts router A on a claimed id. In our runs a client holding a robot's
credentials that claimed A's id (client, peer or router mode) received nothing from B, with A
connected or cut off, but that is Zenoh's behaviour, not a guarantee: on a network you do not
control use TLS between the routers.
"""

from __future__ import annotations

import json
import os
import secrets as _random
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from swarm.net import keys

# What routers exchange about a formation: data, declarations and liveliness, both ways.
MESH_MESSAGES = ["put", "delete", "declare_subscriber", "declare_queryable", "query", "reply",
                 "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def read_json5(path: Path) -> dict[str, Any]:
    """A file of ``swarm secrets`` (JSON behind ``//`` comment lines)."""
    return json.loads("".join(line for line in path.read_text().splitlines(True)
                              if not line.lstrip().startswith("//")))


def _write_private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.write(fd, text.encode())
    finally:
        os.close(fd)


def mesh_files(secrets_dir: Path, formation: str, routers: Sequence[str],
               links: Sequence[tuple[str, str]]) -> dict[str, Path]:
    """A router file per mesh router, from ``secrets_dir/router.json5``.

    Parameters
    ----------
    secrets_dir : Path
        Written by ``swarm secrets`` (user/password mode: ``router.json5``, ``users.txt``).
    formation : str
        The formation whose keys the routers pass on.
    routers : sequence of str
        Router names; each gets ``secrets_dir/mesh-<name>.json5`` (a fixed Zenoh id, the shared
        dictionary, the formation's ACL plus its mesh neighbours).
    links : sequence of (str, str)
        ``(b, a)``: router ``b`` connects to router ``a`` (``swarm router --connect``).

    Returns
    -------
    dict of str to Path
        Router name -> its file (mode 0600).
    """
    base = read_json5(secrets_dir / "router.json5")
    if "usrpwd" not in base.get("transport", {}).get("auth", {}):
        raise ValueError("mesh_files: needs the user/password files of swarm secrets "
                         "(not --tls)")
    # 16 hex digits, the first not 0: Zenoh refuses an id with a leading zero.
    zids = {r: f"{1 + _random.randbelow(15):x}{_random.token_hex(8)[1:]}" for r in routers}
    passwords = {b: _random.token_urlsafe(24) for b, _ in links}
    with (secrets_dir / "users.txt").open("a") as users:
        users.writelines(f"swarm-mesh-{b}:{passwords[b]}\n" for b in passwords)
    glob = keys.formation_glob(formation)
    files = {}
    for r in routers:
        doc = json.loads(json.dumps(base))
        doc["id"] = zids[r]
        acl = doc["access_control"]
        rules = [{"id": f"mesh:{flow}", "permission": "allow", "flows": [flow],
                  "messages": MESH_MESSAGES, "key_exprs": [glob]}
                 for flow in ("ingress", "egress")]
        subjects = []
        for b, a in links:
            if a == r:  # b connects to me: its password proved who it is, and its id
                subjects.append({"id": f"mesh-{b}", "usernames": [f"swarm-mesh-{b}"],
                                 "zids": [zids[b]]})
            elif b == r:  # I connect to a: the link has no user name on my side
                subjects.append({"id": f"mesh-{a}", "zids": [zids[a]]})
                doc["transport"]["auth"]["usrpwd"].update(user=f"swarm-mesh-{b}",
                                                          password=passwords[b])
        if subjects:
            acl["rules"] += rules
            acl["subjects"] += subjects
            acl["policies"].append({"id": "mesh", "rules": [x["id"] for x in rules],
                                    "subjects": [s["id"] for s in subjects]})
        path = secrets_dir / f"mesh-{r}.json5"
        _write_private(path, f"// Mesh router {r!r} of formation {formation!r} "
                             f"(swarm.lab.mesh).\n" + json.dumps(doc, indent=2) + "\n")
        files[r] = path
    return files
