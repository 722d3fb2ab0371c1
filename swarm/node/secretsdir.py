"""The private directory of one launch's secrets: made, held while the run lasts, removed.

A launch removes its directory however it ends, a signal included; only a launcher killed
with SIGKILL cannot. Its name carries the launcher's pid
(``swarm-<formation>-secrets-<pid>-<random>``) and the launcher holds a lock on a file in it
(:mod:`swarm.net.claim`, released by the kernel when the launcher dies): the next launch
removes the directories of launchers that are gone (:func:`remove_stale`). Both must say so
before one is removed: a pid alone may belong to another pid namespace sharing this ``/tmp``,
and a directory being made has no lock file yet (it is locked before it takes its name).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

from swarm.net.claim import Claim, Claimed, claim

HELD = ".held"  # the file whose lock says the launcher is alive
_NAME = re.compile(r"swarm-.+-secrets-(\d+)-[a-z0-9_]+")


def make(formation: str) -> tuple[Path, Claim]:
    """A new private directory (mode 0700) for ``formation``'s secrets, and its held lock.

    The lock file is locked under another name first and then renamed into place (the lock
    stays with the file): there is no instant at which :data:`HELD` exists unlocked for
    :func:`remove_stale` of a launcher in another pid namespace to take."""
    path = Path(tempfile.mkdtemp(prefix=f"swarm-{formation}-secrets-{os.getpid()}-"))
    held = claim(path / f"{HELD}.new")
    os.rename(path / f"{HELD}.new", path / HELD)
    return path, Claim(path / HELD, held.fd)


def remove(path: Path, held: Claim) -> None:
    """Remove the directory, then let go of its lock."""
    shutil.rmtree(path, ignore_errors=True)
    held.release()


def remove_stale(tmp: Path | None = None) -> list[Path]:
    """Remove this user's launch secrets directories in ``tmp`` whose launcher is gone.

    ``tmp``: where they are made (default :func:`tempfile.gettempdir`). Returns those removed.
    """
    tmp = Path(tmp or tempfile.gettempdir())
    removed = []
    for path in tmp.glob("swarm-*-secrets-*"):
        match = _NAME.fullmatch(path.name)
        if match is None or _alive(int(match[1])) or not _own_dir(path):
            continue
        if not (path / HELD).is_file():  # not one of ours, or being made
            continue
        try:
            with claim(path / HELD):
                shutil.rmtree(path, ignore_errors=True)
        except (Claimed, OSError):  # its launcher lives (elsewhere), or it is gone already
            continue
        removed.append(path)
    return removed


def _own_dir(path: Path) -> bool:
    try:
        st = os.lstat(path)
    except OSError:
        return False
    return path.is_dir() and not path.is_symlink() and st.st_uid == os.getuid()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True
