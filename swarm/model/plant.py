"""A robot's body as it really moves: its commanded inputs scaled and perturbed.

Every law and estimator assumes the unicycle of :mod:`swarm.model.unicycle` moves exactly
with the inputs it is given. A real base slips and its actuators are noisy; for studies of
that mismatch the simulators move a robot with

    v_true = s_v v + sigma_v z_v,    omega_true = s_w omega + sigma_w z_w,

``z`` standard normals drawn once per control tick (``v`` first), while the robot, its
estimator and its followers know only ``(v, omega)``.
"""

from __future__ import annotations

__all__ = ["actual_inputs"]


def actual_inputs(v, w, scale: tuple, noise: tuple, z_v, z_w) -> tuple:
    """The inputs the body really applies, m/s and rad/s (floats or arrays over runs)."""
    return scale[0] * v + noise[0] * z_v, scale[1] * w + noise[1] * z_w
