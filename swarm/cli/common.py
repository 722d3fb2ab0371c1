"""What every ``swarm`` command shares: the parser class, the error helper, argument types."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


class Parser(argparse.ArgumentParser):
    """argparse with a one-line message and exit code 2 on bad usage."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)


def fail(message: str, code: int = 2, who: str = "swarm") -> int:
    """Say on one line of stderr why ``who`` cannot go on; returns ``code`` to exit with.

    Code 2 is bad usage or bad input (a config, a file); 1 is a run that could not be made
    (no router, the processes did not come up).
    """
    sys.stderr.write(f"{who}: error: {message}\n")
    return code


def out_problem(out: Path) -> str | None:
    """Why ``out`` cannot be an output directory (created here if it can), or ``None``."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        return f"--out {out}: exists and is not a directory"
    except OSError as exc:
        return f"--out {out}: cannot create this directory: {exc.strerror}"
    return None


def port(text: str) -> int:
    """An argparse type: a TCP port, 0 (any free one) to 65535."""
    if not text.isdigit() or int(text) > 65535:
        raise argparse.ArgumentTypeError(f"not a TCP port (0-65535): {text!r}")
    return int(text)

