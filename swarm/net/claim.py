"""One writer per recording: an exclusive OS lock on the file, held while it is written.

A run's outputs are defined by its recording: ``swarm launch --out DIR`` claims
``DIR/run.mcap`` before anything starts and holds the claim for the whole run, analysis
included; ``swarm record --out FILE`` claims ``FILE``. A second launch into the same directory,
or a recorder aimed at a file being written, is refused at once. Several recorders may still
write different files of one directory (the lab records each side of a partition so).

The lock is ``flock(2)`` on the file itself (no lock file to leave behind or to remove in a
race), taken without truncating it, so a refused process leaves the file as it was. The kernel
releases it when the last descriptor of the holder goes, however the holder ends (SIGKILL
included), and it holds across processes of one machine, containers with a bind mount
included. A launch hands its claim to its recorder: the recorder inherits the locked
descriptor (:data:`ENV` names it), checks that it locks its ``--out`` file, and keeps the
claim alive if the launcher dies before it has finished the file.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

ENV = "SWARM_RECORDING_FD"  # the inherited descriptor of a claim, set by swarm launch


class Claimed(OSError):
    """The file is being written by another process (``pid``, if the kernel says which)."""

    def __init__(self, path: Path, pid: int | None) -> None:
        by = f" (pid {pid})" if pid else ""
        super().__init__(f"{path} is being written by another run{by}")
        self.path, self.pid = path, pid


class Claim:
    """An exclusive lock on one file; released by :meth:`release` or by the process's end.

    ``fd`` is the locked descriptor, to hand to a child (``pass_fds`` and :data:`ENV`).
    """

    def __init__(self, path: Path, fd: int) -> None:
        self.path, self.fd = path, fd

    def release(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1

    def __enter__(self) -> Claim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def claim(path: Path) -> Claim:
    """Claim ``path`` (created empty if missing, never truncated).

    Raises :class:`Claimed` if another process holds it, ``OSError`` if it cannot be opened.
    """
    path = Path(path)
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise Claimed(path, holder(path)) from None
    except BaseException:
        os.close(fd)
        raise
    return Claim(path, fd)


def inherited(path: Path) -> Claim | None:
    """The claim on ``path`` this process inherited from its launcher (:data:`ENV`), if any.

    Trusted only if the descriptor is a lock on this very file: a stray or stale variable
    gives ``None``, and the caller claims the file itself.
    """
    text = os.environ.get(ENV, "")
    if not text.isdigit():
        return None
    fd = int(text)
    try:
        mine, there = os.fstat(fd), os.stat(path)
        if (mine.st_dev, mine.st_ino) != (there.st_dev, there.st_ino):
            return None
        # Our own open file description holds it already: taking it again succeeds at once;
        # a descriptor of the same file that does not hold the lock fails here.
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return None
    return Claim(Path(path), fd)


def holder(path: Path) -> int | None:
    """The pid holding ``path``'s lock, from ``/proc/locks`` (``None`` if it does not say)."""
    try:
        st = os.stat(path)
        table = Path("/proc/locks").read_text()
    except OSError:
        return None
    # "1: FLOCK  ADVISORY  WRITE 4242 fe:00:1441842 0 EOF": device in hex, inode in decimal.
    where = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    for line in table.splitlines():
        fields = line.split()
        if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == where:
            return int(fields[4]) if fields[4].isdigit() and fields[4] != "0" else None
    return None
