"""Many runs of stacks advanced in compiled loops: :func:`simulate_stack_batch`.

Each run is the loop of :func:`pyclik.sim.stack_run.simulate_stack`, whole in machine code:
the targets and feed-forwards of the tasks that follow a trajectory are sampled in advance
into one array per run (a row per step, written by the loop into the packed buffers where
:meth:`PackedStack.refresh <pyclik.stack.packing.PackedStack.refresh>` would write them),
the step is the dispatch module's compiled ``sns_step`` or ``qp_step``
(:mod:`pyclik.stack.dispatch`), the reference is integrated, ``q_ref ← q_ref + v dt``, the
box taken at it, and the plant moves the joints as :func:`pyclik.sim.batch.run_steps`
models it (:func:`~pyclik.sim.batch.plant_model`: a first-order servo behind a delay).
There is no Python per task or per step.

The metrics of :class:`~pyclik.sim.stack_run.StackSummary` are accumulated on the fly, per
:class:`~pyclik.sim.stack_run.ErrorChannel` (a frame task's position and angle apart) and
per level, with each channel's final error; the verdict is
:meth:`StackSummary.verdict <pyclik.sim.stack_run.StackSummary.verdict>`'s. The full time
series are kept only when asked for (``record=True``). A run whose step fails (a non-finite
``v``, or the QP without a solution) ends there and says so; the others go on.

Runs may differ in everything: stack, tree, solver, start, plant, rate, duration. Each has
its own buffers, and the runs are spread over the cores
(:func:`~pyclik.sim.batch.spread_over_threads`), so a run's result does not depend on the
batch it is in, and it is :func:`simulate_stack`'s (bit for bit in practice; the tests
hold them to 1e-10). A tree with a floating base and a task kind registered outside pyclik (whose
dispatch module is generated at run time) are run by :func:`simulate_stack` only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from pyclik._jit import inline_jit, jit
from pyclik._validation import as_choice, as_positive
from pyclik.control.active_set_qp import QpStatus
from pyclik.control.solvers import SolverKind
from pyclik.errors import InvalidInputError
from pyclik.robot.configuration import Configuration
from pyclik.sim.batch import per_run, plant_model, spread_over_threads
from pyclik.sim.plants import IdealPlant, Plant
from pyclik.sim.simulation import DEFAULT_RATE_HZ, LIMIT_TOLERANCE
from pyclik.sim.stack_run import (
    StackLayout,
    StackRun,
    StackSeries,
    StackSummary,
    limit_passed,
    run_duration,
)
from pyclik.sim.verdict import RunVerdict, Verdict, divergence_speeds, tenth
from pyclik.stack import _dispatch
from pyclik.stack.compiled import COMPILED_SOLVERS, CompiledStack
from pyclik.stack.dispatch import dispatch_module
from pyclik.stack.kernels import QpInt
from pyclik.stack.packing import Header
from pyclik.stack.stack import Stack
from pyclik.tasks.base import Task
from pyclik.tasks.frame import FrameTask, pose_rows
from pyclik.trajectory.sampling import chunk_times, sample_times
from pyclik.typing import FloatArray, IntArray


class Total(IntEnum):
    """A run's accumulators over its joints and status, first in its summary vector."""

    STATUS = 0
    """:class:`Status` of the run."""
    FAILED_STEP = 1
    """The step that failed, -1 while none has."""
    SAMPLES = 2
    MAX_JOINT_SPEED = 3
    SPEED_RATIO_MAX = 4
    LIMIT_VIOLATION_SAMPLES = 5
    WORST_LIMIT_EXCESS = 6
    VELOCITY_VIOLATION_SAMPLES = 7
    WORST_LIMIT_JOINT = 8
    """The joint of the worst excess (its first sample), -1 while none."""
    WORST_LIMIT_STEP = 9
    WORST_LIMIT_BELOW = 10
    """1 where the worst excess is below the joint's lower limit, 0 above its upper."""


