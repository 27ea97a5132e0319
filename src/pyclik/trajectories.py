"""Task-space trajectories (Section III): pose and twist over time.

A :class:`PoseTrajectory` combines a position :class:`Path`, a :class:`GeodesicRotation`
and a :class:`TimeScaling` ``s(t)``. It returns the desired pose ``X_d`` (position,
rotation and, for reporting, ZYX Euler angles) and twist ``V_d = [ṗ, ω]``. Note that
``Ẋ_d ≠ V_d``: the angular velocity ``ω`` is not the derivative of the Euler angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pyclik._validation import as_positive, as_rotation, as_vector
from pyclik.errors import InvalidInputError
from pyclik.rotations import euler_zyx, so3_exp, so3_log
from pyclik.typing import FloatArray


class TimeScaling(Protocol):
    """Maps time ``t`` [s] to the path parameter ``s ∈ [0, 1]`` and its rate ``ṡ`` [1/s]."""

    @property
    def duration(self) -> float:
        """Time to go from s = 0 to s = 1 [s]."""
        ...

    def __call__(self, t: float) -> tuple[float, float]:
        """Return ``(s, ṡ)`` at time ``t`` [s]; constant ``(0, 0)`` before 0, ``(1, 0)`` after."""
        ...


@dataclass(frozen=True)
class _FixedDuration:
    """A time scaling over ``[0, T]``, ``T > 0``.

    Attributes:
        duration: T [s].
    """

    duration: float

    def __post_init__(self) -> None:
        as_positive("duration [s]", self.duration)


@dataclass(frozen=True)
class LinearTimeScaling(_FixedDuration):
    """The paper's ``s = t / T``: constant rate, so the motion starts and stops abruptly."""

    def __call__(self, t: float) -> tuple[float, float]:
        """Return ``(s, ṡ)`` at time ``t`` [s]; ``ṡ = 1/T`` on the closed interval [0, T]."""
        if t < 0.0:
            return 0.0, 0.0
        if t > self.duration:
            return 1.0, 0.0
        return t / self.duration, 1.0 / self.duration


@dataclass(frozen=True)
class QuinticTimeScaling(_FixedDuration):
    """``s = 10τ³ − 15τ⁴ + 6τ⁵`` with ``τ = t / T``: zero rate and acceleration at both ends.

    Lynch & Park, *Modern Robotics*, eq. 9.11.
    """

    def __call__(self, t: float) -> tuple[float, float]:
        """Return ``(s, ṡ)`` at time ``t`` [s]."""
        tau = min(max(t / self.duration, 0.0), 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        rate = 30.0 * tau * tau * (1.0 - tau) ** 2 / self.duration
        return s, rate


class Path(Protocol):
    """A position path ``p(s)`` [m] over ``s ∈ [0, 1]``."""

    def position(self, s: float) -> FloatArray:
        """Position at ``s`` [m], (3,)."""
        ...

    def tangent(self, s: float) -> FloatArray:
        """Derivative ``dp/ds`` at ``s`` [m], (3,)."""
        ...


@dataclass(frozen=True, eq=False)
class LinePath:
    """Straight line from ``start`` to ``end``: ``p(s) = P_i + s (P_f − P_i)``.

    Attributes:
        start: P_i [m], (3,).
        end: P_f [m], (3,).
    """

    start: FloatArray
    end: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", as_vector("start (P_i) [m]", self.start, 3))
        object.__setattr__(self, "end", as_vector("end (P_f) [m]", self.end, 3))

    def position(self, s: float) -> FloatArray:
        """Position at ``s`` [m], (3,)."""
        result: FloatArray = self.start + s * (self.end - self.start)
        return result

    def tangent(self, s: float) -> FloatArray:
        """Derivative ``dp/ds`` [m], (3,)."""
        result: FloatArray = self.end - self.start
        return result


@dataclass(frozen=True, eq=False)
class EllipsePath:
    """Closed ellipse ``p(s) = c + a cos(2πs) u + b sin(2πs) v`` (Table II, generalised).

    The paper's ellipse lies in the Y–Z plane: ``u = ŷ``, ``v = ẑ``, centre
    ``(0.386, h, k)`` with ``h = −0.405`` (READING.md: the printed +0.405 is a sign slip),
    ``k = −0.244``, ``a = 0.08``, ``b = 0.05``. It starts and ends at ``c + a u``.

    Attributes:
        center: c [m], (3,).
        semi_axis_a: a [m], along ``first_axis``.
        semi_axis_b: b [m], along ``second_axis``.
        first_axis: Unit vector u, (3,).
        second_axis: Unit vector v orthogonal to u, (3,).
    """

    center: FloatArray
    semi_axis_a: float
    semi_axis_b: float
    first_axis: FloatArray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    second_axis: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_vector("center [m]", self.center, 3))
        as_positive("semi_axis_a [m]", self.semi_axis_a)
        as_positive("semi_axis_b [m]", self.semi_axis_b)
        u = as_vector("first_axis", self.first_axis, 3)
        v = as_vector("second_axis", self.second_axis, 3)
        for name, axis in (("first_axis", u), ("second_axis", v)):
            if abs(np.linalg.norm(axis) - 1.0) > 1e-9:
                raise InvalidInputError(
                    f"{name}: expected a unit vector, got norm {np.linalg.norm(axis):.6g}"
                )
        if abs(u @ v) > 1e-9:
            raise InvalidInputError(
                f"second_axis: expected orthogonal to first_axis, got u·v = {u @ v:.6g}"
            )
        object.__setattr__(self, "first_axis", u)
        object.__setattr__(self, "second_axis", v)

    @classmethod
    def circle(
        cls,
        center: FloatArray,
        radius: float,
        first_axis: FloatArray | None = None,
        second_axis: FloatArray | None = None,
    ) -> EllipsePath:
        """A circle of ``radius`` [m]: an ellipse with equal semi-axes (Y–Z plane by default)."""
        axes = {}
        if first_axis is not None:
            axes["first_axis"] = first_axis
        if second_axis is not None:
            axes["second_axis"] = second_axis
        return cls(center, radius, radius, **axes)

    def position(self, s: float) -> FloatArray:
        """Position at ``s`` [m], (3,)."""
        angle = 2.0 * math.pi * s
        result: FloatArray = (
            self.center
            + self.semi_axis_a * math.cos(angle) * self.first_axis
            + self.semi_axis_b * math.sin(angle) * self.second_axis
        )
        return result

    def tangent(self, s: float) -> FloatArray:
        """Derivative ``dp/ds`` [m], (3,)."""
        angle = 2.0 * math.pi * s
        result: FloatArray = (2.0 * math.pi) * (
            -self.semi_axis_a * math.sin(angle) * self.first_axis
            + self.semi_axis_b * math.cos(angle) * self.second_axis
        )
        return result


@dataclass(frozen=True, eq=False)
class GeodesicRotation:
    """Geodesic orientation ``R(s) = R_i exp(s log(R_iᵀ R_f))`` (Section III).

    Table II prints ``log(R_fᵀ R_i)``, which turns the other way and does not end at R_f;
    this follows Section III (READING.md). Both inputs are projected onto SO(3), so the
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

    def angular_velocity(self, s_rate: float) -> FloatArray:
        """``ω`` from ``Ṙ Rᵀ = [R_i φ]× ṡ`` in the base frame [rad/s], (3,).

        Constant along the path for a constant ``ṡ`` (READING.md).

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
