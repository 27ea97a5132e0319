"""Fixed-rate closed-loop simulation of a stack of tasks on a kinematic tree, and its verdict.

:func:`simulate_stack` is :func:`pyclik.sim.simulation.simulate` for a
:class:`~pyclik.stack.Stack`: each period the tasks that follow a trajectory move to
``t_k``, one step gives ``v`` at the measured ``q`` (the compiled
:class:`~pyclik.stack.compiled.CompiledStack` or the numpy reference
:meth:`Stack.solve <pyclik.stack.Stack.solve>`), the reference is integrated, ``q_ref ←
q_ref ⊕ v dt``, and the plant moves the joints towards it. The box is taken at the
reference and with the last period's ``v``: what is commanded keeps the limits whatever the
plant's lag. A plant (:mod:`pyclik.sim.plants`) moves the tree's joints; a floating base
has no servo and follows its reference, but on a plant that measures it (``measures_base``,
the standing twin :class:`~pyclik.sim.mujoco_tree.FloatingTreePlant`), which takes and
returns the whole ``q``: there the reference's base is the measured one at every period,
and only the joints' part of ``v`` is integrated into a command.

The run is kept as each task's error norms (:class:`ErrorChannel`: a frame task's position
[m] and angle [rad] apart), each level's scale (SNS) and residual, the joints, each frame
task's desired and actual pose (a relative task's: frame B's pose in frame A) and, for a
tree with mass, its centre of mass (:data:`COM_COLUMNS`), which the 3-D view and the
animations draw (:mod:`pyclik.view`).
:func:`simulate_stack_to_csv` runs the same loop in chunks and writes the CSV as it goes,
so that memory is bounded by the chunk, whatever the run's length; each chunk goes whole
through the compiled loop of :mod:`pyclik.sim.stack_batch` where that runs the stack.

The verdict (:meth:`StackSummary.verdict`) follows :mod:`pyclik.sim.verdict`'s rules on
every judged task: **diverged** if a joint speed passed its divergence speed or a judged
error grew :data:`~pyclik.sim.verdict.ERROR_GROWTH` times from the first to the last
tenth with no limit's rows binding at the last tenth's largest error; **degraded** if a
judged error passed its tolerance (:data:`~pyclik.sim.verdict.TRACKED_DISTANCE` [m],
:data:`~pyclik.sim.verdict.TRACKED_ANGLE` [rad]) where no limit's rows bound, a joint
or its reference passed a position limit, a speed its limit, or the limits scaled a level
below 1 (SNS: the level could not be met, named with its tasks and the time); **held** if
a judged error grew or passed its tolerance only where a limit's rows ``G v ≤ h`` bound
(:func:`binding_limits`: two links at their collision margin, the centre of mass at its
polygon's edge), the limit named; else **tracked**. A posture task is a regulariser: its
error is reported, not judged. The limits judged are the robot's own
(``judge_by``, by default the stack's tree's), also where the stack plans inside a margin.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from pyclik._validation import as_choice, as_positive
from pyclik.control.solvers import SolverKind
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.geometry.rotations import so3_log_many
from pyclik.robot import tree_kernels
from pyclik.robot.chain import PRISMATIC
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.sim.plants import IdealPlant, Plant
from pyclik.sim.simulation import (
    DEFAULT_RATE_HZ,
    LIMIT_TOLERANCE,
    write_csv_header,
    write_csv_rows,
)
from pyclik.sim.verdict import (
    ERROR_GROWTH,
    TRACKED_ANGLE,
    TRACKED_DISTANCE,
    RunVerdict,
    Verdict,
    divergence_speeds,
    tenth,
)
from pyclik.stack.compiled import COMPILED_SOLVERS, CompiledStack
from pyclik.stack.stack import Stack
from pyclik.tasks.base import Task
from pyclik.tasks.com import ComTask
from pyclik.tasks.frame import FrameRows, FrameTask
from pyclik.tasks.joint import JointTask
from pyclik.tasks.posture import PostureTask
from pyclik.tasks.relative_frame import RelativeFrameTask
from pyclik.trajectory.sampling import sample_times
from pyclik.typing import FloatArray

ENGINES = ("auto", "compiled", "numpy")
"""How a step is computed: ``compiled`` (:class:`CompiledStack`, SNS and the QP without
linear rows), ``numpy`` (:meth:`Stack.solve`, every solver and limit) or ``auto`` (compiled
where it applies)."""

CHUNK_STEPS = 10_000
"""Steps per chunk of :func:`simulate_stack_to_csv`."""

FIGURE_SAMPLES = 20_000
"""At most this many rows are kept for the figure (every ``stride``-th of a longer run)."""

POSE_COLUMNS = tuple(
    f"{which}_{prefix}{axis}_{unit}"
    for which in ("desired", "actual")
    for prefix, unit in (("", "m"), ("rotvec_", "rad"))
    for axis in "xyz"
)
"""A frame task's pose columns, after its name: its desired then its actual position [m]
and rotation vector [rad] (a relative task's: frame B's in frame A), as a single arm's run
names its tool's (``desired_x_m`` ... ``actual_rotvec_z_rad``)."""

Picked = TypeVar("Picked")

COM_COLUMNS = ("com_x_m", "com_y_m", "com_z_m")
"""The centre of mass of the measured q [m], the last columns of a run of a tree with mass
(:attr:`KinematicTree.total_mass` > 0); a tree without has none."""


