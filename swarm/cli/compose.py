"""``swarm compose``: the docker compose file of a formation (:mod:`swarm.node.compose`)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from swarm.cli.common import CommandError, load, port


def add_parser(sub) -> None:
    c = sub.add_parser(
        "compose", help="write the docker compose file of a formation (one container per "
                        "robot, recorder, starter, analysis, Zenoh router)")
    c.add_argument("config", type=Path, help="formation config (TOML)")
    c.add_argument("--out", type=Path, metavar="FILE",
                   help="write the compose file here (default: print it); paths in it are "
                        "relative to its directory")
    c.add_argument("--duration", type=float, metavar="S",
                   help="run this long instead of the config's duration: writes the config "
                        "with it beside FILE (needs --out), which every service reads")
    c.add_argument("--secrets", type=Path, metavar="DIR",
                   help="the directory of swarm secrets (default out/secrets/<formation>)")
    c.add_argument("--output", type=Path, default=Path("out/compose"), metavar="DIR",
                   help="where the recording and its analysis go (default out/compose)")
    c.add_argument("--context", type=Path, default=Path("."), metavar="DIR",
                   help="the image's build context, with the Dockerfile (default .)")
    c.add_argument("--tls", action="store_true",
                   help="mount the TLS keys of swarm secrets --tls instead of passwords")
    c.add_argument("--port", type=port, default=7447, help="router port (default 7447)")
    c.set_defaults(func=run)


def _rel(path: Path, base: Path) -> str:
    """``path`` (relative to the working directory) as the compose file at ``base`` sees it."""
    return path.as_posix() if path.is_absolute() else Path(
        os.path.relpath(path, base)).as_posix()


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm compose`` from parsed arguments; returns the exit code."""
    from swarm.config import with_overrides
    from swarm.node.compose import Layout, compose_file, effective_config

    config = load(args.config)
    if args.port == 0:
        raise CommandError("--port 0: the compose file needs a fixed port")
    if args.duration is not None and not args.duration > 0:
        raise CommandError(f"--duration must be > 0, got {args.duration:g}")
    longer = args.duration is not None and args.duration != config.duration
    if longer and args.out is None:
        raise CommandError("--duration other than the config's needs --out: the config with "
                           "that duration is written beside the compose file")
    base = Path(".") if args.out is None else args.out.parent
    if args.out is not None and args.out.is_dir():
        raise CommandError(f"--out {args.out}: is a directory")
    secrets = args.secrets or Path("out/secrets") / config.name
    config_file = args.config
    if longer:
        config_file = base / f"{config.name}-{args.duration:g}s.toml"
    layout = Layout(config=config_file.name if longer else _rel(config_file, base),
                    secrets=_rel(secrets, base), out=_rel(args.output, base),
                    context=_rel(args.context, base), tls=args.tls, port=args.port)
    made_by = " ".join(["swarm compose", args.config.as_posix(),
                        *([f"--duration {args.duration:g}"] if longer else []),
                        *([f"--secrets {secrets.as_posix()}"] if args.secrets else []),
                        *([f"--output {args.output.as_posix()}"]
                          if args.output != Path("out/compose") else []),
                        *([f"--context {args.context.as_posix()}"]
                          if args.context != Path(".") else []),
                        *(["--tls"] if args.tls else []),
                        *([f"--port {args.port}"] if args.port != 7447 else [])])
    run_config = with_overrides(config, duration=args.duration) if longer else config
    text = compose_file(run_config, _rel(args.config, base), layout, made_by)
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        base.mkdir(parents=True, exist_ok=True)
        if longer:
            config_file.write_text(effective_config(config, args.config.as_posix(),
                                                    args.duration))
        args.out.write_text(text)
    except OSError as exc:
        raise CommandError(f"--out {args.out}: {exc.strerror}") from None
    sys.stderr.write(f"swarm compose: {args.out}" + (f" and {config_file}" if longer else "")
                     + f" ({len(config.robots)} robots)\n")
    return 0
