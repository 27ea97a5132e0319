"""Fixed-rate closed-loop simulation of a CLIK controller on a plant, and its metrics."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import orjson

from pyclik.control.controller import ClikController
from pyclik.control.solvers import SolverKind
from pyclik.geometry.rotations import euler_zyx, so3_log_many, wrap_angle
from pyclik.sim.checks import check_run
from pyclik.sim.plants import IdealPlant, Plant
from pyclik.sim.verdict import (
    Evidence,
    RunVerdict,
    divergence_speeds,
    judge,
    lowest_scales,
    tenth,
)
from pyclik.trajectory.motion import MotionTrajectory
from pyclik.trajectory.pose import PoseTrajectory, TrajectorySample
from pyclik.trajectory.sampling import check_reachable, sample_times, series_bytes
from pyclik.typing import FloatArray

DEFAULT_RATE_HZ = 100.0
"""Control rate of the paper's hardware loop [Hz]."""

LIMIT_TOLERANCE = 1e-9
"""Excess over a position limit [rad] below which a sample does not count as a violation."""


@dataclass(frozen=True)
class Metrics:
    """Summary of one run (Section V-A metrics and more). Angles in rad, lengths in m.

    Attributes:
        position_error_max: Max of the paper's normalised position error [m].
        position_error_rms: RMS of the normalised position error [m].
        position_distance_max: Max distance ``‖p_d − p‖`` [m], √3 × the normalised error.
        euler_error_max: Max of the paper's normalised ZYX Euler error [rad].
        euler_error_rms: RMS of the normalised Euler error [rad].
        angle_error_max: Max geodesic angle ``‖log(R_dᵀ R)‖`` [rad].
        angle_error_rms: RMS geodesic angle [rad].
        manipulability_min: Smallest manipulability along the run.
        manipulability_mean: Mean manipulability.
        min_singular_value: Smallest singular value of J along the run.
        max_joint_speed: Largest |θ̇| over all joints [rad/s].
        limit_violation_samples: Samples with any joint, measured or commanded (its
            reference), past a position limit.
        worst_limit_excess: Largest excess of θ or its reference over a position limit
            [rad] (0 if none).
        velocity_violation_samples: Samples with any |θ̇| above its velocity limit.
    """

    position_error_max: float
    position_error_rms: float
    position_distance_max: float
    euler_error_max: float
    euler_error_rms: float
    angle_error_max: float
    angle_error_rms: float
    manipulability_min: float
    manipulability_mean: float
    min_singular_value: float
    max_joint_speed: float
    limit_violation_samples: int
    worst_limit_excess: float
    velocity_violation_samples: int

    def to_dict(self) -> dict[str, float | int]:
        """Plain dictionary for JSON."""
        return asdict(self)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time series of one closed-loop run, sampled at the control rate.

    Row k is the state at ``time[k]`` and the command computed there.

    Attributes:
        label: Name of the run.
        joint_names: Names of the chain's joints.
        lower: Position limits of the chain [rad], (n,).
        upper: Position limits of the chain [rad], (n,).
        velocity_limits: Speed limits of the chain [rad/s], (n,).
        time: t [s], (K,).
        joint_positions: Measured θ [rad], (K, n).
        joint_references: Commanded references [rad], (K, n).
        joint_velocities: Commanded θ̇ [rad/s], (K, n).
        desired_positions: p_d [m], (K, 3).
        desired_rotations: R_d, (K, 3, 3).
        actual_positions: p [m], (K, 3).
        actual_rotations: R, (K, 3, 3).
        orientation_errors: ``log(R_d Rᵀ)`` [rad], (K, 3).
        manipulability: w, (K,).
        min_singular_values: σ_min of J, (K,).
        objective_values: One column per secondary objective, (K, m).
        task_scales: The smallest scale SNS gave each priority level along the run, by
            level name in priority order (:func:`scaled_levels`); empty for the other
            solvers.
    """

    label: str
    joint_names: tuple[str, ...]
    lower: FloatArray
    upper: FloatArray
    velocity_limits: FloatArray
    time: FloatArray
    joint_positions: FloatArray
    joint_references: FloatArray
    joint_velocities: FloatArray
    desired_positions: FloatArray
    desired_rotations: FloatArray
    actual_positions: FloatArray
    actual_rotations: FloatArray
    orientation_errors: FloatArray
    manipulability: FloatArray
    min_singular_values: FloatArray
    objective_values: FloatArray
    task_scales: Mapping[str, float] = field(default_factory=dict)

    @property
    def task_scale_min(self) -> float:
        """The smallest scale SNS gave any priority level along the run, 1 without levels."""
        return min(self.task_scales.values(), default=1.0)

    def rows(self, index: slice) -> SimulationResult:
        """The samples ``index`` picks, e.g. ``slice(0, None, 10)``, copied out of this result.

        A copy, not a view: a few rows kept of a large result do not keep all of it alive.
        """
        rows: dict[str, Any] = {name: getattr(self, name)[index].copy() for name in SERIES}
        return replace(self, **rows)

    @classmethod
    def concatenate(cls, parts: Sequence[SimulationResult]) -> SimulationResult:
        """Consecutive pieces of one run joined (label and chain of the first)."""
        series: dict[str, Any] = {
            name: np.concatenate([getattr(p, name) for p in parts]) for name in SERIES
        }
        task_scales = lowest_scales(*(part.task_scales for part in parts))
        return replace(parts[0], **series, task_scales=task_scales)

    @property
    def position_error(self) -> FloatArray:
        """The paper's normalised position error ``sqrt(Σ(p_d − p)²/3)`` [m], (K,)."""
        result: FloatArray = np.sqrt(
            np.mean((self.desired_positions - self.actual_positions) ** 2, axis=1)
        )
        return result

    @property
    def desired_euler(self) -> FloatArray:
        """ZYX Euler angles of R_d [rad], (K, 3)."""
        return euler_zyx(self.desired_rotations)

    @property
    def actual_euler(self) -> FloatArray:
        """ZYX Euler angles of R [rad], (K, 3)."""
        return euler_zyx(self.actual_rotations)

    @property
    def euler_error(self) -> FloatArray:
        """The paper's normalised Euler error, differences wrapped to (−π, π] [rad], (K,)."""
        difference = wrap_angle(self.desired_euler - self.actual_euler)
        result: FloatArray = np.sqrt(np.mean(difference**2, axis=1))
        return result

    @property
    def angle_error(self) -> FloatArray:
        """Geodesic angle between R_d and R [rad], (K,)."""
        result: FloatArray = np.linalg.norm(self.orientation_errors, axis=1)
        return result

    @property
    def limit_excess(self) -> FloatArray:
        """How far each joint, measured or commanded, is past its position limits [rad], (K, n).

        ≥ 0: the larger excess of θ and of its reference, since behind a lagging plant the
        reference, what was commanded, may pass a limit that θ has not reached yet.
        """
        lowest = np.minimum(self.joint_positions, self.joint_references)
        highest = np.maximum(self.joint_positions, self.joint_references)
        result: FloatArray = np.maximum(np.maximum(self.lower - lowest, highest - self.upper), 0.0)
        return result

    def metrics(self) -> Metrics:
        """Compute the run's :class:`Metrics`."""
        return self.summary().metrics()

    def evidence(self) -> Evidence:
        """The numbers :func:`pyclik.sim.verdict.judge` decides this run's verdict from."""
        return self.summary().evidence()

    def summary(self, first: int = 0, samples: int | None = None) -> RunSummary:
        """Sums, extremes and counts of these rows, as rows ``first …`` of a longer run.

        Args:
            first: Index of this result's first row in the whole run.
            samples: Samples of the whole run (default this result's), for its tenths.
        """
        total = self.time.shape[0] if samples is None else samples
        index = first + np.arange(self.time.shape[0])
        edge = tenth(total)
        # Each derived series once: the Euler errors convert every stored rotation.
        position_error = self.position_error
        euler_error = self.euler_error
        angle_error = self.angle_error
        excess = self.limit_excess
        speed = np.abs(self.joint_velocities)
        distance = math.sqrt(3.0) * position_error
        worst = int(np.argmax(distance))
        return RunSummary(
            samples=self.time.shape[0],
            position_error_max=float(np.max(position_error)),
            position_error_sum_sq=float(np.sum(position_error**2)),
            euler_error_max=float(np.max(euler_error)),
            euler_error_sum_sq=float(np.sum(euler_error**2)),
            angle_error_max=float(np.max(angle_error)),
            angle_error_sum_sq=float(np.sum(angle_error**2)),
            manipulability_min=float(np.min(self.manipulability)),
            manipulability_sum=float(np.sum(self.manipulability)),
            min_singular_value=float(np.min(self.min_singular_values)),
            max_joint_speed=float(np.max(speed)),
            limit_violation_samples=int(np.count_nonzero(np.any(excess > LIMIT_TOLERANCE, axis=1))),
            worst_limit_excess=float(np.max(excess)),
            velocity_violation_samples=int(
                np.count_nonzero(np.any(speed - self.velocity_limits > 0.0, axis=1))
            ),
            finite=bool(np.all(np.isfinite(self.joint_velocities))),
            distance_max=float(distance[worst]),
            singular_value=float(self.min_singular_values[worst]),
            early_distance=float(np.max(distance, where=index < edge, initial=0.0)),
            late_distance=float(np.max(distance, where=index >= total - edge, initial=0.0)),
            speed_ratio_max=float(np.max(speed / divergence_speeds(self.velocity_limits))),
            task_scales=dict(self.task_scales),
        )

    def verdict(self) -> RunVerdict:
        """Tracked, limited, degraded, diverged or stalled (:mod:`pyclik.sim.verdict`)."""
        return judge(self.evidence())

    def write_csv(self, path: Path) -> None:
        """Write the time series, one row per sample, with a header naming units.

        Every number reads back to the same float64 (:func:`write_csv_rows`), and
        :func:`pyclik.sim.runlog.read_run_csv` reads the file back into a result.
        """
        with path.open("wb") as handle:
            write_csv_header(handle, self.csv_header())
            write_csv_rows(handle, self.csv_rows())

    def csv_header(self) -> list[str]:
        """Column names of :meth:`write_csv`, units in the names."""
        names = ["time_s"]
        names += [f"{which}_{axis}_m" for axis in "xyz" for which in ("desired", "actual")]
        names += [f"{which}_rotvec_{axis}_rad" for which in ("desired", "actual") for axis in "xyz"]
        names += ["position_error_m", "euler_error_rad", "angle_error_rad", "manipulability"]
        names += ["min_singular_value"]
        names += [f"objective{j + 1}" for j in range(self.objective_values.shape[1])]
        for name in self.joint_names:
            names += [f"{name}_rad", f"{name}_reference_rad", f"{name}_velocity_rad_s"]
        return names

    def csv_rows(self) -> FloatArray:
        """The rows of :meth:`write_csv`, (K, columns of :meth:`csv_header`)."""
        positions = np.stack([self.desired_positions, self.actual_positions], axis=2)
        # Rotation vectors log(R) keep the rotations, so pyclik.sim.runlog can read a run back.
        rotvecs = [so3_log_many(self.desired_rotations), so3_log_many(self.actual_rotations)]
        joints = np.stack(
            [self.joint_positions, self.joint_references, self.joint_velocities], axis=2
        )
        steps = self.time.shape[0]
        return np.column_stack(
            [
                self.time,
                positions.reshape(steps, 6),
                *rotvecs,
                self.position_error,
                self.euler_error,
                self.angle_error,
                self.manipulability,
                self.min_singular_values,
                self.objective_values,
                joints.reshape(steps, -1),
            ]
        )