@dataclass(frozen=True)
class ErrorChannel:
    """One error norm of a task over time: a frame task's position or angle, a joint error.

    Attributes:
        task: The task's name.
        quantity: ``"position"`` [m], ``"angle"`` [rad], ``"joint"`` (a joint task's) or
            ``"error"`` (another task's).
        unit: ``"m"``, ``"rad"`` or ``""`` (joints of both kinds).
        first: The channel's first row in the task's error.
        rows: Its number of rows; the channel is their Euclidean norm.
        tolerance: The largest error of a tracked run, or None: reported, not judged.
    """

    task: str
    quantity: str
    unit: str
    first: int
    rows: int
    tolerance: float | None

    @property
    def name(self) -> str:
        """``task quantity``, the channel's name in the CSV, JSON and figure."""
        return f"{self.task} {self.quantity}"

    @property
    def label(self) -> str:
        """The name with its unit, e.g. ``right_tool pose position [m]``."""
        return f"{self.name} [{self.unit}]" if self.unit else self.name


def error_channels(task: Task, stack: Stack) -> tuple[ErrorChannel, ...]:
    """The error norms a run keeps of ``task``, position and angle apart."""
    if isinstance(task, FrameTask | RelativeFrameTask):
        position = ErrorChannel(task.name, "position", "m", 0, 3, TRACKED_DISTANCE)
        angle = ErrorChannel(task.name, "angle", "rad", 0, 3, TRACKED_ANGLE)
        if task.mode is FrameRows.POSE:
            return position, replace(angle, first=3)
        return (position,) if task.mode is FrameRows.POSITION else (angle,)
    if isinstance(task, ComTask):
        return (ErrorChannel(task.name, "position", "m", 0, 3, TRACKED_DISTANCE),)
    if isinstance(task, JointTask):
        tree = stack.tree
        kinds = {tree.joint_kinds[tree.joint_index(joint)] == PRISMATIC for joint in task.joints}
        unit = "" if len(kinds) > 1 else ("m" if kinds == {True} else "rad")
        tolerance = {"m": TRACKED_DISTANCE, "rad": TRACKED_ANGLE}.get(unit)
        judged = None if isinstance(task, PostureTask) else tolerance
        return (ErrorChannel(task.name, "joint", unit, 0, task.rows, judged),)
    return (ErrorChannel(task.name, "error", "", 0, task.rows, None),)


def joint_columns(tree: KinematicTree) -> tuple[list[str], list[str], list[str]]:
    """Names of a run's position, reference and velocity columns of ``tree``, units in the names.

    A floating base's pose and twist come first (``base_x_m`` ... ``base_qw``,
    ``base_vx_m_s`` ... ``base_wz_rad_s``), then each joint's ``{joint}_{unit}``,
    ``{joint}_reference_{unit}`` and ``{joint}_velocity_{unit}_s``.
    """
    units = ["m" if kind == PRISMATIC else "rad" for kind in tree.joint_kinds]
    names = [f"{name}_{unit}" for name, unit in zip(tree.joint_names, units, strict=True)]
    rates = [
        f"{name}_velocity_{unit}_s" for name, unit in zip(tree.joint_names, units, strict=True)
    ]
    base: list[str] = []
    base_rates: list[str] = []
    if tree.floating_base:
        base = ["base_x_m", "base_y_m", "base_z_m", "base_qx", "base_qy", "base_qz", "base_qw"]
        base_rates = [f"base_v{a}_m_s" for a in "xyz"] + [f"base_w{a}_rad_s" for a in "xyz"]
    references = [
        f"{joint}_reference_{unit}" for joint, unit in zip(tree.joint_names, units, strict=True)
    ]
    base_references = [name.replace("base_", "base_reference_", 1) for name in base]
    return base + names, base_references + references, base_rates + rates


