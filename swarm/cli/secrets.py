"""``swarm secrets``: a formation's Zenoh credentials and the router's access control."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swarm.cli.common import CommandError, load


def add_parser(sub) -> None:
    se = sub.add_parser("secrets", help="write a formation's Zenoh credentials and the router's "
                                        "access control (docs/security.md)")
    se.add_argument("config", type=Path, help="formation config (TOML)")
    se.add_argument("--out", type=Path, required=True, metavar="DIR",
                    help="directory to write (mode 0700, files 0600)")
    se.add_argument("--tls", action="store_true",
                    help="a private CA and mutual TLS; access control by certificate name")
    se.add_argument("--router-host", default="127.0.0.1", metavar="HOST",
                    help="where clients find the router (default 127.0.0.1; 'router' in "
                         "docker compose)")
    se.add_argument("--port", type=int, default=7447, help="router port (default 7447)")
    se.add_argument("--listen-host", metavar="HOST",
                    help="router listen address (default: --router-host if loopback, else "
                         "0.0.0.0)")
    se.add_argument("--files-at", metavar="PATH",
                    help="absolute path at which the processes see DIR (a container mount, "
                         "e.g. /secrets); default DIR itself")
    se.add_argument("--mesh", action="append", default=[], metavar="NAME=HOST[:PORT]",
                    help="a router of a mesh instead of one router (repeat for each, at "
                         "least two; PORT default --port): router-NAME.json5 each, every "
                         "router connecting to those listed before it; with --tls they "
                         "authenticate each other by certificate")
    se.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Execute ``swarm secrets`` from parsed arguments; returns the exit code."""
    from swarm.net.mesh import parse_router
    from swarm.net.secrets import write_secrets

    config = load(args.config)
    if not 0 < args.port < 65536:
        raise CommandError(f"--port {args.port}: not a TCP port (1-65535)")
    try:
        mesh = [parse_router(text, args.port) for text in args.mesh]
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    if args.files_at is not None and not args.files_at.startswith("/"):
        raise CommandError(f"--files-at {args.files_at}: must be an absolute path")
    if args.out.exists() and not args.out.is_dir():
        raise CommandError(f"--out {args.out}: exists and is not a directory")
    try:
        files = write_secrets(args.out, config.name,
                              {r.id: config.leaders_of(r) for r in config.robots},
                              tls=args.tls, router_host=args.router_host, port=args.port,
                              listen_host=args.listen_host, files_at=args.files_at,
                              mesh=mesh)
    except ValueError as exc:
        raise CommandError(f"{args.config}: {exc}") from None
    except OSError as exc:
        raise CommandError(f"--out {args.out}: {exc.strerror}") from None
    how = "mutual TLS" if args.tls else "user/password"
    routers = "".join(f"  router: swarm router --zenoh-config {args.out / (r.file + '.json5')}"
                      f"   (at {r.host}:{r.port})\n" for r in mesh) or \
        f"  router: swarm router --zenoh-config {args.out / 'router.json5'}\n"
    sys.stderr.write(
        f"swarm secrets: {len(files)} files for {config.name} ({how}, access control"
        f"{f', a mesh of {len(mesh)} routers' if mesh else ''}) in {args.out}\n{routers}"
        f"  robot:  swarm robot {args.config} --id ID --zenoh-config {args.out}/ID.json5\n")
    if mesh and not args.tls:
        sys.stderr.write("swarm secrets: note: without --tls a router that connects knows "
                         "the router it reached by its claimed Zenoh id only; use --tls "
                         "between routers on a network you do not control\n")
    return 0
