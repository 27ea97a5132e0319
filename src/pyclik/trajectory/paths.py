"""Position paths ``p(s)`` [m] over ``s ∈ [0, 1]``: line, ellipse (and circle), polyline."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from pyclik._validation import as_positive, as_vector
from pyclik.errors import InvalidInputError
from pyclik.typing import FloatArray

MAX_LENGTH = 1e150
"""Largest coordinate or length of a path [m], in magnitude: the distances along and from it
square them, which past about 1e154 overflows float64 (and no arm reaches a fraction of it)."""


def _length(name: str, value: Any, size: int | None = None) -> FloatArray:
    """A finite vector of ``size`` lengths [m] within ±:data:`MAX_LENGTH` (any size if None)."""
    array = as_vector(name, value, size)
    if np.any(np.abs(array) > MAX_LENGTH):
        raise InvalidInputError(
            f"{name}: expected values within ±{MAX_LENGTH:g} m, got {array.tolist()}"
        )
    return array


class Path(Protocol):
    """A position path ``p(s)`` [m] over ``s ∈ [0, 1]``."""

    def position(self, s: float) -> FloatArray:
        """Position at ``s`` [m], (3,)."""
        ...

    def tangent(self, s: float) -> FloatArray:
        """Derivative ``dp/ds`` at ``s`` [m], (3,)."""
        ...

    def positions(self, s: FloatArray) -> FloatArray:
        """:meth:`position` at each of ``s``, (K,) → (K, 3) [m]."""
        ...

    def tangents(self, s: FloatArray) -> FloatArray:
        """:meth:`tangent` at each of ``s``, (K,) → (K, 3) [m]."""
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
        object.__setattr__(self, "start", _length("start (P_i) [m]", self.start, 3))
        object.__setattr__(self, "end", _length("end (P_f) [m]", self.end, 3))

    def position(self, s: float) -> FloatArray:
        """Position at ``s`` [m], (3,)."""
        result: FloatArray = self.start + s * (self.end - self.start)
        return result

    def tangent(self, s: float) -> FloatArray:
        """Derivative ``dp/ds`` [m], (3,)."""
        result: FloatArray = self.end - self.start
        return result

    def positions(self, s: FloatArray) -> FloatArray:
        """Position at each of ``s`` [m], (K, 3)."""
        result: FloatArray = self.start + s[:, None] * (self.end - self.start)
        return result

    def tangents(self, s: FloatArray) -> FloatArray:
        """``dp/ds`` at each of ``s`` [m], (K, 3)."""
        result: FloatArray = np.broadcast_to(self.end - self.start, (len(s), 3)).copy()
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
        object.__setattr__(self, "center", _length("center [m]", self.center, 3))
        for name, semi_axis in (
            ("semi_axis_a [m]", self.semi_axis_a),
            ("semi_axis_b [m]", self.semi_axis_b),
        ):
            _length(name, [as_positive(name, semi_axis)])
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

    def positions(self, s: FloatArray) -> FloatArray:
        """Position at each of ``s`` [m], (K, 3)."""
        angle = (2.0 * math.pi * s)[:, None]
        result: FloatArray = (
            self.center
            + self.semi_axis_a * np.cos(angle) * self.first_axis
            + self.semi_axis_b * np.sin(angle) * self.second_axis
        )
        return result

    def tangents(self, s: FloatArray) -> FloatArray:
        """``dp/ds`` at each of ``s`` [m], (K, 3)."""
        angle = (2.0 * math.pi * s)[:, None]
        result: FloatArray = (2.0 * math.pi) * (
            -self.semi_axis_a * np.sin(angle) * self.first_axis
            + self.semi_axis_b * np.cos(angle) * self.second_axis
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
        _length("points [m]", np.ravel(self.points))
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

    def tangent(self, s: float) -> FloatArray:
        """``dp/ds`` [m], (3,): the piece's unit direction times the total length."""
        index, _ = self._piece(s)
        direction = self.points[index + 1] - self.points[index]
        result: FloatArray = direction * (self.length / np.linalg.norm(direction))
        return result

    def _pieces(self, s: FloatArray) -> tuple[np.ndarray, FloatArray, FloatArray]:
        """:meth:`_piece` at each of ``s``, and each piece's direction (K, 3) [m]."""
        distance = np.clip(s, 0.0, 1.0) * self.length
        breaks = self._breaks
        index = np.minimum(np.searchsorted(breaks, distance, side="right") - 1, len(breaks) - 2)
        direction = self.points[index + 1] - self.points[index]
        return index, distance - breaks[index], direction

    def positions(self, s: FloatArray) -> FloatArray:
        """Position at each of ``s`` [m], (K, 3)."""
        index, along, direction = self._pieces(s)
        norms = np.linalg.norm(direction, axis=1)
        result: FloatArray = self.points[index] + direction * (along / norms)[:, None]
        return result

    def tangents(self, s: FloatArray) -> FloatArray:
        """``dp/ds`` at each of ``s`` [m], (K, 3)."""
        _, _, direction = self._pieces(s)
        norms = np.linalg.norm(direction, axis=1)
        result: FloatArray = direction * (self.length / norms)[:, None]
        return result


@dataclass(frozen=True, eq=False)
class ShiftedPath:
    """Another path moved by a constant offset: ``p(s) = path(s) + offset``.

    Attributes:
        path: The path moved.
        offset: The translation [m], (3,).
    """

    path: Path
    offset: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset", _length("offset [m]", self.offset, 3))

    def position(self, s: float) -> FloatArray:
        """Position at ``s`` [m], (3,)."""
        result: FloatArray = self.path.position(s) + self.offset
        return result

    def tangent(self, s: float) -> FloatArray:
        """Derivative ``dp/ds`` [m], (3,), the moved path's."""
        return self.path.tangent(s)

    def positions(self, s: FloatArray) -> FloatArray:
        """Position at each of ``s`` [m], (K, 3)."""
        result: FloatArray = self.path.positions(s) + self.offset
        return result

    def tangents(self, s: FloatArray) -> FloatArray:
        """``dp/ds`` at each of ``s`` [m], (K, 3), the moved path's."""
        return self.path.tangents(s)
