"""Batch simulation: many independent closed-loop runs advanced together, compiled.

Each run has its own controller (solver, K_p, λ², β, chain), start configuration, plant and
trajectory; all share the control rate and the number of steps. The runs are spread over
the CPU cores (one thread per core, each running one compiled run at a time, or for large
batches a compiled ``prange`` loop, :data:`KERNEL_MIN_RUNS`) and each
follows exactly the loop of :func:`pyclik.sim.simulation.simulate` through
:func:`pyclik.control.compiled.clik_step` (or, for ``solver="sns"`` or ``"qp"``,
:func:`pyclik.control.compiled.hard_clik_step`, given the last period's θ̇ for its box,
taken at the reference), so a run's result does not depend on the batch it is in. Metrics
are accumulated on the fly; the full time series are kept only when asked for
(``record=True``), since 10,000 runs of 1,001 steps would need gigabytes.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numba
import numpy as np
from numba import prange

from pyclik._jit import jit, parallel_jit
from pyclik.control.compiled import (
    DIAGNOSTICS_SIZE,
    HARD_HEAD,
    MAX_LEVELS,
    Diagnostic,
    Hard,
    HardSolver,
    clik_step,
    copy_vector,
    forward_kinematics,
    geometric_jacobian,
    hard_clik_step,
    pack_hard_settings,
    pack_settings,
)
from pyclik.control.controller import ClikController
from pyclik.control.objectives import Manipulability
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.robot.chain import SerialChain
from pyclik.sim.checks import issue, merge_runs, preflight
from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant, IdealPlant, Plant
from pyclik.sim.simulation import (
    DEFAULT_RATE_HZ,
    LIMIT_TOLERANCE,
    SimulationResult,
    named_scales,
    scaled_levels,
)
from pyclik.sim.verdict import Evidence, RunVerdict, Verdict, divergence_speeds, judge, tenth
from pyclik.trajectory.pose import PoseTrajectory
from pyclik.trajectory.sampling import check_reachable, sample_times, series_bytes
from pyclik.typing import FloatArray


class Summary(IntEnum):
    """Layout of a run's accumulators in the kernel (:func:`fresh_summary`)."""

    POSITION_ERROR_MAX = 0
    POSITION_ERROR_SUM_SQ = 1
    ANGLE_ERROR_MAX = 2
    ANGLE_ERROR_SUM_SQ = 3
    MANIPULABILITY_MIN = 4
    MANIPULABILITY_SUM = 5
    MAX_JOINT_SPEED = 6
    LIMIT_VIOLATION_SAMPLES = 7
    WORST_LIMIT_EXCESS = 8
    VELOCITY_VIOLATION_SAMPLES = 9
    DIVERGED_AT = 10
    EARLY_DISTANCE = 11
    LATE_DISTANCE = 12
    SPEED_RATIO_MAX = 13
    WORST_STEP = 14
    WORST_SPEED_EXCESS = 15
    WORST_ACCELERATION_EXCESS = 16
    WORST_EXCESS_GROWTH = 17
    SCALED_STEPS = 18
    DROPPED_STEPS = 19
    LAST_SCALED_STEP = 20
    FINAL_POSITION_ERROR = 21
    FINAL_ANGLE_ERROR = 22
    DAMPED_STEPS = 23
    LAST_DAMPED_STEP = 24
    LATE_ANGLE = 25
    WORST_INSIDE_ACCELERATION_EXCESS = 26
    LEVEL_SCALE_MIN = 27
    """The smallest scale of each SNS priority level: MAX_LEVELS entries, 1 past the levels."""


_SUMMARY_SIZE = Summary.LEVEL_SCALE_MIN + MAX_LEVELS

_SOFT = float(HardSolver.NONE)
""":attr:`Hard.SOLVER` of a soft solver, as the float the kernel compares it with."""

# numba.config sets its attributes at import, unknown to its type stubs.
BATCH_THREADS: int = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
"""Threads :func:`simulate_batch` runs on: one per CPU core, or ``NUMBA_NUM_THREADS``."""

KERNEL_MIN_RUNS = 5_000
"""Runs from which :func:`simulate_batch` goes through its compiled ``prange`` kernel.

The kernel runs a batch a few percent faster than the threads, but its first call compiles
the step again (seconds of CPU, then cached on disk), which a batch of about this size
takes to win back. So the batches of ``pyclik reproduce`` and ``pyclik tune`` (at most 500
runs, tuning's chunks), of the stress suite and of the tests stay below and never compile
it, and the throughput benchmarks (10,000) use it. The measurements are in
docs/design/measured-choices.md.
"""


def fresh_summary(runs: int) -> FloatArray:
    """Accumulators of ``runs`` runs before their first step, (runs, :class:`Summary`'s size)."""
    summary = np.zeros((runs, _SUMMARY_SIZE))
    summary[:, Summary.MANIPULABILITY_MIN] = np.inf
    summary[:, Summary.DIVERGED_AT] = -1.0
    summary[:, Summary.LEVEL_SCALE_MIN :] = 1.0
    summary[:, Summary.WORST_SPEED_EXCESS] = -np.inf
    summary[:, Summary.WORST_ACCELERATION_EXCESS] = -np.inf
    summary[:, Summary.WORST_EXCESS_GROWTH] = -np.inf
    summary[:, Summary.LAST_SCALED_STEP] = -1.0
    summary[:, Summary.LAST_DAMPED_STEP] = -1.0
    summary[:, Summary.WORST_INSIDE_ACCELERATION_EXCESS] = -np.inf
    return summary


