"""The paper's experiments as configs: its three settings and the variants the study runs.

Every config here is ``configs/paper/exp{1,2,3}.toml`` with one robot's tables or the run's
rate, seed or duration changed; the study's tables name them by the labels given here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarm import config as cfg

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "paper"  # the repository's
PAPER_A = {1: 10.0, 2: 12.0, 3: 15.0}  # the paper's gain a per experiment, 1/s
RATES = (1000.0, 200.0, 100.0, 50.0)  # control rates tried, Hz
GAIN_A = np.geomspace(2.0, 40.0, 7)  # the paper's law, 1/s
GAIN_K = np.geomspace(0.5, 20.0, 7)  # IOL, 1/s
GAIN_R = np.geomspace(0.01, 100.0, 7)  # LQR input-weight scale
LIKE_DURATION = 10.0  # s of Exp 1 for the like-for-like runs (every law settles well before)
LIMITS = {
    "none": cfg.Limits(),
    "v 3 m/s, w 20 rad/s": cfg.Limits(v_max=3.0, omega_max=20.0),
    "v 3 m/s, w 20 rad/s, clip": cfg.Limits(v_max=3.0, omega_max=20.0, saturation="clip"),
    "v 2 m/s, w 5 rad/s": cfg.Limits(v_max=2.0, omega_max=5.0),
    "v 1.5 m/s, w 2 rad/s": cfg.Limits(v_max=1.5, omega_max=2.0),
}
ESTIMATORS = {"luenberger h1=10 (paper)": cfg.Luenberger(h1=10.0), "ekf (filterpy)": cfg.EKF()}


def controllers(exp: int) -> dict[str, cfg.Controller]:
    """The three laws compared in experiment ``exp`` (1, 2 or 3), by label."""
    return {
        f"linearized a={PAPER_A[exp]:g} (paper)": cfg.Linearized(a=PAPER_A[exp]),
        "iol k=(2, 2)": cfg.IOL(k=(2.0, 2.0)),
        "lqr, discrete (ours)": cfg.LQR(),
    }


def base(exp: int, configs: Path = CONFIGS) -> cfg.Config:
    """Experiment ``exp``'s config as the paper sets it (``configs/paper/exp{exp}.toml``)."""
    path = configs / f"exp{exp}.toml"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such config (the paper's experiments are 1, 2, 3)")
    return cfg.load_config(path)


def variant(exp: int, **robot: object) -> cfg.Config:
    """Experiment ``exp`` with the follower ``r2``'s tables changed as given (``rate``,
    ``seed`` and ``duration`` change the run instead)."""
    overrides = {k: robot.pop(k) for k in ("rate", "seed", "duration") if k in robot}
    c = cfg.with_robot(base(exp), "r2", **robot) if robot else base(exp)
    return cfg.with_overrides(c, **overrides)


def diagnostics() -> dict[str, cfg.Config]:
    """Exp 3 at its 1000 Hz without range noise: the observers' own dynamics, by label."""
    return {
        "linearized a=15 + luenberger, noise-free": variant(3, sensor=cfg.Sensor()),
        "iol k=(2, 2) + luenberger, noise-free": variant(3, sensor=cfg.Sensor(),
                                                         controller=cfg.IOL()),
        "iol k=(2, 2) + ekf, noise-free": variant(3, sensor=cfg.Sensor(), controller=cfg.IOL(),
                                                  observer=cfg.EKF()),
    }


def gain_sweeps() -> dict[str, list[cfg.Controller]]:
    """Each law along its gain (:data:`GAIN_A`, :data:`GAIN_K`, :data:`GAIN_R`), by label."""
    return {
        f"linearized (paper), a = {GAIN_A[0]:g}..{GAIN_A[-1]:g}":
            [cfg.Linearized(a=float(a)) for a in GAIN_A],
        f"iol, k1 = k2 = {GAIN_K[0]:g}..{GAIN_K[-1]:g}":
            [cfg.IOL(k=(float(k), float(k))) for k in GAIN_K],
        f"lqr, R = s (1, 0.01), s = {GAIN_R[0]:g}..{GAIN_R[-1]:g}":
            [cfg.LQR(r=(float(r), 0.01 * float(r))) for r in GAIN_R],
    }
