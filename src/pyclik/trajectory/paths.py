"""Position paths ``p(s)`` [m] over ``s ∈ [0, 1]``: line, ellipse (and circle), polyline."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pyclik._validation import as_positive, as_vector
from pyclik.errors import InvalidInputError
from pyclik.typing import FloatArray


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
    ``(0.386, h, k)`` with ``h = −0.405`` (docs/paper.md: the printed +0.405 is a sign slip),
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
class PolylinePath:
    """Straight pieces through ``points``, ``s`` proportional to the arc length.

    Attributes:
        points: Corner points [m], (m, 3), m ≥ 2, no two consecutive ones equal.
    """

    points: FloatArray
    _breaks: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        lengths = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        if self.points.shape[0] < 2 or np.any(lengths < 1e-9):
            raise InvalidInputError(
                f"points: expected at least two points, no two consecutive ones equal; got "
                f"{np.round(self.points, 6).tolist()}"
            )
        object.__setattr__(self, "_breaks", np.concatenate([[0.0], np.cumsum(lengths)]))

    @property
    def length(self) -> float:
        """Total length [m]."""
        return float(self._breaks[-1])

    def _piece(self, s: float) -> tuple[int, float]:
        """The piece that holds ``s`` and the arc length from its first point [m]."""
        distance = min(max(s, 0.0), 1.0) * self.length
        breaks = self._breaks
        index = min(int(np.searchsorted(breaks, distance, side="right")) - 1, len(breaks) - 2)
        return index, distance - float(breaks[index])

    def position(self, s: float) -> FloatArray:
        """Position at ``s`` [m], (3,)."""
        index, along = self._piece(s)
        direction = self.points[index + 1] - self.points[index]
        result: FloatArray = self.points[index] + direction * (along / np.linalg.norm(direction))
        return result

    def positions(self, s: FloatArray) -> FloatArray:
        """Positions [m], (m, 3), at the path parameters ``s``, (m,), in [0, 1], at once."""
        distance = np.clip(s, 0.0, 1.0) * self.length
        columns = [np.interp(distance, self._breaks, self.points[:, i]) for i in range(3)]
        result: FloatArray = np.column_stack(columns)
        return result

    def tangent(self, s: float) -> FloatArray:
        """``dp/ds`` [m], (3,): the piece's unit direction times the total length."""
        index, _ = self._piece(s)
        direction = self.points[index + 1] - self.points[index]
        result: FloatArray = direction * (self.length / np.linalg.norm(direction))
        return result