class PerChannel(IntEnum):
    """Each error channel's accumulators, after :class:`Total`'s, channel by channel."""

    MAX = 0
    MAX_STEP = 1
    SUM_SQ = 2
    EARLY = 3
    LATE = 4
    FINAL = 5


class PerLevel(IntEnum):
    """Each level's accumulators, after the channels', level by level."""

    SCALE_MIN = 0
    """SNS only: the QP leaves it at +inf."""
    SCALE_MIN_STEP = 1
    RESIDUAL_MAX = 2


TOTALS = len(Total)
PER_CHANNEL = len(PerChannel)
PER_LEVEL = len(PerLevel)
"""The sizes of a summary's parts, as the kernel reads them (it takes no ``len`` of a class)."""


class Status(IntEnum):
    """How a run ended."""

    RAN = 0
    NON_FINITE = 1
    """The SNS step gave a non-finite v."""
    NO_QP_SOLUTION = 2
    """The QP found no optimal solution (or a non-finite one)."""


_NON_FINITE = float(Status.NON_FINITE)
_NO_QP_SOLUTION = float(Status.NO_QP_SOLUTION)
"""The statuses as the floats the kernel writes into a summary."""


def summary_size(channels: int, levels: int) -> int:
    """The length of a run's summary vector (:class:`Total`, :class:`PerChannel`, …)."""
    return TOTALS + PER_CHANNEL * channels + PER_LEVEL * levels


def fresh_summary(channels: int, levels: int) -> FloatArray:
    """A run's summary before its first step: maxima at -inf, minima at +inf, sums 0."""
    summary = np.zeros(summary_size(channels, levels))
    summary[Total.FAILED_STEP] = -1.0
    summary[Total.WORST_LIMIT_JOINT] = -1.0
    per_channel = summary[TOTALS : TOTALS + PER_CHANNEL * channels]
    per_channel.reshape(channels, PER_CHANNEL)[:, PerChannel.MAX] = -np.inf
    per_level = summary[TOTALS + PER_CHANNEL * channels :].reshape(levels, PER_LEVEL)
    per_level[:, PerLevel.SCALE_MIN] = np.inf
    per_level[:, PerLevel.RESIDUAL_MAX] = -np.inf
    return summary


