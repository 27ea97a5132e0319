"""Pose trajectories (Section III): pose and twist over time from a path and a rotation.

A :class:`PoseTrajectory` combines a position :class:`~pyclik.trajectory.paths.Path`, a
:class:`GeodesicRotation` and a :class:`~pyclik.trajectory.timing.TimeScaling` ``s(t)``. It
returns the desired pose ``X_d`` (position, rotation and, for reporting, ZYX Euler angles)
and twist ``V_d = [ṗ, ω]``. Note that ``Ẋ_d ≠ V_d``: the angular velocity ``ω`` is not the
derivative of the Euler angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pyclik._validation import as_kernel_array, as_rotation, as_scalar, is_kernel_array
from pyclik.errors import InvalidInputError
from pyclik.geometry.rotations import euler_zyx, so3_exp, so3_exp_many, so3_log
from pyclik.trajectory.paths import Path, ShiftedPath
from pyclik.trajectory.timing import TimeScaling
from pyclik.typing import FloatArray


@dataclass(frozen=True, eq=False)
class GeodesicRotation:
    """Geodesic orientation ``R(s) = R_i exp(s log(R_iᵀ R_f))`` (Section III).

    Table II prints ``log(R_fᵀ R_i)``, which turns the other way and does not end at R_f;
    this follows Section III (docs/paper.md). Both inputs are projected onto SO(3), so the
    paper's R_f, printed to three decimals, is accepted.

    Attributes:
        start: R_i, (3, 3).
        end: R_f, (3, 3).
    """

    start: FloatArray
    end: FloatArray
    _body_rotvec: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        start = as_rotation("start (R_i)", self.start)
        end = as_rotation("end (R_f)", self.end)
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)
        object.__setattr__(self, "_body_rotvec", so3_log(start.T @ end))

    def rotation(self, s: float) -> FloatArray:
        """R(s), (3, 3)."""
        result: FloatArray = self.start @ so3_exp(s * self._body_rotvec)
        return result

    def rotations(self, s: FloatArray) -> FloatArray:
        """R(s) at each of ``s``, (K, 3, 3)."""
        result: FloatArray = self.start @ so3_exp_many(s[:, None] * self._body_rotvec)
        return result

    def angular_velocity(self, s_rate: float) -> FloatArray:
        """``ω`` from ``Ṙ Rᵀ = [R_i φ]× ṡ`` in the base frame [rad/s], (3,).

        Constant along the path for a constant ``ṡ`` (docs/paper.md).

        Args:
            s_rate: ``ṡ`` [1/s].
        """
        result: FloatArray = (self.start @ self._body_rotvec) * s_rate
        return result


@dataclass(frozen=True, eq=False)
class TrajectorySample:
    """Desired pose and twist at one time.

    Attributes:
        time: t [s].
        position: Desired position [m], (3,).
        rotation: Desired rotation R_d, (3, 3).
        euler: ZYX Euler angles of R_d [rad], (3,), for reporting only.
        twist: V_d = [ṗ (m/s), ω (rad/s)] in the base frame, (6,).
    """

    time: float
    position: FloatArray
    rotation: FloatArray
    euler: FloatArray
    twist: FloatArray

    def __post_init__(self) -> None:
        # The compiled steps index these arrays unchecked: the shapes and the float64
        # layout they need are made sure of once, here, rather than in every step. A
        # trajectory's own samples pass the first test (about 1 µs of a 20 µs sample).
        if (
            type(self.time) is float
            and is_kernel_array(self.position, (3,))
            and is_kernel_array(self.rotation, (3, 3))
            and is_kernel_array(self.euler, (3,))
            and is_kernel_array(self.twist, (6,))
        ):
            return
        object.__setattr__(self, "time", as_scalar("TrajectorySample.time [s]", self.time))
        for name, shape in _SAMPLE_SHAPES.items():
            value = as_kernel_array(f"TrajectorySample.{name}", getattr(self, name), shape)
            object.__setattr__(self, name, value)


_SAMPLE_SHAPES: dict[str, tuple[int, ...]] = {
    "position": (3,),
    "rotation": (3, 3),
    "euler": (3,),
    "twist": (6,),
}
"""The shape of each array of a :class:`TrajectorySample`."""


@dataclass(frozen=True, eq=False)
class TrajectorySamples:
    """Desired poses and twists at K times, :class:`TrajectorySample` as arrays.

    Attributes:
        time: t [s], (K,).
        positions: Desired positions [m], (K, 3).
        rotations: Desired rotations R_d, (K, 3, 3).
        eulers: ZYX Euler angles of R_d [rad], (K, 3).
        twists: V_d = [ṗ (m/s), ω (rad/s)] in the base frame, (K, 6).
    """

    time: FloatArray
    positions: FloatArray
    rotations: FloatArray
    eulers: FloatArray
    twists: FloatArray

    def __post_init__(self) -> None:
        # As TrajectorySample's: the batch and streamed loops hand these to the kernels.
        time = as_kernel_array("TrajectorySamples.time [s]", self.time, (None,))
        object.__setattr__(self, "time", time)
        count = time.shape[0]
        for name, shape in _SAMPLE_SHAPES.items():
            field_name = f"{name}s"
            value = as_kernel_array(
                f"TrajectorySamples.{field_name}", getattr(self, field_name), (count, *shape)
            )
            object.__setattr__(self, field_name, value)


@dataclass(frozen=True, eq=False)
class PoseTrajectory:
    """Pose and twist over time from a path, a geodesic rotation and a time scaling.

    Attributes:
        path: Position path p(s).
        orientation: Orientation R(s).
        timing: Time scaling s(t); its duration is the trajectory's.
    """

    path: Path
    orientation: GeodesicRotation
    timing: TimeScaling

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return self.timing.duration

    def sample(self, t: float) -> TrajectorySample:
        """Desired pose and twist at time ``t`` [s] (held at the ends outside [0, T]).

        Raises:
            InvalidInputError: ``t`` is not a finite number.
        """
        if not math.isfinite(t):
            raise InvalidInputError(f"t [s]: expected a finite time, got {t}")
        s, s_rate = self.timing(t)
        rotation = self.orientation.rotation(s)
        twist = np.empty(6)
        twist[:3] = self.path.tangent(s) * s_rate
        twist[3:] = self.orientation.angular_velocity(s_rate)
        return TrajectorySample(
            time=t,
            position=self.path.position(s),
            rotation=rotation,
            euler=euler_zyx(rotation),
            twist=twist,
        )

    def sample_many(self, times: FloatArray) -> TrajectorySamples:
        """:meth:`sample` at each of ``times`` [s], (K,), computed on whole arrays.

        Raises:
            InvalidInputError: A time is not a finite number.
        """
        t = np.asarray(times, dtype=np.float64)
        if not np.all(np.isfinite(t)):
            raise InvalidInputError(f"t [s]: expected finite times, got {t[~np.isfinite(t)][0]}")
        s, s_rate = self.timing.arrays(t)
        rotations = self.orientation.rotations(s)
        twists = np.empty((t.shape[0], 6))
        twists[:, :3] = self.path.tangents(s) * s_rate[:, None]
        twists[:, 3:] = self.orientation.angular_velocity(1.0) * s_rate[:, None]
        return TrajectorySamples(t, self.path.positions(s), rotations, euler_zyx(rotations), twists)


def start_at(
    trajectory: PoseTrajectory, position: FloatArray, rotation: FloatArray
) -> PoseTrajectory:
    """``trajectory`` moved to start at a measured pose, as motion files' ``start: current``.

    The path is translated so that it starts at ``position``; the orientation turns on the
    geodesic from ``rotation`` to the trajectory's end rotation. The timing is unchanged.

    Args:
        trajectory: The trajectory to move.
        position: The tool's position [m], (3,).
        rotation: The tool's rotation, (3, 3).
    """
    offset = np.asarray(position, dtype=np.float64) - trajectory.path.position(0.0)
    return PoseTrajectory(
        ShiftedPath(trajectory.path, offset),
        GeodesicRotation(rotation, trajectory.orientation.end),
        trajectory.timing,
    )