@dataclass(frozen=True)
class RunSummary:
    """Sums, extremes and counts of some rows of a run: its Metrics and Evidence follow.

    :meth:`merge` joins consecutive rows, so a long run is summarised chunk by chunk
    (:mod:`pyclik.sim.stream`). The fields are those of :class:`Metrics` (sums of squares
    for the RMS values, a sum for the mean) and of :class:`~pyclik.sim.verdict.Evidence`;
    ``samples`` counts the rows and ``singular_value``
    is σ_min at the first row of the largest distance.
    """

    samples: int
    position_error_max: float
    position_error_sum_sq: float
    euler_error_max: float
    euler_error_sum_sq: float
    angle_error_max: float
    angle_error_sum_sq: float
    manipulability_min: float
    manipulability_sum: float
    min_singular_value: float
    max_joint_speed: float
    limit_violation_samples: int
    worst_limit_excess: float
    velocity_violation_samples: int
    finite: bool
    distance_max: float
    singular_value: float
    early_distance: float
    late_distance: float
    speed_ratio_max: float
    task_scales: Mapping[str, float]

    def merge(self, later: RunSummary) -> RunSummary:
        """The summary of these rows followed by ``later``'s."""
        first_worst = self.distance_max >= later.distance_max
        worst = self if first_worst else later
        return RunSummary(
            samples=self.samples + later.samples,
            position_error_max=max(self.position_error_max, later.position_error_max),
            position_error_sum_sq=self.position_error_sum_sq + later.position_error_sum_sq,
            euler_error_max=max(self.euler_error_max, later.euler_error_max),
            euler_error_sum_sq=self.euler_error_sum_sq + later.euler_error_sum_sq,
            angle_error_max=max(self.angle_error_max, later.angle_error_max),
            angle_error_sum_sq=self.angle_error_sum_sq + later.angle_error_sum_sq,
            manipulability_min=min(self.manipulability_min, later.manipulability_min),
            manipulability_sum=self.manipulability_sum + later.manipulability_sum,
            min_singular_value=min(self.min_singular_value, later.min_singular_value),
            max_joint_speed=max(self.max_joint_speed, later.max_joint_speed),
            limit_violation_samples=self.limit_violation_samples + later.limit_violation_samples,
            worst_limit_excess=max(self.worst_limit_excess, later.worst_limit_excess),
            velocity_violation_samples=(
                self.velocity_violation_samples + later.velocity_violation_samples
            ),
            finite=self.finite and later.finite,
            distance_max=worst.distance_max,
            singular_value=worst.singular_value,
            early_distance=max(self.early_distance, later.early_distance),
            late_distance=max(self.late_distance, later.late_distance),
            speed_ratio_max=max(self.speed_ratio_max, later.speed_ratio_max),
            task_scales=lowest_scales(self.task_scales, later.task_scales),
        )

    def metrics(self) -> Metrics:
        """The :class:`Metrics` of these rows."""
        k = self.samples
        return Metrics(
            position_error_max=self.position_error_max,
            position_error_rms=math.sqrt(self.position_error_sum_sq / k),
            position_distance_max=math.sqrt(3.0) * self.position_error_max,
            euler_error_max=self.euler_error_max,
            euler_error_rms=math.sqrt(self.euler_error_sum_sq / k),
            angle_error_max=self.angle_error_max,
            angle_error_rms=math.sqrt(self.angle_error_sum_sq / k),
            manipulability_min=self.manipulability_min,
            manipulability_mean=self.manipulability_sum / k,
            min_singular_value=self.min_singular_value,
            max_joint_speed=self.max_joint_speed,
            limit_violation_samples=self.limit_violation_samples,
            worst_limit_excess=self.worst_limit_excess,
            velocity_violation_samples=self.velocity_violation_samples,
        )

    def evidence(self) -> Evidence:
        """The :class:`~pyclik.sim.verdict.Evidence` of these rows."""
        return Evidence(
            finite=self.finite,
            distance_max=self.distance_max,
            early_distance=self.early_distance,
            late_distance=self.late_distance,
            angle_max=self.angle_error_max,
            speed_ratio_max=self.speed_ratio_max,
            singular_value=self.singular_value,
            limit_violation_samples=self.limit_violation_samples,
            velocity_violation_samples=self.velocity_violation_samples,
            task_scales=self.task_scales,
        )