@dataclass(frozen=True, eq=False)
class StackLayout:
    """What a run of ``stack`` records, and the names of its columns.

    Attributes:
        stack: The stack.
        solver: The solver of the run.
        channels: Every task's :class:`ErrorChannel`, in stack order.
        channel_rows: For each channel, its rows of the stacked error, (C, 2): first, end.
        judged: The tree whose position and velocity limits the verdict judges: the
            stack's own, or the robot's where the stack plans inside a margin of them.
    """

    stack: Stack
    solver: str
    channels: tuple[ErrorChannel, ...]
    channel_rows: tuple[tuple[int, int], ...]
    judged: KinematicTree

    @classmethod
    def of(cls, stack: Stack, solver: str, judge_by: KinematicTree | None = None) -> StackLayout:
        """The layout of ``stack`` solved by ``solver``, judged by ``judge_by``'s limits.

        Args:
            stack: The stack.
            solver: The solver of the run.
            judge_by: A tree of the same joints whose limits the verdict judges, default
                the stack's (a margin's planned limits lie inside the robot's).

        Raises:
            InvalidInputError: Two tasks of one name, whose columns could not be told apart,
                or a ``judge_by`` of other joints.
        """
        judged = stack.tree if judge_by is None else judge_by
        if judged.joint_names != stack.tree.joint_names or judged.n_q != stack.tree.n_q:
            raise InvalidInputError(
                f"judge_by: expected the joints of {stack.tree.name!r} "
                f"({', '.join(stack.tree.joint_names[:12])}), got those of {judged.name!r}"
            )
        names = [task.name for task in stack.tasks]
        twice = sorted({name for name in names if names.count(name) > 1})
        if twice:
            raise InvalidInputError(
                f"stack on {stack.tree.name!r}: tasks {twice} share a name; give each task "
                "its own (name=...) so that the run's columns tell them apart"
            )
        channels: list[ErrorChannel] = []
        rows: list[tuple[int, int]] = []
        start = 0
        for task in stack.tasks:
            for channel in error_channels(task, stack):
                channels.append(channel)
                rows.append((start + channel.first, start + channel.first + channel.rows))
            start += task.rows
        return cls(stack, solver, tuple(channels), tuple(rows), judged)

    @property
    def levels(self) -> int:
        """L, the stack's levels."""
        return len(self.stack.levels)

    @property
    def has_scales(self) -> bool:
        """Whether the solver scales levels (SNS)."""
        return self.solver == SolverKind.SNS

    def channel_errors(self, task_errors: Sequence[FloatArray]) -> list[float]:
        """Each channel's error norm, from a step's task errors in stack order."""
        stacked = np.concatenate(task_errors)
        return [math.sqrt(float(np.dot(stacked[a:b], stacked[a:b]))) for a, b in self.channel_rows]

    def level_name(self, k: int) -> str:
        """``level k (task, task)`` for messages."""
        return f"level {k} ({', '.join(task.name for task in self.stack.levels[k])})"

    def joint_columns(self) -> tuple[list[str], list[str], list[str]]:
        """Names of the CSV's position, reference and velocity columns, units in the names."""
        return joint_columns(self.stack.tree)

    @property
    def pose_tasks(self) -> tuple[FrameTask | RelativeFrameTask, ...]:
        """The stack's frame and relative frame tasks, whose poses a run records."""
        return tuple(
            task for task in self.stack.tasks if isinstance(task, FrameTask | RelativeFrameTask)
        )

    def pose_columns(self) -> list[str]:
        """Names of the CSV's pose columns: per :attr:`pose_tasks`, :data:`POSE_COLUMNS`."""
        return [f"{task.name} {column}" for task in self.pose_tasks for column in POSE_COLUMNS]

    @property
    def has_com(self) -> bool:
        """Whether the run records the centre of mass (the tree has moving mass)."""
        return self.stack.tree.total_mass > 0.0

    def csv_header(self) -> list[str]:
        """Column names of a run's CSV: time, error norms, levels, joints, poses, the CoM."""
        header = ["time_s"]
        header += [f"{c.name}_{c.unit}" if c.unit else c.name for c in self.channels]
        if self.has_scales:
            header += [f"level{k}_scale" for k in range(self.levels)]
        header += [f"level{k}_residual" for k in range(self.levels)]
        positions, references, velocities = self.joint_columns()
        com = list(COM_COLUMNS) if self.has_com else []
        return header + positions + references + velocities + self.pose_columns() + com

    def poses(
        self, time: FloatArray, positions: FloatArray, desired: FloatArray | None = None
    ) -> FloatArray:
        """The pose columns of samples at ``time`` [s], (K,), and measured ``positions``, (K, n_q).

        A frame task's desired pose is its trajectory's at the sample's time, or its fixed
        target; a relative task's its target, frame B's pose in frame A. The actual poses
        are the tree's forward kinematics at the measured ``q``, where the errors are taken.

        Args:
            time: The samples' times [s], (K,).
            positions: The measured configurations, (K, n_q).
            desired: The :attr:`pose_tasks`' targets as they were at each sample, (K,
                tasks, 4, 4), where something other than the tasks' own trajectories moved
                them (the ROS loop sets a motion's targets each cycle); default as above.

        Returns:
            (K, 12 × tasks), :meth:`pose_columns`' order.
        """
        tasks = self.pose_tasks
        tree = self.stack.tree
        count = time.shape[0]
        actual = np.empty((count, len(tasks), 4, 4))
        if desired is None:
            desired = np.empty((count, len(tasks), 4, 4))
            for i, task in enumerate(tasks):
                if isinstance(task, FrameTask) and task.trajectory is not None:
                    sampled = task.trajectory.sample_many(time)
                    desired[:, i] = np.eye(4)
                    desired[:, i, :3, :3] = sampled.rotations
                    desired[:, i, :3, 3] = sampled.positions
                else:
                    desired[:, i] = task.target
        indices = [
            (tree.frame_index(task.frame), -1)
            if isinstance(task, FrameTask)
            else (tree.frame_index(task.frame_b), tree.frame_index(task.frame_a))
            for task in tasks
        ]
        for k in range(count):
            frames = tree.forward_kinematics(positions[k])[1]
            for i, (b, a) in enumerate(indices):
                if a < 0:
                    actual[k, i] = frames[b]
                else:
                    tree_kernels.relative_pose(a, b, frames, actual[k, i])
        columns = np.empty((count, len(tasks), 4, 3))
        for which, poses in enumerate((desired, actual)):
            columns[:, :, 2 * which] = poses[:, :, :3, 3]
            columns[:, :, 2 * which + 1] = so3_log_many(poses[:, :, :3, :3]).reshape(
                count, len(tasks), 3
            )
        return columns.reshape(count, 12 * len(tasks))

    def centres_of_mass(self, positions: FloatArray) -> FloatArray:
        """The centre of mass at each measured q of ``positions``, (K, n_q) [m].

        Returns:
            (K, 3); (K, 0) if the tree has no mass (:attr:`has_com`).
        """
        count = positions.shape[0]
        if not self.has_com:
            return np.zeros((count, 0))
        tree = self.stack.tree
        return np.array([tree.center_of_mass(q) for q in positions]).reshape(count, 3)


@dataclass(frozen=True, eq=False)
class StackSeries:
    """Consecutive samples of a run; row k is the state at ``time[k]`` and its command.

    Attributes:
        time: t [s], (K,).
        positions: Measured q, (K, n_q).
        references: Commanded references q_ref, (K, n_q).
        velocities: Commanded v, (K, n_v).
        errors: Each :class:`ErrorChannel`'s norm, (K, C).
        scales: SNS: each level's scale, (K, L); (K, 0) for the other solvers.
        residuals: Each level's residual ``‖diag(sqrt(w)) (J_k v − v_k)‖``, (K, L).
        poses: Each frame task's desired and actual pose, (K, 12 × tasks)
            (:meth:`StackLayout.poses`).
        com: The centre of mass at each measured q [m], (K, 3); (K, 0) for a tree
            without mass, or a run that keeps no kinematics
            (:meth:`StackLayout.centres_of_mass`).
    """

    time: FloatArray
    positions: FloatArray
    references: FloatArray
    velocities: FloatArray
    errors: FloatArray
    scales: FloatArray
    residuals: FloatArray
    poses: FloatArray
    com: FloatArray

    def rows(self, index: slice) -> StackSeries:
        """The samples ``index`` picks, copied."""
        return StackSeries(**{name: getattr(self, name)[index].copy() for name in _SERIES_FIELDS})

    @classmethod
    def concatenate(cls, parts: Sequence[StackSeries]) -> StackSeries:
        """Consecutive pieces joined."""
        return cls(
            **{
                name: np.concatenate([getattr(part, name) for part in parts])
                for name in _SERIES_FIELDS
            }
        )

    def csv_rows(self) -> FloatArray:
        """The CSV's rows (:meth:`StackLayout.csv_header`)."""
        return np.column_stack(
            [
                self.time,
                self.errors,
                self.scales,
                self.residuals,
                self.positions,
                self.references,
                self.velocities,
                self.poses,
                self.com,
            ]
        )


