"""The outer loop over one kinematic tree: every task on every joint in one solve per cycle.

:class:`TreeLoop` is what the controller node runs for a stack file
(:mod:`pyclik.ros.stack_file`); it shares the arms loop's feedback, hold and clock
(:class:`~pyclik.ros.loop.FeedbackLoop`). Per cycle it moves the tasks that follow the
motion's segments to the motion's time (their target pose and feed-forward twist), runs one
:meth:`CompiledStack.step <pyclik.stack.compiled.CompiledStack.step>` over all the tree's
joints at the measured ``dt`` and the motion's time, which moves a limit that follows the
world's time there (a scene's obstacles: :attr:`~pyclik.limits.base.Limit.moves_with_time`),
with the box of the limits taken at the commanded reference and the previous commanded
velocity, integrates ``q_ref += v dt`` and records the cycle.
The last-resort limiter (:class:`~pyclik.control.safety.CommandLimiter`) stays behind the
solve, every cycle it acts counted and reported. Each cycle also gives, per frame task, its
frame's measured pose and, while a motion runs, its target and the error the step solved for
(:class:`~pyclik.ros.loop.FrameOutput`: the node's ``~/<task>/…`` topics), and
:meth:`TreeLoop.desired_poses` the targets the live view draws.

The recording has the columns of :func:`pyclik.sim.stack_run.simulate_stack_to_csv` (each
task's error norms, a frame task's position [m] and angle [rad] apart, each level's scale
and residual, every joint, its reference and velocity), so a ROS log of a tree replays as a
simulated run does; the report judges it by the same rules
(:meth:`~pyclik.sim.stack_run.StackSummary.verdict`): a level the limits scaled below 1
"could not be met", said with its tasks and the time.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pyclik.control.safety import CommandLimiter, check_start_pose
from pyclik.errors import ConfigError, InvalidInputError, SafetyError
from pyclik.robot.chain import PRISMATIC
from pyclik.robot.configuration import Configuration
from pyclik.robot.kinematics import Pose
from pyclik.robot.tree import KinematicTree
from pyclik.ros.loop import (
    CycleOutput,
    FeedbackLoop,
    FrameOutput,
    LoopSettings,
    MotionRun,
    feedback_timing,
    first_limits,
    loop_timing,
)
from pyclik.ros.stack_file import StackFile, joint_set
from pyclik.sim.stack_run import (
    COM_COLUMNS,
    StackLayout,
    StackRun,
    StackSeries,
    StackSummary,
)
from pyclik.sim.verdict import PASSING, RunVerdict
from pyclik.stack.compiled import CompiledStack, CompiledStepDiagnostics
from pyclik.tasks.base import Task
from pyclik.tasks.com import ComTask
from pyclik.tasks.frame import FrameRows, FrameTask
from pyclik.tasks.joint import JointTask
from pyclik.tasks.relative_frame import RelativeFrameTask
from pyclik.trajectory.motion import Motion, MotionTrajectory, TaskTarget, check_within_reach
from pyclik.trajectory.sampling import check_memory, sample_count
from pyclik.typing import FloatArray

SPARE_CYCLES = 64
"""Rows a recording holds beyond the motion's nominal cycles before it grows."""

RECORDED_COPIES = 3
"""Copies of a recording the report holds at once: the recording, its series for the
summary and the CSV's rows."""