@inline_jit
def _accumulate(
    k: int,
    total: int,
    edge: int,
    sns: bool,
    q: FloatArray,
    reference: FloatArray,
    velocity: FloatArray,
    outputs: FloatArray,
    levels: int,
    channel_rows: IntArray,
    lower: FloatArray,
    upper: FloatArray,
    speed_limits: FloatArray,
    divergence: FloatArray,
    summary: FloatArray,
    errors: FloatArray,
) -> None:
    """Sample ``k`` of a run of ``total`` into ``summary``; its channel norms into ``errors``.

    ``edge``: the samples in a tenth of the run (:func:`pyclik.sim.verdict.tenth`).

    As :meth:`StackSummary.of <pyclik.sim.stack_run.StackSummary.of>` over the samples: the
    first of equal maxima (and minima) is the one kept, with its step.
    """
    channels = channel_rows.shape[0]
    first_error = 3 * levels + 2
    for c in range(channels):
        square = 0.0
        for row in range(channel_rows[c, 0], channel_rows[c, 1]):
            square += outputs[first_error + row] * outputs[first_error + row]
        error = math.sqrt(square)
        errors[c] = error
        at = TOTALS + PER_CHANNEL * c
        if error > summary[at + PerChannel.MAX]:
            summary[at + PerChannel.MAX] = error
            summary[at + PerChannel.MAX_STEP] = k
        summary[at + PerChannel.SUM_SQ] += error * error
        if k < edge:
            summary[at + PerChannel.EARLY] = max(summary[at + PerChannel.EARLY], error)
        if k >= total - edge:
            summary[at + PerChannel.LATE] = max(summary[at + PerChannel.LATE], error)
        summary[at + PerChannel.FINAL] = error
    for level in range(levels):
        at = TOTALS + PER_CHANNEL * channels + PER_LEVEL * level
        if sns and outputs[level] < summary[at + PerLevel.SCALE_MIN]:
            summary[at + PerLevel.SCALE_MIN] = outputs[level]
            summary[at + PerLevel.SCALE_MIN_STEP] = k
        residual = outputs[2 * levels + 2 + level]
        summary[at + PerLevel.RESIDUAL_MAX] = max(summary[at + PerLevel.RESIDUAL_MAX], residual)
    n = lower.shape[0]
    q_offset = q.shape[0] - n
    v_offset = velocity.shape[0] - n
    past_limit = False
    too_fast = False
    for j in range(n):
        lowest = min(q[q_offset + j], reference[q_offset + j])
        highest = max(q[q_offset + j], reference[q_offset + j])
        below = lower[j] - lowest
        excess = max(max(below, highest - upper[j]), 0.0)
        past_limit |= excess > LIMIT_TOLERANCE
        # Strictly larger: the first sample and joint of the largest, as StackSummary.of.
        if excess > summary[Total.WORST_LIMIT_EXCESS]:
            summary[Total.WORST_LIMIT_EXCESS] = excess
            summary[Total.WORST_LIMIT_JOINT] = j
            summary[Total.WORST_LIMIT_STEP] = k
            summary[Total.WORST_LIMIT_BELOW] = 1.0 if below >= highest - upper[j] else 0.0
        speed = abs(velocity[v_offset + j])
        summary[Total.MAX_JOINT_SPEED] = max(summary[Total.MAX_JOINT_SPEED], speed)
        summary[Total.SPEED_RATIO_MAX] = max(summary[Total.SPEED_RATIO_MAX], speed / divergence[j])
        too_fast |= speed - speed_limits[j] > 0.0
    summary[Total.LIMIT_VIOLATION_SAMPLES] += 1.0 if past_limit else 0.0
    summary[Total.VELOCITY_VIOLATION_SAMPLES] += 1.0 if too_fast else 0.0
    summary[Total.SAMPLES] += 1.0


@inline_jit
def _steps(step: Any, run: Any) -> None:
    """Steps ``first …`` of a run of ``total`` (one per row of ``schedule``), in place.

    ``run``: the arguments of :meth:`StackRunState.advance`'s call, in the order unpacked
    below (one tuple: numba inlines no call with ``*args``).

    The state (``q``, the reference, the last ``v``, the references in flight, the QP's
    active set) is carried in and out, so that a long run goes chunk by chunk; row ``c``
    of ``schedule`` holds step ``first + c``'s values of the targets, its column ``s``
    written to ``floats[slots[s]]``. ``step`` is the dispatch module's step,
    given the QP's buffers (which SNS ignores); each of the two entry points inlines its
    own, so that each compiles one solver.
    """
    (
        ints,
        floats,
        work,
        outputs,
        saturated_by,
        qp_floats,
        qp_ints,
        q,
        reference,
        velocity,
        decay,
        in_flight,
        slots,
        schedule,
        channel_rows,
        divergence,
        dt,
        first,
        total,
        edge,
        summary,
        record,
        recorded_positions,
        recorded_references,
        recorded_velocities,
        recorded_errors,
        recorded_outputs,
    ) = run
    n = ints[Header.JOINTS]
    limits = ints[Header.LIMITS]
    lower = floats[limits : limits + n]
    upper = floats[limits + n : limits + 2 * n]
    speed_limits = floats[limits + 2 * n : limits + 3 * n]
    levels = ints[Header.LEVELS]
    sns = qp_floats.shape[0] == 0
    q_offset = q.shape[0] - n
    v_offset = velocity.shape[0] - n
    previous = np.empty(velocity.shape[0])
    errors = np.empty(channel_rows.shape[0])
    delay = in_flight.shape[0]
    for c in range(schedule.shape[0]):
        k = first + c
        for s in range(slots.shape[0]):
            floats[slots[s]] = schedule[c, s]
        previous[:] = velocity
        if not step(
            ints,
            floats,
            work,
            q,
            previous,
            # The box at the commanded reference, which a lagging plant's q trails.
            reference[q_offset:],
            dt,
            velocity,
            outputs,
            saturated_by,
            qp_floats,
            qp_ints,
        ):
            summary[Total.STATUS] = _NON_FINITE if sns else _NO_QP_SOLUTION
            summary[Total.FAILED_STEP] = k
            velocity[:] = previous
            return
        _accumulate(
            k,
            total,
            edge,
            sns,
            q,
            reference,
            velocity,
            outputs,
            levels,
            channel_rows,
            lower,
            upper,
            speed_limits,
            divergence,
            summary,
            errors,
        )
        if record:
            recorded_positions[c] = q
            recorded_references[c] = reference
            recorded_velocities[c] = velocity
            recorded_errors[c] = errors
            recorded_outputs[c] = outputs
        for j in range(n):
            reference[q_offset + j] += velocity[v_offset + j] * dt
        # The plant (run_steps'): q ← q_ref + (q − q_ref)·decay, with q_ref the reference
        # sent D periods ago; decay 0 is the ideal plant, which takes it as it is.
        slot = k % delay if delay > 0 else 0
        for j in range(n):
            target = reference[q_offset + j]
            if delay > 0:
                target = in_flight[slot, j]
                in_flight[slot, j] = reference[q_offset + j]
            if decay == 0.0:
                q[q_offset + j] = target
            else:
                q[q_offset + j] = target + (q[q_offset + j] - target) * decay


