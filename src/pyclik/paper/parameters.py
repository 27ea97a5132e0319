"""The paper's numbers (Table II, Sections V and VII), with the project's readings.

Every constant here cites where it comes from; the departures from the printed text are:
the ellipse centre ``h = −0.405`` (printed +0.405), the rotation path of Section III
(Table II prints the reversed log), and R_f projected onto SO(3) (printed to 3 decimals).
"""

from __future__ import annotations

import numpy as np

from pyclik._validation import as_choice
from pyclik.trajectory.motion import PathDefaults
from pyclik.trajectory.paths import EllipsePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import time_scaling
from pyclik.typing import FloatArray

R_INITIAL = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
"""R_i of Table II: the right-arm tool rotation at q = 0 (a +90° rotation about y)."""

R_FINAL_PRINTED = np.array([[0.0, -0.174, 0.985], [0.0, 0.985, 0.174], [-1.0, 0.0, 0.0]])
"""R_f as printed in Table II (≈ Rz(10°)·R_i, not exactly orthonormal)."""

P_INITIAL = np.array([0.386, -0.325, -0.244])
"""P_i = P_f of Table II [m]."""

ELLIPSE_CENTER = np.array([0.386, -0.405, -0.244])
"""Ellipse centre (x, h, k) [m]: Table II's plane x = 0.386, with h = −0.405 (docs/paper.md)."""

ELLIPSE_SEMI_AXES = (0.08, 0.05)
"""(a, b) of Table II [m], along y and z."""

ELLIPSE_FIRST_AXIS = np.array([0.0, 1.0, 0.0])
"""Direction of the semi-axis a: the path starts at centre + a·ŷ = P_i."""

GAINS_KP1 = np.array([256.0, 256.0, 256.0, 2.56, 7.11, 64.0]) * 1e-4
"""K_p1 of Table II [1/s], position gains first."""

GAINS_KP2 = GAINS_KP1 * 100.0
"""K_p2 of Table II [1/s] = K_p1 · 100."""

DAMPING_SQ = 1e-3
"""λ² of Sections V-A and V-B."""

THETA1_LIMITS = (0.0, 0.05)
"""Test range of θ1 [rad] for joint-limit avoidance (Section VII)."""

HARD_VELOCITY_LIMIT = 1.0
"""|θ̇| bound [rad/s] of every joint in the hard-limit runs of claim 3; not the paper's (it
prints none): the bound of the Set 2 tuning, well above the soft runs' peak of 0.24."""

HARD_POSITION_WEIGHT = 1e4
"""Weight of the position task over the orientation task [m⁻² per rad⁻²] in the weighted
hard-limit run of claim 3 (the reference QP); one of the floor's weights."""

DURATION = 10.0
"""Trajectory duration T [s]; not printed, docs/paper.md's default (s = t/T)."""

RATE_HZ = 100.0
"""Control rate [Hz] of the hardware (Section VI), used for the simulations too."""


def for_side(point: FloatArray, side: str) -> FloatArray:
    """Return a point given for the right arm, mirrored in y (y → −y) for the left arm.

    The arms are mirror images about the x–z plane (d1 = +l1, d8 = −l1) and share R_i at
    q = 0, so the left arm's version of a task mirrors the positions and keeps rotations.
    """
    mirror = -1.0 if as_choice("side", side, ("right", "left")) == "left" else 1.0
    result: FloatArray = np.asarray(point, dtype=np.float64) * np.array([1.0, mirror, 1.0])
    return result


def ellipse_trajectory(
    duration: float = DURATION, timing: str = "linear", side: str = "right"
) -> PoseTrajectory:
    """The paper's ellipse with its rotation from R_i to R_f (Table II, Section III).

    Args:
        duration: T [s].
        timing: ``"linear"`` (the paper's) or ``"quintic"`` (starts and stops at rest).
        side: ``"right"`` (the paper's) or ``"left"``: the ellipse mirrored in y (centre and
            first axis), starting at the left arm's tool position at q = 0; its centre
            y = +0.405 is the printed value.
    """
    a, b = ELLIPSE_SEMI_AXES
    return PoseTrajectory(
        path=EllipsePath(
            for_side(ELLIPSE_CENTER, side), a, b, first_axis=for_side(ELLIPSE_FIRST_AXIS, side)
        ),
        orientation=GeodesicRotation(R_INITIAL, R_FINAL_PRINTED),
        timing=time_scaling(timing, duration),
    )


def motion_path_defaults() -> dict[str, PathDefaults]:
    """Motion files' closed-path defaults per arm: the paper's ellipse, mirrored for the left.

    A motion file's ``path: ellipse`` without ``center`` or ``semi_axes`` then runs Table II's
    ellipse (centre with h = −0.405 m, semi-axes (0.08, 0.05) m, first axis ŷ, second ẑ),
    as the ROS front end has always read it.
    """
    return {
        side: PathDefaults(
            first_axis=for_side(ELLIPSE_FIRST_AXIS, side),
            second_axis=np.array([0.0, 0.0, 1.0]),
            ellipse_center=for_side(ELLIPSE_CENTER, side),
            ellipse_semi_axes=ELLIPSE_SEMI_AXES,
        )
        for side in ("right", "left")
    }