class _Recording:
    """A tree run's samples, in :class:`~pyclik.sim.stack_run.StackSeries`' arrays.

    Preallocated for the motion's cycles; doubled if a run has more (cycles come at the
    measured times, not on a grid).
    """

    def __init__(self, layout: StackLayout, capacity: int) -> None:
        tree = layout.stack.tree
        self.layout = layout
        self.count = 0
        self._columns = {
            "time": (),
            "positions": (tree.n_q,),
            "references": (tree.n_q,),
            "velocities": (tree.n_v,),
            "errors": (len(layout.channels),),
            "scales": (layout.levels if layout.has_scales else 0,),
            "residuals": (layout.levels,),
            "desired": (len(layout.pose_tasks), 4, 4),
        }
        self._arrays = {name: np.empty((capacity, *shape)) for name, shape in self._columns.items()}

    def append(
        self,
        t: float,
        q: FloatArray,
        reference: FloatArray,
        velocity: FloatArray,
        last: CompiledStepDiagnostics,
    ) -> None:
        """Record one cycle: the state at ``t`` [s], its command and the step's diagnostics."""
        if self.count == self._arrays["time"].shape[0]:
            self._arrays = {
                name: np.concatenate([array, np.empty_like(array)])
                for name, array in self._arrays.items()
            }
        k = self.count
        arrays = self._arrays
        arrays["time"][k] = t
        arrays["positions"][k] = q
        arrays["references"][k] = reference
        arrays["velocities"][k] = velocity
        arrays["errors"][k] = self.layout.channel_errors(last.task_errors)
        if self.layout.has_scales:
            arrays["scales"][k] = last.level_scales
        arrays["residuals"][k] = last.level_residuals
        for i, task in enumerate(self.layout.pose_tasks):
            arrays["desired"][k, i] = task.target
        self.count += 1

    def series(self) -> StackSeries:
        """The recorded samples, copied, with the frame tasks' poses and the centre of mass.

        The actual poses and the centre of mass are forward kinematics per sample, computed
        here, at the report, not in the control cycle.
        """
        recorded = {name: a[: self.count].copy() for name, a in self._arrays.items()}
        desired = recorded.pop("desired")
        poses = self.layout.poses(recorded["time"], recorded["positions"], desired)
        com = self.layout.centres_of_mass(recorded["positions"])
        return StackSeries(**recorded, poses=poses, com=com)

    @staticmethod
    def row_bytes(layout: StackLayout) -> int:
        """Bytes one recorded cycle holds."""
        tree = layout.stack.tree
        levels = layout.levels * (2 if layout.has_scales else 1)
        # Each pose task: its target as recorded (16) and its two poses' columns (12).
        poses = 28 * len(layout.pose_tasks)
        com = len(COM_COLUMNS) if layout.has_com else 0
        return 8 * (1 + 2 * tree.n_q + tree.n_v + len(layout.channels) + levels + poses + com)


@dataclass(eq=False, kw_only=True)
class _TreeRun(MotionRun):
    """The tree's motion being run."""

    moved: dict[str, FrameTask]
    """The frame tasks that follow segments (:attr:`trajectories`), by name."""
    recording: _Recording
    previous_velocity: FloatArray
    """The v commanded last cycle [rad/s], for the box's acceleration bounds."""
    step_times: list[float] = field(default_factory=list)
    """The compute time of each cycle's compiled step [s]."""
    clamps: int = 0
    """The cycles in which the last-resort limiter acted."""


@dataclass(frozen=True, eq=False)
class PreparedTreeMotion:
    """A tree's motion built and checked by :meth:`TreeLoop.prepare`, for :meth:`TreeLoop.begin`.

    Attributes:
        motion: The motion file.
        trajectories: Per frame task that follows segments, its trajectory.
    """

    motion: Motion
    trajectories: dict[str, MotionTrajectory]