@jit
def run_steps(
    placements: FloatArray,
    axes: FloatArray,
    tool: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    speed_limits: FloatArray,
    divergence: FloatArray,
    settings: FloatArray,
    hard: FloatArray,
    q: FloatArray,
    reference: FloatArray,
    velocity: FloatArray,
    decay: float,
    in_flight: FloatArray,
    positions: FloatArray,
    rotations: FloatArray,
    twists: FloatArray,
    eulers: FloatArray,
    dt: float,
    first: int,
    steps: int,
    edge: int,
    summary: FloatArray,
    worst_q: FloatArray,
    record: bool,
    recorded_q: FloatArray,
    recorded_reference: FloatArray,
    recorded_velocity: FloatArray,
    recorded_diagnostics: FloatArray,
) -> None:
    """The loop of ``simulate`` over steps ``first …`` of a run of ``steps``, in place.

    The run's state, θ (``q``), the reference and the last θ̇ (``velocity``), is carried in
    and out, so that a long run goes chunk by chunk (``positions`` and the other desired
    series hold the chunk's samples, and so do the ``recorded_*`` series); ``summary``
    accumulates :class:`Summary` over the chunks (start from :func:`fresh_summary`).
    ``divergence`` holds each joint's divergence speed [rad/s], ``edge`` the samples in a
    tenth of the run (:mod:`pyclik.sim.verdict`); ``worst_q`` gets θ at the sample of the
    largest position error, where the verdict looks for a singularity.

    The plant (:func:`plant_model`): the reference reaches a first-order servo of decay
    ``exp(−ω_b dt)`` (0: the ideal plant) after ``D`` periods, ``in_flight`` (D, n) holding
    the references on their way (the start before the first D have arrived), carried in
    and out like the state: the one sent at step k sits in row ``k mod D``.
    """
    n = q.shape[0]
    previous = np.zeros(n)
    # The reference at this sample, before the step integrates it: with θ, what the limits
    # are checked on (a lagging plant's θ trails it; with the ideal plant the two are one).
    commanded = np.empty(n)
    diagnostics = np.empty(DIAGNOSTICS_SIZE)
    # A hard solver ("sns" or "qp") takes the fused step with the box; the QP's levels all
    # report scale 1, so the counts of scaled levels below are SNS's alone.
    sns = hard[Hard.SOLVER] != _SOFT
    levels = int(hard[Hard.LEVELS])
    scales = np.empty(MAX_LEVELS + 1)
    saturated_by = np.empty(n, dtype=np.int64)
    acceleration_limits = hard[HARD_HEAD:]
    # Each joint's excess over its position limits at the previous sample of this chunk.
    last_excess = np.zeros(n)
    # Whether every joint was inside its limits at the previous sample. A run starts at
    # rest, a state the box could have produced wherever q is inside; a later chunk does
    # not see the sample before its first, whose step it leaves out.
    was_inside = first == 0
    for c in range(positions.shape[0]):
        k = first + c
        copy_vector(reference, commanded)
        if record:
            copy_vector(q, recorded_q[c])
            copy_vector(reference, recorded_reference[c])
        copy_vector(velocity, previous)
        if sns:
            finite = hard_clik_step(
                placements,
                axes,
                tool,
                settings,
                hard,
                lower,
                upper,
                speed_limits,
                q,
                # The box at the commanded reference, which a lagging plant's q trails: the
                # reference, not q, is what must stay inside the limits.
                reference,
                positions[c],
                rotations[c],
                twists[c],
                eulers[c],
                previous,
                reference,
                dt,
                # A bool, not Literal[True]: the type a caller from Python passes.
                np.bool_(True),  # type: ignore[arg-type]
                velocity,
                diagnostics,
                scales,
                saturated_by,
            )
        else:
            finite = clik_step(
                placements,
                axes,
                tool,
                settings,
                q,
                positions[c],
                rotations[c],
                twists[c],
                eulers[c],
                reference,
                dt,
                velocity,
                diagnostics,
            )
        if not finite:
            first = summary[Summary.DIVERGED_AT]
            summary[:] = np.nan
            summary[Summary.DIVERGED_AT] = k if first < 0.0 else first
            return
        if record:
            copy_vector(velocity, recorded_velocity[c])
            copy_vector(diagnostics, recorded_diagnostics[c])
        if sns:
            for level in range(levels):
                column = Summary.LEVEL_SCALE_MIN + level
                summary[column] = min(summary[column], scales[level])
        error_sq = 0.0
        angle_sq = 0.0
        for a in range(3):
            error_sq += diagnostics[Diagnostic.POSITION_ERROR + a] ** 2
            angle_sq += diagnostics[Diagnostic.ORIENTATION_ERROR + a] ** 2
        # The paper's normalised position error sqrt(Σ(p_d − p)²/3) (Section V-A).
        position_error = math.sqrt(error_sq / 3.0)
        if k == 0 or position_error > summary[Summary.POSITION_ERROR_MAX]:
            summary[Summary.POSITION_ERROR_MAX] = position_error
            summary[Summary.WORST_STEP] = k
            copy_vector(q, worst_q)
        distance = math.sqrt(error_sq)
        if k < edge:
            summary[Summary.EARLY_DISTANCE] = max(summary[Summary.EARLY_DISTANCE], distance)
        if k >= steps - edge:
            summary[Summary.LATE_DISTANCE] = max(summary[Summary.LATE_DISTANCE], distance)
        summary[Summary.POSITION_ERROR_SUM_SQ] += position_error * position_error
        summary[Summary.ANGLE_ERROR_MAX] = max(
            summary[Summary.ANGLE_ERROR_MAX], math.sqrt(angle_sq)
        )
        summary[Summary.ANGLE_ERROR_SUM_SQ] += angle_sq
        summary[Summary.FINAL_POSITION_ERROR] = position_error
        summary[Summary.FINAL_ANGLE_ERROR] = math.sqrt(angle_sq)
        if k >= steps - edge:
            summary[Summary.LATE_ANGLE] = max(summary[Summary.LATE_ANGLE], math.sqrt(angle_sq))
        if sns:
            smallest = 1.0
            for level in range(levels):
                smallest = min(smallest, scales[level])
            if smallest < 1.0:
                summary[Summary.SCALED_STEPS] += 1.0
                summary[Summary.LAST_SCALED_STEP] = k
            summary[Summary.DROPPED_STEPS] += 1.0 if smallest == 0.0 else 0.0
            if diagnostics[Diagnostic.TASK_DAMPING_SQ] > 0.0:
                summary[Summary.DAMPED_STEPS] += 1.0
                summary[Summary.LAST_DAMPED_STEP] = k
        w = diagnostics[Diagnostic.MANIPULABILITY]
        summary[Summary.MANIPULABILITY_MIN] = min(summary[Summary.MANIPULABILITY_MIN], w)
        summary[Summary.MANIPULABILITY_SUM] += w
        past_limit = False
        too_fast = False
        inside = True
        for j in range(n):
            inside &= lower[j] <= q[j] <= upper[j] and lower[j] <= commanded[j] <= upper[j]
        for j in range(n):
            excess = max(
                lower[j] - q[j],
                q[j] - upper[j],
                lower[j] - commanded[j],
                commanded[j] - upper[j],
                0.0,
            )
            summary[Summary.WORST_LIMIT_EXCESS] = max(summary[Summary.WORST_LIMIT_EXCESS], excess)
            # Growth is compared within a chunk only: the first sample of a chunk has no
            # previous one here (a run of simulate_batch is one chunk).
            if c > 0:
                summary[Summary.WORST_EXCESS_GROWTH] = max(
                    summary[Summary.WORST_EXCESS_GROWTH], excess - last_excess[j]
                )
            last_excess[j] = excess
            past_limit |= excess > LIMIT_TOLERANCE
            speed = abs(velocity[j])
            summary[Summary.MAX_JOINT_SPEED] = max(summary[Summary.MAX_JOINT_SPEED], speed)
            too_fast |= speed - speed_limits[j] > 0.0
            summary[Summary.WORST_SPEED_EXCESS] = max(
                summary[Summary.WORST_SPEED_EXCESS], speed - speed_limits[j]
            )
            if math.isfinite(acceleration_limits[j]):
                # The commanded acceleration by finite differences, from rest at k = 0.
                acceleration = abs(velocity[j] - previous[j]) / dt
                summary[Summary.WORST_ACCELERATION_EXCESS] = max(
                    summary[Summary.WORST_ACCELERATION_EXCESS],
                    acceleration - acceleration_limits[j],
                )
                if inside and was_inside:
                    summary[Summary.WORST_INSIDE_ACCELERATION_EXCESS] = max(
                        summary[Summary.WORST_INSIDE_ACCELERATION_EXCESS],
                        acceleration - acceleration_limits[j],
                    )
            ratio = speed / divergence[j]
            summary[Summary.SPEED_RATIO_MAX] = max(summary[Summary.SPEED_RATIO_MAX], ratio)
            if ratio > 1.0 and summary[Summary.DIVERGED_AT] < 0.0:
                summary[Summary.DIVERGED_AT] = k
        was_inside = inside
        summary[Summary.LIMIT_VIOLATION_SAMPLES] += 1.0 if past_limit else 0.0
        summary[Summary.VELOCITY_VIOLATION_SAMPLES] += 1.0 if too_fast else 0.0
        # The plant: q ← q_ref + (q − q_ref)·exp(−ω_b dt), with q_ref the reference sent
        # D periods ago; decay 0 is the ideal plant.
        delay = in_flight.shape[0]
        slot = k % delay if delay > 0 else 0
        for j in range(n):
            target = reference[j]
            if delay > 0:
                target = in_flight[slot, j]
                in_flight[slot, j] = reference[j]
            q[j] = target + (q[j] - target) * decay


