"""Loss and partitions on a :class:`~swarm.lab.netns.NetLab`'s bridge, with nftables.

Everything is one table, ``bridge swarmlab``, in the lab's hub namespace, hooked on the
bridge's forward path: a packet from one node to another passes it exactly once, so a rule
here acts "on the wire", outside both endpoints' network stacks (their TCP sees a lost
packet, not a local error). Per node ``X`` two regular chains hold its rules: ``to_X`` for
packets towards ``X`` (its port is the output port), ``from_X`` for packets it sent; cuts
between two given nodes are in ``cuts``. Every rule has a named counter, so what nftables
dropped can be set beside what the swarm recorded.

- :meth:`Filter.loss`: i.i.d. random loss, ``numgen random mod 10000 < P`` (P in 1/10,000),
  on packets towards a node (the path its leaders' data takes, as ``[robots.link]`` loss);
- :meth:`Filter.cut`: a partition: every packet to and from a node, or between two nodes;
- :meth:`Filter.heal`: the node's (or the pair's) rules removed, counters kept.

``nft`` is installed with apt-get if missing (:func:`ensure_nft`): CI starts from a clean
machine.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass

from swarm.lab.netns import LabUnavailable, NetLab

TABLE = "swarmlab"
SCALE = 10_000  # loss probabilities in steps of 1/10,000


def ensure_nft() -> str:
    """The path of ``nft``, installing the ``nftables`` package with apt-get if it is missing.

    Raises
    ------
    LabUnavailable
        ``nft`` is missing and cannot be installed (not root, no apt-get, no registry).
    """
    found = shutil.which("nft")
    if found:
        return found
    if os.geteuid() != 0 or shutil.which("apt-get") is None:
        raise LabUnavailable("nft (nftables) is not installed and cannot be installed here "
                             "(needs root and apt-get)")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    install = ["apt-get", "install", "-y", "-q", "--no-install-recommends", "nftables"]
    # A clean machine may have no package lists yet: update once, then try again.
    for attempt in (install, ["apt-get", "update", "-q"], install):
        proc = subprocess.run(attempt, capture_output=True, text=True, env=env, timeout=600)
        if attempt is install and proc.returncode == 0:
            break
    found = shutil.which("nft") or ("/usr/sbin/nft" if os.path.exists("/usr/sbin/nft") else None)
    if not found:
        raise LabUnavailable(f"cannot install nftables: {proc.stderr.strip()[-300:]}")
    return found


def _ident(name: str) -> str:
    return name.replace("-", "_")


@dataclass
class Counts:
    """What one named counter saw: packets and bytes."""

    packets: int
    bytes: int


class Filter:
    """The nftables table of one lab (see the module docstring).

    Parameters
    ----------
    lab : NetLab
        The lab; its hub namespace gets the table, one pair of chains per node that exists
        when a rule for it is first set.
    """

    def __init__(self, lab: NetLab) -> None:
        self.lab = lab
        self.nft = ensure_nft()
        self._chains: set[str] = set()
        self._apply(f"add table bridge {TABLE}\n"
                    f"add chain bridge {TABLE} forward {{ type filter hook forward priority 0; "
                    f"policy accept; }}\n"
                    f"add chain bridge {TABLE} cuts\n"
                    f"add rule bridge {TABLE} forward jump cuts\n")

    def _apply(self, script: str) -> None:
        proc = subprocess.run(["ip", "netns", "exec", self.lab.hub, self.nft, "-f", "-"],
                              input=script, capture_output=True, text=True, timeout=30)
        if proc.returncode != 0:
            raise RuntimeError(f"nft: {proc.stderr.strip()}\n{script}")

    def _node_chains(self, name: str) -> tuple[str, str]:
        port = self.lab.node(name).port
        to, frm = f"to_{_ident(name)}", f"from_{_ident(name)}"
        if name not in self._chains:
            self._chains.add(name)
            self._apply(f"add chain bridge {TABLE} {to}\n"
                        f"add chain bridge {TABLE} {frm}\n"
                        f"add rule bridge {TABLE} forward oifname \"{port}\" jump {to}\n"
                        f"add rule bridge {TABLE} forward iifname \"{port}\" jump {frm}\n")
        return to, frm

    def _counter(self, name: str) -> str:
        # Created once, kept across heal() (rules go, counters stay): the totals of a run.
        self._apply(f"add counter bridge {TABLE} {name}\n")
        return name

    def loss(self, name: str, p: float) -> None:
        """Drop each packet towards node ``name`` with probability ``p`` (i.i.d.).

        Counters ``to_<name>_seen`` (every packet towards it) and ``to_<name>_lost``.
        """
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"loss must be in [0, 1], got {p}")
        to, _ = self._node_chains(name)
        seen, lost = self._counter(f"{to}_seen"), self._counter(f"{to}_lost")
        steps = round(p * SCALE)
        # numgen's range is 0..SCALE-1: "< SCALE" is no valid rule, a plain drop is.
        draw = "" if steps >= SCALE else f"numgen random mod {SCALE} < {steps} "
        self._apply(f"add rule bridge {TABLE} {to} counter name {seen}\n"
                    + (f"add rule bridge {TABLE} {to} {draw}counter name {lost} drop\n"
                       if steps > 0 else ""))

    def cut(self, a: str, b: str | None = None) -> None:
        """Partition node ``a`` from every other node, or only from node ``b``.

        Counter ``cut_<a>`` (or ``cut_<a>_<b>``): packets dropped by the cut.
        """
        if b is None:
            to, frm = self._node_chains(a)
            n = self._counter(f"cut_{_ident(a)}")
            self._apply(f"add rule bridge {TABLE} {to} counter name {n} drop\n"
                        f"add rule bridge {TABLE} {frm} counter name {n} drop\n")
            return
        pa, pb = self.lab.node(a).port, self.lab.node(b).port
        n = self._counter(f"cut_{_ident(a)}_{_ident(b)}")
        self._apply(
            f"add rule bridge {TABLE} cuts iifname \"{pa}\" oifname \"{pb}\" counter name {n} "
            f"drop\nadd rule bridge {TABLE} cuts iifname \"{pb}\" oifname \"{pa}\" counter "
            f"name {n} drop\n")

    def heal(self, a: str | None = None, b: str | None = None) -> None:
        """Remove node ``a``'s rules (its loss and its cut), the cuts between ``a`` and
        ``b``, or, with no argument, every rule of the lab. Counters keep their totals."""
        if a is None:
            script = f"flush chain bridge {TABLE} cuts\n" + "".join(
                f"flush chain bridge {TABLE} {c}\n"
                for n in self._chains for c in self._node_chains(n))
        elif b is None:
            script = "".join(f"flush chain bridge {TABLE} {c}\n" for c in self._node_chains(a))
        else:
            script = self._drop_cut_rules(a, b)
        if script:
            self._apply(script)

    def _drop_cut_rules(self, a: str, b: str) -> str:
        names = {f"cut_{_ident(a)}_{_ident(b)}", f"cut_{_ident(b)}_{_ident(a)}"}
        listing = self._json(f"list chain bridge {TABLE} cuts")
        lines = []
        for item in listing:
            rule = item.get("rule")
            if rule and any(e.get("counter") in names for e in rule.get("expr", [])
                            if isinstance(e, dict)):
                lines.append(f"delete rule bridge {TABLE} cuts handle {rule['handle']}\n")
        return "".join(lines)

    def _json(self, what: str) -> list[dict]:
        proc = subprocess.run(["ip", "netns", "exec", self.lab.hub, self.nft, "-j", *what.split()],
                              capture_output=True, text=True, timeout=30, check=True)
        return json.loads(proc.stdout)["nftables"]

    def counters(self) -> dict[str, Counts]:
        """Every named counter of the lab: ``{"to_r4_seen": Counts(packets, bytes), ...}``."""
        out = {}
        for item in self._json(f"list counters table bridge {TABLE}"):
            c = item.get("counter")
            if c:
                out[c["name"]] = Counts(int(c["packets"]), int(c["bytes"]))
        return out