def scaled_levels(controller: ClikController) -> tuple[str, ...]:
    """The priority levels whose scales a run records: SNS's, none for the other solvers.

    The QP weighs its levels instead of scaling them; the soft solvers have one 6-D task.
    """
    return tuple(controller.priorities) if controller.solver is SolverKind.SNS else ()


def named_scales(levels: Sequence[str], scales: Iterable[float]) -> dict[str, float]:
    """``scales``, one per level in the order of ``levels``, by level name."""
    return {name: float(scale) for name, scale in zip(levels, scales, strict=False)}


def write_csv_header(handle: BinaryIO, names: Sequence[str]) -> None:
    """Write the header line of a CSV file opened in binary mode (names quoted as needed)."""
    line = io.StringIO()
    csv.writer(line, lineterminator="\n").writerow(names)
    handle.write(line.getvalue().encode())


def write_csv_rows(handle: BinaryIO, rows: FloatArray) -> None:
    """Append ``rows`` (K, columns) to a CSV file opened in binary mode, one line a row.

    Each number is written as the shortest decimal that reads back to the same float64
    (``float(text) == value`` bit for bit, as Python's ``repr``; ``1e-05`` may read
    ``0.00001``); NaN and infinities as ``nan``, ``inf`` and ``-inf``. orjson formats the
    finite rows in C (Ryu), about ten times faster than the csv module; a block with a
    non-finite value, which JSON cannot hold, goes through ``repr``.
    """
    block = np.ascontiguousarray(rows, dtype=np.float64)
    if block.shape[0] == 0:
        return
    if np.all(np.isfinite(block)):
        # [[a,b],[c,d]] → a,b\nc,d\n, written through a view: no copy of the chunk's text.
        text = orjson.dumps(block, option=orjson.OPT_SERIALIZE_NUMPY).replace(b"],[", b"\n")
        handle.write(memoryview(text)[2:-2])
        handle.write(b"\n")
    else:
        handle.write("".join(",".join(map(repr, row)) + "\n" for row in block.tolist()).encode())


