"""The formation in real containers: tools/compose-check builds the images locally, runs
docker-compose.yml's services (as ``swarm compose`` writes them) under podman, waits for the run
to end by itself and analyses the recording.

It changes the machine (packages, images), so it runs only under ``tools/test --system``. Skips
where no container engine can run; under CI=true only for that reason (any other reason to
skip, such as a package that could not be installed, fails)."""

from __future__ import annotations

import os
import re
import subprocess

import pytest

from swarm import config as cfg
from tests.conftest import ROOT, require_system

# Its own worker: the image build and the containers' podman state are one machine's.
pytestmark = pytest.mark.xdist_group("containers")

CHAIN5 = cfg.load_config(ROOT / "configs" / "chain5.toml")


@pytest.mark.slow
def test_chain5_runs_in_containers_and_every_link_settles():
    require_system("installs podman, runc, mmdebstrap, docker-compose; builds images from a "
                   "Debian base into podman's store and ~/.cache/swarm")
    r = subprocess.run([str(ROOT / "tools" / "compose-check"), "--duration", "20"], cwd=ROOT,
                       capture_output=True, text=True, timeout=1500,
                       env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    out = r.stdout + r.stderr
    if r.returncode == 3:
        reason = re.search(r"compose-check: skip: (.*)", out)
        reason = reason.group(1) if reason else out[-300:]
        if os.environ.get("CI") == "true" and not reason.startswith("no engine possible"):
            pytest.fail(f"tools/compose-check skipped under CI: {reason}")
        pytest.skip(reason)
    assert r.returncode == 0, out[-4000:]
    assert "the run ended by itself" in out
    for name in ["router", "recorder", "start", "analyze", *(x.id for x in CHAIN5.robots)]:
        assert re.search(rf"^  {name} exited 0$", out, re.M), (name, out[-4000:])
    followers = [x.id for x in CHAIN5.robots if x.follow is not None]
    for f in followers:
        assert re.search(rf"^  {f} \(l-(phi|l) to .*\): settled at [0-9.]+ s", out, re.M), out
    assert "20 s recorded of 20 s" in out
    assert re.search(r"output in .* owned by \d+:\d+: .*run\.mcap.*summary\.json", out)
    assert "ok: every link settled" in out