@inline_jit
def _sns(
    ints: IntArray,
    floats: FloatArray,
    work: FloatArray,
    q: FloatArray,
    previous_velocity: FloatArray,
    box_position: FloatArray,
    dt: float,
    joint_velocity: FloatArray,
    outputs: FloatArray,
    saturated_by: IntArray,
    qp_floats: FloatArray,
    qp_ints: IntArray,
) -> bool:
    """The SNS step with the QP's signature (whose buffers it does not need)."""
    return bool(
        _dispatch.sns_step(
            ints,
            floats,
            work,
            q,
            previous_velocity,
            box_position,
            dt,
            joint_velocity,
            outputs,
            saturated_by,
        )
    )


@jit
def sns_steps(run: Any) -> None:
    """:func:`_steps` with the SNS step."""
    _steps(_sns, run)


@jit
def qp_steps(run: Any) -> None:
    """:func:`_steps` with the QP step."""
    _steps(_dispatch.qp_step, run)


def unsupported(stack: Stack, plant: Plant) -> str | None:
    """Why the loop cannot run ``stack`` (its tree, its tasks) on ``plant``, or None."""
    try:
        plant_model(plant, 1.0, 0)
    except InvalidInputError as exc:
        return f"the plant: {exc}"
    tree = stack.tree
    if tree.floating_base:
        return f"the tree {tree.name!r} has a floating base, which the loop does not integrate"
    kinds = {task.kind for task in stack.tasks}
    if dispatch_module(kinds) is not _dispatch:
        outside = sorted(kinds - set(_dispatch.KINDS))
        return f"the task kinds {outside} are registered outside pyclik and have no loop"
    for task in stack.tasks:
        if type(task).update not in (Task.update, FrameTask.update):
            return (
                f"task {task.name!r} moves with time by its own update(), which the loop "
                "does not sample"
            )
    for limit in stack.limits:
        if limit.moves_with_time:
            return (
                f"limit {limit.name!r} moves with time (obstacles), which the loop does not sample"
            )
    return None


@dataclass(frozen=True, eq=False)
class RecordedSteps:
    """Consecutive samples of a run, as it recorded them.

    Attributes:
        series: The samples, as :func:`~pyclik.sim.stack_run.simulate_stack` keeps them.
        outputs: Each step's outputs vector, (K, size), in the layout of
            :class:`~pyclik.stack.packing.OutputLayout` (the scales, λ², residuals and
            every task's error e of :attr:`CompiledStack.last
            <pyclik.stack.compiled.CompiledStack.last>`).
    """

    series: StackSeries
    outputs: FloatArray