SERIES = (
    "time",
    "joint_positions",
    "joint_references",
    "joint_velocities",
    "desired_positions",
    "desired_rotations",
    "actual_positions",
    "actual_rotations",
    "orientation_errors",
    "manipulability",
    "min_singular_values",
    "objective_values",
)
"""The fields of :class:`SimulationResult` with one row per sample (the CSV's columns)."""


def simulate(
    controller: ClikController,
    trajectory: PoseTrajectory | MotionTrajectory,
    q0: object = None,
    *,
    plant: Plant | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    label: str = "run",
    strict: bool = False,
) -> SimulationResult:
    """Run the controller along ``trajectory`` at a fixed rate.

    Each period: sample ``X_d, V_d`` at ``t_k``, compute ``θ̇`` at the measured ``θ``,
    integrate the reference ``q_ref += θ̇·dt`` (the outer loop of Section VI publishes
    references, not velocities) and let the plant move for ``dt``. The step gets ``dt`` and
    the last period's θ̇ (zeros at the start), from which the hard solvers (``"sns"``,
    ``"qp"``) build their joint-velocity box, taken at the reference: what is commanded,
    ``q_ref`` and its rate of change, keeps the limits whatever the plant's lag.

    Args:
        controller: The CLIK controller.
        trajectory: Desired pose and twist over time: one path, or a motion file's
            segments (:meth:`~pyclik.trajectory.motion.ArmMotion.build`).
        q0: Initial joint positions [rad], default zeros (the paper's initial pose).
        plant: Default :class:`IdealPlant`.
        rate_hz: Control rate [Hz], default 100.
        duration: Simulated time [s], default the trajectory's duration.
        label: Name of the run, kept in the result.
        strict: Refuse a run that the checks before it warn of (:mod:`pyclik.sim.checks`:
            K_p·dt, q0 outside a limit, a far start, no velocity limit behind servos).

    Returns:
        The time series at ``t_k = k / rate`` for every ``t_k ≤ duration``, that is
        ``⌊duration·rate⌋ + 1`` samples.

    Warns:
        PreflightWarning: For each thing the checks before the run found (a subclass per
            check, :mod:`pyclik.errors`).

    Raises:
        InvalidInputError: On a bad ``q0``, rate or duration.
        PreflightError: ``strict`` and a check before the run found something; nothing ran.
        UnreachableError: A desired position lies beyond the chain's reach; nothing ran.
        NumericalError: The controller produced a non-finite command.
    """
    chain = controller.chain
    q = chain.check_configuration(np.zeros(chain.dof) if q0 is None else q0, "q0")
    # The series and a TrajectorySample object per sample beside them hold 3.1 times the
    # series (1.3 kB per sample for the humanoid's arm).
    held = 4 * series_bytes(chain.dof, len(controller.objectives))
    time = sample_times(trajectory.duration if duration is None else duration, rate_hz, held, label)
    check_run(controller, trajectory, q, rate_hz, plant, label=label, strict=strict)
    dt = 1.0 / rate_hz
    steps = time.shape[0]
    plant = plant or IdealPlant()

    n = chain.dof
    m = len(controller.objectives)
    series = {
        "joint_positions": np.empty((steps, n)),
        "joint_references": np.empty((steps, n)),
        "joint_velocities": np.empty((steps, n)),
        "desired_positions": np.empty((steps, 3)),
        "desired_rotations": np.empty((steps, 3, 3)),
        "actual_positions": np.empty((steps, 3)),
        "actual_rotations": np.empty((steps, 3, 3)),
        "orientation_errors": np.empty((steps, 3)),
        "manipulability": np.empty(steps),
        "min_singular_values": np.empty(steps),
        "objective_values": np.empty((steps, m)),
    }
    desired = [trajectory.sample(float(t)) for t in time]
    check_reachable(chain, time, np.array([sample.position for sample in desired]))
    q = plant.reset(q)
    reference = q.copy()
    # A diverging run overflows on its way to inf; the controller then raises NumericalError,
    # which says more than numpy's overflow warnings would.
    with np.errstate(over="ignore", invalid="ignore"):
        task_scales = _run_loop(controller, desired, plant, q, reference, dt, series)
    return SimulationResult(
        label=label,
        joint_names=chain.joint_names,
        lower=chain.lower,
        upper=chain.upper,
        velocity_limits=chain.velocity_limits,
        time=time,
        **series,
        task_scales=task_scales,
    )


