"""Fixed-rate closed-loop simulation of a CLIK controller on a plant, and its metrics."""

from __future__ import annotations

import csv
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from pyclik.control.controller import ClikController
from pyclik.geometry.rotations import euler_zyx, so3_log, wrap_angle
from pyclik.sim.plants import IdealPlant, Plant
from pyclik.sim.verdict import Evidence, RunVerdict, divergence_speeds, judge, tenth
from pyclik.trajectory.pose import PoseTrajectory, TrajectorySample
from pyclik.trajectory.sampling import check_reachable, sample_times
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
        limit_violation_samples: Samples with any joint past a position limit.
        worst_limit_excess: Largest excess over a position limit [rad] (0 if none).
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
        task_scale_min: Smallest scale a hard solver (``"sns"``) gave a task along the run,
            1 for the other solvers.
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
    task_scale_min: float = 1.0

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
        """How far each joint is past its position limits [rad], ≥ 0, (K, n)."""
        below = self.lower - self.joint_positions
        above = self.joint_positions - self.upper
        result: FloatArray = np.maximum(np.maximum(below, above), 0.0)
        return result

    def metrics(self) -> Metrics:
        """Compute the run's :class:`Metrics`."""
        # Each derived series once: the Euler errors convert every stored rotation.
        position_error = self.position_error
        euler_error = self.euler_error
        angle_error = self.angle_error
        excess = self.limit_excess
        speed_excess = np.abs(self.joint_velocities) - self.velocity_limits
        return Metrics(
            position_error_max=float(np.max(position_error)),
            position_error_rms=_rms(position_error),
            position_distance_max=math.sqrt(3.0) * float(np.max(position_error)),
            euler_error_max=float(np.max(euler_error)),
            euler_error_rms=_rms(euler_error),
            angle_error_max=float(np.max(angle_error)),
            angle_error_rms=_rms(angle_error),
            manipulability_min=float(np.min(self.manipulability)),
            manipulability_mean=float(np.mean(self.manipulability)),
            min_singular_value=float(np.min(self.min_singular_values)),
            max_joint_speed=float(np.max(np.abs(self.joint_velocities))),
            limit_violation_samples=int(np.count_nonzero(np.any(excess > LIMIT_TOLERANCE, axis=1))),
            worst_limit_excess=float(np.max(excess)),
            velocity_violation_samples=int(np.count_nonzero(np.any(speed_excess > 0.0, axis=1))),
        )

    def evidence(self) -> Evidence:
        """The numbers :func:`pyclik.sim.verdict.judge` decides this run's verdict from."""
        distance = np.linalg.norm(self.desired_positions - self.actual_positions, axis=1)
        edge = tenth(distance.shape[0])
        speeds = np.abs(self.joint_velocities) / divergence_speeds(self.velocity_limits)
        excess = self.limit_excess
        speed_excess = np.abs(self.joint_velocities) - self.velocity_limits
        return Evidence(
            finite=bool(np.all(np.isfinite(self.joint_velocities))),
            distance_max=float(np.max(distance)),
            early_distance=float(np.max(distance[:edge])),
            late_distance=float(np.max(distance[-edge:])),
            angle_max=float(np.max(self.angle_error)),
            speed_ratio_max=float(np.max(speeds)),
            singular_value=float(self.min_singular_values[int(np.argmax(distance))]),
            limit_violation_samples=int(np.count_nonzero(np.any(excess > LIMIT_TOLERANCE, axis=1))),
            velocity_violation_samples=int(np.count_nonzero(np.any(speed_excess > 0.0, axis=1))),
            task_scale_min=self.task_scale_min,
        )

    def verdict(self) -> RunVerdict:
        """Tracked, degraded, diverged or stalled, by the rules of :mod:`pyclik.sim.verdict`."""
        return judge(self.evidence())

    def write_csv(self, path: Path) -> None:
        """Write the time series, one row per sample, with a header naming units.

        :func:`pyclik.sim.runlog.read_run_csv` reads the file back into a result.
        """
        columns: list[tuple[str, FloatArray]] = [("time_s", self.time)]
        for axis, index in (("x", 0), ("y", 1), ("z", 2)):
            columns.append((f"desired_{axis}_m", self.desired_positions[:, index]))
            columns.append((f"actual_{axis}_m", self.actual_positions[:, index]))
        # Rotation vectors log(R) keep the rotations, so pyclik.sim.runlog can read a run back.
        for which, rotations in (
            ("desired", self.desired_rotations),
            ("actual", self.actual_rotations),
        ):
            rotvecs = np.array([so3_log(rotation) for rotation in rotations]).reshape(-1, 3)
            for axis, index in (("x", 0), ("y", 1), ("z", 2)):
                columns.append((f"{which}_rotvec_{axis}_rad", rotvecs[:, index]))
        columns.append(("position_error_m", self.position_error))
        columns.append(("euler_error_rad", self.euler_error))
        columns.append(("angle_error_rad", self.angle_error))
        columns.append(("manipulability", self.manipulability))
        columns.append(("min_singular_value", self.min_singular_values))
        for j in range(self.objective_values.shape[1]):
            columns.append((f"objective{j + 1}", self.objective_values[:, j]))
        for j, name in enumerate(self.joint_names):
            columns.append((f"{name}_rad", self.joint_positions[:, j]))
            columns.append((f"{name}_reference_rad", self.joint_references[:, j]))
            columns.append((f"{name}_velocity_rad_s", self.joint_velocities[:, j]))
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow([name for name, _ in columns])
            writer.writerows(np.column_stack([values for _, values in columns]).tolist())