_SERIES_FIELDS = (
    "time",
    "positions",
    "references",
    "velocities",
    "errors",
    "scales",
    "residuals",
    "poses",
    "com",
)


def limit_passed(tree: KinematicTree, joint: int, below: bool, time: float) -> str:
    """Where a limit was passed, e.g. ``joint1 below its lower limit 0 at t = 1.2 s``.

    Args:
        tree: The tree whose limits were passed.
        joint: The joint's index among the tree's joints.
        below: Below its lower limit, else above its upper one.
        time: When [s].
    """
    side, limit = ("lower", tree.lower[joint]) if below else ("upper", tree.upper[joint])
    return (
        f"{tree.joint_names[joint]} {'below' if below else 'above'} its {side} limit "
        f"{limit:g} at t = {time:g} s"
    )


@dataclass(frozen=True)
class StackSummary:
    """Extremes, sums and counts of a run's samples; :meth:`merge` joins consecutive rows.

    Attributes:
        samples: Samples summarised.
        error_max: Each channel's largest norm, (C,).
        error_max_time: When it occurred [s], (C,).
        error_sum_sq: Each channel's sum of squares, for its RMS, (C,).
        early_error: Each channel's largest norm over the run's first tenth, (C,).
        late_error: Each channel's largest norm over the run's last tenth, (C,).
        scale_min: SNS: each level's smallest scale, (L,); empty for the other solvers.
        scale_min_time: When it occurred [s], (L,).
        residual_max: Each level's largest residual, (L,).
        max_joint_speed: Largest |v| of a joint [rad/s or m/s].
        speed_ratio_max: Largest |v_j| / divergence speed of joint j.
        limit_violation_samples: Samples with a joint or its reference past a position limit.
        worst_limit_excess: The largest such excess [rad or m], 0 if none.
        velocity_violation_samples: Samples with a joint speed above its limit.
        error_max_held_by: Each channel's limits whose rows bound at its largest norm, where
            that missed the channel's tolerance (:func:`binding_limits`), (C,); empty
            strings elsewhere.
        late_error_held_by: The same at each channel's largest norm over the last tenth.
        worst_limit: Where the worst excess was: the joint, the limit it passed and when,
            e.g. ``joint1 below its lower limit 0 at t = 1.2 s``; empty if none.
    """

    samples: int
    error_max: tuple[float, ...]
    error_max_time: tuple[float, ...]
    error_sum_sq: tuple[float, ...]
    early_error: tuple[float, ...]
    late_error: tuple[float, ...]
    scale_min: tuple[float, ...]
    scale_min_time: tuple[float, ...]
    residual_max: tuple[float, ...]
    max_joint_speed: float
    speed_ratio_max: float
    limit_violation_samples: int
    worst_limit_excess: float
    velocity_violation_samples: int
    error_max_held_by: tuple[str, ...]
    late_error_held_by: tuple[str, ...]
    worst_limit: str = ""

    @classmethod
    def of(
        cls,
        layout: StackLayout,
        series: StackSeries,
        first: int = 0,
        samples: int | None = None,
        *,
        dt: float,
    ) -> StackSummary:
        """The summary of ``series``, rows ``first …`` of a run of ``samples`` samples.

        Args:
            layout: What the run records.
            series: The rows.
            first: The index of the first row in the run.
            samples: The run's samples in all; default the rows'.
            dt: Control period [s], at which the limits' rows are taken to see which bind
                (:func:`binding_limits`).
        """
        tree = layout.judged
        count = series.time.shape[0]
        total = count if samples is None else samples
        index = first + np.arange(count)
        edge = tenth(total)
        early, late = index < edge, index >= total - edge
        errors, time = series.errors, series.time
        worst = np.argmax(errors, axis=0) if count else np.zeros(0, dtype=np.int64)
        late_worst = (
            np.argmax(np.where(late[:, None], errors, -np.inf), axis=0)
            if np.any(late)
            else np.zeros(errors.shape[1], dtype=np.int64)
        )
        held_by: dict[int, str] = {}

        def held_at(k: int, c: int, error: float) -> str:
            """The limits binding at row k, where channel c's ``error`` missed its tolerance."""
            tolerance = layout.channels[c].tolerance
            if tolerance is None or not error > tolerance:
                return ""
            if k not in held_by:
                held_by[k] = binding_limits(
                    layout.stack, float(time[k]), series.positions[k], series.velocities[k], dt
                )
            return held_by[k]

        offset = tree.n_q - tree.joint_count
        joints = (series.positions[:, offset:], series.references[:, offset:])
        lowest, highest = np.minimum(*joints), np.maximum(*joints)
        excess = np.maximum(np.maximum(tree.lower - lowest, highest - tree.upper), 0.0)
        worst_limit = ""
        if count and np.max(excess) > LIMIT_TOLERANCE:
            k, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
            below = tree.lower[j] - lowest[k, j] >= highest[k, j] - tree.upper[j]
            worst_limit = limit_passed(tree, int(j), bool(below), float(time[k]))
        speed = np.abs(series.velocities[:, tree.joint_offset :])
        lowest_scale = np.argmin(series.scales, axis=0)
        return cls(
            samples=count,
            error_max=tuple(float(errors[k, c]) for c, k in enumerate(worst)),
            error_max_time=tuple(float(time[k]) for k in worst),
            error_sum_sq=tuple(float(s) for s in np.sum(errors**2, axis=0)),
            early_error=tuple(
                float(e) for e in np.max(errors, axis=0, where=early[:, None], initial=0.0)
            ),
            late_error=tuple(
                float(e) for e in np.max(errors, axis=0, where=late[:, None], initial=0.0)
            ),
            scale_min=tuple(float(series.scales[k, j]) for j, k in enumerate(lowest_scale)),
            scale_min_time=tuple(float(time[k]) for k in lowest_scale),
            residual_max=tuple(float(r) for r in np.max(series.residuals, axis=0)),
            max_joint_speed=float(np.max(speed, initial=0.0)),
            speed_ratio_max=float(
                np.max(speed / divergence_speeds(tree.velocity_limits), initial=0.0)
            ),
            limit_violation_samples=int(np.count_nonzero(np.any(excess > LIMIT_TOLERANCE, axis=1))),
            worst_limit_excess=float(np.max(excess, initial=0.0)),
            velocity_violation_samples=int(
                np.count_nonzero(np.any(speed - tree.velocity_limits > 0.0, axis=1))
            ),
            worst_limit=worst_limit,
            error_max_held_by=tuple(
                held_at(int(k), c, float(errors[k, c])) for c, k in enumerate(worst)
            ),
            late_error_held_by=tuple(
                held_at(int(k), c, float(errors[k, c])) if np.any(late) else ""
                for c, k in enumerate(late_worst)
            ),
        )

    def merge(self, later: StackSummary) -> StackSummary:
        """The summary of these rows followed by ``later``'s."""
        first_max = [a >= b for a, b in zip(self.error_max, later.error_max, strict=True)]
        first_late = [a >= b for a, b in zip(self.late_error, later.late_error, strict=True)]
        first_min = [a <= b for a, b in zip(self.scale_min, later.scale_min, strict=True)]
        return StackSummary(
            samples=self.samples + later.samples,
            error_max=_pick(first_max, self.error_max, later.error_max),
            error_max_time=_pick(first_max, self.error_max_time, later.error_max_time),
            error_sum_sq=tuple(
                a + b for a, b in zip(self.error_sum_sq, later.error_sum_sq, strict=True)
            ),
            early_error=tuple(map(max, self.early_error, later.early_error)),
            late_error=tuple(map(max, self.late_error, later.late_error)),
            scale_min=_pick(first_min, self.scale_min, later.scale_min),
            scale_min_time=_pick(first_min, self.scale_min_time, later.scale_min_time),
            residual_max=tuple(map(max, self.residual_max, later.residual_max)),
            max_joint_speed=max(self.max_joint_speed, later.max_joint_speed),
            speed_ratio_max=max(self.speed_ratio_max, later.speed_ratio_max),
            limit_violation_samples=self.limit_violation_samples + later.limit_violation_samples,
            worst_limit_excess=max(self.worst_limit_excess, later.worst_limit_excess),
            velocity_violation_samples=(
                self.velocity_violation_samples + later.velocity_violation_samples
            ),
            worst_limit=(
                self.worst_limit
                if self.worst_limit_excess >= later.worst_limit_excess
                else later.worst_limit
            ),
            error_max_held_by=_pick(first_max, self.error_max_held_by, later.error_max_held_by),
            late_error_held_by=_pick(first_late, self.late_error_held_by, later.late_error_held_by),
        )

    def verdict(self, layout: StackLayout) -> RunVerdict:
        """Tracked, held, degraded or diverged, by the rules of this module's docstring."""
        diverged = []
        if self.speed_ratio_max > 1.0:
            diverged.append(
                f"|v| reached {self.speed_ratio_max:.3g} × the divergence speed of a joint"
            )
        judged = [
            (c, channel, channel.tolerance)
            for c, channel in enumerate(layout.channels)
            if channel.tolerance is not None
        ]
        held = []
        for c, channel, tolerance in judged:
            floor = ERROR_GROWTH * max(self.early_error[c], tolerance)
            if self.late_error[c] > floor:
                grew = (
                    f"its {channel.quantity} error grew from {self.early_error[c]:.3g} "
                    f"{channel.unit} (first tenth) to {self.late_error[c]:.3g} {channel.unit} "
                    "(last tenth)"
                )
                limits = self.late_error_held_by[c]
                if limits:
                    held.append(
                        f"task {channel.task!r} held by limit {limits}: {grew}, where the "
                        "limit's rows bound"
                    )
                else:
                    diverged.append(f"task {channel.task!r}: {grew}")
        if diverged:
            return RunVerdict(Verdict.DIVERGED, tuple(diverged))
        missed = []
        for c, channel, tolerance in judged:
            if self.error_max[c] > tolerance:
                error = (
                    f"{channel.quantity} error up to {self.error_max[c]:.3g} {channel.unit} at "
                    f"t = {self.error_max_time[c]:g} s (tracked: ≤ {tolerance:g} {channel.unit})"
                )
                limits = self.error_max_held_by[c]
                if not limits:
                    missed.append(f"task {channel.task!r}: {error}")
                elif not any(reason.startswith(f"task {channel.task!r} ") for reason in held):
                    held.append(
                        f"task {channel.task!r} held by limit {limits}: {error}, where the "
                        "limit's rows bound"
                    )
        for k, scale in enumerate(self.scale_min):
            if scale < 1.0:
                what = "dropped (scale 0)" if scale == 0.0 else f"scaled down to {scale:.3g}"
                missed.append(
                    f"{layout.level_name(k)} could not be met: {what} by the limits at "
                    f"t = {self.scale_min_time[k]:g} s"
                )
        if self.limit_violation_samples:
            missed.append(
                f"{self.limit_violation_samples} samples past a position limit (worst "
                f"{self.worst_limit_excess:.3g}"
                + (f": {self.worst_limit})" if self.worst_limit else ")")
            )
        if self.velocity_violation_samples:
            missed.append(f"{self.velocity_violation_samples} samples above a velocity limit")
        if missed:
            return RunVerdict(Verdict.DEGRADED, (*missed, *held))
        if held:
            return RunVerdict(Verdict.HELD, tuple(held))
        return RunVerdict(Verdict.TRACKED, ())

    def metrics(self, layout: StackLayout) -> dict[str, Any]:
        """The run's numbers by task and level, for JSON."""
        tasks: dict[str, dict[str, float]] = {}
        for c, channel in enumerate(layout.channels):
            unit = f"_{channel.unit}" if channel.unit else ""
            entry = tasks.setdefault(channel.task, {})
            entry[f"{channel.quantity}_error_max{unit}"] = self.error_max[c]
            entry[f"{channel.quantity}_error_rms{unit}"] = math.sqrt(
                self.error_sum_sq[c] / self.samples
            )
            entry[f"{channel.quantity}_error_max_time_s"] = self.error_max_time[c]
        levels = []
        for k, level in enumerate(layout.stack.levels):
            entry_level: dict[str, Any] = {
                "tasks": [task.name for task in level],
                "residual_max": self.residual_max[k],
            }
            if self.scale_min:
                entry_level["scale_min"] = self.scale_min[k]
                entry_level["scale_min_time_s"] = self.scale_min_time[k]
            levels.append(entry_level)
        return {
            "samples": self.samples,
            "solver": layout.solver,
            "tasks": tasks,
            "levels": levels,
            "max_joint_speed": self.max_joint_speed,
            "limit_violation_samples": self.limit_violation_samples,
            "worst_limit_excess": self.worst_limit_excess,
            "worst_limit": self.worst_limit,
            "velocity_violation_samples": self.velocity_violation_samples,
        }