def _run_loop(
    controller: ClikController,
    desired_samples: list[TrajectorySample],
    plant: Plant,
    q: FloatArray,
    reference: FloatArray,
    dt: float,
    series: dict[str, FloatArray],
) -> dict[str, float]:
    """Fill ``series``; return the smallest scale of each level (:func:`scaled_levels`)."""
    previous_velocity = np.zeros_like(q)
    levels = scaled_levels(controller)
    task_scales = dict.fromkeys(levels, 1.0)
    for k, desired in enumerate(desired_samples):
        # The box at the reference, which a lagging plant's q trails (ClikController.step).
        result = controller.step(q, desired, dt, previous_velocity, box_position=reference)
        previous_velocity = result.joint_velocity
        task_scales = lowest_scales(task_scales, named_scales(levels, result.task_scales))
        series["joint_positions"][k] = q
        series["joint_references"][k] = reference
        series["joint_velocities"][k] = result.joint_velocity
        series["desired_positions"][k] = desired.position
        series["desired_rotations"][k] = desired.rotation
        series["actual_positions"][k] = result.position
        series["actual_rotations"][k] = result.rotation
        series["orientation_errors"][k] = result.orientation_error
        series["manipulability"][k] = result.manipulability
        series["min_singular_values"][k] = result.min_singular_value
        series["objective_values"][k] = result.objective_values
        reference = reference + result.joint_velocity * dt
        q = plant.step(reference, dt)
    return task_scales