def _run_arguments(
    i: int | np.int64,
    placements: FloatArray,
    axes: FloatArray,
    tool: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    speed_limits: FloatArray,
    divergence: FloatArray,
    chain_index: np.ndarray,
    settings: FloatArray,
    hard: FloatArray,
    q0: FloatArray,
    decay: FloatArray,
    delay: np.ndarray,
    trajectory_index: np.ndarray,
    positions: FloatArray,
    rotations: FloatArray,
    twists: FloatArray,
    eulers: FloatArray,
    dt: float,
    edge: int,
    summary: FloatArray,
    worst_q: FloatArray,
    record: bool,
    recorded_q: FloatArray,
    recorded_reference: FloatArray,
    recorded_velocity: FloatArray,
    recorded_diagnostics: FloatArray,
) -> tuple[Any, ...]:
    """The arguments of :func:`run_steps` for run ``i`` of a batch, in its order.

    Plain Python for the thread path, which then calls the ``run_steps`` the streamed run
    compiles too, and compiled into the ``prange`` kernel (:data:`_compiled_run_arguments`):
    one list of the 29 arguments for both. ``first`` is an int64 on both paths, as the
    streamed run passes it, so that all three share one machine code of ``run_steps``.
    """
    c = chain_index[i]
    t = trajectory_index[i]
    # Without recording, the series arrays hold one unused row.
    r = i if record else np.int64(0)
    start = q0[i]
    in_flight = np.empty((delay[i], start.shape[0]))
    for row in range(delay[i]):
        in_flight[row] = start
    return (
        placements[c],
        axes[c],
        tool[c],
        lower[c],
        upper[c],
        speed_limits[c],
        divergence[c],
        settings[i],
        hard[i],
        start.copy(),
        start.copy(),
        np.zeros(start.shape[0]),
        decay[i],
        in_flight,
        positions[t],
        rotations[t],
        twists[t],
        eulers[t],
        dt,
        np.int64(0),
        positions.shape[1],
        edge,
        summary[i],
        worst_q[i],
        record,
        recorded_q[r],
        recorded_reference[r],
        recorded_velocity[r],
        recorded_diagnostics[r],
    )


