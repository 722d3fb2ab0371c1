"""The same floating-point code paths on every x86-64 machine, for the studies' reports.

A run's numbers depend on the last bits of ``sin``, ``cos``, ``exp`` and of small matrix
products, and those bits depend on which code each library picks for the CPU it finds:

- glibc's libm takes FMA variants where the CPU has FMA: their ``sin``, ``cos`` and ``exp``
  differ from the SSE2 variants' in the last bit for about one argument in 1,500 (``atan2``
  and ``log`` more rarely), and numpy's float64 ``sin`` and ``cos`` call libm up to AVX2;
- numpy dispatches AVX-512 loops (float64 ``sin`` and ``cos`` from SVML) where it finds
  AVX-512;
- OpenBLAS picks its kernels for the CPU: filterpy's 2x2 products in the reference engine
  come out in other bits from Haswell's FMA kernels than from Nehalem's.

The Monte-Carlo runs with an EKF are chaotic enough that such a bit, grown over thousands of
ticks, decides whether a marginal seed keeps the formation (docs/reproduction.md, "Platforms").

:data:`PINNED` fixes those choices: libm's SSE2 variants and OpenBLAS's Nehalem kernels, which
every x86-64-v2 CPU runs, numpy's loops up to AVX2 (exact IEEE float64 arithmetic, the same
bits as its baseline's), and one BLAS thread. They act only when set before numpy loads, so a
study runs in a process started with them: :func:`in_child` (a command) or :func:`pin` (a
script, re-executed). Whatever the caller's shell set for these variables is replaced (also
``OPENBLAS_CORETYPE``, set on some machines for old OpenBLAS bugs). On other architectures
nothing is pinned.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from collections.abc import Mapping

PINNED = {
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX,-AVX2,-FMA,-FMA4,-AVX512F",  # libm: SSE2 variants
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",  # numpy: no SVML
    "OPENBLAS_CORETYPE": "Nehalem",  # no FMA kernels; any x86-64-v2 CPU runs them
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
}


def needed(env: Mapping[str, str] | None = None) -> bool:
    """Whether a process with environment ``env`` (default: this one's) must be started
    again to be pinned: on x86-64, unless every variable of :data:`PINNED` is set already."""
    env = os.environ if env is None else env
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    return any(env.get(k) != v for k, v in PINNED.items())


def in_child(argv: list[str]) -> int:
    """Run ``python -m swarm *argv`` in a child process with :data:`PINNED` in its
    environment and return its exit code (its workers inherit the environment)."""
    env = {**os.environ, **PINNED}
    return subprocess.run([sys.executable, "-m", "swarm", *argv], env=env).returncode


def pin() -> None:
    """Re-execute this Python program with :data:`PINNED` in its environment, unless it has
    it already or ``--unpinned`` is on its command line (then return); for a script, before
    it imports numpy."""
    if "--unpinned" in sys.argv or not needed():
        return
    if "numpy" in sys.modules:
        raise RuntimeError("swarm.study.pinned.pin() must run before numpy is imported")
    os.execve(sys.executable, [sys.executable, *sys.argv], {**os.environ, **PINNED})