@dataclass(eq=False)
class StackRunState:
    """One run of a batch: its stack's buffers, its state between chunks and its summary.

    Build it with :meth:`prepare`; :meth:`advance` runs the next rows.

    Attributes:
        label: The run's name.
        layout: What the run records.
        compiled: The stack, packed, with its buffers (:class:`CompiledStack`).
        rate_hz: Control rate [Hz].
        steps: Samples of the whole run.
        q: Measured configuration (n_q,), carried between chunks.
        reference: Commanded reference (n_q,).
        velocity: The last step's v (n_v,).
        decay: The plant's ``exp(−ω_b dt)`` (0: ideal).
        in_flight: The references on their way through the plant's delay (D, n).
        summary: The accumulators (:class:`Total`, :class:`PerChannel`, :class:`PerLevel`).
        done: Samples run so far.
    """

    label: str
    layout: StackLayout
    compiled: CompiledStack
    rate_hz: float
    steps: int
    q: FloatArray
    reference: FloatArray
    velocity: FloatArray
    decay: float
    in_flight: FloatArray
    summary: FloatArray
    done: int = 0

    @classmethod
    def prepare(
        cls,
        stack: Stack,
        q0: object,
        solver: str,
        plant: Plant,
        rate_hz: float,
        duration: float | None,
        label: str,
        q0_name: str = "q0",
    ) -> StackRunState:
        """Check a run and build its buffers, before any step.

        Raises:
            InvalidInputError: What :func:`~pyclik.sim.stack_run.simulate_stack` refuses of
                a compiled run (a start :meth:`~pyclik.stack.stack.Stack.check_start`
                refuses among it); what :func:`unsupported` names.
        """
        tree = stack.tree
        solver = as_choice(f"{label}: solver", solver, COMPILED_SOLVERS)
        rate_hz = as_positive(f"{label}: rate_hz [Hz]", rate_hz)
        reason = unsupported(stack, plant)
        if reason is not None:
            raise InvalidInputError(f"{label}: {reason}; run it with simulate_stack")
        q_start = tree.check_configuration(tree.neutral() if q0 is None else q0, q0_name)
        try:
            stack.check_start(Configuration(tree, q_start))
        except InvalidInputError as exc:
            raise InvalidInputError(f"{label}: {exc}") from None
        time = sample_times(run_duration(stack, duration, label), rate_hz, 0, label)
        dt = 1.0 / rate_hz
        decay, delay = plant_model(plant, dt, 0)
        layout = StackLayout.of(stack, solver)
        compiled = CompiledStack(stack, solver)
        return cls(
            label=label,
            layout=layout,
            compiled=compiled,
            rate_hz=rate_hz,
            steps=time.shape[0],
            q=q_start.copy(),
            reference=q_start.copy(),
            velocity=np.zeros(tree.n_v),
            decay=decay,
            in_flight=np.tile(q_start[tree.n_q - tree.joint_count :], (delay, 1)),
            summary=fresh_summary(len(layout.channels), layout.levels),
        )

    @property
    def failed(self) -> bool:
        """Whether a step failed, which ended the run."""
        return bool(self.summary[Total.STATUS] != Status.RAN)

    def failure(self) -> str | None:
        """Why the run ended early, one line naming the run; None if it did not."""
        reason = self.failed_step()
        return None if reason is None else f"{self.label}: {reason}"

    def failed_step(self) -> str | None:
        """What stopped the run, its tree, time and q (:meth:`failure` without the label)."""
        status = Status(int(self.summary[Total.STATUS]))
        if status is Status.RAN:
            return None
        t = self.summary[Total.FAILED_STEP] / self.rate_hz
        tree = self.layout.stack.tree
        if status is Status.NON_FINITE:
            what = "the compiled stack step gave a non-finite joint velocity"
        else:
            found = QpStatus(int(self.compiled._qp_ints[QpInt.STATUS]))
            what = f"the compiled QP step found no optimal solution ({found.name})"
        return f"{tree.name}: {what} at t = {t:g} s, q = {self.q.tolist()}"

    def advance(self, count: int, record: bool, poses: bool = True) -> RecordedSteps | None:
        """Run the next ``count`` samples (fewer at the end); what they were if ``record``.

        Nothing runs after a failed step: the samples then end at the one before it.
        ``poses``: with ``record``, the frame tasks' poses and the centre of mass too
        (forward kinematics per sample, in Python, after the loop); without, the series'
        poses and centre of mass are (K, 0).
        """
        first = self.done
        count = max(0, min(count, self.steps - first)) if not self.failed else 0
        tree = self.layout.stack.tree
        kept = count if record else 1
        time = chunk_times(first, count, self.rate_hz)
        positions = np.zeros((kept, tree.n_q))
        references = np.zeros((kept, tree.n_q))
        velocities = np.zeros((kept, tree.n_v))
        errors = np.zeros((kept, len(self.layout.channels)))
        outputs = np.zeros((kept, self.compiled.packed.outputs.size))
        slots, schedule = self._schedule(time)
        compiled = self.compiled
        packed = compiled.packed
        steps = qp_steps if compiled.solver == SolverKind.QP else sns_steps
        before = int(self.summary[Total.SAMPLES])
        steps(
            (
                packed.ints,
                packed.floats,
                packed.work,
                compiled._outputs,
                compiled._saturated_by,
                compiled._qp_floats,
                compiled._qp_ints,
                self.q,
                self.reference,
                self.velocity,
                self.decay,
                self.in_flight,
                slots,
                schedule,
                np.array(self.layout.channel_rows, dtype=np.int64).reshape(-1, 2),
                divergence_speeds(tree.velocity_limits),
                1.0 / self.rate_hz,
                first,
                self.steps,
                tenth(self.steps),
                self.summary,
                record,
                positions,
                references,
                velocities,
                errors,
                outputs,
            )
        )
        ran = int(self.summary[Total.SAMPLES]) - before
        self.done += ran
        if not record:
            return None
        layout = self.compiled.packed.outputs
        levels = layout.levels if self.layout.has_scales else 0
        series = StackSeries(
            time=time[:ran],
            positions=positions[:ran],
            references=references[:ran],
            velocities=velocities[:ran],
            errors=errors[:ran],
            scales=outputs[:ran, :levels],
            residuals=outputs[:ran, layout.residuals],
            poses=self.layout.poses(time[:ran], positions[:ran]) if poses else np.zeros((ran, 0)),
            com=self.layout.centres_of_mass(positions[:ran]) if poses else np.zeros((ran, 0)),
        )
        return RecordedSteps(series, outputs[:ran])

    def _schedule(self, times: FloatArray) -> tuple[IntArray, FloatArray]:
        """The targets of the tasks that follow a trajectory at ``times``: slots, (K, slots).

        A frame task's target is its pose ``[R p; 0 1]`` flattened, then its feed-forward,
        as :meth:`FrameTask.update <pyclik.tasks.frame.FrameTask.update>` sets them.
        """
        packed = self.compiled.packed
        slots: list[IntArray] = []
        blocks: list[FloatArray] = []
        for t, task in enumerate(packed.stack.tasks):
            if not isinstance(task, FrameTask) or task.trajectory is None:
                continue
            samples = task.trajectory.sample_many(times)
            poses = np.zeros((times.shape[0], 4, 4))
            poses[:, :3, :3] = samples.rotations
            poses[:, :3, 3] = samples.positions
            poses[:, 3, 3] = 1.0
            feed_forward = pose_rows(samples.twists.T, task.mode).T
            blocks.append(np.hstack([poses.reshape(times.shape[0], 16), feed_forward]))
            slots.append(packed.task_slots(t))
        if not blocks:
            return np.zeros(0, dtype=np.int64), np.zeros((times.shape[0], 0))
        return np.concatenate(slots), np.hstack(blocks)

    def stack_summary(self) -> StackSummary:
        """The accumulators as :class:`~pyclik.sim.stack_run.StackSummary`."""
        channels, levels = len(self.layout.channels), self.layout.levels
        summary = self.summary
        per_channel = summary[TOTALS : TOTALS + PER_CHANNEL * channels].reshape(
            channels, PER_CHANNEL
        )
        per_level = summary[TOTALS + PER_CHANNEL * channels :].reshape(levels, PER_LEVEL)
        rate = self.rate_hz
        has_scales = self.layout.has_scales
        return StackSummary(
            samples=int(summary[Total.SAMPLES]),
            error_max=tuple(float(e) for e in per_channel[:, PerChannel.MAX]),
            error_max_time=tuple(float(k / rate) for k in per_channel[:, PerChannel.MAX_STEP]),
            error_sum_sq=tuple(float(s) for s in per_channel[:, PerChannel.SUM_SQ]),
            early_error=tuple(float(e) for e in per_channel[:, PerChannel.EARLY]),
            late_error=tuple(float(e) for e in per_channel[:, PerChannel.LATE]),
            scale_min=tuple(float(s) for s in per_level[:, PerLevel.SCALE_MIN])
            if has_scales
            else (),
            scale_min_time=tuple(float(k / rate) for k in per_level[:, PerLevel.SCALE_MIN_STEP])
            if has_scales
            else (),
            residual_max=tuple(float(r) for r in per_level[:, PerLevel.RESIDUAL_MAX]),
            max_joint_speed=float(summary[Total.MAX_JOINT_SPEED]),
            speed_ratio_max=float(summary[Total.SPEED_RATIO_MAX]),
            limit_violation_samples=int(summary[Total.LIMIT_VIOLATION_SAMPLES]),
            worst_limit_excess=float(summary[Total.WORST_LIMIT_EXCESS]),
            velocity_violation_samples=int(summary[Total.VELOCITY_VIOLATION_SAMPLES]),
            # The accumulators keep no configuration at a channel's largest error, where
            # StackSummary.of asks which limits bound: a run a limit held is not told apart.
            error_max_held_by=("",) * channels,
            late_error_held_by=("",) * channels,
            worst_limit=self._worst_limit(),
        )

    def _worst_limit(self) -> str:
        """:attr:`StackSummary.worst_limit` of the run so far, from its summary."""
        summary = self.summary
        if not summary[Total.WORST_LIMIT_EXCESS] > LIMIT_TOLERANCE:
            return ""
        return limit_passed(
            self.layout.judged,
            int(summary[Total.WORST_LIMIT_JOINT]),
            summary[Total.WORST_LIMIT_BELOW] == 1.0,
            float(summary[Total.WORST_LIMIT_STEP] / self.rate_hz),
        )

    def final_errors(self) -> FloatArray:
        """Each channel's error at the last sample run, (C,)."""
        channels = len(self.layout.channels)
        per_channel = self.summary[TOTALS : TOTALS + PER_CHANNEL * channels]
        result: FloatArray = per_channel.reshape(channels, PER_CHANNEL)[:, PerChannel.FINAL]
        return result.copy()

    def verdict(self) -> RunVerdict:
        """:meth:`StackSummary.verdict`, or diverged with the failed step's reason."""
        failure = self.failure()
        if failure is not None:
            return RunVerdict(Verdict.DIVERGED, (failure,))
        return self.stack_summary().verdict(self.layout)