BINDING_TOLERANCE = 1e-6
"""How near its bound a row of ``G v ≤ h`` binds: ``h − G v`` at most this, in the row's
units (m/s for a pair's distance). A row the solve holds (SNS as an equality, the QP in its
active set) comes within round-off of its bound; a pair the hold keeps at its margin
within the hold's tolerance per period."""


def binding_limits(
    stack: Stack, time: float, q: FloatArray, velocity: FloatArray, dt: float
) -> str:
    """The limits whose rows ``G v ≤ h`` bind at a sample, by name, or an empty string.

    A row binds where ``h − G v`` is at most :data:`BINDING_TOLERANCE` at the sample's
    configuration and velocity: the step could not move further along it. A limit that
    moves with time is placed at the sample's ``time`` first; a box is not a row.

    Args:
        stack: The run's stack.
        time: The sample's time [s].
        q: Its configuration, (n_q,).
        velocity: The velocity solved there, (n_v,).
        dt: Control period [s].
    """
    rows = [limit for limit in stack.limits if not limit.gives_box and limit.rows]
    if not rows:
        return ""
    configuration = Configuration(stack.tree, q)
    binding = []
    for limit in rows:
        if limit.moves_with_time:
            limit.update(time, dt)
        inequalities = limit.inequalities(configuration, dt)
        if inequalities is None:
            continue
        matrix, bound = inequalities
        if np.any(bound - matrix @ velocity <= BINDING_TOLERANCE):
            binding.append(repr(limit.name))
    return ", ".join(binding)


