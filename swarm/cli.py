"""The ``swarm`` command."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from swarm import __version__


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line message and exit code 2 on bad usage."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)


def _fail(message: str) -> int:
    sys.stderr.write(f"swarm: error: {message}\n")
    return 2


def _out_problem(out: Path) -> str | None:
    """Why ``out`` cannot be an output directory (created here if it can), or ``None``."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        return f"--out {out}: exists and is not a directory"
    except OSError as exc:
        return f"--out {out}: cannot create this directory: {exc.strerror}"
    return None


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="swarm", description="Leader-follower formation control: simulate, run, analyse."
    )
    p.add_argument("--version", action="version", version=f"swarm {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("sim", help="run a formation in the in-process deterministic simulator",
                       description="Simulate a formation in this process. Exit code 0, or 1 "
                                   "if the formation diverged (the metrics are still printed "
                                   "and written), 2 on bad usage or a bad config.")
    s.add_argument("config", type=Path, help="formation config (TOML)")
    s.add_argument("--json", action="store_true", help="print the metrics document on stdout")
    s.add_argument("--out", type=Path,
                   help="write run.mcap (as a distributed run records), metrics.json and plots")
    s.add_argument("--duration", type=float, help="override the config's duration, s")
    s.add_argument("--rate", type=float, help="override the config's control rate, Hz")
    s.add_argument("--seed", type=int, help="override the config's seed")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=_cmd_sim)

    from swarm.node import cli as robot_cli

    robot_cli.add_parser(sub)

    from swarm.node import conductor

    conductor.add_parsers(sub)

    from swarm.record import cli as record_cli

    record_cli.add_parser(sub)

    from swarm.analysis import cli as analysis_cli

    analysis_cli.add_parser(sub)

    la = sub.add_parser(
        "launch", help="run a formation as real processes over Zenoh",
        description="Run a formation as one process per robot, a recorder and an embedded "
                    "router; write run.mcap, summary.json, links.json, report.md, plots, "
                    "processes.json and logs/ into --out. Exit code 0 if the run is as asked; "
                    "1 if it diverged or a robot did not keep its control rate (more than "
                    "1 %% of its ticks missed); 128 + the signal if interrupted (130 Ctrl-C, "
                    "143 SIGTERM); 2 on bad usage or a bad config. The outputs are written in "
                    "every case.")
    la.add_argument("config", type=Path, help="formation config (TOML)")
    la.add_argument("--duration", type=float, help="override the config's duration, s")
    la.add_argument("--out", type=Path, help="output directory (default out/<name>)")
    la.add_argument("--no-live", action="store_true", help="no live status display")
    la.add_argument("--foxglove", action="store_true",
                    help="serve a live Foxglove WebSocket view (ws://127.0.0.1:PORT)")
    la.add_argument("--foxglove-port", type=_port, default=8765, metavar="PORT",
                    help="port of the Foxglove WebSocket server (default 8765)")
    sec = la.add_mutually_exclusive_group()
    sec.add_argument("--insecure", action="store_true",
                     help="no authentication or access control (default: per-run "
                          "user/password secrets and the formation's access control)")
    sec.add_argument("--tls", action="store_true",
                     help="per-run CA and mutual TLS instead of user/password")
    la.set_defaults(func=_cmd_launch)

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
    se.set_defaults(func=_cmd_secrets)
    return p


