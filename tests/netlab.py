"""Helpers of the network-namespace tests (tests/test_netlab.py): whether a lab can run here,
and running a scenario of :mod:`swarm.lab.scenarios` into a test's directory.

Namespaces need root (and a kernel or container that allows them) and nftables, which the
lab installs with apt-get when it is missing. They change the machine's network for a while,
so they run only under ``tools/test --system``. Where they cannot be made the tests skip with
the reason, except under ``CI=true``, where they must run: there they fail instead.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm.lab import scenarios
from swarm.lab.filter import ensure_nft
from swarm.lab.netns import LabUnavailable, unavailable
from tests.conftest import IN_CI, ROOT, require_system

CHAIN5 = ROOT / "configs" / "chain5.toml"

_checked: list[str | None] = []  # once per session: the probe creates a namespace


def lab_unavailable() -> str | None:
    """Why no lab can run here (``None`` if one can); nftables is installed if need be."""
    if not _checked:
        why = unavailable()
        if why is None:
            try:
                ensure_nft()
            except LabUnavailable as exc:
                why = str(exc)
        _checked.append(why)
    return _checked[0]


def require_lab() -> None:
    """Skip the calling test where no lab can run, or fail it under CI=true."""
    require_system("network namespaces, veth pairs and nftables tables; installs nftables")
    why = lab_unavailable()
    if why is None:
        return
    if IN_CI:
        pytest.fail(f"{why} (CI=true: the network-namespace tests must run)", pytrace=False)
    pytest.skip(why)


def run_scenario(name: str, out: Path, **kwargs) -> scenarios.Result:
    """Scenario ``name`` on chain5 into ``out``; its verdicts are for the test to assert."""
    require_lab()
    return scenarios.SCENARIOS[name](CHAIN5, out, **kwargs)


def failed(result: scenarios.Result) -> str:
    """The failed verdicts in one message (for assertions)."""
    return "; ".join(result.failed()) + f" (outputs in {result.out})"