_compiled_run_arguments = jit(_run_arguments)


@parallel_jit
def _run_batch_kernel(runs: int, *batch: Any) -> None:
    """Every run through :func:`run_steps`, spread over the cores by numba's ``prange``.

    ``batch``: the arguments of :func:`_run_arguments` after the run's index.

    Inside this kernel numba optimises the whole step again (the first time, cached on disk
    afterwards) and runs it faster than the thread path, most likely as it
    marks the arrays of a parallel loop as not aliasing one another (see
    :data:`KERNEL_MIN_RUNS`).
    """
    for run in prange(runs):
        # prange counts in uint64; uint64 mixed with int64 would type as float64.
        run_steps(*_compiled_run_arguments(np.int64(run), *batch))


def _run_batch(runs: int, batch: tuple[Any, ...], kernel_min_runs: int) -> None:
    """Every run of ``batch`` (the arguments of :func:`_run_arguments` after ``i``), in place.

    From ``kernel_min_runs`` runs on, the compiled :func:`_run_batch_kernel`; below, the
    threads: ``run_steps`` releases the GIL, so :data:`BATCH_THREADS` threads compute in
    parallel and only take turns to pass each run's arguments (a few µs against
    milliseconds of steps), and they call the ``run_steps`` the streamed run compiles too,
    so a small batch adds nothing to the first run's compile. Each thread takes the next
    run when it finishes one, so a batch of slow SNS runs and fast pinv runs keeps both
    cores busy to its end.
    """
    if runs >= kernel_min_runs:
        _run_batch_kernel(runs, *batch)
        return
    spread_over_threads(runs, lambda i: run_steps(*_run_arguments(i, *batch)))


def spread_over_threads(runs: int, run_one: Callable[[int], None]) -> None:
    """``run_one(i)`` for every ``i < runs`` on :data:`BATCH_THREADS` threads.

    ``run_one`` is to spend its time in a compiled kernel that releases the GIL. Each
    thread takes the next run when it finishes one, so a batch of slow and fast runs keeps
    every core busy to its end; an error in one run stops the others after their current
    run and is raised here.
    """
    following = iter(range(runs))
    handing_out = threading.Lock()
    stop = threading.Event()

    def work() -> None:
        while not stop.is_set():
            with handing_out:
                i = next(following, None)
            if i is None:
                return
            run_one(i)

    threads = min(BATCH_THREADS, runs)
    if threads == 1:
        work()
        return
    with ThreadPoolExecutor(threads, thread_name_prefix="pyclik-batch") as pool:
        workers = [pool.submit(work) for _ in range(threads)]
        try:
            for worker in workers:
                worker.result()
        finally:
            # On an error or Ctrl-C here, the other threads end after their current run.
            stop.set()


@jit
def _jacobians(
    placements: FloatArray, axes: FloatArray, tool: FloatArray, configurations: FloatArray
) -> FloatArray:
    """Geometric Jacobian at each row of ``configurations`` [rad], (K, 6, n)."""
    steps, n = configurations.shape
    result = np.empty((steps, 6, n))
    frames = np.empty((n + 1, 3, 4))
    for k in range(steps):
        forward_kinematics(placements, axes, tool, configurations[k], frames)
        geometric_jacobian(frames, axes, result[k])
    return result