@dataclass(frozen=True, eq=False)
class StackBatchResult:
    """The runs of :func:`simulate_stack_batch`, by index.

    Attributes:
        states: Each run's final state and accumulators.
        recorded: Each run's samples, with ``record``; else None.
    """

    states: tuple[StackRunState, ...]
    recorded: tuple[RecordedSteps, ...] | None

    @property
    def runs(self) -> int:
        """The number of runs."""
        return len(self.states)

    def summary(self, i: int) -> StackSummary:
        """Run ``i``'s summary over the samples it ran."""
        return self.states[i].stack_summary()

    def verdict(self, i: int) -> RunVerdict:
        """Run ``i``'s verdict (:meth:`StackRunState.verdict`)."""
        return self.states[i].verdict()

    def failure(self, i: int) -> str | None:
        """Why run ``i`` ended early (a step failed), None if it ran to its end."""
        return self.states[i].failure()

    def final_errors(self, i: int) -> FloatArray:
        """Run ``i``'s error channels at its last sample, (C,)."""
        return self.states[i].final_errors()

    def run(self, i: int) -> StackRun:
        """Run ``i`` as :func:`~pyclik.sim.stack_run.simulate_stack` returns it.

        Raises:
            InvalidInputError: The batch was run without ``record=True``.
        """
        state = self.states[i]
        return StackRun(
            state.label, state.layout, self.steps(i).series, state.stack_summary(), 1, state.rate_hz
        )

    def steps(self, i: int) -> RecordedSteps:
        """Run ``i``'s samples and each step's outputs.

        Raises:
            InvalidInputError: The batch was run without ``record=True``.
        """
        if self.recorded is None:
            raise InvalidInputError(
                "simulate_stack_batch: the series were not kept; run it with record=True"
            )
        return self.recorded[i]


