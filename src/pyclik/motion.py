"""Motion files: the paper's Motion Initialization Module (Section VI), apart from the controller.

A motion file says, per arm, where the motion starts and the segments it runs through in
sequence; both arms in one file make a dual-arm task. Format::

    description: the paper's ellipse        # optional
    right:                                  # and/or left
      start: current                        # the measured tool pose when the motion starts
      # or: start: {position: [0.386, -0.325, -0.244],       [m]
      #             rotation: [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]}   # or rpy: [r, p, y] [rad]
      segments:
        - path: ellipse                     # line | ellipse | circle | waypoints
          goal: {rotation: [[0, -0.174, 0.985], [0, 0.985, 0.174], [-1, 0, 0]]}
          timing: linear                    # linear (default) | quintic
          duration: 10                      # [s]

Each segment starts where the previous one ended (the first at ``start``) and ends at its
goal pose; the rotation turns along the geodesic from the start rotation to the goal's
(Section III), which defaults to no rotation. The paths:

- ``line``: straight to ``goal.position`` (required).
- ``waypoints``: straight through ``points: [[x, y, z], …]`` [m] to ``goal.position``
  (default: the last point), parameterised by arc length; the velocity changes direction
  at each point.
- ``ellipse``: ``center`` [m], ``semi_axes: [a, b]`` [m], ``first_axis``, ``second_axis``;
  the defaults are the paper's ellipse (Table II, :mod:`pyclik.paper`), mirrored in y for
  the left arm. It starts at ``center + a·first_axis``, which must be the segment's start
  within :data:`JOIN_TOLERANCE`, and ends there: ``goal`` holds a rotation only.
- ``circle``: ``radius`` [m] (required), ``first_axis``, ``second_axis`` as for the
  ellipse; ``center`` defaults to ``start − radius·first_axis``, a circle through the start.

Rotations are a 3×3 ``rotation`` matrix (projected onto SO(3), so three printed decimals
do) or ``rpy: [roll, pitch, yaw]`` [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)``: the ZYX
Euler angles (yaw, pitch, roll), as in URDF. Positions are continuous at the joins; the
velocity is continuous there only with ``quintic`` timing (zero at both ends).

Every problem raises :class:`~pyclik.errors.ConfigError` naming the file, the line, the
dotted key and what was expected; unknown and duplicate keys are errors.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pyclik._validation import as_positive, as_rotation
from pyclik.config import _Section, read_yaml
from pyclik.errors import ConfigError, InvalidInputError, UnreachableError
from pyclik.humanoid import SIDES, Side
from pyclik.kinematics import Pose
from pyclik.model import SerialChain
from pyclik.paper import (
    ELLIPSE_CENTER,
    ELLIPSE_FIRST_AXIS,
    ELLIPSE_SEMI_AXES,
    for_side,
    time_scaling,
)
from pyclik.rotations import so3_exp
from pyclik.trajectories import (
    EllipsePath,
    GeodesicRotation,
    LinePath,
    PoseTrajectory,
    TrajectorySample,
)
from pyclik.trajectories import Path as TaskPath
from pyclik.typing import FloatArray

JOIN_TOLERANCE = 1e-3
"""Largest gap [m] between a closed path's first point and the segment's start."""

PATHS = ("line", "ellipse", "circle", "waypoints")
CLOSED_PATHS = ("ellipse", "circle")


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> FloatArray:
    """``Rz(yaw) Ry(pitch) Rx(roll)``: fixed-axis X, Y, Z angles [rad] as in URDF, (3, 3)."""
    result: FloatArray = (
        so3_exp(np.array([0.0, 0.0, yaw]))
        @ so3_exp(np.array([0.0, pitch, 0.0]))
        @ so3_exp(np.array([roll, 0.0, 0.0]))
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


@dataclass(frozen=True, eq=False)
class MotionTrajectory:
    """Segments run one after the other: pose and twist over ``[0, duration]``.

    Attributes:
        segments: The segments, each starting where the previous one ends.
    """

    segments: tuple[PoseTrajectory, ...]
    _starts: list[float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.segments:
            raise InvalidInputError("segments: expected at least one segment, got none")
        starts = np.cumsum([0.0] + [segment.duration for segment in self.segments])
        object.__setattr__(self, "_starts", starts.tolist())

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return self._starts[-1]

    def sample(self, t: float) -> TrajectorySample:
        """Desired pose and twist at time ``t`` [s], held at the ends outside [0, duration].

        At a join the later segment answers (its start is the earlier one's end).

        Raises:
            InvalidInputError: ``t`` is not a finite number.
        """
        starts = self._starts
        index = min(max(bisect.bisect_right(starts, t) - 1, 0), len(self.segments) - 1)
        return replace(self.segments[index].sample(t - starts[index]), time=t)


@dataclass(frozen=True, eq=False)
class _Segment:
    """One segment as read from the file; its path needs the start pose to be built."""

    section: _MotionSection
    path: str
    goal_rotation: FloatArray | None
    options: dict[str, Any]
    timing: str
    duration: float


@dataclass(frozen=True, eq=False)
class ArmMotion:
    """One arm's part of a motion file.

    Attributes:
        arm: ``"right"`` or ``"left"``.
        start: The start pose, or ``None`` for ``current`` (the measured pose).
        segments: The segments as read; :meth:`build` turns them into a trajectory.
    """

    arm: Side
    start: Pose | None
    segments: tuple[_Segment, ...]

    def build(self, current: Pose | None = None) -> MotionTrajectory:
        """Build the trajectory from ``start``, or from ``current`` if ``start`` is ``current``.

        Args:
            current: The measured tool pose; needed when the file says ``start: current``.

        Raises:
            ConfigError: A closed path does not start at its segment's start, or waypoints
                repeat a point, naming the file and line; or ``current`` is missing where
                the file asks for it.
        """
        pose = self.start or current
        if pose is None:
            raise ConfigError(f"{self.arm}.start: is 'current', but no measured pose was given")
        built = []
        for segment in self.segments:
            trajectory = _build_segment(segment, pose, self.arm)
            end = trajectory.sample(trajectory.duration)
            pose = Pose(end.position, end.rotation)
            built.append(trajectory)
        return MotionTrajectory(tuple(built))


@dataclass(frozen=True, eq=False)
class Motion:
    """A motion file: one :class:`ArmMotion` per arm it names.

    Attributes:
        source: The file, for messages.
        description: Free text from the file ("" if none).
        arms: By arm name, in file order.
    """

    source: str
    description: str
    arms: dict[str, ArmMotion]


class _LineDict(dict[Any, Any]):
    """A YAML mapping that remembers the line of itself and of each key (1-based)."""

    line = 0
    key_lines: dict[Any, int]


class _LineLoader(yaml.SafeLoader):
    """A safe loader whose mappings are :class:`_LineDict` and that refuses duplicate keys."""


def _construct_mapping(loader: _LineLoader, node: yaml.MappingNode) -> _LineDict:
    loader.flatten_mapping(node)
    mapping = _LineDict()
    mapping.line = node.start_mark.line + 1
    mapping.key_lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in mapping:
            raise yaml.constructor.ConstructorError(
                "while reading a mapping",
                node.start_mark,
                f"duplicate key {key!r}",
                key_node.start_mark,
            )
        mapping[key] = loader.construct_object(value_node, deep=True)
        mapping.key_lines[key] = key_node.start_mark.line + 1
    return mapping


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


class _MotionSection(_Section):
    """A :class:`~pyclik.config._Section` whose messages also name the line."""

    def __init__(self, data: object, source: str, path: str) -> None:
        # Set first: the base class reports a non-mapping through where().
        self.data_lines = data if isinstance(data, _LineDict) else _LineDict()
        super().__init__(data, source, path)

    def line_of(self, key: str | None) -> int:
        """Line of ``key`` (of the mapping itself if ``key`` is absent); 0 if unknown."""
        lines: dict[Any, int] = getattr(self.data_lines, "key_lines", {})
        return lines.get(key, self.data_lines.line)

    def where(self, key: str | None = None) -> str:
        dotted = ".".join(part for part in (self.path, key) if part) or "(top level)"
        line = self.line_of(key)
        return f"{self.source}: line {line}: {dotted}" if line else f"{self.source}: {dotted}"

    def section(self, key: str) -> _MotionSection:
        child = ".".join(p for p in (self.path, key) if p)
        value = self.raw(key)
        if value is not None and not isinstance(value, dict):
            raise self.error(f"expected a mapping, got {type(value).__name__} {value!r}", key)
        return _MotionSection(value if value is not None else self._at(key), self.source, child)

    def _at(self, key: str) -> _LineDict:
        """An empty mapping placed at ``key``'s line, for a missing or empty section."""
        empty = _LineDict()
        empty.line = self.line_of(key)
        empty.key_lines = {}
        return empty

    def items(self, key: str) -> list[_MotionSection]:
        """The mappings of a non-empty list under ``key``."""
        entries = self.raw(key)
        if not isinstance(entries, list) or not entries:
            raise self.error(f"expected a non-empty list, got {entries!r}", key)
        path = ".".join(p for p in (self.path, key) if p)
        result = []
        for index, entry in enumerate(entries):
            if not isinstance(entry, dict):
                raise self.error(
                    f"expected a mapping, got {type(entry).__name__} {entry!r}", f"{key}[{index}]"
                )
            result.append(_MotionSection(entry, self.source, f"{path}[{index}]"))
        return result


def _rotation(spec: _MotionSection) -> FloatArray | None:
    """``rotation`` (matrix) or ``rpy`` of ``spec``, projected onto SO(3); ``None`` if neither."""
    if spec.has("rotation") and spec.has("rpy"):
        raise spec.error("expected either rotation or rpy, got both")
    if spec.has("rpy"):
        roll, pitch, yaw = spec.vector("rpy", 3)
        return rotation_from_rpy(roll, pitch, yaw)
    if spec.has("rotation"):
        matrix = spec.matrix("rotation", None)
        return spec.build("rotation", lambda: as_rotation("rotation", matrix))
    return None


def _start(top: _MotionSection, key: str) -> Pose | None:
    if top.raw(key) == "current":
        return None
    if not isinstance(top.raw(key), dict):
        raise top.error(
            f"expected 'current' or a mapping with position and rotation (or rpy); "
            f"got {top.raw(key)!r}",
            key,
        )
    spec = top.section(key)
    position = spec.vector("position", 3)
    rotation = _rotation(spec)
    if rotation is None:
        raise spec.error("expected a rotation (3×3 matrix) or rpy [rad], but neither is given")
    spec.finish()
    return Pose(position, rotation)


def _segment(spec: _MotionSection) -> _Segment:
    kind = spec.choice("path", PATHS, "line")
    goal = spec.section("goal")
    if kind in CLOSED_PATHS and goal.has("position"):
        raise goal.error(
            f"expected no position: an {kind} ends where it starts (give a rotation only)",
            "position",
        )
    options: dict[str, Any] = {}
    if kind == "line":
        options["end"] = goal.vector("position", 3)
    if kind == "waypoints":
        points = spec.raw("points")
        if not isinstance(points, list) or not points:
            raise spec.error(
                f"expected a non-empty list of [x, y, z] [m], got {points!r}", "points"
            )
        options["points"] = [
            spec.vector(f"points[{i}]", 3, point) for i, point in enumerate(points)
        ]
        options["end"] = (
            goal.vector("position", 3) if goal.has("position") else options["points"][-1]
        )
    rotation = _rotation(goal)
    goal.finish()
    for key in ("center", "first_axis", "second_axis"):
        if kind in CLOSED_PATHS and spec.has(key):
            options[key] = spec.vector(key, 3)
    if kind == "ellipse" and spec.has("semi_axes"):
        options["semi_axes"] = spec.vector("semi_axes", 2)
    if kind == "circle":
        options["radius"] = spec.number("radius")
    timing = spec.choice("timing", ("linear", "quintic"), "linear")
    duration = spec.number("duration")
    spec.build("duration", lambda: as_positive("duration [s]", duration))
    spec.finish()
    return _Segment(spec, kind, rotation, options, timing, duration)


def _path(segment: _Segment, start: FloatArray, side: Side) -> TaskPath:
    spec, options = segment.section, segment.options
    if segment.path == "line":
        return spec.build("goal.position", lambda: LinePath(start, options["end"]))
    if segment.path == "waypoints":
        points = np.array([start, *options["points"]])
        if np.linalg.norm(options["end"] - points[-1]) > 1e-9:
            points = np.vstack([points, options["end"]])
        return spec.build("points", lambda: PolylinePath(points))
    u = options.get("first_axis", for_side(ELLIPSE_FIRST_AXIS, side))
    v = options.get("second_axis", np.array([0.0, 0.0, 1.0]))
    path: EllipsePath
    if segment.path == "circle":
        radius = options["radius"]
        center = options.get("center", start - radius * np.asarray(u))
        path = spec.build(None, lambda: EllipsePath.circle(center, radius, u, v))
    else:
        a, b = options.get("semi_axes", ELLIPSE_SEMI_AXES)
        center = options.get("center", for_side(ELLIPSE_CENTER, side))
        path = spec.build(None, lambda: EllipsePath(center, a, b, u, v))
    gap = float(np.linalg.norm(path.position(0.0) - start))
    if gap > JOIN_TOLERANCE:
        raise spec.error(
            f"expected the {segment.path} to start at the segment's start "
            f"{np.round(start, 4).tolist()} m (within {JOIN_TOLERANCE:g} m), but it starts at "
            f"{np.round(path.position(0.0), 4).tolist()} m, {gap:.4f} m away "
            "(center + first semi-axis · first_axis)",
            "center",
        )
    return path


def _build_segment(segment: _Segment, start: Pose, side: Side) -> PoseTrajectory:
    path = _path(segment, start.position, side)
    end_rotation = start.rotation if segment.goal_rotation is None else segment.goal_rotation
    return PoseTrajectory(
        path,
        GeodesicRotation(start.rotation, end_rotation),
        time_scaling(segment.timing, segment.duration),
    )


def parse_motion(data: object, source: str = "<motion>") -> Motion:
    """Build a :class:`Motion` from parsed YAML (see the module docstring for the format).

    Segments of an arm with an explicit start are built here once, so every error shows
    on load; with ``start: current`` the paths that depend on the start (a closed path's
    join) are checked when the motion starts.

    Raises:
        ConfigError: Naming ``source``, the line, the key and what was expected.
    """
    top = _MotionSection(data, source, "")
    description = top.text("description", "")
    arms: dict[str, ArmMotion] = {}
    for arm in SIDES:
        if top.raw(arm) is None:  # raw() also lists the arm among the expected keys
            continue
        spec = top.section(arm)
        start = _start(spec, "start")
        segments = tuple(_segment(item) for item in spec.items("segments"))
        spec.finish()
        arms[arm] = ArmMotion(arm, start, segments)
        if start is not None:
            arms[arm].build()
    top.finish()
    if not arms:
        raise top.error(f"expected at least one arm ({', '.join(SIDES)}), got none")
    return Motion(source, description, arms)


def load_motion(path: Path) -> Motion:
    """Read and validate a motion file; see the module docstring for the format.

    Raises:
        ConfigError: Missing file, malformed YAML, an unknown, duplicate or missing key, a
            bad value; the message names the file, the line and the key.
    """
    return parse_motion(read_yaml(Path(path), _LineLoader), str(path))


def check_reachable(chain: SerialChain, trajectory: MotionTrajectory, rate_hz: float) -> None:
    """Refuse a trajectory that leaves ``chain``'s reach, sampled at ``rate_hz`` [Hz] or finer.

    The tool runs through each segment's path once, from s = 0 to s = 1, so the path is
    sampled in s, all samples at once, with as many points as the segment has control
    cycles: the same points as the cycles for linear timing, finer than the coarsest cycle
    for quintic timing. The reach is a constant of the chain and is computed once. This
    keeps the check to milliseconds for a motion of minutes.

    Raises:
        UnreachableError: Naming the time, the point and both distances.
    """
    rate_hz = as_positive("rate_hz [Hz]", rate_hz)
    reach = chain.reach
    origin = chain.first_joint_position
    start = 0.0
    for segment in trajectory.segments:
        s = np.linspace(0.0, 1.0, math.ceil(segment.duration * rate_hz) + 1)
        distances = np.linalg.norm(_path_positions(segment.path, s) - origin, axis=1)
        far = np.flatnonzero(distances > reach + 1e-9)
        if far.size:
            k = int(far[0])
            point = segment.path.position(float(s[k]))
            t = start + _time_at(segment, float(s[k]))
            raise UnreachableError(
                f"trajectory: the desired position {np.round(point, 4).tolist()} m at "
                f"t = {t:.6g} s is {distances[k]:.4f} m from the first joint of "
                f"{chain.name}, beyond its reach of {reach:.4f} m"
            )
        start += segment.duration


def _path_positions(path: TaskPath, s: FloatArray) -> FloatArray:
    """Positions [m], (m, 3), of ``path`` at the path parameters ``s``, (m,), in [0, 1]."""
    column = s[:, np.newaxis]
    result: FloatArray
    if isinstance(path, LinePath):
        result = path.start + column * (path.end - path.start)
    elif isinstance(path, EllipsePath):
        angle = 2.0 * np.pi * column
        result = (
            path.center
            + path.semi_axis_a * np.cos(angle) * path.first_axis
            + path.semi_axis_b * np.sin(angle) * path.second_axis
        )
    elif isinstance(path, PolylinePath):
        result = path.positions(s)
    else:  # a path of another module: one sample at a time
        result = np.array([path.position(float(value)) for value in s])
    return result


def _time_at(segment: PoseTrajectory, s: float) -> float:
    """The first time [s] at which ``segment`` reaches the path parameter ``s``.

    Bisection: every time scaling takes s from 0 to 1 without going back.
    """
    low, high = 0.0, segment.duration
    for _ in range(60):
        middle = 0.5 * (low + high)
        if segment.timing(middle)[0] < s:
            low = middle
        else:
            high = middle
    return high