def _pick(first: list[bool], a: tuple[Picked, ...], b: tuple[Picked, ...]) -> tuple[Picked, ...]:
    """``a[i]`` where ``first[i]``, else ``b[i]``."""
    return tuple(x if take else y for take, x, y in zip(first, a, b, strict=True))


@dataclass(frozen=True, eq=False)
class StackRun:
    """A run of a stack: its layout, its samples (all, or every ``stride``-th) and summary.

    Attributes:
        label: The run's name.
        layout: What was recorded.
        series: The samples kept: every one from :func:`simulate_stack`, every
            ``stride``-th from :func:`simulate_stack_to_csv`.
        summary: Over every sample.
        stride: Samples between two kept rows.
        rate_hz: Control rate [Hz].
    """

    label: str
    layout: StackLayout
    series: StackSeries
    summary: StackSummary
    stride: int
    rate_hz: float

    @property
    def samples(self) -> int:
        """Samples of the whole run."""
        return self.summary.samples

    def error(self, task: str, quantity: str) -> FloatArray:
        """The kept samples of the error norm ``quantity`` of task ``task``, (K,).

        Raises:
            InvalidInputError: No such task or quantity.
        """
        for c, channel in enumerate(self.layout.channels):
            if channel.task == task and channel.quantity == quantity:
                result: FloatArray = self.series.errors[:, c]
                return result
        known = ", ".join(repr(channel.name) for channel in self.layout.channels)
        raise InvalidInputError(f"{self.label}: no error {task!r} {quantity!r} (errors: {known})")

    @property
    def verdict(self) -> RunVerdict:
        """The run's verdict (this module's rules), over every sample."""
        return self.summary.verdict(self.layout)

    def metrics(self) -> dict[str, Any]:
        """The run's numbers (:meth:`StackSummary.metrics`) and its verdict."""
        return {**self.summary.metrics(self.layout), "verdict": self.verdict.to_dict()}

    def write_csv(self, path: Path) -> None:
        """Write the kept samples, one row each, a header naming units."""
        with path.open("wb") as handle:
            write_csv_header(handle, self.layout.csv_header())
            write_csv_rows(handle, self.series.csv_rows())