def simulate_stack_batch(
    stacks: Sequence[Stack],
    q0: Sequence[object] | None = None,
    *,
    solver: str | Sequence[str] = SolverKind.SNS,
    plants: Plant | Sequence[Plant] | None = None,
    rate_hz: float | Sequence[float] = DEFAULT_RATE_HZ,
    duration: float | Sequence[float] | None = None,
    record: bool = False,
    record_poses: bool = True,
    labels: Sequence[str] | None = None,
) -> StackBatchResult:
    """Run every stack of ``stacks`` on its tree, as :func:`simulate_stack` runs one.

    Args:
        stacks: One stack per run (their trees may differ); one stack may serve several
            runs, each of which packs its own buffers.
        q0: Each run's start (n_q,), default each tree's neutral configuration.
        solver: ``"sns"`` or ``"qp"``, one for all runs or one per run.
        plants: :class:`~pyclik.sim.plants.IdealPlant` (default) or
            :class:`~pyclik.sim.plants.FirstOrderServoPlant`, either behind a
            :class:`~pyclik.sim.plants.DelayedPlant` or not; one for all or one per run.
        rate_hz: Control rate [Hz], one for all runs or one per run.
        duration: Simulated time [s], one for all runs or one per run; default each
            stack's longest trajectory.
        record: Keep every run's samples, for :meth:`StackBatchResult.run`.
        record_poses: With ``record``, keep the frame tasks' poses and the centre of mass
            too (forward kinematics of every sample, in Python); False leaves them out,
            (K, 0).
        labels: Each run's name, default ``run0, run1, …``.

    Raises:
        InvalidInputError: No stacks, sequences of the wrong length, or what
            :meth:`StackRunState.prepare` refuses of a run (the message names it); nothing
            ran.
    """
    count = len(stacks)
    if count == 0:
        raise InvalidInputError("simulate_stack_batch: expected at least one stack, got none")
    starts: list[object] = [None] * count if q0 is None else list(q0)
    if len(starts) != count:
        raise InvalidInputError(f"q0: expected one per run ({count}), got {len(starts)}")
    names = list(labels) if labels is not None else [f"run{i}" for i in range(count)]
    if len(names) != count:
        raise InvalidInputError(f"labels: expected one per run ({count}), got {len(names)}")
    states = tuple(
        StackRunState.prepare(stack, start, kind, plant, rate, length, label, f"q0[{i}]")
        for i, (stack, start, kind, plant, rate, length, label) in enumerate(
            zip(
                stacks,
                starts,
                per_run("solver", solver, count),
                per_run("plants", IdealPlant() if plants is None else plants, count),
                per_run("rate_hz", rate_hz, count),
                per_run("duration", duration, count),
                names,
                strict=True,
            )
        )
    )
    recorded: list[RecordedSteps | None] = [None] * count

    def run_one(i: int) -> None:
        recorded[i] = states[i].advance(states[i].steps, record, record_poses)

    spread_over_threads(count, run_one)
    kept = tuple(part for part in recorded if part is not None) if record else None
    return StackBatchResult(states, kept)
