"""``swarm secrets``: one formation's Zenoh credentials and the router's access control.

Writes into a directory (mode 0700; every file 0600, readable by its owner only):

- ``router.json5``: listen endpoint, authentication (user/password dictionary, or mutual TLS)
  and the access-control list of :mod:`swarm.net.acl`; for a mesh instead, a
  ``router-<name>.json5`` per router, each knowing the others (:mod:`swarm.net.mesh`);
- ``<robot id>.json5``, ``recorder.json5``, ``start.json5``: each client's endpoint and
  credentials, for ``--zenoh-config``;
- ``users.txt`` (user/password: the router's dictionary), or with TLS ``ca.pem`` and a key and
  certificate per party (``<name>.key``, ``<name>.pem``).

Paths inside the files are absolute: the directory itself, or ``files_at`` where the processes
will see it (a container's mount point).
"""

from __future__ import annotations

import json
import os
import re
import secrets as _random
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm.net.acl import RESERVED, ROUTER, access_control, client_names
from swarm.net.mesh import MeshRouter, check_mesh, connects_to, mesh_access, zenoh_ids

LOOPBACK = ("127.0.0.1", "localhost", "::1")
# Not robot ids: their files would collide with the router's, the CA's or a service's.
RESERVED_IDS = (*RESERVED, "ca")


