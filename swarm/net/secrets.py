"""``swarm secrets``: one formation's Zenoh credentials and the router's access control.

Writes into a directory (mode 0700; every file 0600, readable by its owner only):

- ``router.json5``: listen endpoint, authentication (user/password dictionary, or mutual TLS)
  and the access-control list of :mod:`swarm.net.acl`;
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


def _base(mode: str, endpoints: dict[str, list[str]]) -> dict[str, Any]:
    return {"mode": mode, **endpoints, "scouting": {"multicast": {"enabled": False}}}


def write_secrets(
    out: Path, formation: str, leaders: Mapping[str, Sequence[str]], *, tls: bool = False,
    router_host: str = "127.0.0.1", port: int = 7447, listen_host: str | None = None,
    files_at: str | None = None,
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

    Raises
    ------
    ValueError
        A robot id that is reserved (``router``, ``recorder``, ``start``, ``ca``).
    """
    clash = sorted(set(leaders) & set(RESERVED_IDS))
    if clash:
        raise ValueError(f"robot id {clash[0]!r} is reserved for a file of swarm secrets "
                         f"({', '.join(RESERVED_IDS)}); rename the robot")
    out.mkdir(parents=True, exist_ok=True, mode=0o700)
    out.chmod(0o700)
    at = Path(files_at) if files_at else out.resolve()
    proto = "tls" if tls else "tcp"
    listen_host = listen_host or (router_host if router_host in LOOPBACK else "0.0.0.0")
    names = client_names(list(leaders))
    written: list[Path] = []

    # Regenerating in the other mode: the previous mode's credentials must not linger.
    stale = ["users.txt"] if tls else [
        "ca.pem", *(f"{n}.{ext}" for n in (*names, ROUTER) for ext in ("key", "pem"))]
    for name in stale:
        (out / name).unlink(missing_ok=True)

    def put(name: str, data: bytes | str) -> None:
        _write(out / name, data)
        written.append(out / name)

    router = _base("router", {"listen": {"endpoints": [f"{proto}/{listen_host}:{port}"]}})
    clients = {c: _base("client", {"connect": {"endpoints": [f"{proto}/{router_host}:{port}"]}})
               for c in names}
    if tls:
        from swarm.net.pki import Authority

        ca = Authority(f"swarm {formation} CA")
        put("ca.pem", ca.cert_pem())
        hosts = list(dict.fromkeys([router_host, "localhost", "127.0.0.1", ROUTER]))
        key, cert = ca.issue(f"swarm-{ROUTER}", server_names=hosts)
        put("router.key", key)
        put("router.pem", cert)
        router["transport"] = {"link": {"protocols": ["tls"], "tls": {
            "root_ca_certificate": str(at / "ca.pem"), "enable_mtls": True,
            "listen_private_key": str(at / "router.key"),
            "listen_certificate": str(at / "router.pem")}}}
        for c, cn in names.items():
            key, cert = ca.issue(cn)
            put(f"{c}.key", key)
            put(f"{c}.pem", cert)
            clients[c]["transport"] = {"link": {"protocols": ["tls"], "tls": {
                "root_ca_certificate": str(at / "ca.pem"), "enable_mtls": True,
                "connect_private_key": str(at / f"{c}.key"),
                "connect_certificate": str(at / f"{c}.pem")}}}
        subject_field = "cert_common_names"
    else:
        passwords = {c: _random.token_urlsafe(24) for c in names}
        put("users.txt", "".join(f"{names[c]}:{passwords[c]}\n" for c in names))
        router["transport"] = {"auth": {"usrpwd": {"dictionary_file": str(at / "users.txt")}}}
        for c in names:
            clients[c]["transport"] = {"auth": {"usrpwd": {"user": names[c],
                                                           "password": passwords[c]}}}
        subject_field = "usernames"
    router["access_control"] = access_control(formation, leaders, subject_field)
    how = "mutual TLS" if tls else "user/password"
    put("router.json5", _json5(
        f"Zenoh router of formation {formation!r}: {how}, access control (swarm secrets).\n"
        "Run: swarm router --zenoh-config router.json5 (or zenohd -c router.json5).", router))
    for c in names:
        put(f"{c}.json5", _json5(
            f"Zenoh client {names[c]!r} of formation {formation!r} ({how}; swarm secrets).\n"
            "Use with --zenoh-config; keep it private: it is this client's credential.",
            clients[c]))
    return written