@dataclass(eq=False)
class TreeEndedRun:
    """A tree's motion that has ended but is not reported yet.

    Attributes:
        outcome: ``finished``, ``aborted: <why>`` or ``interrupted``.
        run: The run, with its recording.
        layout: What the recording holds.
        rate_hz: The nominal control rate [Hz], for the loop timing.
        log_dir: Folder for the CSV and the summary, or ``None``.
        verdict: The run's verdict, once :meth:`report` has judged it.
    """

    outcome: str
    run: _TreeRun
    layout: StackLayout
    rate_hz: float
    log_dir: Path | None
    verdict: RunVerdict | None = None

    @property
    def name(self) -> str:
        """The motion file's name."""
        return self.run.name

    @property
    def finished(self) -> bool:
        """Whether the motion ran to its end."""
        return self.outcome == "finished"

    @property
    def clamped(self) -> bool:
        """Whether the last-resort limiter acted in any cycle."""
        return self.run.clamps > 0

    @property
    def succeeded(self) -> bool:
        """Whether the motion finished and, once reported, its verdict passes.

        ``tracked``, or ``held`` by a limit (:data:`~pyclik.sim.verdict.PASSING`).
        """
        passed = self.verdict is None or self.verdict.verdict in PASSING
        return self.finished and passed

    def report(self) -> str:
        """Judge the run, write the logs and return the status line.

        The line names the motion, the time it ran and the verdict with its reasons, then
        per task each error's largest and final value (a frame task's position in mm and
        angle in mrad apart), per level its smallest scale (SNS) and largest residual, the
        median compute time of the step, the cycles in which the last-resort limiter
        acted, the loop's mean period and p99 jitter, and the files:
        ``<motion>_tree.csv`` (the columns of a simulated tree run) and
        ``<motion>_tree_summary.json`` (:meth:`~pyclik.sim.stack_run.StackRun.metrics` and
        the same numbers).
        """
        run = self.run
        ran = run.cycle_times[-1] if run.cycle_times else 0.0
        parts = [f"{self.outcome} {run.name} after {ran:.2f} s"]
        if not run.recording.count:
            return parts[0]
        series = run.recording.series()
        label = f"{Path(run.motion.source).stem}_tree"
        summary = StackSummary.of(self.layout, series, dt=1.0 / self.rate_hz)
        result = StackRun(label, self.layout, series, summary, 1, self.rate_hz)
        self.verdict = result.verdict
        parts[0] += f": {self.verdict.verdict}" + "".join(
            f"; {reason}" for reason in self.verdict.reasons
        )
        final = series.errors[-1]
        for c, channel in enumerate(self.layout.channels):
            scale, unit = {"m": (1e3, "mm"), "rad": (1e3, "mrad")}.get(channel.unit, (1.0, ""))
            parts.append(
                f"{channel.name} error max {summary.error_max[c] * scale:.4g} {unit}, final "
                f"{final[c] * scale:.4g} {unit}".rstrip()
            )
        for k in range(self.layout.levels):
            level = self.layout.level_name(k)
            scales = ""
            if summary.scale_min:
                lowest = summary.scale_min[k]
                met = "met" if lowest >= 1.0 else "could not be met"
                scales = f" scale min {lowest:.3g} ({met}),"
            parts.append(f"{level}{scales} residual max {summary.residual_max[k]:.3g}")
        step_time = float(np.median(run.step_times))
        cycles = len(run.step_times)
        parts.append(
            f"step median {step_time * 1e6:.1f} µs, last-resort clamp acted in {run.clamps} "
            f"of {cycles} cycles"
        )
        timing: dict[str, float] = {}
        if len(run.cycle_times) > 2:
            mean, jitter = loop_timing(np.array(run.cycle_times), self.rate_hz)
            timing = {"loop_period_mean_s": mean, "loop_period_jitter_p99_s": jitter}
            parts.append(f"loop period mean {mean * 1e3:.3f} ms, p99 jitter {jitter * 1e3:.3f} ms")
        feedback, said = feedback_timing(run, self.rate_hz)
        parts.append(said)
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            path = self.log_dir / f"{label}.csv"
            result.write_csv(path)
            numbers: dict[str, Any] = {
                "motion": run.name,
                "outcome": self.outcome,
                "cycles": cycles,
                "clamp_cycles": run.clamps,
                "step_time_median_s": step_time,
                **timing,
                **feedback,
                **result.metrics(),
                "final_errors": {
                    channel.name: float(final[c]) for c, channel in enumerate(self.layout.channels)
                },
            }
            summary_path = self.log_dir / f"{label}_summary.json"
            summary_path.write_text(json.dumps(numbers, indent=2) + "\n")
            parts.append(f"log {path}")
        return "; ".join(parts)


def frame_reach(tree: KinematicTree, frame: str) -> tuple[FloatArray, float] | None:
    """The point a frame's reach is measured from [m] and the reach [m], or ``None``.

    The first joint from the root on the frame's path is fixed in the world, and every
    revolute joint's origin lies on its axis, so the distance between the origins of a
    joint and of its child is a constant of the tree: the reach is their sum along the
    path, and the frame's offset from its joint. ``None`` where that does not hold: a
    prismatic joint on the path, or a frame that no joint moves.
    """
    index = tree.frame_index(frame)
    joint = int(tree.frame_joints[index])
    if joint < 0:
        return None
    reach = float(np.linalg.norm(tree.frame_placements[index][:3, 3]))
    while True:
        if tree.joint_kinds[joint] == PRISMATIC:
            return None
        parent = int(tree.joint_parents[joint])
        if parent < 0:
            break
        reach += float(np.linalg.norm(tree.joint_placements[joint][:3, 3]))
        joint = parent
    origin: FloatArray = tree.forward_kinematics(tree.neutral())[0][joint][:3, 3].copy()
    return origin, reach


