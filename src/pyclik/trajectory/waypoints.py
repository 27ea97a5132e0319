"""Waypoint paths: the tool straight from its start through points, at given times or speed.

One path, :class:`~pyclik.trajectory.paths.PolylinePath`, behind every front end:

- Python: :func:`waypoint_trajectory`;
- simulation files: ``trajectory: {path: waypoints, points: [[x, y, z], …], times: […]}``
  (:func:`pyclik.config.build_simulation`);
- motion files: a ``waypoints`` segment (:mod:`pyclik.trajectory.motion`);
- the command line: ``pyclik simulate --path waypoints --points FILE``, a CSV file
  (:func:`read_points_csv`).

Everywhere the points are where the tool goes after its start, in order, and ``times``
(optional) are when it reaches each [s], the start being at t = 0: one per point,
increasing. Between two points the tool moves on the straight line at a constant speed.
Without times the path takes a given duration, its speed proportional to the arc length
(or shaped by a quintic time scaling). Two consecutive equal points with times make the
tool wait.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from pyclik._validation import as_array, as_rotation
from pyclik.errors import ConfigError, InvalidInputError
from pyclik.files import Section, brief, read_text
from pyclik.trajectory.paths import PolylinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import LinearTimeScaling, time_scaling
from pyclik.typing import FloatArray

CSV_COLUMNS = (("x", "y", "z"), ("t", "x", "y", "z"))
"""The header lines a points file may have: positions [m], or times [s] and positions."""


def _time_problem(times: FloatArray) -> tuple[int, str] | None:
    """The first time that is not after the one before it (the start, at 0), and why."""
    previous = 0.0
    for index, time in enumerate(times.tolist()):
        if not time > previous:
            before = "the start (t = 0)" if index == 0 else f"the time before it ({previous:g} s)"
            return index, f"expected a time after {before}, got {time:g} s"
        previous = time
    return None


def waypoint_path(
    start: npt.ArrayLike, points: npt.ArrayLike, times: npt.ArrayLike | None = None
) -> PolylinePath:
    """The straight pieces from ``start`` through ``points``, at ``times`` if given.

    Args:
        start: Where the tool starts [m], (3,).
        points: Where it goes, in order [m], (m, 3), m ≥ 1.
        times: When it reaches each point [s], (m,), increasing from above 0; ``None`` for
            a path parameterised by arc length.

    Raises:
        InvalidInputError: A shape is wrong, a time does not increase, or (without times)
            two consecutive points are equal.
    """
    start = as_array("start [m]", start, (3,))
    points = as_array("points [m]", points, (None, 3))
    if points.shape[0] == 0:
        raise InvalidInputError("points [m]: expected at least one point, got none")
    corners = np.vstack([start, points])
    if times is None:
        return PolylinePath(corners)
    times = as_array("times [s]", times, (points.shape[0],))
    problem = _time_problem(times)
    if problem is not None:
        raise InvalidInputError(f"times[{problem[0]}] [s]: {problem[1]}")
    return PolylinePath.timed(corners, np.concatenate([[0.0], times]))


def waypoint_trajectory(
    start: npt.ArrayLike,
    points: npt.ArrayLike,
    rotation: npt.ArrayLike,
    *,
    times: npt.ArrayLike | None = None,
    duration: float | None = None,
    end_rotation: npt.ArrayLike | None = None,
    timing: str = "linear",
) -> PoseTrajectory:
    """The tool from ``start`` straight through ``points``: at ``times``, or in ``duration``.

    Give ``times`` (the tool is at ``points[k]`` at ``times[k]``, at a constant speed on
    each piece) or ``duration`` (the whole path, at a speed proportional to the arc length
    with ``timing`` linear, or with a quintic time scaling). The tool turns on the geodesic
    from ``rotation`` to ``end_rotation`` (default: it keeps ``rotation``) over the whole
    path.

    Args:
        start: Where the tool starts [m], (3,), e.g. its position at q0.
        points: Where it goes, in order [m], (m, 3).
        rotation: The tool's rotation at the start, (3, 3).
        times: When it reaches each point [s], (m,), increasing from above 0.
        duration: The path's duration [s], without ``times``.
        end_rotation: The tool's rotation at the end, (3, 3).
        timing: ``"linear"`` or ``"quintic"``, without ``times``.

    Raises:
        InvalidInputError: Neither or both of ``times`` and ``duration``, a quintic timing
            with times, or a bad point, time or rotation.
    """
    start_rotation = as_rotation("rotation", rotation)
    end = start_rotation if end_rotation is None else as_rotation("end_rotation", end_rotation)
    orientation = GeodesicRotation(start_rotation, end)
    if duration is not None:
        if times is not None:
            raise InvalidInputError("waypoints: expected times or a duration [s], got both")
        return PoseTrajectory(
            waypoint_path(start, points), orientation, time_scaling(timing, duration)
        )
    if times is None:
        raise InvalidInputError("waypoints: expected times or a duration [s], got neither")
    if timing != "linear":
        raise InvalidInputError(
            f"timing: the times give the timing, expected linear (the default), got {timing!r}"
        )
    path = waypoint_path(start, points, times)
    return PoseTrajectory(path, orientation, LinearTimeScaling(float(np.asarray(times)[-1])))


def read_waypoints(spec: Section) -> tuple[FloatArray, FloatArray | None]:
    """``points`` [m], (m, 3), and ``times`` [s], (m,) or ``None``, of a file's section.

    Raises:
        ConfigError: Naming the file, the key (and the line, for a line-aware section).
    """
    points = spec.raw("points")
    if not isinstance(points, list) or not points:
        raise spec.error(
            f"expected a non-empty list of [x, y, z] [m], got {brief(points)}", "points"
        )
    positions = np.array([spec.vector(f"points[{i}]", 3, point) for i, point in enumerate(points)])
    if not spec.has("times"):
        return positions, None
    times = spec.vector("times", len(points))
    problem = _time_problem(times)
    if problem is not None:
        raise spec.error(problem[1], f"times[{problem[0]}]")
    return positions, times


def read_points_csv(path: Path) -> tuple[FloatArray, FloatArray | None]:
    """The points [m], (m, 3), and times [s], (m,) or ``None``, of a points file.

    Format: CSV, a header line ``x,y,z`` or ``t,x,y,z`` first, then one line per point
    (where the tool goes after its start, in order): its position [m] and, with ``t``,
    when the tool reaches it [s], increasing from above 0. Lines starting with ``#`` and
    blank lines are skipped::

        # t [s], x y z [m]
        t,x,y,z
        2.0, 0.45, 0.10, 0.40
        4.0, 0.45, 0.10, 0.55

    Raises:
        ConfigError: Naming the file, the line and what was expected.
    """
    rows: list[tuple[int, list[str]]] = [
        (number, [cell.strip() for cell in line.split(",")])
        for number, line in enumerate(read_text(Path(path), "CSV").splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not rows:
        raise ConfigError(f"{path}: expected a header line (x,y,z or t,x,y,z), got an empty file")
    header_line, header = rows[0]
    columns = tuple(name.lower() for name in header)
    if columns not in CSV_COLUMNS:
        raise ConfigError(
            f"{path}: line {header_line}: expected the header x,y,z or t,x,y,z, got "
            f"{brief(','.join(header))}"
        )
    if len(rows) == 1:
        raise ConfigError(
            f"{path}: line {header_line}: expected a point after the header, got none"
        )
    values = np.empty((len(rows) - 1, len(columns)))
    for k, (number, cells) in enumerate(rows[1:]):
        if len(cells) != len(columns):
            raise ConfigError(
                f"{path}: line {number}: expected {len(columns)} values "
                f"({','.join(columns)}), got {len(cells)}"
            )
        for j, cell in enumerate(cells):
            try:
                values[k, j] = float(cell)
            except ValueError:
                values[k, j] = np.nan
            if not np.isfinite(values[k, j]):
                raise ConfigError(
                    f"{path}: line {number}: {columns[j]}: expected a finite number, got "
                    f"{brief(cell)}"
                )
    if len(columns) == 3:
        return values, None
    times = values[:, 0]
    problem = _time_problem(times)
    if problem is not None:
        raise ConfigError(f"{path}: line {rows[1 + problem[0]][0]}: t: {problem[1]}")
    return values[:, 1:], times
