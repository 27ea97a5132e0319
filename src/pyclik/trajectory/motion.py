"""Motion files: the paper's Motion Initialization Module (Section VI), apart from the controller.

A motion file says, per arm, where the motion starts and the segments it runs through in
sequence; both arms in one file make a dual-arm task. Format::

    description: the paper's ellipse        # optional
    right:                                  # one key per arm, by the arm's name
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
  at each point. Or with ``times: […]`` [s] instead of ``duration`` and ``timing``: the
  tool reaches each point at its time from the segment's start, increasing, at a constant
  speed between them (:mod:`pyclik.trajectory.waypoints`), and the last point is the goal.
- ``ellipse``: ``center`` [m], ``semi_axes: [a, b]`` [m], ``first_axis``, ``second_axis``;
  the defaults are the arm's :class:`PathDefaults`: the ROS front end passes the paper's
  ellipse (Table II, mirrored in y for the left arm,
  :func:`pyclik.paper.motion_path_defaults`); without them ``center`` and ``semi_axes``
  are required. It starts at ``center + a·first_axis``, which must be the segment's start
  within :data:`JOIN_TOLERANCE`, and is moved by that gap to start and end there exactly:
  ``goal`` holds a rotation only.
- ``circle``: ``radius`` [m] (required), ``first_axis``, ``second_axis`` as for the
  ellipse; ``center`` defaults to ``start − radius·first_axis``, a circle through the start.

Rotations are a 3×3 ``rotation`` matrix (projected onto SO(3), so three printed decimals
do) or ``rpy: [roll, pitch, yaw]`` [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)``: the ZYX
Euler angles (yaw, pitch, roll), as in URDF. Positions are continuous at the joins; the
velocity is continuous there only with ``quintic`` timing (zero at both ends).

A tree's motion (the ROS nodes' stack file, :mod:`pyclik.ros.stack_file`) names the stack's
tasks instead of arms: a frame task takes ``start`` and ``segments`` as an arm does; any
task may instead hold a fixed ``target`` while the motion runs::

    box:                                    # a frame task: its frame follows the segments
      start: current
      segments: [{path: ellipse, center: [0.386, -0.405, -0.244], semi_axes: [0.08, 0.05],
                  duration: 10}]
    grip:                                   # a relative_frame task
      target: current                       # its value measured when the motion starts
      # or: target: {position: [0, 0.65, 0], rpy: [0, 0, 0]}   (B in A)
    # com: target [x, y, z] [m]; joint, posture: target one value per joint

A task the file does not name holds its value measured when the motion starts.

Every problem raises :class:`~pyclik.errors.ConfigError` naming the file, the line, the
dotted key and what was expected; unknown and duplicate keys are errors.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pyclik._validation import as_positive, as_rotation, as_vector
from pyclik.errors import ConfigError, InvalidInputError, UnreachableError
from pyclik.files import LineLoader, LineSection, Section, read_yaml
from pyclik.geometry.rotations import so3_exp
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import Pose
from pyclik.trajectory.paths import EllipsePath, LinePath
from pyclik.trajectory.paths import Path as TaskPath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory, TrajectorySample
from pyclik.trajectory.timing import TIMINGS, time_scaling
from pyclik.trajectory.waypoints import read_waypoints, waypoint_path
from pyclik.typing import FloatArray

JOIN_TOLERANCE = 1e-3
"""Largest gap [m] between a closed path's first point and the segment's start."""

PATHS = ("line", "ellipse", "circle", "waypoints")
CLOSED_PATHS = ("ellipse", "circle")


@dataclass(frozen=True, eq=False)
class PathDefaults:
    """What an arm's closed paths take where a segment leaves a key out.

    The library's own defaults put circles in the y–z plane and give ellipses no centre or
    semi-axes (a segment must then name them); :func:`pyclik.paper.motion_path_defaults`
    gives the paper's ellipse, mirrored for the left arm.

    Attributes:
        first_axis: Unit direction of the first semi-axis, (3,).
        second_axis: Unit direction of the second semi-axis, (3,).
        ellipse_center: Centre of an ellipse [m], (3,), or ``None`` (required in the file).
        ellipse_semi_axes: ``(a, b)`` of an ellipse [m], or ``None`` (required in the file).
    """

    first_axis: FloatArray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    second_axis: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    ellipse_center: FloatArray | None = None
    ellipse_semi_axes: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "first_axis", as_vector("first_axis", self.first_axis, 3))
        object.__setattr__(self, "second_axis", as_vector("second_axis", self.second_axis, 3))
        if self.ellipse_center is not None:
            center = as_vector("ellipse_center [m]", self.ellipse_center, 3)
            object.__setattr__(self, "ellipse_center", center)


def rotation_from_rpy(roll: float, pitch: float, yaw: float) -> FloatArray:
    """``Rz(yaw) Ry(pitch) Rx(roll)``: fixed-axis X, Y, Z angles [rad] as in URDF, (3, 3)."""
    result: FloatArray = (
        so3_exp(np.array([0.0, 0.0, yaw]))
        @ so3_exp(np.array([0.0, pitch, 0.0]))
        @ so3_exp(np.array([roll, 0.0, 0.0]))
    )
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

    section: LineSection
    path: str
    goal_rotation: FloatArray | None
    options: dict[str, Any]
    timing: str
    duration: float


@dataclass(frozen=True, eq=False)
class ArmMotion:
    """One arm's part of a motion file.

    Attributes:
        arm: The arm's name, as the file's top-level key.
        start: The start pose, or ``None`` for ``current`` (the measured pose).
        segments: The segments as read; :meth:`build` turns them into a trajectory.
        defaults: What the arm's closed paths take where a segment leaves a key out.
    """

    arm: str
    start: Pose | None
    segments: tuple[_Segment, ...]
    defaults: PathDefaults = field(default_factory=PathDefaults)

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
            trajectory = _build_segment(segment, pose, self.defaults)
            end = trajectory.sample(trajectory.duration)
            pose = Pose(end.position, end.rotation)
            built.append(trajectory)
        return MotionTrajectory(tuple(built))


POSE_TASKS = ("frame", "relative_frame")
"""The task kinds whose target is a pose (a relative task's: frame B in frame A)."""

TRAJECTORY_TASKS = ("frame",)
"""The task kinds that follow segments: a frame, whose pose the segments give."""


@dataclass(frozen=True)
class MotionTask:
    """What a tree's motion file needs to know of a task of the stack it names.

    Attributes:
        kind: The task's kind (``frame``, ``relative_frame``, ``com``, ``joint``, ``posture``).
        rows: Its rows: a joint or posture task's target has one value per row.
    """

    kind: str
    rows: int


@dataclass(frozen=True, eq=False)
class TaskTarget:
    """A task's fixed target while a tree's motion runs.

    Attributes:
        task: The task's name.
        kind: The task's kind (``frame``, ``relative_frame``, ``com``, ``joint``, ``posture``).
        value: ``None`` for ``current`` (its value measured when the motion starts); a pose
            (4, 4) [m] for a frame or relative task, a point (3,) [m] for the centre of
            mass, one position per joint [rad or m] for a joint or posture task.
    """

    task: str
    kind: str
    value: FloatArray | None


@dataclass(frozen=True, eq=False)
class Motion:
    """A motion file: one :class:`ArmMotion` per arm it names (or per frame task it moves).

    Attributes:
        source: The file, for messages.
        description: Free text from the file ("" if none).
        arms: By arm name (a tree's motion: frame task name), in file order.
        targets: A tree's motion: the tasks that hold a fixed target, by name.
    """

    source: str
    description: str
    arms: dict[str, ArmMotion]
    targets: dict[str, TaskTarget] = field(default_factory=dict)

    @property
    def names(self) -> tuple[str, ...]:
        """Every arm or task the file names, in file order of arms then targets."""
        return (*self.arms, *self.targets)


def read_rotation(spec: Section) -> FloatArray | None:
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


def _start(top: LineSection, key: str) -> Pose | None:
    """``key``: ``current`` (``None``) or a pose."""
    if top.raw(key) == "current":
        return None
    return _pose(top, key)


def _pose(top: LineSection, key: str) -> Pose:
    """``key``: a mapping of ``position`` and ``rotation`` or ``rpy``."""
    if not isinstance(top.raw(key), dict):
        raise top.error(
            f"expected 'current' or a mapping with position and rotation (or rpy); "
            f"got {top.raw(key)!r}",
            key,
        )
    spec = top.section(key)
    position = spec.vector("position", 3)
    rotation = read_rotation(spec)
    if rotation is None:
        raise spec.error("expected a rotation (3×3 matrix) or rpy [rad], but neither is given")
    spec.finish()
    return Pose(position, rotation)


def _segment(spec: LineSection) -> _Segment:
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
    times = None
    if kind == "waypoints":
        points, times = read_waypoints(spec)
        if times is not None and goal.has("position"):
            raise goal.error(
                "expected no position with times: the last point is the goal", "position"
            )
        options["points"] = points
        options["times"] = times
        options["end"] = goal.vector("position", 3) if goal.has("position") else points[-1]
    rotation = read_rotation(goal)
    goal.finish()
    for key in ("center", "first_axis", "second_axis"):
        if kind in CLOSED_PATHS and spec.has(key):
            options[key] = spec.vector(key, 3)
    if kind == "ellipse" and spec.has("semi_axes"):
        options["semi_axes"] = spec.vector("semi_axes", 2)
    if kind == "circle":
        options["radius"] = spec.number("radius")
    timing = spec.choice("timing", TIMINGS, "linear")
    if times is None:
        duration = spec.number("duration")
        spec.build("duration", lambda: as_positive("duration [s]", duration))
    else:
        for key in ("duration", "timing"):
            if spec.has(key):
                raise spec.error("has no effect with times (they give the timing)", key)
        duration = float(times[-1])
    spec.finish()
    return _Segment(spec, kind, rotation, options, timing, duration)


def _path(segment: _Segment, start: FloatArray, defaults: PathDefaults) -> TaskPath:
    spec, options = segment.section, segment.options
    if segment.path == "line":
        return spec.build("goal.position", lambda: LinePath(start, options["end"]))
    if segment.path == "waypoints":
        points = options["points"]
        if np.linalg.norm(options["end"] - points[-1]) > 1e-9:
            points = np.vstack([points, options["end"]])
        return spec.build("points", lambda: waypoint_path(start, points, options["times"]))
    u = options.get("first_axis", defaults.first_axis)
    v = options.get("second_axis", defaults.second_axis)
    path: EllipsePath
    if segment.path == "circle":
        radius = options["radius"]
        center = options.get("center", start - radius * np.asarray(u))
        path = spec.build(None, lambda: EllipsePath.circle(center, radius, u, v))
    else:
        semi_axes = options.get("semi_axes", defaults.ellipse_semi_axes)
        center = options.get("center", defaults.ellipse_center)
        missing = [
            key for key, value in (("semi_axes", semi_axes), ("center", center)) if value is None
        ]
        if semi_axes is None or center is None:
            raise spec.error(
                f"expected {' and '.join(missing)} [m]: this arm has no default ellipse"
            )
        a, b = semi_axes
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
    # Moved by the gap, the path starts where the tool is: a start measured off the file's
    # by a margin (a robot held inside its limits) is the first target, not a step to it.
    return replace(path, center=path.center + (start - path.position(0.0)))


def _build_segment(segment: _Segment, start: Pose, defaults: PathDefaults) -> PoseTrajectory:
    path = _path(segment, start.position, defaults)
    end_rotation = start.rotation if segment.goal_rotation is None else segment.goal_rotation
    return PoseTrajectory(
        path,
        GeodesicRotation(start.rotation, end_rotation),
        time_scaling(segment.timing, segment.duration),
    )


def parse_motion(
    data: object,
    source: str = "<motion>",
    arms: Collection[str] | None = None,
    defaults: Mapping[str, PathDefaults] | None = None,
    tasks: Mapping[str, MotionTask] | None = None,
) -> Motion:
    """Build a :class:`Motion` from parsed YAML (see the module docstring for the format).

    Segments of an arm with an explicit start are built here once, so every error shows
    on load; with ``start: current`` the paths that depend on the start (a closed path's
    join) are checked when the motion starts.

    Args:
        data: The parsed file.
        source: The file's name, for messages.
        arms: The arm names the file may use; ``None`` takes every top-level key but
            ``description`` as an arm.
        defaults: Per arm name, what its closed paths take where a segment leaves a key
            out; arms not in it get :class:`PathDefaults` ``()``.
        tasks: A tree's motion: the stack's tasks by name (their kind and rows), which
            the file's keys name in place of arms (``arms`` is then unused).

    Raises:
        ConfigError: Naming ``source``, the line, the key and what was expected: an
            unknown arm or task, segments for a task that cannot follow them, a target
            of the wrong kind or size.
    """
    top = LineSection(data, source, "")
    description = top.text("description", "")
    if tasks is not None:
        arms = [key for key in top.data if key != "description"]
        unknown = [name for name in arms if name not in tasks]
        if unknown:
            raise top.error(
                f"unknown task {unknown[0]!r}; expected one of the stack's tasks "
                f"({', '.join(tasks)})",
                str(unknown[0]),
            )
    names = [key for key in top.data if key != "description"] if arms is None else list(arms)
    motions: dict[str, ArmMotion] = {}
    targets: dict[str, TaskTarget] = {}
    for arm in names:
        if top.raw(arm) is None:  # raw() also lists the arm among the expected keys
            continue
        spec = top.section(str(arm))
        if tasks is not None and not {"start", "segments"} & set(spec.data):
            targets[str(arm)] = _task_target(spec, str(arm), tasks[str(arm)])
            spec.finish()
            continue
        if tasks is not None and tasks[str(arm)].kind not in TRAJECTORY_TASKS:
            key = "segments" if spec.has("segments") else "start"
            raise spec.error(
                f"task {arm!r} is a {tasks[str(arm)].kind} task, which cannot follow segments "
                f"(only a {' or '.join(TRAJECTORY_TASKS)} task can); give it a target: "
                "current or a fixed value",
                key,
            )
        if spec.has("target"):
            raise spec.error("expected start and segments or a target, got both", "target")
        start = _start(spec, "start")
        segments = tuple(_segment(item) for item in spec.items("segments"))
        spec.finish()
        arm_defaults = (defaults or {}).get(arm, PathDefaults())
        motions[arm] = ArmMotion(str(arm), start, segments, arm_defaults)
        if start is not None:
            motions[arm].build()
    top.finish()
    if not motions and not targets:
        kind = "task" if tasks is not None else "arm"
        expected = f" ({', '.join(names)})" if arms is not None and tasks is None else ""
        raise top.error(f"expected at least one {kind}{expected}, got none")
    return Motion(source, description, motions, targets)


def _task_target(spec: LineSection, name: str, task: MotionTask) -> TaskTarget:
    """A task's ``target``: ``current`` or a value of the task's kind."""
    if not spec.has("target"):
        raise spec.error(
            "expected a target (current or a fixed value), or start and segments for a frame task"
        )
    if spec.raw("target") == "current":
        return TaskTarget(name, task.kind, None)
    if task.kind in POSE_TASKS:
        pose = _pose(spec, "target")
        matrix = np.eye(4)
        matrix[:3, :3], matrix[:3, 3] = pose.rotation, pose.position
        return TaskTarget(name, task.kind, matrix)
    return TaskTarget(name, task.kind, spec.vector("target", task.rows))


def load_motion(
    path: Path,
    arms: Collection[str] | None = None,
    defaults: Mapping[str, PathDefaults] | None = None,
    tasks: Mapping[str, MotionTask] | None = None,
) -> Motion:
    """Read and validate a motion file; see the module docstring for the format.

    Args:
        path: The file.
        arms: The arm names the file may use (see :func:`parse_motion`).
        defaults: Per arm name, the closed paths' defaults (see :func:`parse_motion`).
        tasks: A tree's motion: the stack's tasks by name (see :func:`parse_motion`).

    Raises:
        ConfigError: Missing file, malformed YAML, an unknown, duplicate or missing key, a
            bad value; the message names the file, the line and the key.
    """
    return parse_motion(read_yaml(Path(path), LineLoader), str(path), arms, defaults, tasks)


def check_reachable(chain: SerialChain, trajectory: MotionTrajectory, rate_hz: float) -> None:
    """Refuse a trajectory that leaves ``chain``'s reach (:func:`check_within_reach`).

    Raises:
        UnreachableError: Naming the time, the point and both distances.
    """
    where = f"the first joint of {chain.name}"
    check_within_reach(trajectory, chain.first_joint_position, chain.reach, where, rate_hz)


def check_within_reach(
    trajectory: MotionTrajectory, origin: FloatArray, reach: float, where: str, rate_hz: float
) -> None:
    """Refuse a trajectory that passes farther than ``reach`` [m] from ``origin`` [m], (3,).

    The tool runs through each segment's path once, from s = 0 to s = 1, so the path is
    sampled in s, all samples at once, with as many points as the segment has control
    cycles (``rate_hz`` [Hz]): the same points as the cycles for linear timing, finer than
    the coarsest cycle for quintic timing. This keeps the check to milliseconds for a
    motion of minutes.

    Args:
        trajectory: The motion's trajectory.
        origin: The point the reach is measured from [m], (3,).
        reach: The largest distance of the path from ``origin`` [m].
        where: The origin in words, for the message.
        rate_hz: Control rate [Hz].

    Raises:
        UnreachableError: Naming the time, the point and both distances.
    """
    rate_hz = as_positive("rate_hz [Hz]", rate_hz)
    start = 0.0
    for segment in trajectory.segments:
        s = np.linspace(0.0, 1.0, math.ceil(segment.duration * rate_hz) + 1)
        distances = np.linalg.norm(segment.path.positions(s) - origin, axis=1)
        far = np.flatnonzero(distances > reach + 1e-9)
        if far.size:
            k = int(far[0])
            point = segment.path.position(float(s[k]))
            t = start + _time_at(segment, float(s[k]))
            raise UnreachableError(
                f"trajectory: the desired position {np.round(point, 4).tolist()} m at "
                f"t = {t:.6g} s is {distances[k]:.4f} m from {where}, beyond its reach of "
                f"{reach:.4f} m"
            )
        start += segment.duration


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