def _write(path: Path, data: bytes | str) -> None:
    """Write ``path`` readable by its owner only (also when it already existed)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, data.encode() if isinstance(data, str) else data)
    finally:
        os.close(fd)


def _json5(comment: str, doc: dict[str, Any]) -> str:
    lines = "".join(f"// {line}\n" for line in comment.splitlines())
    text = json.dumps(doc, indent=2)
    # Lists of strings on one line: an ACL rule then reads as one short block.
    text = re.sub(r'\[\s+("[^"\n]*"(?:,\s+"[^"\n]*")*)\s+\]',
                  lambda m: "[" + re.sub(r",\s+", ", ", m[1]) + "]", text)
    return lines + text + "\n"


def credential_name(conf_json: str) -> str | None:
    """The user name a client config authenticates with (``None`` if none or TLS).

    ``conf_json`` is ``zenoh.Config.get_json("transport/auth/usrpwd/user")``.
    """
    user = json.loads(conf_json)
    return user if isinstance(user, str) and user else None


def _base(mode: str, endpoints: dict[str, Any]) -> dict[str, Any]:
    return {"mode": mode, **endpoints, "scouting": {"multicast": {"enabled": False}}}


def _tls(at: Path, side: str, stem: str) -> dict[str, Any]:
    """The TLS link section with ``stem``'s key and certificate for ``side`` (listen or
    connect, or both: ``"listen,connect"``)."""
    tls: dict[str, Any] = {"root_ca_certificate": str(at / "ca.pem"), "enable_mtls": True}
    for s in side.split(","):
        tls |= {f"{s}_private_key": str(at / f"{stem}.key"),
                f"{s}_certificate": str(at / f"{stem}.pem")}
    return {"link": {"protocols": ["tls"], "tls": tls}}


def _stale(out: Path, tls: bool, names: Sequence[str], routers: Sequence[str]) -> list[Path]:
    """Files of an earlier generation in another mode, or of other routers, that must not
    linger beside the new ones (a removed router's key would still open the mesh)."""
    keep = {*names, *routers}
    stale = [out / "users.txt"] if tls else [
        out / "ca.pem", *(out / f"{n}.{ext}" for n in keep for ext in ("key", "pem"))]
    for path in out.glob("router*"):
        if path.suffix in (".json5", ".key", ".pem") and path.stem not in keep:
            stale.append(path)
    return stale


def write_secrets(
    out: Path, formation: str, leaders: Mapping[str, Sequence[str]], *, tls: bool = False,
    router_host: str = "127.0.0.1", port: int = 7447, listen_host: str | None = None,
    files_at: str | None = None, mesh: Sequence[MeshRouter] = (),
) -> list[Path]:
    """Write a formation's secrets into ``out``; returns the files written.

    Parameters
    ----------
    out : Path
        Directory, created (or tightened) to mode 0700.
    formation : str
        Formation name.
    leaders : mapping of str to sequence of str
        Every robot id -> the ids of its leaders.
    tls : bool
        Mutual TLS with a private CA (subjects by certificate common name) instead of
        user/password over plain TCP.
    router_host, port : str, int
        Where clients find the router (``tcp/`` or ``tls/HOST:PORT`` in their files); with TLS
        the router's certificate is valid for this host, ``localhost``, ``127.0.0.1`` and
        ``router`` (docker compose's service name).
    listen_host : str, optional
        The router's listen address; default ``router_host`` if it is loopback, else every
        interface (``0.0.0.0``).
    files_at : str, optional
        The directory's absolute path as the processes see it (default: ``out`` resolved).
    mesh : sequence of MeshRouter, optional
        Instead of one router, a mesh of these (:mod:`swarm.net.mesh`): a file
        ``router-<name>.json5`` each (and its key and certificate with TLS); the clients'
        files name every router. ``router_host``, ``port`` and ``listen_host`` are then
        unused: each router listens at its own host (every interface unless loopback).

    Raises
    ------
    ValueError
        A robot id that is reserved (``router``, ``recorder``, ``start``, ``ca``), or a
        mesh that cannot be (:func:`swarm.net.mesh.check_mesh`).
    """
    clash = sorted(set(leaders) & set(RESERVED_IDS))
    if clash:
        raise ValueError(f"robot id {clash[0]!r} is reserved for a file of swarm secrets "
                         f"({', '.join(RESERVED_IDS)}); rename the robot")
    if mesh:
        check_mesh(mesh, list(leaders))
    out.mkdir(parents=True, exist_ok=True, mode=0o700)
    out.chmod(0o700)
    at = Path(files_at) if files_at else out.resolve()
    proto = "tls" if tls else "tcp"
    routers = list(mesh) or [MeshRouter(
        "", listen_host or (router_host if router_host in LOOPBACK else "0.0.0.0"), port)]
    stems = {r.name: (r.file if mesh else ROUTER) for r in routers}
    names = client_names(list(leaders))
    for path in _stale(out, tls, list(names), list(stems.values())):
        path.unlink(missing_ok=True)
    written: list[Path] = []

    def put(name: str, data: bytes | str) -> None:
        _write(out / name, data)
        written.append(out / name)

    def listen_at(r: MeshRouter) -> str:
        return r.host if not mesh or r.host in LOOPBACK else "0.0.0.0"

    reach = [f"{proto}/{r.host}:{r.port}" for r in routers] if mesh else \
        [f"{proto}/{router_host}:{port}"]
    docs = {r.name: _base("router", {"listen": {"endpoints": [
        f"{proto}/{listen_at(r)}:{r.port}"]}}) for r in routers}
    zids = zenoh_ids(routers) if mesh else {}
    for r in routers:
        if mesh:
            docs[r.name]["id"] = zids[r.name]
            docs[r.name]["connect"] = {"endpoints": [
                f"{proto}/{o.host}:{o.port}" for o in connects_to(routers, r)]}
    clients = {c: _base("client", {"connect": {"endpoints": reach}}) for c in names}
    if tls:
        from swarm.net.pki import Authority

        ca = Authority(f"swarm {formation} CA")
        put("ca.pem", ca.cert_pem())
        for r in routers:
            hosts = [router_host, "localhost", "127.0.0.1", ROUTER] if not mesh else \
                [r.host, "localhost", "127.0.0.1", r.name]
            cn = r.user if mesh else f"swarm-{ROUTER}"
            key, cert = ca.issue(cn, server_names=list(dict.fromkeys(hosts)),
                                 connects=bool(mesh))
            put(f"{stems[r.name]}.key", key)
            put(f"{stems[r.name]}.pem", cert)
            docs[r.name]["transport"] = _tls(at, "listen,connect" if mesh else "listen",
                                             stems[r.name])
        for c, cn in names.items():
            key, cert = ca.issue(cn)
            put(f"{c}.key", key)
            put(f"{c}.pem", cert)
            clients[c]["transport"] = _tls(at, "connect", c)
        subject_field = "cert_common_names"
    else:
        passwords = {c: _random.token_urlsafe(24) for c in names}
        joining = {r.name: _random.token_urlsafe(24) for r in routers if connects_to(routers, r)}
        put("users.txt", "".join(f"{names[c]}:{passwords[c]}\n" for c in names)
            + "".join(f"{r.user}:{joining[r.name]}\n" for r in routers if r.name in joining))
        for r in routers:
            auth: dict[str, Any] = {"dictionary_file": str(at / "users.txt")}
            if r.name in joining:  # it connects to other routers: its own user
                auth |= {"user": r.user, "password": joining[r.name]}
            docs[r.name]["transport"] = {"auth": {"usrpwd": auth}}
        for c in names:
            clients[c]["transport"] = {"auth": {"usrpwd": {"user": names[c],
                                                           "password": passwords[c]}}}
        subject_field = "usernames"
    how = "mutual TLS" if tls else "user/password"
    for r in routers:
        acl = access_control(formation, leaders, subject_field)
        if mesh:
            for part, entries in mesh_access(formation, routers, r, zids, tls).items():
                acl[part] += entries
        docs[r.name]["access_control"] = acl
        what = f"Mesh router {r.name!r}" if mesh else "Zenoh router"
        put(f"{stems[r.name]}.json5", _json5(
            f"{what} of formation {formation!r}: {how}, access control (swarm secrets).\n"
            f"Run: swarm router --zenoh-config {stems[r.name]}.json5", docs[r.name]))
    for c in names:
        put(f"{c}.json5", _json5(
            f"Zenoh client {names[c]!r} of formation {formation!r} ({how}; swarm secrets).\n"
            "Use with --zenoh-config; keep it private: it is this client's credential.",
            clients[c]))
    return written
