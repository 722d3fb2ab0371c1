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

:func:`pin` re-executes the tool once with those choices fixed, before numpy is imported:
libm's SSE2 variants and OpenBLAS's Nehalem kernels, which every x86-64-v2 CPU runs, numpy's
loops up to AVX2 (exact IEEE float64 arithmetic, the same bits as its baseline's), and one
BLAS thread. The tool then makes the same bits on any x86-64 machine with the same packages
and glibc. Whatever the caller's shell set for these variables is replaced (also
``OPENBLAS_CORETYPE``, set on some machines for old OpenBLAS bugs). On other architectures it
does nothing. ``--unpinned`` on the command line leaves the environment as it is (to see what
moves: compare its output with a pinned run's).
"""

from __future__ import annotations

import os
import platform
import sys

PINNED = {
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX,-AVX2,-FMA,-FMA4,-AVX512F",  # libm: SSE2 variants
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",  # numpy: no SVML
    "OPENBLAS_CORETYPE": "Nehalem",  # no FMA kernels; any x86-64-v2 CPU runs them
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
}


def pin() -> None:
    """Re-execute this Python program with :data:`PINNED` in its environment, unless it has
    it already (then return); call before importing numpy. The spawned workers inherit it."""
    if platform.machine().lower() not in ("x86_64", "amd64") or "--unpinned" in sys.argv:
        return
    if all(os.environ.get(k) == v for k, v in PINNED.items()):
        return
    if "numpy" in sys.modules:
        raise RuntimeError("tools/_pinned.pin() must run before numpy is imported")
    os.execve(sys.executable, [sys.executable, *sys.argv], {**os.environ, **PINNED})
