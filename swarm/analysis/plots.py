"""Plots of a run: trajectories with the formation's shape, errors, estimates, inputs.

Works on a :class:`swarm.rundata.trace.Trace` (time ``t``, ``poses``, ``inputs``, ``links``,
``targets``), whatever produced it. Figures are PNG files written with matplotlib's Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from swarm.rundata.metrics import ANGLE_TOL, DIST_TOL  # noqa: E402


def plot_trajectories(trace, path: Path, snapshots: int = 7, ax=None) -> None:
    """Paths of all robots, with robots and leader-follower links drawn at ``snapshots`` times."""
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(7, 6))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ids = list(trace.poses)
    n = len(trace.t)
    marks = np.linspace(0, n - 1, snapshots).astype(int) if n > 1 else np.array([0])
    for i, rid in enumerate(ids):
        p = trace.poses[rid]
        c = colors[i % len(colors)]
        ax.plot(p[:, 0], p[:, 1], color=c, lw=1.2, label=rid)
        ax.plot(p[0, 0], p[0, 1], "o", color=c, ms=4)
        scale = 0.25
        for k in marks:
            ax.arrow(
                p[k, 0],
                p[k, 1],
                scale * np.cos(p[k, 2]),
                scale * np.sin(p[k, 2]),
                color=c,
                width=0.01,
                head_width=0.08,
                length_includes_head=True,
            )
    for link in trace.links:
        f = trace.poses[link.follower]
        for lid in link.leaders:
            lp = trace.poses[lid]
            for k in marks:
                ax.plot([lp[k, 0], f[k, 0]], [lp[k, 1], f[k, 1]], color="0.6", lw=0.7, ls="--")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{trace.name}: trajectories (links dashed at {len(marks)} instants)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    if own:
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def plot_errors(trace, path: Path) -> None:
    """Errors over time of every link: distance (top) and bearing or second distance (bottom)."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for link in trace.links:
        lbl = f"{link.follower} <- {','.join(link.leaders)}"
        t = trace.t[: len(link.errors)]
        axes[0].plot(t, link.errors[:, 0], lw=1, label=lbl)
        axes[1].plot(t, link.errors[:, 1], lw=1, label=lbl)
    schemes = {link.scheme for link in trace.links}
    axes[0].set_ylabel("l - l_d (m)")
    axes[1].set_ylabel(
        "phi - phi_d (rad)"
        if schemes == {"l-phi"}
        else "2nd error: phi - phi_d (rad) or l23 - l23_d (m)"
    )
    for ax, tol in zip(
        axes, (DIST_TOL, ANGLE_TOL if schemes == {"l-phi"} else DIST_TOL), strict=True
    ):
        ax.axhspan(-tol, tol, color="g", alpha=0.1, lw=0)
        ax.axhline(0, color="k", lw=0.5)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[1].set_xlabel("t (s)")
    axes[0].set_title(f"{trace.name}: formation errors (shaded: settle tolerance)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_estimates(trace, path: Path) -> bool:
    """Estimated against true ``(l, phi)`` for every link with an observer; False if none."""
    links = [k for k in trace.links if k.est_errors is not None]
    if not links:
        return False
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for link in links:
        ld, phid = trace.targets[link.follower]
        t = trace.t[: len(link.errors)]
        true_l, true_phi = link.errors[:, 0] + ld, link.errors[:, 1] + phid
        axes[0].plot(
            t, true_l + link.est_errors[:, 0], lw=0.8, alpha=0.8, label=f"{link.follower}: estimate"
        )
        axes[0].plot(t, true_l, lw=1.4, color="k", label=f"{link.follower}: truth")
        axes[1].plot(
            t,
            true_phi + link.est_errors[:, 1],
            lw=0.8,
            alpha=0.8,
            label=f"{link.follower}: estimate",
        )
        axes[1].plot(t, true_phi, lw=1.4, color="k", label=f"{link.follower}: truth")
    axes[0].set_ylabel("l (m)")
    axes[1].set_ylabel("phi (rad)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[0].set_title(f"{trace.name}: estimate against truth")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def plot_inputs(trace, path: Path) -> None:
    """Applied inputs ``v`` and ``omega`` of every robot over time."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for rid, u in trace.inputs.items():
        t = trace.t[: len(u)]
        axes[0].plot(t, u[:, 0], lw=0.9, label=rid)
        axes[1].plot(t, u[:, 1], lw=0.9, label=rid)
    axes[0].set_ylabel("v (m/s)")
    axes[1].set_ylabel("omega (rad/s)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[0].set_title(f"{trace.name}: applied inputs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_trace(trace, out: Path) -> list[Path]:
    """Write every plot of ``trace`` into ``out``; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "overview.png", out / "trajectories.png", out / "errors.png", out / "inputs.png"]
    plot_overview(trace, files[0])
    plot_trajectories(trace, files[1])
    plot_errors(trace, files[2])
    plot_inputs(trace, files[3])
    if plot_estimates(trace, out / "estimates.png"):
        files.append(out / "estimates.png")
    return files


def plot_overview(trace, path: Path, title: str | None = None) -> None:
    """One figure in the layout of the paper's Figs. 5-7: trajectories, both errors over time,
    and (with an observer) the bearing estimate against the truth, else the applied inputs."""
    fig = plt.figure(figsize=(11, 7.5))
    grid = fig.add_gridspec(2, 2)
    plot_trajectories(trace, path, ax=fig.add_subplot(grid[:, 0]))
    ax1, ax2 = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])
    est = [k for k in trace.links if k.est_errors is not None]
    for link in trace.links:
        t = trace.t[: len(link.errors)]
        lbl = f"{link.follower} <- {','.join(link.leaders)}"
        ax1.plot(t, link.errors[:, 0], lw=1, label=f"{lbl}: l - l_d (m)")
        if not est:
            second = "phi - phi_d (rad)" if link.scheme == "l-phi" else "l2 - l2_d (m)"
            ax1.plot(t, link.errors[:, 1], lw=1, label=f"{lbl}: {second}")
    ax1.axhline(0, color="k", lw=0.5)
    ax1.set_ylabel("error (m or rad)")
    ax1.set_title("formation errors")
    if est:
        for link in est:
            t = trace.t[: len(link.errors)]
            phid = trace.targets[link.follower][1]
            true_phi = link.errors[:, 1] + phid
            ax1.plot(t, link.errors[:, 1], lw=1, label=f"{link.follower}: phi - phi_d")
            ax2.plot(t, true_phi + link.est_errors[:, 1], lw=0.8, label="phi estimate")
            ax2.plot(t, true_phi, lw=1.4, color="k", label="phi truth")
        ax2.set_ylabel("phi (rad)")
        ax2.set_title("bearing: estimate against truth")
    else:
        for rid, u in trace.inputs.items():
            if any(k.follower == rid for k in trace.links):
                t = trace.t[: len(u)]
                ax2.plot(t, u[:, 0], lw=0.9, label=f"{rid}: v (m/s)")
                ax2.plot(t, u[:, 1], lw=0.9, label=f"{rid}: omega (rad/s)")
        ax2.set_ylabel("input")
        ax2.set_title("follower inputs")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    ax2.set_xlabel("t (s)")
    fig.suptitle(title or trace.name)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