@dataclass(frozen=True, eq=False)
class BatchMetrics:
    """The :class:`~pyclik.sim.simulation.Metrics` of every run of a batch, one array each.

    A run whose θ̇ became non-finite has NaN in every float field and −1 in the counts.
    Euler-angle errors and singular values are not accumulated on the fly; record the
    batch for those.

    Attributes:
        position_error_max: Max normalised position error [m], (N,).
        position_error_rms: RMS normalised position error [m], (N,).
        angle_error_max: Max geodesic angle error [rad], (N,).
        angle_error_rms: RMS geodesic angle error [rad], (N,).
        manipulability_min: Smallest manipulability, (N,).
        manipulability_mean: Mean manipulability, (N,).
        max_joint_speed: Largest |θ̇| [rad/s], (N,).
        limit_violation_samples: Samples with a joint, measured or commanded (its
            reference), past a position limit, (N,).
        worst_limit_excess: Largest excess of θ or its reference over a position limit
            [rad], (N,).
        velocity_violation_samples: Samples with |θ̇| above a velocity limit, (N,).
        diverged_at: Step at which the run diverged (:mod:`pyclik.sim.verdict`): θ̇
            non-finite or above the divergence speed, or, for an error that grew, the first
            step of the last tenth; −1 for none, (N,).
        task_scale_min: Smallest scale ``solver="sns"`` gave a task (1 for the other
            solvers), (N,).
        task_scales: Smallest scale ``solver="sns"`` gave each priority level, in
            priority order, 1 past a run's levels and for the other solvers,
            (N, :data:`~pyclik.control.compiled.MAX_LEVELS`).
        worst_speed_excess: Largest ``|θ̇_j| − v_max,j`` over steps and joints [rad/s],
            negative when every limit is kept with room, (N,).
        worst_acceleration_excess: Largest ``|θ̇_k,j − θ̇_k−1,j|/dt − a_max,j`` over steps
            and the joints with an acceleration limit (θ̇_−1 = 0) [rad/s²]; −inf with none,
            (N,).
        worst_excess_growth: Largest growth from one sample to the next of a joint's excess
            over its position limits [rad]: ≤ 0 where a joint outside only moves back, (N,).
        worst_inside_acceleration_excess: As ``worst_acceleration_excess``, over the steps
            computed with every joint inside its position limits at that sample and at the
            one before (from the start for a start inside, at rest): the steps from which
            the box never has to let the acceleration yield (:mod:`pyclik.control.bounds`);
            −inf with none, (N,).
        scaled_steps: Steps with a level scaled below 1 (``"sns"``), (N,).
        dropped_steps: Steps with a level dropped, scale 0 (``"sns"``), (N,).
        last_scaled_step: Last step with a level scaled below 1, −1 for none, (N,).
        damped_steps: Steps where SNS damped a task level (λ² > 0, near a singularity of
            that level), (N,).
        last_damped_step: Last such step, −1 for none, (N,).
        final_position_error: Normalised position error at the last sample [m], (N,).
        final_angle_error: Geodesic angle error at the last sample [rad], (N,).
        late_distance_max: Largest ``‖p_d − p‖`` over the last tenth of the samples [m],
            (N,).
        late_angle_max: Largest geodesic angle error over the last tenth [rad], (N,).
    """

    position_error_max: FloatArray
    position_error_rms: FloatArray
    angle_error_max: FloatArray
    angle_error_rms: FloatArray
    manipulability_min: FloatArray
    manipulability_mean: FloatArray
    max_joint_speed: FloatArray
    limit_violation_samples: np.ndarray
    worst_limit_excess: FloatArray
    velocity_violation_samples: np.ndarray
    diverged_at: np.ndarray
    task_scale_min: FloatArray
    worst_speed_excess: FloatArray
    worst_acceleration_excess: FloatArray
    worst_excess_growth: FloatArray
    scaled_steps: np.ndarray
    dropped_steps: np.ndarray
    last_scaled_step: np.ndarray
    final_position_error: FloatArray
    final_angle_error: FloatArray
    worst_inside_acceleration_excess: FloatArray
    damped_steps: np.ndarray
    last_damped_step: np.ndarray
    late_distance_max: FloatArray
    late_angle_max: FloatArray
    task_scales: FloatArray

    @classmethod
    def from_summary(
        cls, summary: FloatArray, steps: int, verdicts: Sequence[RunVerdict]
    ) -> BatchMetrics:
        """Metrics from the kernel's per-run accumulators over ``steps`` samples."""
        grew = np.array([v.verdict is Verdict.DIVERGED for v in verdicts])
        found = summary[:, Summary.DIVERGED_AT]
        diverged_at = np.where(found >= 0, found, np.where(grew, steps - tenth(steps), -1))
        nonfinite = np.isnan(summary[:, Summary.POSITION_ERROR_MAX])

        def count(column: int) -> np.ndarray:
            return np.where(nonfinite, -1, np.nan_to_num(summary[:, column])).astype(np.int64)

        def last_step(column: int) -> np.ndarray:
            found = np.nan_to_num(summary[:, column], nan=-1.0)
            return np.where(nonfinite, -1, found).astype(np.int64)

        return cls(
            position_error_max=summary[:, Summary.POSITION_ERROR_MAX],
            position_error_rms=np.sqrt(summary[:, Summary.POSITION_ERROR_SUM_SQ] / steps),
            angle_error_max=summary[:, Summary.ANGLE_ERROR_MAX],
            angle_error_rms=np.sqrt(summary[:, Summary.ANGLE_ERROR_SUM_SQ] / steps),
            manipulability_min=summary[:, Summary.MANIPULABILITY_MIN],
            manipulability_mean=summary[:, Summary.MANIPULABILITY_SUM] / steps,
            max_joint_speed=summary[:, Summary.MAX_JOINT_SPEED],
            limit_violation_samples=count(Summary.LIMIT_VIOLATION_SAMPLES),
            worst_limit_excess=summary[:, Summary.WORST_LIMIT_EXCESS],
            velocity_violation_samples=count(Summary.VELOCITY_VIOLATION_SAMPLES),
            diverged_at=diverged_at.astype(np.int64),
            task_scale_min=np.min(summary[:, Summary.LEVEL_SCALE_MIN :], axis=1),
            worst_speed_excess=summary[:, Summary.WORST_SPEED_EXCESS],
            worst_acceleration_excess=summary[:, Summary.WORST_ACCELERATION_EXCESS],
            worst_excess_growth=summary[:, Summary.WORST_EXCESS_GROWTH],
            scaled_steps=count(Summary.SCALED_STEPS),
            dropped_steps=count(Summary.DROPPED_STEPS),
            last_scaled_step=last_step(Summary.LAST_SCALED_STEP),
            final_position_error=summary[:, Summary.FINAL_POSITION_ERROR],
            final_angle_error=summary[:, Summary.FINAL_ANGLE_ERROR],
            worst_inside_acceleration_excess=summary[:, Summary.WORST_INSIDE_ACCELERATION_EXCESS],
            damped_steps=count(Summary.DAMPED_STEPS),
            last_damped_step=last_step(Summary.LAST_DAMPED_STEP),
            late_distance_max=summary[:, Summary.LATE_DISTANCE],
            late_angle_max=summary[:, Summary.LATE_ANGLE],
            task_scales=summary[:, Summary.LEVEL_SCALE_MIN :],
        )


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Outcome of :func:`simulate_batch`.

    Attributes:
        controllers: The controllers, one per run.
        labels: Name of each run.
        time: Control instants t_k [s], (K,).
        metrics: Per-run metrics.
        verdicts: Each run's verdict (:mod:`pyclik.sim.verdict`).
        recorded: Whether the time series were kept (then :meth:`run` works).
    """

    controllers: tuple[ClikController, ...]
    labels: tuple[str, ...]
    time: FloatArray
    metrics: BatchMetrics
    verdicts: tuple[RunVerdict, ...]
    recorded: bool
    _desired: tuple[FloatArray, FloatArray]
    _trajectory_index: np.ndarray
    _series: tuple[FloatArray, FloatArray, FloatArray, FloatArray]

    def __len__(self) -> int:
        return len(self.controllers)

    def run(self, index: int) -> SimulationResult:
        """The full :class:`~pyclik.sim.simulation.SimulationResult` of run ``index``.

        Raises:
            InvalidInputError: The batch was not recorded, or ``index`` is out of range.
            NumericalError: That run diverged, as ``simulate`` would have raised.
        """
        if not self.recorded:
            raise InvalidInputError(
                "BatchResult.run: expected a batch simulated with record=True, got one "
                "without time series"
            )
        if not 0 <= index < len(self):
            raise InvalidInputError(
                f"BatchResult.run: expected an index in [0, {len(self) - 1}], got {index}"
            )
        controller = self.controllers[index]
        chain = controller.chain
        if np.isnan(self.metrics.position_error_max[index]):
            diverged_at = int(self.metrics.diverged_at[index])
            raise NumericalError(
                f"{self.labels[index]}: {chain.name} diverged at t = "
                f"{self.time[diverged_at]:g} s (non-finite joint velocity)"
            )
        positions, rotations = (desired[self._trajectory_index[index]] for desired in self._desired)
        q, reference, velocity, diagnostics = self._series
        return recorded_result(
            controller,
            self.labels[index],
            self.time,
            q[index],
            reference[index],
            velocity[index],
            diagnostics[index],
            positions,
            rotations,
            named_scales(scaled_levels(controller), self.metrics.task_scales[index]),
        )


def recorded_result(
    controller: ClikController,
    label: str,
    time: FloatArray,
    q: FloatArray,
    reference: FloatArray,
    velocity: FloatArray,
    diagnostics: FloatArray,
    positions: FloatArray,
    rotations: FloatArray,
    task_scales: Mapping[str, float],
) -> SimulationResult:
    """The :class:`~pyclik.sim.simulation.SimulationResult` of series :func:`run_steps` kept.

    The series: θ, references [rad] and θ̇ [rad/s], (K, n); diagnostics,
    (K, DIAGNOSTICS_SIZE); the desired positions [m] and rotations, (K, 3) and (K, 3, 3);
    the smallest scale of each level (:func:`~pyclik.sim.simulation.scaled_levels`).
    """
    chain = controller.chain
    jacobians = _jacobians(*writable_kinematics(chain)[:3], q)
    sigma = np.linalg.svd(jacobians, compute_uv=False).astype(np.float64)
    w = diagnostics[:, Diagnostic.MANIPULABILITY]
    columns = [
        w if isinstance(objective, Manipulability) else diagnostics[:, Diagnostic.JOINT_LIMIT_COST]
        for objective in controller.objectives
    ]
    steps = time.shape[0]
    rotation = Diagnostic.ROTATION
    return SimulationResult(
        label=label,
        joint_names=chain.joint_names,
        lower=chain.lower,
        upper=chain.upper,
        velocity_limits=chain.velocity_limits,
        time=time,
        joint_positions=q,
        joint_references=reference,
        joint_velocities=velocity,
        desired_positions=positions,
        desired_rotations=rotations,
        actual_positions=diagnostics[:, Diagnostic.POSITION : Diagnostic.POSITION + 3],
        actual_rotations=diagnostics[:, rotation : rotation + 9].reshape(steps, 3, 3),
        orientation_errors=diagnostics[
            :, Diagnostic.ORIENTATION_ERROR : Diagnostic.ORIENTATION_ERROR + 3
        ],
        manipulability=w,
        min_singular_values=sigma[:, -1],
        objective_values=np.column_stack(columns) if columns else np.empty((steps, 0)),
        task_scales=dict(task_scales),
    )


def _evidence(row: FloatArray, controller: ClikController, worst_q: FloatArray) -> Evidence:
    """A run's :class:`~pyclik.sim.verdict.Evidence` from its accumulators."""
    chain = controller.chain
    if np.isnan(row[Summary.POSITION_ERROR_MAX]):
        inf = math.inf
        return Evidence(False, inf, inf, inf, inf, inf, 0.0, 0, 0)
    jacobian = _jacobians(*writable_kinematics(chain)[:3], worst_q[np.newaxis])[0]
    return Evidence(
        finite=True,
        distance_max=math.sqrt(3.0) * row[Summary.POSITION_ERROR_MAX],
        early_distance=row[Summary.EARLY_DISTANCE],
        late_distance=row[Summary.LATE_DISTANCE],
        angle_max=row[Summary.ANGLE_ERROR_MAX],
        speed_ratio_max=row[Summary.SPEED_RATIO_MAX],
        singular_value=float(np.linalg.svd(jacobian, compute_uv=False)[-1]),
        limit_violation_samples=int(row[Summary.LIMIT_VIOLATION_SAMPLES]),
        velocity_violation_samples=int(row[Summary.VELOCITY_VIOLATION_SAMPLES]),
        task_scales=named_scales(scaled_levels(controller), row[Summary.LEVEL_SCALE_MIN :]),
    )