class TreeLoop(FeedbackLoop[_TreeRun, PreparedTreeMotion]):
    """Per-cycle logic of the controller node for one tree: one solve over all its joints.

    Args:
        stack_file: The tree, its tasks, limits and solver.
        settings: Rate, timeouts, tolerances and the log folder.

    Raises:
        ConfigError: The stack cannot run in the compiled step (naming the file).
    """

    def __init__(self, stack_file: StackFile, settings: LoopSettings) -> None:
        tree, robot = stack_file.tree, stack_file.robot
        super().__init__(tree.joint_names, robot.lower, robot.upper, settings)
        self.stack_file = stack_file
        self.stack = stack_file.stack
        self.tree = tree
        try:
            self.step = CompiledStack(self.stack, stack_file.solver)
            self.layout = StackLayout.of(self.stack, stack_file.solver, judge_by=robot)
        except InvalidInputError as exc:
            raise ConfigError(f"{stack_file.source}: {exc}") from exc
        self.limiter = CommandLimiter(joint_set(tree))
        self.tasks: dict[str, Task] = {task.name: task for task in self.stack.tasks}
        self._frame_tasks = [
            (i, task, tree.frame_index(task.frame))
            for i, task in enumerate(self.stack.tasks)
            if isinstance(task, FrameTask)
        ]
        self._reach = {
            task.name: frame_reach(tree, task.frame)
            for task in self.stack.tasks
            if isinstance(task, FrameTask) and task.mode is not FrameRows.ORIENTATION
        }

    def describe(self) -> str:
        """The tree, its levels and solver, in words, for the node's ready line."""
        levels = "; ".join(
            f"level {k}: {', '.join(task.name for task in level)}"
            for k, level in enumerate(self.stack.levels)
        )
        return (
            f"tree {self.tree.name} ({self.tree.joint_count} joints, {self.stack_file.solver}; "
            f"{levels})"
        )

    def prepare(self, motion: Motion, measured: FloatArray | None) -> PreparedTreeMotion:
        """Build and check ``motion`` at the joint positions ``measured`` [rad], (n,).

        The slow part of starting a motion, run beside the control cycle on a copy of the
        measurement; its result goes to :meth:`begin`.

        Raises:
            SafetyError: A motion is running, there is no measurement, the file names a
                task the stack lacks or has no task that follows segments (so no
                duration), or a start is far from its frame's measured pose.
            ConfigError: A path does not fit the measured start (``start: current``).
            InvalidInputError: The stack cannot start where the joints are
                (:meth:`~pyclik.stack.Stack.check_start`: a limit broken there, e.g. two
                links closer than the collision margin), the recording would not fit in
                memory, or the motion lasts less than two cycles.
            UnreachableError: A desired position lies beyond its frame's reach.
        """
        self.check_idle(motion.source)
        if measured is None:
            raise SafetyError(f"{motion.source}: no valid joint state has arrived yet")
        unknown = [name for name in motion.names if name not in self.tasks]
        if unknown:
            raise SafetyError(
                f"{motion.source}: task(s) {', '.join(unknown)} not in the stack "
                f"(tasks: {', '.join(self.tasks)})"
            )
        if not motion.arms:
            raise SafetyError(
                f"{motion.source}: no task follows segments, so the motion has no duration; "
                "give a frame task start and segments"
            )
        start = self.planned_start(measured)
        # As a simulation's start: no contact over-constrains the robot, no limit is broken
        # (two links, or a link and an obstacle, closer than the margin), with the limits
        # that move (a scene's obstacles) where they are at the motion's start. Idle, no
        # step reads them meanwhile.
        for limit in self.stack.limits:
            limit.update(0.0, 1.0 / self.settings.rate_hz)
        self.stack.check_start(Configuration(self.tree, start))
        measured_poses = self.tree.forward_kinematics(measured)[1]
        start_poses = self.tree.forward_kinematics(start)[1]
        trajectories = {}
        for name, task_motion in motion.arms.items():
            task = self._moved(motion, name)
            index = self.tree.frame_index(task.frame)
            if task_motion.start is not None:
                self._check_start(name, task, measured_poses[index], task_motion.start)
            pose = start_poses[index]
            trajectories[name] = task_motion.build(Pose(pose[:3, 3], pose[:3, :3]))
        duration = max(trajectory.duration for trajectory in trajectories.values())
        rate = self.settings.rate_hz
        what = f"{motion.source}: {duration:g} s at {rate:g} Hz"
        held = RECORDED_COPIES * _Recording.row_bytes(self.layout)
        check_memory(what, sample_count(duration, rate), held)
        for name, trajectory in trajectories.items():
            reach = self._reach.get(name)
            if reach is not None:
                frame = self._moved(motion, name).frame
                where = f"the first joint that moves frame {frame!r} of {self.tree.name}"
                check_within_reach(trajectory, reach[0], reach[1], where, rate)
        return PreparedTreeMotion(motion, trajectories)

    def planned_start(self, measured: FloatArray) -> FloatArray:
        """The joints ``measured`` [rad], (n,), a motion starts from: inside the planned limits.

        A joint between the robot's limit and the stack's, which plans ``limit_margin``
        inside it (a robot that rests on its limit, as the humanoid's θ1 = 0), is taken
        onto the stack's: the frames' poses there are the tasks' starts and held targets,
        and the first reference. From the measured joint itself the first step must move
        it inside, away from where the tasks start, and where that joint is all that can
        (θ1 of the box pinned, the right arm's six others singular at q = 0) SNS drops the
        level for good. A joint past the robot's own limit is left as measured: the box of
        limits brings it back at its speed limit.
        """
        robot = self.stack_file.robot
        within = (robot.lower <= measured) & (measured <= robot.upper)
        inside: FloatArray = np.where(
            within, np.clip(measured, self.tree.lower, self.tree.upper), measured
        )
        return inside

    def _moved(self, motion: Motion, name: str) -> FrameTask:
        """The frame task ``name`` that follows segments in ``motion``."""
        task = self.tasks[name]
        if not isinstance(task, FrameTask):
            raise SafetyError(
                f"{motion.source}: task {name!r} is a {task.kind} task, which cannot follow "
                "segments; give it a target"
            )
        return task

    def _check_start(self, name: str, task: FrameTask, measured: FloatArray, start: Pose) -> None:
        """Refuse ``start`` far from the measured pose (4, 4) of ``task``'s frame."""
        check_start_pose(
            f"task {name!r}",
            f"frame {task.frame!r}",
            Pose(measured[:3, 3], measured[:3, :3]),
            start,
            self.settings.start_position_tolerance,
            self.settings.start_angle_tolerance,
        )

    def begin(self, prepared: PreparedTreeMotion, now: float) -> str:
        """Run ``prepared`` from the next cycle, checked again at ``now`` [s]; return the status.

        Each start is checked once more against the latest measurement, at which, taken
        inside the planned limits (:meth:`planned_start`), the tasks that hold ``current``
        (or are not named) take their targets.

        Raises:
            SafetyError: A motion runs already, the feedback is missing or stale, or a
                frame is no longer at its motion's start.
        """
        motion = prepared.motion
        measured, reference = self._fresh(motion.source, now)
        measured_poses = self.tree.forward_kinematics(measured)[1]
        start = self.planned_start(measured)
        frame_poses = self.tree.forward_kinematics(start)[1]
        moved = {}
        for name, trajectory in prepared.trajectories.items():
            task = self._moved(motion, name)
            first = trajectory.sample(0.0)
            frame = self.tree.frame_index(task.frame)
            start_pose = Pose(first.position, first.rotation)
            self._check_start(name, task, measured_poses[frame], start_pose)
            task.follow(first)
            moved[name] = task
        for held in self.stack.tasks:
            if held.name not in moved:
                fixed = motion.targets.get(held.name, TaskTarget(held.name, held.kind, None))
                self._hold(held, fixed, start, frame_poses)
        self.step.refresh()
        reference[:] = start
        duration = max(trajectory.duration for trajectory in prepared.trajectories.values())
        capacity = sample_count(duration, self.settings.rate_hz) + SPARE_CYCLES
        self.run = _TreeRun(
            motion=motion,
            trajectories=prepared.trajectories,
            moved=moved,
            recording=_Recording(self.layout, capacity),
            previous_velocity=np.zeros(self.tree.n_v),
        )
        holding = [task.name for task in self.stack.tasks if task.name not in moved]
        return (
            f"started {self.run.name}: {', '.join(moved)} following segments"
            + (f", {', '.join(holding)} held" if holding else "")
            + f" on {self.tree.joint_count} joints of {self.tree.name}, {self.run.duration:g} s"
        )

    def _hold(self, task: Task, fixed: TaskTarget, q: FloatArray, frame_poses: FloatArray) -> None:
        """Set ``task``'s fixed target: the motion's value, or its value at ``q``."""
        value = fixed.value
        tree = self.tree
        if isinstance(task, FrameTask):
            task.set_target(frame_poses[tree.frame_index(task.frame)] if value is None else value)
        elif isinstance(task, RelativeFrameTask):
            if value is None:
                a = frame_poses[tree.frame_index(task.frame_a)]
                b = frame_poses[tree.frame_index(task.frame_b)]
                value = np.linalg.solve(a, b)
            task.set_target(value)
        elif isinstance(task, ComTask):
            task.set_target(tree.center_of_mass(q) if value is None else value)
        elif isinstance(task, JointTask):
            offset = tree.n_q - tree.joint_count
            at_q = [q[offset + tree.joint_index(joint)] for joint in task.joints]
            task.set_target(at_q if value is None else value)
        elif value is not None:
            raise SafetyError(f"task {task.name!r}: a {task.kind} task takes no target")

    def _advance(
        self,
        run: _TreeRun,
        now: float,
        measured: FloatArray,
        reference: FloatArray,
        warnings: list[str],
    ) -> dict[str, FrameOutput]:
        """One step of the whole stack; updates ``reference`` and ``warnings`` in place."""
        t, dt = self._clock(run, now)
        for name, trajectory in run.trajectories.items():
            run.moved[name].follow(trajectory.sample(t))
        self.step.refresh()
        started = time.perf_counter()
        velocity = self.step.step(
            self.state_estimate(), dt, run.previous_velocity, box_position=reference, time=t
        )
        run.step_times.append(time.perf_counter() - started)
        last = self.step.last
        command = self.limiter.limit(reference, velocity, dt)
        reference[:] = command.reference
        run.previous_velocity = command.velocity
        run.clamps += command.acted
        warnings += first_limits(
            run.limited,
            self.tree.name,
            self.joint_names,
            last.saturated,
            last.level_scales,
            command,
        )
        # The solve's own v where the limiter left it: the limiter's difference quotient
        # of the references carries round-off past a speed limit the solve sits on.
        recorded = command.velocity if command.acted else velocity
        run.recording.append(t, measured, command.reference, recorded, last)
        return self._frame_outputs(measured, last)

    def _idle_outputs(self, measured: FloatArray) -> dict[str, FrameOutput]:
        return self._frame_outputs(measured, None)

    def _frame_outputs(
        self, measured: FloatArray, last: CompiledStepDiagnostics | None
    ) -> dict[str, FrameOutput]:
        """Per frame task, its frame's measured pose; with ``last``, its target and error.

        The error is the one the step solved for (``last``'s), at the same measurement.
        """
        frame_poses = self.tree.forward_kinematics(measured)[1]
        outputs = {}
        for i, task, frame in self._frame_tasks:
            pose = frame_poses[frame]
            actual = Pose(pose[:3, 3].copy(), pose[:3, :3].copy())
            if last is None:
                outputs[task.name] = FrameOutput(actual, None, None)
                continue
            desired = Pose(task.target[:3, 3], task.target[:3, :3])
            outputs[task.name] = FrameOutput(actual, desired, last.task_errors[i])
        return outputs

    @property
    def frame_task_names(self) -> tuple[str, ...]:
        """The frame tasks, whose poses and errors each cycle gives (:class:`FrameOutput`)."""
        return tuple(task.name for _, task, _ in self._frame_tasks)

    def desired_poses(self, output: CycleOutput) -> dict[str, FloatArray | None]:
        """Each frame and relative task's target (4, 4) in ``output``'s cycle, for the view.

        A frame task's pose in the world, a relative task's frame B's in frame A; None for
        every one in a cycle that ran no motion.
        """
        moving = self.run is not None or output.ended is not None
        return {task.name: task.target if moving else None for task in self.layout.pose_tasks}

    def _ended(self, outcome: str, run: _TreeRun) -> TreeEndedRun:
        return TreeEndedRun(outcome, run, self.layout, self.settings.rate_hz, self.settings.log_dir)

    def warm_up(self) -> float:
        """Compile the stack's step and the tree's kinematics before the first cycle [s].

        One step at the joints' zero (clipped into the limits), every task held at its
        value there, compiles what a cycle and :meth:`begin` run; the targets are set
        again when a motion begins.
        """
        started = time.perf_counter()
        q = np.clip(self.tree.neutral(), self.tree.lower, self.tree.upper)
        frame_poses = self.tree.forward_kinematics(q)[1]
        for task in self.stack.tasks:
            self._hold(task, TaskTarget(task.name, task.kind, None), q, frame_poses)
        self.step.refresh()
        velocity = self.step.step(q, 1.0 / self.settings.rate_hz, None, box_position=q)
        recording = _Recording(self.layout, 1)
        recording.append(0.0, q, q, velocity, self.step.last)
        return time.perf_counter() - started