def _rms(values: FloatArray) -> float:
    return float(np.sqrt(np.mean(values**2)))


def simulate(
    controller: ClikController,
    trajectory: PoseTrajectory,
    q0: object = None,
    *,
    plant: Plant | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    label: str = "run",
) -> SimulationResult:
    """Run the controller along ``trajectory`` at a fixed rate.

    Each period: sample ``X_d, V_d`` at ``t_k``, compute ``θ̇`` at the measured ``θ``,
    integrate the reference ``q_ref += θ̇·dt`` (the outer loop of Section VI publishes
    references, not velocities) and let the plant move for ``dt``. The step gets ``dt`` and
    the last period's θ̇ (zeros at the start), from which the hard solvers (``"sns"``,
    ``"qp"``) build their joint-velocity box.

    Args:
        controller: The CLIK controller.
        trajectory: Desired pose and twist over time.
        q0: Initial joint positions [rad], default zeros (the paper's initial pose).
        plant: Default :class:`IdealPlant`.
        rate_hz: Control rate [Hz], default 100.
        duration: Simulated time [s], default the trajectory's duration.
        label: Name of the run, kept in the result.

    Returns:
        The time series at ``t_k = k / rate`` for every ``t_k ≤ duration``, that is
        ``⌊duration·rate⌋ + 1`` samples.

    Raises:
        InvalidInputError: On a bad ``q0``, rate or duration.
        UnreachableError: A desired position lies beyond the chain's reach; nothing ran.
        NumericalError: The controller produced a non-finite command.
    """
    chain = controller.chain
    q = chain.check_configuration(np.zeros(chain.dof) if q0 is None else q0, "q0")
    time = sample_times(trajectory.duration if duration is None else duration, rate_hz)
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
    check_reachable(chain, desired)
    q = plant.reset(q)
    reference = q.copy()
    # A diverging run overflows on its way to inf; the controller then raises NumericalError,
    # which says more than numpy's overflow warnings would.
    with np.errstate(over="ignore", invalid="ignore"):
        task_scale_min = _run_loop(controller, desired, plant, q, reference, dt, series)
    return SimulationResult(
        label=label,
        joint_names=chain.joint_names,
        lower=chain.lower,
        upper=chain.upper,
        velocity_limits=chain.velocity_limits,
        time=time,
        **series,
        task_scale_min=task_scale_min,
    )


def _run_loop(
    controller: ClikController,
    desired_samples: list[TrajectorySample],
    plant: Plant,
    q: FloatArray,
    reference: FloatArray,
    dt: float,
    series: dict[str, FloatArray],
) -> float:
    """Fill ``series``; return the smallest task scale of a hard solver (1 without one)."""
    previous_velocity = np.zeros_like(q)
    task_scale_min = 1.0
    for k, desired in enumerate(desired_samples):
        result = controller.step(q, desired, dt, previous_velocity)
        previous_velocity = result.joint_velocity
        task_scale_min = min((task_scale_min, *result.task_scales))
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
    return task_scale_min