def writable_kinematics(
    chain: SerialChain,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Writable copies of the placements, kernel axes, tool, lower, upper and velocity limits.

    The chain's arrays are read-only, and numba compiles a kernel once per read-only or
    writable argument: copies give every caller the types of the batch's stacked arrays,
    so one cached machine code serves the batch, the streamed run and the Jacobians.
    """
    return (
        np.array(chain.placements),
        np.array(chain.kernel_axes),
        np.array(chain.tool),
        np.array(chain.lower),
        np.array(chain.upper),
        np.array(chain.velocity_limits),
    )


def plant_model(plant: Plant, dt: float, index: int) -> tuple[float, int]:
    """The kernel's form of a plant it knows: ``(exp(−ω_b dt), delay [periods])``.

    Decay 0 is the ideal plant; a :class:`DelayedPlant` adds its delay to its plant's.

    Raises:
        InvalidInputError: A plant the kernel does not model (``plants[index]``).
    """
    if isinstance(plant, DelayedPlant):
        decay, delay = plant_model(plant.plant, dt, index)
        return decay, delay + plant.delay_steps
    if isinstance(plant, IdealPlant):
        return 0.0, 0
    if isinstance(plant, FirstOrderServoPlant):
        return math.exp(-plant.bandwidth * dt), 0
    raise InvalidInputError(
        f"plants[{index}]: expected IdealPlant or FirstOrderServoPlant, either behind a "
        f"DelayedPlant or not, got {type(plant).__name__}"
    )


def per_run(name: str, value: object, count: int) -> list[Any]:
    """One item for all runs, or a sequence of exactly ``count`` items.

    Raises:
        InvalidInputError: A sequence of another length, naming ``name``.
    """
    if isinstance(value, Sequence) and not isinstance(value, str):
        if len(value) != count:
            raise InvalidInputError(
                f"{name}: expected one for all runs or {count} (one per run), got {len(value)}"
            )
        return list(value)
    return [value] * count


def simulate_batch(
    controllers: Sequence[ClikController],
    trajectories: PoseTrajectory | Sequence[PoseTrajectory],
    q0: object = None,
    *,
    plants: Plant | Sequence[Plant] | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    record: bool = False,
    labels: Sequence[str] | None = None,
    kernel_min_runs: int = KERNEL_MIN_RUNS,
    strict: bool = False,
    checks: bool = True,
) -> BatchResult:
    """Run ``len(controllers)`` closed-loop simulations at once, as ``simulate`` runs one.

    Args:
        controllers: One controller per run; their chains must have the same joint count.
        trajectories: One for all runs or one per run.
        q0: Start configuration [rad]: None (zeros), (n,) for all runs, or (N, n).
        plants: :class:`IdealPlant` (default) or :class:`FirstOrderServoPlant`, either
            behind a :class:`DelayedPlant` or not, one for all runs or one per run.
        rate_hz: Control rate [Hz].
        duration: Simulated time [s]; default the trajectories' common duration.
        record: Keep every run's time series, for :meth:`BatchResult.run`.
        labels: Name of each run, default ``run0, run1, …``.
        kernel_min_runs: Batches of at least this many runs go through the compiled
            ``prange`` kernel, smaller ones over threads (:data:`KERNEL_MIN_RUNS`); both
            give the same results bit for bit.
        strict: Refuse the batch if the checks before it warn of a run
            (:mod:`pyclik.sim.checks`).
        checks: Run those checks; ``False`` for a search that tries such settings on
            purpose (``pyclik tune``'s random gains).

    Returns:
        Per-run metrics and, with ``record``, the time series.

    Warns:
        PreflightWarning: For each thing the checks found, once for all the runs it
            concerns, which it names.

    Raises:
        PreflightError: ``strict`` and a check found something; nothing ran.
        InvalidInputError: On no controllers, mismatched joint counts or sequence lengths,
            a bad ``q0``, rate, duration or ``kernel_min_runs``, or an unsupported
            objective or plant.
        UnreachableError: A desired position lies beyond a chain's reach; nothing ran.
    """
    runs = len(controllers)
    if runs == 0:
        raise InvalidInputError("simulate_batch: expected at least one controller, got none")
    if kernel_min_runs < 1:
        raise InvalidInputError(
            f"simulate_batch: expected kernel_min_runs of at least 1, got {kernel_min_runs}"
        )
    chains: dict[int, SerialChain] = {}
    for controller in controllers:
        chains.setdefault(id(controller.chain), controller.chain)
    dofs = {chain.dof for chain in chains.values()}
    if len(dofs) != 1:
        raise InvalidInputError(
            f"simulate_batch: expected chains with one joint count, got {sorted(dofs)}"
        )
    n = dofs.pop()
    trajectory_list = per_run("trajectories", trajectories, runs)
    distinct: dict[int, PoseTrajectory] = {}
    for trajectory in trajectory_list:
        if not isinstance(trajectory, PoseTrajectory):
            raise InvalidInputError(
                f"trajectories: expected PoseTrajectory, got {type(trajectory).__name__}"
            )
        distinct.setdefault(id(trajectory), trajectory)
    if duration is None:
        durations = {trajectory.duration for trajectory in distinct.values()}
        if len(durations) != 1:
            raise InvalidInputError(
                f"simulate_batch: trajectories of different durations {sorted(durations)} s "
                "need an explicit duration"
            )
        duration = durations.pop()
    # The recorded runs' series, and each distinct trajectory's samples twice (sampled,
    # then stacked).
    kept = runs if record else 1
    held = (kept + 2 * len(distinct)) * series_bytes(n)
    time = sample_times(duration, rate_hz, held, "simulate_batch")
    dt = 1.0 / rate_hz
    chain_slot = {key: slot for slot, key in enumerate(chains)}
    trajectory_slot = {key: slot for slot, key in enumerate(distinct)}
    chain_index = np.array([chain_slot[id(c.chain)] for c in controllers], dtype=np.int64)
    trajectory_index = np.array([trajectory_slot[id(t)] for t in trajectory_list], dtype=np.int64)

    samples = {key: t.sample_many(time) for key, t in distinct.items()}
    checked: set[tuple[int, int]] = set()
    for controller, trajectory in zip(controllers, trajectory_list, strict=True):
        pair = (id(controller.chain), id(trajectory))
        if pair not in checked:
            checked.add(pair)
            check_reachable(controller.chain, time, samples[id(trajectory)].positions)
    positions = np.array([samples[key].positions for key in distinct])
    rotations = np.array([samples[key].rotations for key in distinct])
    twists = np.array([samples[key].twists for key in distinct])
    eulers = np.array([samples[key].eulers for key in distinct])

    starts = np.zeros((runs, n))
    if q0 is not None:
        given = np.asarray(q0, dtype=np.float64)
        rows = given if given.ndim == 2 else np.broadcast_to(given, (runs, *given.shape))
        if rows.shape[0] != runs:
            raise InvalidInputError(
                f"q0: expected shape ({n},) or ({runs}, {n}), got {given.shape}"
            )
        for i, (controller, row) in enumerate(zip(controllers, rows, strict=True)):
            starts[i] = controller.chain.check_configuration(row, f"q0[{i}]")
    plant_list = per_run("plants", IdealPlant() if plants is None else plants, runs)
    models = [plant_model(plant, dt, i) for i, plant in enumerate(plant_list)]
    run_labels = tuple(labels) if labels is not None else tuple(f"run{i}" for i in range(runs))
    if len(run_labels) != runs:
        raise InvalidInputError(f"labels: expected one per run ({runs}), got {len(run_labels)}")
    if checks:
        found = [
            (label, preflight(controller, trajectory, start, rate_hz, plant))
            for label, controller, trajectory, start, plant in zip(
                run_labels, controllers, trajectory_list, starts, plant_list, strict=True
            )
        ]
        issue(merge_runs(found), "simulate_batch", strict=strict, stacklevel=1)
    decay = np.array([model[0] for model in models])
    delay = np.array([model[1] for model in models], dtype=np.int64)
    settings = np.array([pack_settings(controller) for controller in controllers])
    hard = np.array([pack_hard_settings(controller) for controller in controllers])

    stacked = list(chains.values())
    summary = fresh_summary(runs)
    worst_q = np.zeros((runs, n))
    steps = time.shape[0]
    series = (
        np.zeros((kept, steps, n)),
        np.zeros((kept, steps, n)),
        np.zeros((kept, steps, n)),
        np.zeros((kept, steps, DIAGNOSTICS_SIZE)),
    )
    batch = (
        np.array([chain.placements for chain in stacked]),
        np.array([chain.kernel_axes for chain in stacked]),
        np.array([chain.tool for chain in stacked]),
        np.array([chain.lower for chain in stacked]),
        np.array([chain.upper for chain in stacked]),
        np.array([chain.velocity_limits for chain in stacked]),
        np.array([divergence_speeds(chain.velocity_limits) for chain in stacked]),
        chain_index,
        settings,
        hard,
        starts,
        decay,
        delay,
        trajectory_index,
        positions,
        rotations,
        twists,
        eulers,
        dt,
        tenth(steps),
        summary,
        worst_q,
        record,
        *series,
    )
    _run_batch(runs, batch, kernel_min_runs)
    verdicts = tuple(
        judge(_evidence(row, controller, q))
        for row, controller, q in zip(summary, controllers, worst_q, strict=True)
    )
    return BatchResult(
        controllers=tuple(controllers),
        labels=run_labels,
        time=time,
        metrics=BatchMetrics.from_summary(summary, steps, verdicts),
        verdicts=verdicts,
        recorded=record,
        _desired=(positions, rotations),
        _trajectory_index=trajectory_index,
        _series=series,
    )
