"""The outer loop of Section VI without ROS: feedback in, references out, once per cycle.

:class:`OuterLoop` is what the controller node runs; the node only moves messages. Per
cycle it checks the feedback (:mod:`pyclik.control.safety`), runs the compiled step
(:class:`~pyclik.control.compiled.CompiledController`) per arm of the running motion,
integrates ``q_ref += θ̇ dt`` and records the run. With ``solver="sns"`` (the arms file's
default, :mod:`pyclik.ros.arms`) the step keeps θ̇ inside the box of the chain's limits
taken at the commanded reference, for the measured ``dt`` and the previous commanded θ̇,
so ``q_ref + θ̇ dt`` is inside the limits by construction; the limiter after it
(:class:`~pyclik.control.safety.CommandLimiter`) stays as a last-resort check, and every
cycle in which it acts is counted per arm and reported with the motion. With a soft solver
(``dls``, ``pinv``) the limiter is what enforces the limits, and its count shows it.

A motion's time starts at its first cycle (t = 0, as in a simulation), not when it
was accepted, so the checks at the start cost no tracking. ``dt`` is the measured time since
the previous cycle, capped at the stale timeout, so a late cycle does not make the reference
fall behind the trajectory, which is sampled at the measured time since the first cycle.

Nothing slow runs in :meth:`OuterLoop.cycle`: building and checking a motion
(:meth:`OuterLoop.prepare`) and reporting an ended one (:meth:`EndedRun.report`, which
writes the logs) are separate steps, which the node runs beside the control cycle.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

import numpy as np

from pyclik._validation import as_non_negative, as_positive
from pyclik.control import compiled
from pyclik.control.compiled import CompiledController
from pyclik.control.controller import ClikController, StepResult
from pyclik.control.objectives import Manipulability
from pyclik.control.safety import (
    DEFAULT_FEEDBACK_MARGIN,
    CommandLimiter,
    JointStateReader,
    LimitedCommand,
    StaleWatchdog,
    check_start,
)
from pyclik.errors import PyclikError, SafetyError
from pyclik.geometry.rotations import euler_zyx
from pyclik.robot.kinematics import Pose, forward_kinematics
from pyclik.sim.runlog import RunRecorder
from pyclik.trajectory.motion import Motion, MotionTrajectory, check_reachable
from pyclik.trajectory.pose import TrajectorySample
from pyclik.trajectory.sampling import check_memory, sample_count, series_bytes
from pyclik.typing import FloatArray

RECORDED_SERIES = 16
"""Memory a motion's recording holds per arm and cycle, in series' worth
(:func:`~pyclik.trajectory.sampling.series_bytes`): its rows as Python objects, then their
result for the report beside them; 5.0 kB of the 6.5 kB this gives for the humanoid's arm
measured."""


@dataclass(frozen=True)
class LoopSettings:
    """Settings of the outer loop.

    Attributes:
        rate_hz: Control rate [Hz]; the paper's hardware runs at 100 Hz.
        stale_timeout: Age of the last valid joint state [s] past which the loop holds.
        start_position_tolerance: Largest distance [m] between a motion's start and the
            measured tool position.
        start_angle_tolerance: Largest angle [rad] between a motion's start rotation and
            the measured one.
        feedback_margin: Accepted excess of a measured joint over its limits [rad].
        log_dir: Folder for one CSV per arm and motion; ``None`` records nothing.
    """

    rate_hz: float = 100.0
    stale_timeout: float = 0.2
    start_position_tolerance: float = 0.01
    start_angle_tolerance: float = 0.05
    feedback_margin: float = DEFAULT_FEEDBACK_MARGIN
    log_dir: Path | None = None

    def __post_init__(self) -> None:
        as_positive("rate_hz [Hz]", self.rate_hz)
        as_positive("stale_timeout [s]", self.stale_timeout)
        as_non_negative("start_position_tolerance [m]", self.start_position_tolerance)
        as_non_negative("start_angle_tolerance [rad]", self.start_angle_tolerance)
        as_non_negative("feedback_margin [rad]", self.feedback_margin)


@dataclass(frozen=True, eq=False)
class FrameOutput:
    """One target frame's part of a cycle (an arm's tool, a tree's frame task), for its topics.

    Attributes:
        actual: The measured pose of the frame.
        desired: The desired pose, or ``None`` when no motion runs.
        error: The tracking error, ``p_d − p`` [m] then ``log(R_d Rᵀ)`` [rad] (a tree's
            frame task: the rows it takes), or ``None`` when no motion runs.
    """

    actual: Pose
    desired: Pose | None
    error: FloatArray | None


@dataclass(frozen=True, eq=False)
class CycleOutput:
    """What one cycle publishes.

    Attributes:
        reference: Joint references of all arms [rad], in :attr:`OuterLoop.joint_names`
            order, or ``None`` (nothing to send: no valid joint state yet).
        frames: Per arm (or a tree's frame task), once a joint state has arrived.
        events: Status lines (joint states back) for the log and topic.
        warnings: Status lines that want attention (holding, a limit reached).
        ended: The motion that ended in this cycle (finished or aborted), to be reported
            with its :meth:`~EndedMotion.report`.
    """

    reference: FloatArray | None
    frames: dict[str, FrameOutput] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    ended: EndedMotion | None = None


class EndedMotion(Protocol):
    """A motion that has ended, reported beside the control cycle (an arm's or a tree's)."""

    @property
    def outcome(self) -> str:
        """``finished``, ``aborted: <why>`` or ``interrupted``."""

    @property
    def name(self) -> str:
        """The motion file's name."""

    @property
    def finished(self) -> bool:
        """Whether the motion ran to its end."""

    @property
    def clamped(self) -> bool:
        """Whether the last-resort limiter acted in any cycle."""

    @property
    def succeeded(self) -> bool:
        """Whether it finished and, once reported, tracked: what the exit status says."""

    def report(self) -> str:
        """Write the logs and return the status line."""


@dataclass(eq=False, kw_only=True)
class MotionRun:
    """What the shared loop keeps of a running motion, whatever drives it.

    Attributes:
        motion: The motion file.
        trajectories: Per arm or frame task that follows segments, its trajectory.
        cycle_times: When each cycle ran [s, monotonic clock].
        limited: Limits already reported in this run, so each is said once.
        started: The first cycle's time [s], None before it.
        last_cycle: The last cycle's time [s].
        state_ages: Per cycle, the age of the joint state it stepped from [s].
    """

    motion: Motion
    trajectories: dict[str, MotionTrajectory]
    cycle_times: list[float] = field(default_factory=list)
    state_ages: list[float] = field(default_factory=list)
    limited: set[str] = field(default_factory=set)
    started: float | None = None
    last_cycle: float = 0.0

    @property
    def name(self) -> str:
        """The motion file's name."""
        return Path(self.motion.source).name

    @property
    def duration(self) -> float:
        """The longest trajectory [s]."""
        return max(trajectory.duration for trajectory in self.trajectories.values())


RunT = TypeVar("RunT", bound=MotionRun)
PreparedT = TypeVar("PreparedT")


@dataclass(eq=False, kw_only=True)
class _Run(MotionRun):
    """The arms' motion being run."""

    recorders: dict[str, RunRecorder]
    previous_velocity: dict[str, FloatArray]
    """Per arm, the θ̇ commanded last cycle [rad/s], for the box's acceleration bounds."""
    step_times: dict[str, list[float]] = field(default_factory=dict)
    """Per arm, the compute time of each cycle's compiled step [s]."""
    clamps: dict[str, int] = field(default_factory=dict)
    """Per arm, the cycles in which the last-resort limiter acted."""


def first_limits(
    limited: set[str],
    label: str,
    joint_names: Sequence[str],
    saturated: Sequence[int],
    scales: Sequence[float],
    command: LimitedCommand,
) -> list[str]:
    """Status lines for the limits this cycle met that the run has not reported yet.

    ``limited`` holds what was reported (and is updated): the solver's own (joints
    saturated in the box, levels scaled) once per ``label``, an arm or a tree; the
    last-resort limiter's once per ``label`` and kind.
    """
    lines = []
    bound = saturated or any(scale < 1.0 for scale in scales)
    if bound and f"{label}:box" not in limited:
        limited.add(f"{label}:box")
        names = ", ".join(joint_names[j] for j in saturated) or "none"
        listed = ", ".join(f"{scale:.3g}" for scale in scales)
        lines.append(
            f"{label}: limits bind inside the solve: {names} saturated, task scales {listed} "
            "(said once per motion)"
        )
    if command.acted and command.velocity_scale < 1.0 and f"{label}:scale" not in limited:
        limited.add(f"{label}:scale")
        lines.append(
            f"{label}: last-resort clamp: joint velocity scaled by {command.velocity_scale:.3g} "
            "to the velocity limits (said once per motion)"
        )
    for name in command.clamped:
        if f"{label}:{name}" not in limited:
            limited.add(f"{label}:{name}")
            lines.append(
                f"{label}: last-resort clamp: {name} reference held at its position limit "
                "(said once per motion)"
            )
    return lines


def _step_result(
    controller: ClikController,
    velocity: FloatArray,
    last: compiled.CompiledStepResult,
    q: FloatArray,
) -> StepResult:
    """The compiled step's diagnostics as the reference step's result, for the run's log.

    σ_min, which the compiled step does not compute, comes from one Jacobian and its
    singular values (about 9 µs); the objectives' values from the step's w and W. The log
    has no column for ``N θ̇₀``, which is left at zeros.
    """
    chain = controller.chain
    frames = np.empty((chain.dof + 1, 3, 4))
    jacobian = np.empty((6, chain.dof))
    compiled.forward_kinematics(chain.placements, chain.kernel_axes, chain.tool, q, frames)
    compiled.geometric_jacobian(frames, chain.kernel_axes, jacobian)
    values = tuple(
        last.manipulability if isinstance(objective, Manipulability) else last.joint_limit_cost
        for objective in controller.objectives
    )
    return StepResult(
        joint_velocity=velocity,
        position=last.position,
        rotation=last.rotation,
        position_error=last.position_error,
        orientation_error=last.orientation_error,
        manipulability=last.manipulability,
        min_singular_value=float(np.linalg.svd(jacobian, compute_uv=False)[-1]),
        objective_values=values,
        null_space_velocity=np.zeros_like(velocity),
        saturated=last.saturated,
        task_scales=last.task_scales,
        dropped_levels=last.dropped_levels,
    )


@dataclass(frozen=True, eq=False)
class PreparedMotion:
    """A motion built and checked by :meth:`OuterLoop.prepare`, ready for :meth:`OuterLoop.begin`.

    Attributes:
        motion: The motion file.
        trajectories: Per arm of the motion, its trajectory from the measured start.
    """

    motion: Motion
    trajectories: dict[str, MotionTrajectory]


@dataclass(frozen=True, eq=False)
class EndedRun:
    """A motion that has ended but is not reported yet.

    The report computes each arm's errors and writes the logs, which takes a fraction of
    a second for a motion of minutes, so the node makes it beside the control cycle.

    Attributes:
        outcome: ``finished``, ``aborted: <why>`` or ``interrupted``.
        run: The run, with its recordings.
        rate_hz: The nominal control rate [Hz], for the loop timing.
        log_dir: Folder for one CSV per arm, or ``None``.
    """

    outcome: str
    run: _Run
    rate_hz: float
    log_dir: Path | None

    @property
    def name(self) -> str:
        """The motion file's name."""
        return self.run.name

    @property
    def finished(self) -> bool:
        """Whether the motion ran to its end."""
        return self.outcome == "finished"

    @property
    def succeeded(self) -> bool:
        """Whether the motion ran to its end (an arm's run has no verdict)."""
        return self.finished

    @property
    def clamped(self) -> bool:
        """Whether the last-resort limiter acted in any cycle of any arm."""
        return any(self.run.clamps.values())

    def report(self) -> str:
        """Write the logs and return the status line.

        The line names the motion, the time it ran, per arm its largest normalised position
        error, the median compute time of its step and the cycles in which the last-resort
        limiter acted, then the loop's mean period and p99 jitter, and the files: per arm
        the CSV and ``<motion>_<arm>_summary.json`` with the same numbers.
        """
        run = self.run
        ran = run.cycle_times[-1] if run.cycle_times else 0.0
        parts = [f"{self.outcome} {run.name} after {ran:.2f} s"]
        timing: dict[str, float] = {}
        if len(run.cycle_times) > 2:
            mean, jitter = loop_timing(np.array(run.cycle_times), self.rate_hz)
            timing = {"loop_period_mean_s": mean, "loop_period_jitter_p99_s": jitter}
        # Each arm's recording becomes a result once, for its error and for its log.
        results = {arm: rec.result() for arm, rec in run.recorders.items() if len(rec)}
        summaries = {}
        for arm, result in results.items():
            error = result.metrics().position_error_max
            step_time = float(np.median(run.step_times[arm]))
            cycles = len(run.step_times[arm])
            parts.append(
                f"{arm} max position error {error * 1e3:.3f} mm, step median "
                f"{step_time * 1e6:.1f} µs, last-resort clamp acted in {run.clamps[arm]} of "
                f"{cycles} cycles"
            )
            summaries[arm] = {
                "motion": run.name,
                "arm": arm,
                "outcome": self.outcome,
                "cycles": cycles,
                "clamp_cycles": run.clamps[arm],
                "position_error_max_m": error,
                "step_time_median_s": step_time,
                **timing,
            }
        if timing:
            parts.append(
                f"loop period mean {timing['loop_period_mean_s'] * 1e3:.3f} ms, p99 jitter "
                f"{timing['loop_period_jitter_p99_s'] * 1e3:.3f} ms"
            )
        feedback, said = feedback_timing(run, self.rate_hz)
        parts.append(said)
        for numbers in summaries.values():
            numbers.update(feedback)
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            for arm, result in results.items():
                path = self.log_dir / f"{result.label}.csv"
                result.write_csv(path)
                summary = self.log_dir / f"{result.label}_summary.json"
                summary.write_text(json.dumps(summaries[arm], indent=2) + "\n")
                parts.append(f"log {path}")
        return "; ".join(parts)


LATE_STATE_PERIODS = 2.0
"""Periods past which a cycle's joint state counts as late in the report.

Such a cycle steps from the last state advanced by the references commanded since
(:meth:`FeedbackLoop.state_estimate`), an estimate; the report and the summary say where.
"""


def feedback_timing(run: MotionRun, rate_hz: float) -> tuple[dict[str, Any], str]:
    """The ages of the joint states ``run``'s cycles stepped from, for its summary and line.

    Returns:
        ``state_age_max_s`` [s] and ``late_states``: the spans of motion time [s] in which
        the cycles' state was older than :data:`LATE_STATE_PERIODS` periods, each from
        that state's arrival to the last cycle before the next; and the report's words.
    """
    times, ages = np.array(run.cycle_times), np.array(run.state_ages)
    late = ages > LATE_STATE_PERIODS / rate_hz
    spans: list[list[float]] = []
    for k in np.flatnonzero(late):
        if k > 0 and late[k - 1] and ages[k] > ages[k - 1]:  # still the same state
            spans[-1][1] = float(times[k])
        else:
            spans.append([float(times[k] - ages[k]), float(times[k])])
    oldest = float(np.max(ages)) if ages.size else 0.0
    said = f"joint states up to {oldest * 1e3:.0f} ms old"
    if spans:
        said += (
            f" ({np.count_nonzero(late)} cycles stepped from a state older than "
            f"{LATE_STATE_PERIODS:g} periods, advanced by the references since)"
        )
    return {"state_age_max_s": oldest, "late_states": spans}, said


def loop_timing(times: FloatArray, rate_hz: float) -> tuple[float, float]:
    """Mean period and 99th percentile of ``|period − 1/rate|`` of cycle times [s].

    Args:
        times: Cycle start times [s], at least two.
        rate_hz: Nominal rate [Hz].
    """
    periods = np.diff(times)
    return float(np.mean(periods)), float(np.percentile(np.abs(periods - 1.0 / rate_hz), 99))


class FeedbackLoop(Generic[RunT, PreparedT]):
    """What every outer loop shares: feedback read and watched, holding, one motion's clock.

    The joint states are read by name and the stale rule holds the last commanded
    reference; a cycle steps from the latest state advanced by the references commanded
    since it came (:meth:`state_estimate`); one motion runs at a time. A subclass advances
    its running motion by one cycle (:meth:`_advance`), says what an idle cycle publishes
    (:meth:`_idle_outputs`) and how an ended motion is reported (:meth:`_ended`).

    Args:
        joint_names: Every joint commanded, in command order.
        lower: Their lower position limits [rad or m], (n,).
        upper: Their upper position limits [rad or m], (n,).
        settings: Rate, timeouts, tolerances and the log folder.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        lower: FloatArray,
        upper: FloatArray,
        settings: LoopSettings,
    ) -> None:
        self.settings = settings
        self.joint_names = tuple(joint_names)
        self.reader = JointStateReader(self.joint_names, lower, upper, settings.feedback_margin)
        self.watchdog = StaleWatchdog(settings.stale_timeout)
        self.measured: FloatArray | None = None
        self.reference: FloatArray | None = None
        self.holding = False
        self.run: RunT | None = None
        self._previous_cycle: float | None = None
        self._late_since_feed = 0.0
        self._reference_at_feed: FloatArray | None = None

    def joint_state(
        self, names: list[str], positions: list[float] | FloatArray, received: float
    ) -> None:
        """Take a joint-state message received at ``received`` [s].

        ``received`` is when the message arrived, not when it is processed: the stale
        rule measures the age of the feedback, not the node's own latency.

        Raises:
            SafetyError: The message is rejected (missing, non-finite or out-of-range
                joints); it does not count as fresh.
        """
        self.measured = self.reader.read(names, positions)
        self.watchdog.feed(received)
        self._late_since_feed = 0.0
        if self.reference is None:
            self.reference = self.measured.copy()
        self._reference_at_feed = self.reference.copy()

    def check_idle(self, source: str) -> None:
        """Refuse a motion from ``source`` while another runs: first, before any other check.

        Raises:
            SafetyError: A motion is running.
        """
        if self.run is not None:
            raise SafetyError(f"{source}: {self.run.name} is running; wait until it finishes")

    def _fresh(self, source: str, now: float) -> tuple[FloatArray, FloatArray]:
        """The latest measurement and reference, to begin ``source`` at ``now`` [s].

        Raises:
            SafetyError: A motion runs already, or the feedback is missing or stale.
        """
        self.check_idle(source)
        if self.measured is None or self.reference is None or self.watchdog.is_stale(now):
            raise SafetyError(
                f"{source}: no valid joint state for {self.watchdog.age(now):.3g} s "
                f"(timeout {self.watchdog.timeout:g} s)"
            )
        return self.measured, self.reference

    def describe(self) -> str:
        """What the loop drives and with which solver, in words, for the ready line."""
        raise NotImplementedError

    def warm_up(self) -> float:
        """Compile what a cycle runs (numba) before the first cycle; return the time [s]."""
        raise NotImplementedError

    def prepare(self, motion: Motion, measured: FloatArray | None) -> PreparedT:
        """Build and check ``motion`` at the joint positions ``measured``, beside the cycle."""
        raise NotImplementedError

    def begin(self, prepared: PreparedT, now: float) -> str:
        """Run ``prepared`` from the next cycle, checked again at ``now`` [s]; the status."""
        raise NotImplementedError

    def start(self, motion: Motion, now: float) -> str:
        """:meth:`prepare` at the latest measurement, then :meth:`begin`, in one call.

        Raises:
            SafetyError, ConfigError, UnreachableError: As those two do.
        """
        return self.begin(self.prepare(motion, self.measured), now)

    def cycle(self, now: float) -> CycleOutput:
        """Run one control cycle at ``now`` [s].

        When the feedback goes stale the running motion ends and the reference stays
        where it was last commanded: the first held command equals the last one sent,
        so holding moves nothing by a step.
        """
        # Time since the previous cycle beyond one period is this node's own delay (it was
        # not running): its middleware threads could not receive either, and after it the
        # executor may run a cycle before the messages that queued meanwhile. So the node's
        # delays since the last accepted state do not count as the feedback's age: the
        # timeout is of the node's running time, and a real loss is seen after it.
        previous, self._previous_cycle = self._previous_cycle, now
        period = 1.0 / self.settings.rate_hz
        if previous is not None:
            self._late_since_feed += max(0.0, now - previous - period)
        if self.measured is None or self.reference is None:
            return CycleOutput(None)
        events: list[str] = []
        warnings: list[str] = []
        if self.watchdog.age(now) - self._late_since_feed > self.watchdog.timeout:
            ended = None
            if not self.holding:
                self.holding = True
                reason = (
                    f"no valid joint state for {self.watchdog.age(now):.3f} s "
                    f"(timeout {self.watchdog.timeout:g} s; not counting the node's own "
                    f"delay of {self._late_since_feed:.3f} s)"
                )
                ended = self.end(f"aborted: {reason}")
                warnings.append(f"holding the last commanded reference: {reason}")
            idle = self._idle_outputs(self.measured)
            return CycleOutput(self.reference.copy(), idle, events, warnings, ended)
        if self.holding:
            self.holding = False
            events.append("joint states are back; holding until the next motion")
        if self.run is None:
            return CycleOutput(self.reference.copy(), self._idle_outputs(self.measured), events)
        try:
            arms = self._advance(self.run, now, self.measured, self.reference, warnings)
        except PyclikError as exc:
            idle = self._idle_outputs(self.measured)
            return CycleOutput(
                self.reference.copy(), idle, events, warnings, self.end(f"aborted: {exc}")
            )
        ended = self.end("finished") if self.run.cycle_times[-1] >= self.run.duration else None
        return CycleOutput(self.reference.copy(), arms, events, warnings, ended)

    def state_estimate(self) -> FloatArray:
        """The joint positions a cycle steps from [rad or m], (n,).

        The latest measurement, advanced by the references commanded since it came: a
        cycle without a new joint state must not apply the same tracking error and the
        same limit rows again, or the references run ahead of a stale measurement (a
        velocity damper's allowed approach, repeated each cycle, winds the references into
        the margin). With a state per cycle the offset is zero; it is the estimate that
        keeps the robot's lag behind its references as it was last measured.

        Raises:
            SafetyError: No joint state has come yet.
        """
        if self.measured is None or self.reference is None or self._reference_at_feed is None:
            raise SafetyError("no joint state has come yet")
        state: FloatArray = self.measured + (self.reference - self._reference_at_feed)
        return state

    def _clock(self, run: RunT, now: float) -> tuple[float, float]:
        """The motion's time ``t`` [s] at ``now`` and the measured period ``dt`` [s].

        ``t`` is 0 at the motion's first cycle; ``dt`` is the time since the previous
        cycle (one nominal period at the first), capped at the stale timeout.
        """
        if run.started is None:
            run.started, run.last_cycle = now, now - 1.0 / self.settings.rate_hz
        t = now - run.started
        dt = min(max(now - run.last_cycle, 1e-6), self.settings.stale_timeout)
        run.last_cycle = now
        run.cycle_times.append(t)
        run.state_ages.append(self.watchdog.age(now))
        return t, dt

    def _advance(
        self,
        run: RunT,
        now: float,
        measured: FloatArray,
        reference: FloatArray,
        warnings: list[str],
    ) -> dict[str, FrameOutput]:
        """One cycle of ``run``; updates ``reference`` and ``warnings`` in place.

        The step runs from :meth:`state_estimate`; the log keeps ``measured``.
        """
        raise NotImplementedError

    def _idle_outputs(self, measured: FloatArray) -> dict[str, FrameOutput]:
        """What a cycle without a running motion publishes besides the reference."""
        raise NotImplementedError

    def _ended(self, outcome: str, run: RunT) -> EndedMotion:
        """``run``, ended with ``outcome``, to be reported."""
        raise NotImplementedError

    def end(self, outcome: str) -> EndedMotion | None:
        """End the running motion (if any) with ``outcome``, to be reported later."""
        run, self.run = self.run, None
        if run is None:
            return None
        return self._ended(outcome, run)

    def stop(self, outcome: str) -> list[str]:
        """End the running motion (if any) with ``outcome`` and report it now."""
        ended = self.end(outcome)
        return [] if ended is None else [ended.report()]


class OuterLoop(FeedbackLoop[_Run, PreparedMotion]):
    """Per-cycle logic of the controller node, for one or more arms.

    Args:
        controllers: One CLIK controller per arm name, in command order.
        settings: Rate, timeouts, tolerances and the log folder.
    """

    def __init__(self, controllers: dict[str, ClikController], settings: LoopSettings) -> None:
        chains = [c.chain for c in controllers.values()]
        super().__init__(
            [name for chain in chains for name in chain.joint_names],
            np.concatenate([chain.lower for chain in chains]),
            np.concatenate([chain.upper for chain in chains]),
            settings,
        )
        self.controllers = dict(controllers)
        self.steps = {arm: CompiledController(c) for arm, c in controllers.items()}
        self.limiters = {arm: CommandLimiter(c.chain) for arm, c in controllers.items()}
        self.slices: dict[str, slice] = {}
        start = 0
        for arm, controller in controllers.items():
            self.slices[arm] = slice(start, start + controller.chain.dof)
            start += controller.chain.dof

    def prepare(self, motion: Motion, measured: FloatArray | None) -> PreparedMotion:
        """Build and check ``motion`` at the joint positions ``measured`` [rad], (n,).

        This is the slow part of starting a motion; it reads only the arms and settings,
        so the node runs it beside the control cycle, on a copy of the measurement, and
        hands the result to :meth:`begin`.

        Raises:
            SafetyError: A motion is running (:meth:`check_idle`), there is no
                measurement, the file names an arm that is not configured, or a start is
                far from the measured pose.
            ConfigError: A path does not fit the measured start (``start: current``).
            InvalidInputError: The motion's recording would not fit in memory, or it
                lasts less than two cycles.
            UnreachableError: A desired position lies beyond the arm's reach.
        """
        self.check_idle(motion.source)
        if measured is None:
            raise SafetyError(f"{motion.source}: no valid joint state has arrived yet")
        unknown = [arm for arm in motion.arms if arm not in self.controllers]
        if unknown:
            raise SafetyError(
                f"{motion.source}: arm(s) {', '.join(unknown)} not configured "
                f"(configured: {', '.join(self.controllers)})"
            )
        trajectories = {}
        for arm, arm_motion in motion.arms.items():
            chain = self.controllers[arm].chain
            q = measured[self.slices[arm]]
            if arm_motion.start is not None:
                check_start(
                    chain,
                    q,
                    arm_motion.start,
                    self.settings.start_position_tolerance,
                    self.settings.start_angle_tolerance,
                )
            trajectories[arm] = arm_motion.build(forward_kinematics(chain, q))
        self._check_size(motion, trajectories)
        for arm, trajectory in trajectories.items():
            check_reachable(self.controllers[arm].chain, trajectory, self.settings.rate_hz)
        return PreparedMotion(motion, trajectories)

    def _check_size(self, motion: Motion, trajectories: dict[str, MotionTrajectory]) -> None:
        """Refuse a motion whose recording, one row per arm and cycle, would not fit in memory."""
        duration = max(trajectory.duration for trajectory in trajectories.values())
        rate = self.settings.rate_hz
        held = 0
        for arm in trajectories:
            controller = self.controllers[arm]
            held += RECORDED_SERIES * series_bytes(controller.chain.dof, len(controller.objectives))
        what = f"{motion.source}: {duration:g} s at {rate:g} Hz"
        check_memory(what, sample_count(duration, rate), held)

    def begin(self, prepared: PreparedMotion, now: float) -> str:
        """Run ``prepared`` from the next cycle, checked again at ``now`` [s]; return the status.

        The arms may have moved since :meth:`prepare` measured them, so each start is
        checked once more against the latest measurement (one forward kinematics per arm).

        Raises:
            SafetyError: A motion runs already, the feedback is missing or stale, or an
                arm is no longer at its motion's start.
        """
        motion = prepared.motion
        measured, reference = self._fresh(motion.source, now)
        for arm, trajectory in prepared.trajectories.items():
            first = trajectory.sample(0.0)
            check_start(
                self.controllers[arm].chain,
                measured[self.slices[arm]],
                Pose(first.position, first.rotation),
                self.settings.start_position_tolerance,
                self.settings.start_angle_tolerance,
            )
        label = Path(motion.source).stem
        recorders = {
            arm: RunRecorder(self.controllers[arm].chain, f"{label}_{arm}") for arm in motion.arms
        }
        for arm in motion.arms:
            reference[self.slices[arm]] = measured[self.slices[arm]]
        arms = tuple(motion.arms)
        self.run = _Run(
            motion=motion,
            trajectories=prepared.trajectories,
            recorders=recorders,
            previous_velocity={arm: np.zeros(self.controllers[arm].chain.dof) for arm in arms},
            step_times={arm: [] for arm in arms},
            clamps=dict.fromkeys(arms, 0),
        )
        return f"started {self.run.name}: {', '.join(motion.arms)} arm(s), {self.run.duration:g} s"

    def _advance(
        self,
        run: _Run,
        now: float,
        measured: FloatArray,
        reference: FloatArray,
        warnings: list[str],
    ) -> dict[str, FrameOutput]:
        """One CLIK step per arm of ``run``; updates ``reference`` and ``warnings`` in place."""
        t, dt = self._clock(run, now)
        outputs = self._idle_outputs(measured, skip=tuple(run.trajectories))
        state = self.state_estimate()
        for arm, trajectory in run.trajectories.items():
            part = self.slices[arm]
            q = state[part]
            desired = trajectory.sample(t)
            started = time.perf_counter()
            velocity = self.steps[arm].step(
                q,
                desired,
                dt=dt,
                previous_velocity=run.previous_velocity[arm],
                box_position=reference[part],
            )
            run.step_times[arm].append(time.perf_counter() - started)
            last = self.steps[arm].last
            command = self.limiters[arm].limit(reference[part], velocity, dt)
            reference[part] = command.reference
            run.previous_velocity[arm] = command.velocity
            run.clamps[arm] += command.acted
            chain = self.controllers[arm].chain
            warnings += first_limits(
                run.limited, arm, chain.joint_names, last.saturated, last.task_scales, command
            )
            step = _step_result(self.controllers[arm], velocity, last, q)
            run.recorders[arm].append(
                t, measured[part], command.reference, command.velocity, desired, step
            )
            outputs[arm] = FrameOutput(
                Pose(step.position, step.rotation),
                Pose(desired.position, desired.rotation),
                np.concatenate([step.position_error, step.orientation_error]),
            )
        return outputs

    def describe(self) -> str:
        """The arms and their solvers, e.g. ``right (sns), left (sns) arm(s)``."""
        return ", ".join(f"{arm} ({c.solver})" for arm, c in self.controllers.items()) + " arm(s)"

    def warm_up(self) -> float:
        """Compile every arm's step (numba) before the first cycle; return the time [s].

        The first call of a compiled kernel in a process compiles it, or loads it from
        numba's cache: seconds, which a control cycle must not wait for. One step per arm
        at its joints' zero (clipped into the limits), towards its own pose, compiles
        everything a cycle runs; it changes nothing of the loop's state.
        """
        started = time.perf_counter()
        period = 1.0 / self.settings.rate_hz
        for arm, controller in self.controllers.items():
            chain = controller.chain
            q = np.clip(np.zeros(chain.dof), chain.lower, chain.upper)
            pose = forward_kinematics(chain, q)
            desired = TrajectorySample(
                0.0, pose.position, pose.rotation, euler_zyx(pose.rotation), np.zeros(6)
            )
            velocity = self.steps[arm].step(
                q, desired, dt=period, previous_velocity=np.zeros(chain.dof), box_position=q
            )
            _step_result(controller, velocity, self.steps[arm].last, q)
        return time.perf_counter() - started

    def _idle_outputs(
        self, measured: FloatArray, skip: tuple[str, ...] = ()
    ) -> dict[str, FrameOutput]:
        """The measured tool pose of every arm but ``skip``, with no desired pose."""
        return {
            arm: FrameOutput(forward_kinematics(c.chain, measured[self.slices[arm]]), None, None)
            for arm, c in self.controllers.items()
            if arm not in skip
        }

    def _ended(self, outcome: str, run: _Run) -> EndedRun:
        return EndedRun(outcome, run, self.settings.rate_hz, self.settings.log_dir)
