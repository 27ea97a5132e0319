"""Position paths ``p(s)`` [m] over ``s ∈ [0, 1]``: line, ellipse (and circle), polyline."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from pyclik._validation import as_array, as_positive, as_vector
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
    """Straight pieces through ``points``; by default ``s`` is proportional to the arc length.

    ``breaks`` gives instead the value of ``s`` at each point: with the linear time scaling
    ``s = t/T`` the tool then reaches ``points[k]`` at ``t = breaks[k] T``, so a waypoint
    path with times is this path with ``breaks = times / T`` (:meth:`timed`). Within a piece
    ``s`` runs at a constant speed. Given breaks, two consecutive equal points make the tool
    wait there.

    Attributes:
        points: Corner points [m], (m, 3), m ≥ 2.
        breaks: ``s`` at each point, (m,), from 0 to 1, increasing; ``None`` for the arc
            length (no two consecutive points equal).
    """

    points: FloatArray
    breaks: FloatArray | None = None
    _breaks: FloatArray = field(init=False, repr=False)
    _length: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        points = as_array("points [m]", self.points, (None, 3))
        _length("points [m]", np.ravel(points))
        object.__setattr__(self, "points", points)
        lengths = np.linalg.norm(np.diff(points, axis=0), axis=1)
        object.__setattr__(self, "_length", float(lengths.sum()))
        if self.breaks is None:
            if points.shape[0] < 2 or np.any(lengths < 1e-9):
                raise InvalidInputError(
                    f"points: expected at least two points, no two consecutive ones equal; got "
                    f"{np.round(points, 6).tolist()}"
                )
            object.__setattr__(
                self, "_breaks", np.concatenate([[0.0], np.cumsum(lengths)]) / self._length
            )
            return
        breaks = as_array("breaks", self.breaks, (points.shape[0],))
        if (
            points.shape[0] < 2
            or breaks[0] != 0.0
            or breaks[-1] != 1.0
            or np.any(np.diff(breaks) <= 0.0)
        ):
            raise InvalidInputError(
                "breaks: expected one per point, increasing from 0 to 1, at least two; got "
                f"{np.round(breaks, 6).tolist()}"
            )
        object.__setattr__(self, "breaks", breaks)
        object.__setattr__(self, "_breaks", breaks)

    @classmethod
    def timed(cls, points: FloatArray, times: FloatArray) -> PolylinePath:
        """The path at ``points[k]`` at ``times[k]`` [s] when run in ``s = t/T``, ``T = times[-1]``.

        Args:
            points: The points [m], (m, 3), m ≥ 2.
            times: When the tool is at each [s], (m,), increasing from 0.

        Raises:
            InvalidInputError: Shapes disagree, or the times do not increase from 0.
        """
        times = as_array("times [s]", times, (None,))
        if times.shape[0] < 2 or times[0] != 0.0 or np.any(np.diff(times) <= 0.0):
            raise InvalidInputError(
                f"times [s]: expected at least two, increasing from 0; got {times.tolist()}"
            )
        return cls(points, times / times[-1])

    @property
    def length(self) -> float:
        """Total length [m]."""
        return self._length

    def _pieces(self, s: FloatArray) -> tuple[np.ndarray, FloatArray]:
        """The piece that holds each of ``s``, and the fraction of it done there."""
        breaks = self._breaks
        clipped = np.clip(s, 0.0, 1.0)
        index = np.minimum(np.searchsorted(breaks, clipped, side="right") - 1, len(breaks) - 2)
        return index, (clipped - breaks[index]) / (breaks[index + 1] - breaks[index])

    def position(self, s: float) -> FloatArray:
        """Position at ``s`` [m], (3,)."""
        result: FloatArray = self.positions(np.array([s]))[0]
        return result

    def tangent(self, s: float) -> FloatArray:
        """``dp/ds`` [m], (3,): the piece's direction over its share of ``s``."""
        result: FloatArray = self.tangents(np.array([s]))[0]
        return result

    def positions(self, s: FloatArray) -> FloatArray:
        """Position at each of ``s`` [m], (K, 3)."""
        index, fraction = self._pieces(s)
        start = self.points[index]
        result: FloatArray = start + (self.points[index + 1] - start) * fraction[:, None]
        return result

    def tangents(self, s: FloatArray) -> FloatArray:
        """``dp/ds`` at each of ``s`` [m], (K, 3)."""
        index, _ = self._pieces(s)
        span = self._breaks[index + 1] - self._breaks[index]
        result: FloatArray = (self.points[index + 1] - self.points[index]) / span[:, None]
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