def _cmd_secrets(args: argparse.Namespace) -> int:
    from swarm.config import ConfigError, load_config
    from swarm.net.secrets import write_secrets

    try:
        config = load_config(args.config)
    except ConfigError as exc:
        return _fail(str(exc))
    if not 0 < args.port < 65536:
        return _fail(f"--port {args.port}: not a TCP port (1-65535)")
    if args.files_at is not None and not args.files_at.startswith("/"):
        return _fail(f"--files-at {args.files_at}: must be an absolute path")
    if args.out.exists() and not args.out.is_dir():
        return _fail(f"--out {args.out}: exists and is not a directory")
    try:
        files = write_secrets(args.out, config.name,
                              {r.id: config.leaders_of(r) for r in config.robots},
                              tls=args.tls, router_host=args.router_host, port=args.port,
                              listen_host=args.listen_host, files_at=args.files_at)
    except ValueError as exc:
        return _fail(f"{args.config}: {exc}")
    except OSError as exc:
        return _fail(f"--out {args.out}: {exc.strerror}")
    how = "mutual TLS" if args.tls else "user/password"
    sys.stderr.write(
        f"swarm secrets: {len(files)} files for {config.name} ({how}, access control) in "
        f"{args.out}\n  router: swarm router --zenoh-config {args.out / 'router.json5'}\n"
        f"  robot:  swarm robot {args.config} --id ID --zenoh-config {args.out}/ID.json5\n")
    return 0


def _port(text: str) -> int:
    """An argparse type: a TCP port, 0 (any free one) to 65535."""
    if not text.isdigit() or int(text) > 65535:
        raise argparse.ArgumentTypeError(f"not a TCP port (0-65535): {text!r}")
    return int(text)


def _cmd_launch(args: argparse.Namespace) -> int:
    from swarm.config import ConfigError, load_config, with_overrides
    from swarm.node.launch import launch

    try:
        config = with_overrides(load_config(args.config), duration=args.duration)
    except ConfigError as exc:
        return _fail(str(exc))
    out = args.out or Path("out") / config.name
    if problem := _out_problem(out):
        return _fail(problem)
    sys.stderr.write(f"swarm launch: {config.name}, {len(config.robots)} robots at "
                     f"{config.rate:g} Hz for {config.duration:g} s; writing {out}/\n")
    try:
        result = launch(config, args.config, out, live=not args.no_live,
                        foxglove_port=args.foxglove_port if args.foxglove else None,
                        security="insecure" if args.insecure else "tls" if args.tls else "auth")
    except ValueError as exc:
        return _fail(str(exc))
    except RuntimeError as exc:  # the processes did not come up
        sys.stderr.write(f"swarm launch: {exc}; logs in {out / 'logs'}\n")
        return 1
    wrote = ("run.mcap, summary.json, links.json, report.md, plots, " if result.doc else
             "run.mcap, ")
    sys.stderr.write(f"swarm launch: wrote {out}/: {wrote}processes.json, logs/\n")
    for problem in result.problems:
        sys.stderr.write(f"swarm launch: {problem}\n")
    return result.exit_code


def _cmd_sim(args: argparse.Namespace) -> int:
    from swarm.config import ConfigError, load_config, with_overrides
    from swarm.sim.engine import simulate
    from swarm.sim.run import print_summary, run_sim

    try:
        config = with_overrides(
            load_config(args.config), duration=args.duration, rate=args.rate, seed=args.seed
        )
    except ConfigError as exc:
        return _fail(str(exc))
    if args.out is not None and (problem := _out_problem(args.out)):
        return _fail(problem)
    runner = simulate
    if args.out is not None:
        from swarm.record.simrun import record_simulation

        text = args.config.read_text()

        def runner(c, progress=None):
            return record_simulation(c, args.out / "run.mcap", text, progress=progress)

    trace, doc = run_sim(config, progress=not (args.quiet or args.json), out=args.out,
                         runner=runner)
    if args.json:
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        print_summary(doc)
    if args.out is not None:
        sys.stderr.write(f"swarm sim: wrote {args.out}/: run.mcap, metrics.json, plots\n")
    if doc["diverged"]:  # the run cannot give what was asked; its document stands
        sys.stderr.write(f"swarm sim: {config.name} diverged\n")
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``swarm`` console script; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        code = args.func(args)
        return code if isinstance(code, int) else 0
    except KeyboardInterrupt:
        sys.stderr.write("swarm: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
