"""What every ``swarm`` command shares: the parser class, the error helper, argument types."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import zenoh

    from swarm import config as cfg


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


QUIET = ("no progress display and no status lines (what was written where) on stderr; the "
         "result on stdout, notes, a diverged run's verdict and errors are still printed")


def add_quiet(p: argparse.ArgumentParser) -> None:
    """``--quiet``, one meaning for every command that has it (:data:`QUIET`)."""
    p.add_argument("--quiet", action="store_true", help=QUIET)


def status(args: argparse.Namespace, line: str) -> None:
    """Say ``line`` on stderr, prefixed ``swarm <command>:``, unless ``--quiet``."""
    if not getattr(args, "quiet", False):
        sys.stderr.write(f"swarm {args.command}: {line}\n")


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


class CommandError(Exception):
    """Raised by a command to end with a one-line error; :func:`swarm.cli.main` reports it.

    ``who`` is the line's prefix, by default ``swarm <command>`` (as argparse's own usage
    errors say it); a process among many of one command names itself (``swarm robot r2``).
    """

    def __init__(self, message: str, code: int = 2, who: str | None = None) -> None:
        super().__init__(message)
        self.code, self.who = code, who


def load(path: Path | str, **overrides: float | int | None) -> cfg.Config:
    """The formation config at ``path`` with command-line ``overrides`` (``None``: keep).

    Raises :class:`CommandError` (exit 2) naming what is wrong with it.
    """
    from swarm.config import ConfigError, load_config, with_overrides

    try:
        return with_overrides(load_config(path), **overrides)
    except ConfigError as exc:
        raise CommandError(str(exc)) from None


def session_config(args: argparse.Namespace, mode: str | None = None) -> zenoh.Config:
    """The Zenoh config of the options of :func:`swarm.net.options.add_zenoh_args`.

    Raises :class:`CommandError` (exit 2) for a bad endpoint or config file.
    """
    from swarm.net.session import ZenohConfigError, zenoh_config

    try:
        return zenoh_config(mode or args.mode, args.connect, args.listen,
                            config_file=args.zenoh_config,
                            connect_timeout=getattr(args, "connect_timeout", 30.0))
    except ZenohConfigError as exc:
        raise CommandError(str(exc)) from None


@contextmanager
def zenoh_failures(who: str) -> Iterator[None]:
    """Turn a session that cannot open or a Zenoh error into :class:`CommandError` (exit 1)."""
    import zenoh

    from swarm.net.session import SessionError, error_text

    try:
        yield
    except SessionError as exc:
        raise CommandError(str(exc), 1, who) from None
    except zenoh.ZError as exc:
        raise CommandError(f"zenoh: {error_text(exc)}", 1, who) from None