def simulate_stack(
    stack: Stack,
    q0: object = None,
    *,
    solver: str = SolverKind.SNS,
    plant: Plant | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    engine: str = "auto",
    label: str = "run",
    judge_by: KinematicTree | None = None,
) -> StackRun:
    """Run ``stack`` on its tree at a fixed rate (this module's loop); keep every sample.

    Args:
        stack: The tasks and limits; its tasks that follow a trajectory move with time.
        q0: Initial configuration (n_q,), default the tree's neutral one.
        solver: ``"sns"``, ``"qp"``, or the soft ``"dls"`` / ``"pinv"`` (numpy engine only).
        plant: Default :class:`~pyclik.sim.plants.IdealPlant`; it moves the joints.
        rate_hz: Control rate [Hz].
        duration: Simulated time [s], default the longest trajectory of a task.
        engine: One of :data:`ENGINES`.
        label: The run's name.
        judge_by: The tree whose limits the verdict judges (:meth:`StackLayout.of`),
            default the stack's.

    Returns:
        The samples at ``t_k = k / rate`` for every ``t_k ≤ duration``.

    Raises:
        InvalidInputError: A bad ``q0``, rate, duration, solver or engine; no duration and
            no trajectory; two tasks of one name; a start the stack refuses
            (:meth:`Stack.check_start`: dependent contacts, a centre of mass outside its
            polygon); what :class:`CompiledStack` or :meth:`Stack.solve` refuse (checked
            before the first step); a ``judge_by`` of other joints.
        NumericalError: A step gave a non-finite joint velocity.
    """
    run = _Run(stack, q0, solver, plant, rate_hz, duration, engine, label, CHUNK_STEPS, judge_by)
    parts = list(run.chunks())
    series = StackSeries.concatenate([part for part, _ in parts])
    summary = parts[0][1]
    for _, later in parts[1:]:
        summary = summary.merge(later)
    return StackRun(label, run.layout, series, summary, 1, run.rate_hz)


def simulate_stack_to_csv(
    stack: Stack,
    path: Path,
    q0: object = None,
    *,
    solver: str = SolverKind.SNS,
    plant: Plant | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    engine: str = "auto",
    label: str = "run",
    chunk_steps: int = CHUNK_STEPS,
    progress: Callable[[int, int], None] | None = None,
    judge_by: KinematicTree | None = None,
    on_chunk: Callable[[StackSeries], None] | None = None,
) -> StackRun:
    """:func:`simulate_stack`, its CSV written chunk by chunk to ``path``.

    Memory is bounded by ``chunk_steps`` whatever the run's length: the summary is merged
    chunk by chunk and every ``stride``-th sample is kept for the figure (at most
    :data:`FIGURE_SAMPLES`).

    Args:
        stack: The tasks and limits.
        path: The CSV file to write (:meth:`StackLayout.csv_header`'s columns).
        q0: Initial configuration (n_q,), default the tree's neutral one.
        solver: As :func:`simulate_stack`.
        plant: As :func:`simulate_stack`.
        rate_hz: Control rate [Hz].
        duration: Simulated time [s], default the longest trajectory of a task.
        engine: One of :data:`ENGINES`.
        label: The run's name.
        chunk_steps: Steps per chunk, >= 1.
        progress: Called with (steps done, steps in all) after each chunk.
        judge_by: As :func:`simulate_stack`.
        on_chunk: Called with each chunk's samples once they are written (the live view
            of ``pyclik simulate --view``).

    Raises:
        InvalidInputError: As :func:`simulate_stack`.
        NumericalError: As :func:`simulate_stack`.
    """
    run = _Run(stack, q0, solver, plant, rate_hz, duration, engine, label, chunk_steps, judge_by)
    stride = max(1, math.ceil(run.steps / FIGURE_SAMPLES))
    kept: list[StackSeries] = []
    summary: StackSummary | None = None
    with path.open("wb") as handle:
        write_csv_header(handle, run.layout.csv_header())
        first = 0
        for part, part_summary in run.compiled_chunks():
            write_csv_rows(handle, part.csv_rows())
            if on_chunk is not None:
                on_chunk(part)
            summary = part_summary if summary is None else summary.merge(part_summary)
            kept.append(part.rows(slice((-first) % stride, None, stride)))
            first += part.time.shape[0]
            if progress is not None:
                progress(first, run.steps)
    assert summary is not None  # sample_times gives at least one sample
    return StackRun(label, run.layout, StackSeries.concatenate(kept), summary, stride, run.rate_hz)


def run_duration(stack: Stack, duration: float | None, label: str) -> float:
    """``duration`` [s], or if None the longest trajectory a task of ``stack`` follows.

    Raises:
        InvalidInputError: No duration, and no task follows a trajectory.
    """
    if duration is not None:
        return duration
    durations = [
        task.trajectory.duration
        for task in stack.tasks
        if isinstance(task, FrameTask) and task.trajectory is not None
    ]
    if not durations:
        raise InvalidInputError(
            f"{label}: expected a duration [s]: no task of the stack follows a trajectory"
        )
    return max(durations)


def runs_compiled(stack: Stack, solver: str, engine: str) -> bool:
    """Whether a run of ``stack`` by ``solver`` on ``engine`` steps with :class:`CompiledStack`.

    ``auto`` takes the compiled step for SNS and the QP where every limit that gives rows
    ``G v ≤ h`` has a kernel (a registered kind), the numpy one otherwise.
    """
    kernels = all(limit.kind is not None for limit in stack.limits if not limit.gives_box)
    compiled = solver in COMPILED_SOLVERS and kernels
    return engine == "compiled" or (engine == "auto" and compiled)


