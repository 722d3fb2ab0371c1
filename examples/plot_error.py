"""Simulate a shipped formation in this process and plot one follower's formation error.

Shows the simulator's Python API: :func:`swarm.config.load_config` reads a TOML formation,
:func:`swarm.config.with_overrides` shortens it, :func:`swarm.sim.engine.simulate` runs it and
returns a :class:`~swarm.rundata.trace.Trace`, whose ``links`` hold each follower's true errors
per control tick (m and rad for ``l-phi``, m and m for ``l-l``). Writes ``error-<id>.png``::

    python examples/plot_error.py configs/paper/exp1.toml --out out/example --duration 10
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt  # noqa: E402

from swarm.config import ConfigError, load_config, with_overrides  # noqa: E402
from swarm.sim.engine import simulate  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", type=Path, help="formation config (TOML), e.g. configs/chain5.toml")
    p.add_argument("--out", type=Path, required=True, help="directory for the PNG")
    p.add_argument("--follower", help="robot id to plot (default: the first follower)")
    p.add_argument("--duration", type=float, help="simulate this many seconds instead")
    args = p.parse_args(argv)
    try:
        config = load_config(args.config)
        if args.duration is not None:
            config = with_overrides(config, duration=args.duration)
    except ConfigError as exc:
        p.error(str(exc))
    trace = simulate(config)
    links = {link.follower: link for link in trace.links}
    if not links:
        p.error(f"{args.config}: no follower, so no formation error to plot")
    follower = args.follower or next(iter(links))
    if follower not in links:
        p.error(f"--follower {follower}: not a follower of {config.name} ({', '.join(links)})")
    link = links[follower]
    lphi = link.scheme == "l-phi"
    names = ("l - l_d (m)", "phi - phi_d (rad)") if lphi else ("l13 - l13_d (m)", "l23 - l23_d (m)")
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 4.5))
    for j, ax in enumerate(axes):
        ax.plot(trace.t, link.errors[:, j])
        ax.set_ylabel(names[j])
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{config.name}: {follower} following {', '.join(link.leaders)}")
    axes[-1].set_xlabel("t (s)")
    args.out.mkdir(parents=True, exist_ok=True)
    png = args.out / f"error-{follower}.png"
    fig.savefig(png, dpi=100, bbox_inches="tight")
    e = link.errors[-1]
    print(f"{png}: final errors {e[0]:+.4f}, {e[1]:+.4f}" + (" (diverged)" * trace.diverged))


if __name__ == "__main__":
    main()