class _Run:
    """The loop of :func:`simulate_stack`, checked before its first step, run in chunks."""

    def __init__(
        self,
        stack: Stack,
        q0: object,
        solver: str,
        plant: Plant | None,
        rate_hz: float,
        duration: float | None,
        engine: str,
        label: str,
        chunk_steps: int,
        judge_by: KinematicTree | None = None,
    ) -> None:
        tree = stack.tree
        self.stack = stack
        self.label = label
        self.solver = as_choice("solver", solver, tuple(SolverKind))
        engine = as_choice("engine", engine, ENGINES)
        self.rate_hz = as_positive("rate_hz [Hz]", rate_hz)
        self.q0 = tree.check_configuration(tree.neutral() if q0 is None else q0, "q0")
        self.duration = run_duration(stack, duration, label)
        self.time = sample_times(self.duration, self.rate_hz, 0, label)
        self.steps = self.time.shape[0]
        if isinstance(chunk_steps, bool) or not isinstance(chunk_steps, int) or chunk_steps < 1:
            raise InvalidInputError(
                f"chunk_steps: expected a whole number >= 1, got {chunk_steps!r}"
            )
        self.chunk_steps = chunk_steps
        self.plant = plant or IdealPlant()
        self.layout = StackLayout.of(stack, self.solver, judge_by)
        # Limits that move with time (a scene's obstacles) start from where they are at
        # the run's start, whatever time they were left at; each step moves them on.
        for limit in stack.limits:
            limit.update(float(self.time[0]), 1.0 / self.rate_hz)
        stack.check_start(Configuration(tree, self.q0))
        if runs_compiled(stack, self.solver, engine):
            self.compiled: CompiledStack | None = CompiledStack(stack, self.solver)
        else:
            self.compiled = None
            # What Stack.solve refuses, it refuses at the first step: ask it before.
            start = Configuration(tree, self.q0)
            stack.solve(start, 1.0 / self.rate_hz, solver=self.solver, time=0.0)

    def chunks(self) -> Iterator[tuple[StackSeries, StackSummary]]:
        """Run the loop; yield each chunk's samples and summary."""
        tree = self.stack.tree
        dt = 1.0 / self.rate_hz
        q_offset = tree.n_q - tree.joint_count
        # A plant that measures the floating base (the standing twin) takes and returns all
        # of q: the loop takes its base as the reference's, and integrates only the joints'.
        measured_base = q_offset > 0 and getattr(self.plant, "measures_base", False)
        plant_offset = 0 if measured_base else q_offset
        q = self.q0.copy()
        q[plant_offset:] = self.plant.reset(self.q0[plant_offset:])
        reference = self.q0.copy()
        velocity = np.zeros(tree.n_v)
        levels = self.layout.levels
        for first in range(0, self.steps, self.chunk_steps):
            times = self.time[first : first + self.chunk_steps]
            count = times.shape[0]
            series = StackSeries(
                time=times.copy(),
                positions=np.empty((count, tree.n_q)),
                references=np.empty((count, tree.n_q)),
                velocities=np.empty((count, tree.n_v)),
                errors=np.empty((count, len(self.layout.channels))),
                scales=np.empty((count, levels if self.layout.has_scales else 0)),
                residuals=np.empty((count, levels)),
                poses=np.empty((count, 12 * len(self.layout.pose_tasks))),
                com=np.empty((count, len(COM_COLUMNS) if self.layout.has_com else 0)),
            )
            for k, t in enumerate(times):
                velocity = self._step(q, reference, velocity, dt, float(t), series, k)
                series.positions[k] = q
                series.references[k] = reference
                series.velocities[k] = velocity
                reference = tree.integrate(reference, velocity * dt)
                q = reference.copy()
                q[plant_offset:] = self.plant.step(reference[plant_offset:], dt)
                if measured_base:
                    reference[:q_offset] = q[:q_offset]
            series.poses[:] = self.layout.poses(series.time, series.positions)
            series.com[:] = self.layout.centres_of_mass(series.positions)
            yield series, StackSummary.of(self.layout, series, first, self.steps, dt=dt)

    def compiled_chunks(self) -> Iterator[tuple[StackSeries, StackSummary]]:
        """:meth:`chunks`, each chunk whole in :mod:`pyclik.sim.stack_batch`'s compiled loop.

        The same numbers bit for bit, without Python per step (several times faster); with
        the numpy engine, or where the loop does not run the stack or its plant
        (:func:`~pyclik.sim.stack_batch.unsupported`), :meth:`chunks`.
        """
        # Imported here: stack_batch builds on this module's layout and summaries.
        from pyclik.sim.stack_batch import StackRunState, unsupported

        if self.compiled is None or unsupported(self.stack, self.plant) is not None:
            yield from self.chunks()
            return
        state = StackRunState.prepare(
            self.stack, self.q0, self.solver, self.plant, self.rate_hz, self.duration, self.label
        )
        while state.done < state.steps:
            first = state.done
            recorded = state.advance(self.chunk_steps, record=True)
            if state.failed:
                raise NumericalError(state.failure())
            assert recorded is not None  # record=True
            yield (
                recorded.series,
                StackSummary.of(
                    self.layout, recorded.series, first, self.steps, dt=1.0 / self.rate_hz
                ),
            )

    def _step(
        self,
        q: FloatArray,
        reference: FloatArray,
        previous: FloatArray,
        dt: float,
        t: float,
        series: StackSeries,
        k: int,
    ) -> FloatArray:
        """One step's v at ``q``, the box at ``reference``; its diagnostics into row k."""
        box_position = reference[self.stack.tree.n_q - self.stack.tree.joint_count :]
        if self.compiled is not None:
            velocity = self.compiled.step(q, dt, previous, box_position=box_position, time=t)
            last = self.compiled.last
            errors, scales, residuals = last.task_errors, last.level_scales, last.level_residuals
        else:
            result = self.stack.solve(
                Configuration(self.stack.tree, q),
                dt,
                solver=self.solver,
                previous_velocity=previous,
                box_position=box_position,
                time=t,
            )
            velocity = result.joint_velocity
            errors, scales, residuals = (
                result.task_errors,
                result.level_scales,
                result.level_residuals,
            )
            if not np.all(np.isfinite(velocity)):
                raise NumericalError(
                    f"{self.label}: the stack gave a non-finite joint velocity at t = {t:g} s"
                )
        series.errors[k] = self.layout.channel_errors(errors)
        if self.layout.has_scales:
            series.scales[k] = scales
        series.residuals[k] = residuals
        return velocity
