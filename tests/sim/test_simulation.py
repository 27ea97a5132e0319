"""Tests of pyclik.sim.simulation and plants: sampling, integration, servo lag, metrics, CSV."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest

from pyclik.control.controller import ClikController
from pyclik.errors import InvalidInputError, UnreachableError
from pyclik.paper import DAMPING_SQ, GAINS_KP2, ellipse_trajectory
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.batch import simulate_batch
from pyclik.sim.plants import FirstOrderServoPlant, IdealPlant
from pyclik.sim.simulation import SimulationResult, simulate, write_csv_header, write_csv_rows
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import LinearTimeScaling
from pyclik.typing import FloatArray

ARM = humanoid_arm("right")


def paper_controller() -> ClikController:
    return ClikController(ARM, solver="dls", gains=GAINS_KP2, damping_sq=DAMPING_SQ)


def angle_between(a: FloatArray, b: FloatArray) -> float:
    cos_angle = 0.5 * (float(np.trace(a.T @ b)) - 1.0)
    return math.acos(min(1.0, max(-1.0, cos_angle)))


@pytest.fixture(scope="module")
def paper_run() -> SimulationResult:
    return simulate(paper_controller(), ellipse_trajectory(10.0), rate_hz=100.0)


# --- sampling -----------------------------------------------------------------------------


def test_paper_ellipse_run_has_one_sample_per_period_plus_one(paper_run: SimulationResult) -> None:
    expected = round(10.0 * 100.0) + 1
    assert paper_run.time.shape == (expected,)
    assert paper_run.time[0] == 0.0
    assert paper_run.time[-1] == 10.0
    np.testing.assert_allclose(np.diff(paper_run.time), 0.01, atol=1e-12)
    for name in ("joint_positions", "joint_references", "joint_velocities"):
        assert getattr(paper_run, name).shape == (expected, 7)
    assert paper_run.desired_rotations.shape == (expected, 3, 3)
    assert paper_run.objective_values.shape == (expected, 0)


def test_paper_ellipse_run_starts_at_initial_pose(paper_run: SimulationResult) -> None:
    np.testing.assert_array_equal(paper_run.joint_positions[0], np.zeros(7))
    np.testing.assert_allclose(paper_run.actual_positions[0], [0.386, -0.325, -0.244], atol=1e-12)
    np.testing.assert_allclose(paper_run.desired_positions[-1], [0.386, -0.325, -0.244], atol=1e-12)


def test_paper_ellipse_run_tracks(paper_run: SimulationResult) -> None:
    metrics = paper_run.metrics()
    assert metrics.position_error_max < 5e-3
    assert metrics.angle_error_max < 5e-2
    assert metrics.limit_violation_samples == 0  # the humanoid has no limits


@pytest.mark.parametrize(
    ("duration", "rate"), [(0.3, 100.0), (0.7, 100.0), (1.1, 100.0), (1.0, 30.0), (0.5, 40.0)]
)
def test_sample_count_and_last_time(duration: float, rate: float) -> None:
    result = simulate(paper_controller(), ellipse_trajectory(10.0), rate_hz=rate, duration=duration)
    assert result.time.shape == (round(duration * rate) + 1,)
    assert result.time[-1] == duration


# --- integration --------------------------------------------------------------------------


def test_ideal_plant_is_explicit_euler_of_the_commanded_velocity() -> None:
    controller = paper_controller()
    trajectory = ellipse_trajectory(10.0)
    q0 = np.random.default_rng(0).normal(scale=0.05, size=7)
    result = simulate(controller, trajectory, q0, rate_hz=100.0, duration=0.5)
    q = q0.copy()
    for k in range(51):
        step = controller.step(q, trajectory.sample(0.01 * k))
        np.testing.assert_allclose(result.joint_positions[k], q, rtol=0, atol=1e-15)
        np.testing.assert_allclose(result.joint_velocities[k], step.joint_velocity, atol=1e-15)
        q = q + step.joint_velocity * 0.01
    np.testing.assert_array_equal(result.joint_references, result.joint_positions)


def test_recorded_poses_match_forward_kinematics() -> None:
    trajectory = ellipse_trajectory(10.0)
    result = simulate(paper_controller(), trajectory, rate_hz=100.0, duration=0.3)
    for k in (0, 10, 30):
        pose = forward_kinematics(ARM, result.joint_positions[k])
        np.testing.assert_allclose(result.actual_positions[k], pose.position, atol=1e-15)
        np.testing.assert_allclose(result.actual_rotations[k], pose.rotation, atol=1e-15)
        sample = trajectory.sample(float(result.time[k]))
        np.testing.assert_allclose(result.desired_positions[k], sample.position, atol=1e-15)
        angle = angle_between(sample.rotation, pose.rotation)
        assert result.angle_error[k] == pytest.approx(angle, abs=1e-9)
        position_error = math.sqrt(float(np.sum((sample.position - pose.position) ** 2)) / 3)
        assert result.position_error[k] == pytest.approx(position_error, abs=1e-15)


def test_ideal_plant_returns_copies() -> None:
    plant = IdealPlant()
    q0 = np.array([0.1, 0.2])
    measured = plant.reset(q0)
    q0[0] = 9.0
    assert measured[0] == 0.1
    reference = np.array([0.3, 0.4])
    out = plant.step(reference, 0.01)
    reference[0] = 9.0
    assert out[0] == 0.3


# --- first-order servo plant --------------------------------------------------------------


def test_servo_plant_one_step_is_exact_exponential() -> None:
    plant = FirstOrderServoPlant(bandwidth=20.0)
    q0 = np.array([0.5, -0.2, 1.0])
    reference = np.array([0.0, 0.3, 1.0])
    np.testing.assert_array_equal(plant.reset(q0), q0)
    q1 = plant.step(reference, 0.01)
    np.testing.assert_allclose(q1, reference + (q0 - reference) * math.exp(-0.2), atol=1e-15)


def test_servo_plant_converges_to_constant_reference_exponentially() -> None:
    bandwidth, dt = 15.0, 0.01
    plant = FirstOrderServoPlant(bandwidth)
    q0 = np.array([1.0, -2.0])
    reference = np.array([0.25, 0.5])
    plant.reset(q0)
    q = q0
    for k in range(1, 101):
        q = plant.step(reference, dt)
        # Solution of q̇ = ω_b (q_ref − q): q(t) = q_ref + (q0 − q_ref) e^(−ω_b t).
        expected = reference + (q0 - reference) * math.exp(-bandwidth * k * dt)
        np.testing.assert_allclose(q, expected, atol=1e-14)
    np.testing.assert_allclose(q, reference, atol=1e-6)


def test_servo_plant_in_the_loop_lags_the_reference() -> None:
    bandwidth = 30.0
    result = simulate(
        paper_controller(),
        ellipse_trajectory(10.0),
        plant=FirstOrderServoPlant(bandwidth),
        rate_hz=100.0,
        duration=0.5,
    )
    decay = math.exp(-bandwidth * 0.01)
    q, ref = result.joint_positions, result.joint_references
    np.testing.assert_allclose(q[1:], ref[1:] + (q[:-1] - ref[1:]) * decay, atol=1e-15)
    np.testing.assert_allclose(ref[1:], ref[:-1] + result.joint_velocities[:-1] * 0.01, atol=1e-15)
    assert np.max(np.abs(q[1:] - ref[1:])) > 0.0


@pytest.mark.parametrize("bandwidth", [0.0, -5.0, math.nan, math.inf])
def test_servo_plant_rejects_bad_bandwidth(bandwidth: float) -> None:
    with pytest.raises(InvalidInputError, match="bandwidth"):
        FirstOrderServoPlant(bandwidth)


# --- metrics ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def limited_run() -> SimulationResult:
    """A stationary target that makes joint 1 cross an upper limit of 0.1 rad."""
    q_target = np.array([0.6, -0.3, 0.2, -0.5, 0.4, 0.3, -0.2])
    target = forward_kinematics(ARM, q_target)
    trajectory = PoseTrajectory(
        LinePath(target.position, target.position),
        GeodesicRotation(target.rotation, target.rotation),
        LinearTimeScaling(1.0),
    )
    upper = np.full(7, np.inf)
    upper[0] = 0.1
    speed = np.full(7, np.inf)
    speed[0] = 0.5
    chain = ARM.with_limits(upper=upper, velocity_limits=speed)
    controller = ClikController(chain, solver="pinv", gains=5.0)
    q0 = q_target - 0.1
    q0[0] = 0.0
    return simulate(controller, trajectory, q0, rate_hz=100.0, duration=4.0)


def test_metrics_count_limit_violations(limited_run: SimulationResult) -> None:
    theta1 = limited_run.joint_positions[:, 0]
    over = [k for k, value in enumerate(theta1) if value > 0.1 + 1e-9]
    assert theta1[0] < 0.1
    assert 0 < len(over) < theta1.shape[0]  # the run does cross the limit
    metrics = limited_run.metrics()
    assert metrics.limit_violation_samples == len(over)
    assert metrics.worst_limit_excess == pytest.approx(float(np.max(theta1)) - 0.1, abs=1e-15)
    speeding = [k for k, row in enumerate(limited_run.joint_velocities) if abs(row[0]) > 0.5]
    assert len(speeding) > 0
    assert metrics.velocity_violation_samples == len(speeding)
    assert metrics.max_joint_speed == pytest.approx(
        float(np.max(np.abs(limited_run.joint_velocities))), rel=1e-15
    )


def test_metrics_summaries(limited_run: SimulationResult) -> None:
    metrics = limited_run.metrics()
    errors = [
        math.sqrt(float(np.mean((d - a) ** 2)))
        for d, a in zip(limited_run.desired_positions, limited_run.actual_positions, strict=True)
    ]
    assert metrics.position_error_max == pytest.approx(max(errors), rel=1e-12)
    assert metrics.position_error_rms == pytest.approx(
        math.sqrt(sum(e * e for e in errors) / len(errors)), rel=1e-12
    )
    angles = [
        angle_between(d, a)
        for d, a in zip(limited_run.desired_rotations, limited_run.actual_rotations, strict=True)
    ]
    assert metrics.angle_error_max == pytest.approx(max(angles), abs=1e-9)
    assert metrics.manipulability_min == pytest.approx(
        float(np.min(limited_run.manipulability)), rel=1e-15
    )
    # The run converges: the last sample is on target.
    assert errors[-1] < 1e-6
    assert set(metrics.to_dict()) >= {"limit_violation_samples", "position_error_max"}


def test_no_violation_within_limits(paper_run: SimulationResult) -> None:
    assert paper_run.metrics().worst_limit_excess == 0.0
    assert paper_run.metrics().velocity_violation_samples == 0


# --- CSV ----------------------------------------------------------------------------------


def test_write_csv_header_and_rows(tmp_path: Path, limited_run: SimulationResult) -> None:
    path = tmp_path / "run.csv"
    limited_run.write_csv(path)
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    assert len(body) == limited_run.time.shape[0]
    assert header[0] == "time_s"
    # time, 3 × (desired, actual), 2 rotation vectors, 4 errors and w, σ_min, no objective
    assert len(header) == 1 + 6 + 6 + 4 + 1 + 3 * 7
    assert len(set(header)) == len(header)
    for name in ("joint1_rad", "joint7_velocity_rad_s", "desired_x_m", "actual_z_m"):
        assert name in header
    assert all(len(row) == len(header) for row in body)
    column = header.index("joint1_rad")
    np.testing.assert_allclose(
        [float(row[column]) for row in body], limited_run.joint_positions[:, 0], rtol=1e-15
    )
    np.testing.assert_allclose([float(row[0]) for row in body], limited_run.time, rtol=1e-15)


def test_csv_rows_read_back_bit_for_bit(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    # Seeded doubles over the whole exponent range, signs, zeros, subnormals and extremes.
    bits = rng.integers(0, 2**63, size=(500, 7), dtype=np.uint64)
    finite = bits.view(np.float64)
    finite = np.where(np.isfinite(finite), finite, 1.0)
    special = np.array([[0.0, -0.0, 5e-324, -2.2250738585072014e-308, 1e-5, 1e16, 1.8e308]])
    rows = np.vstack([finite, special, rng.standard_normal((50, 7))])
    path = tmp_path / "rows.csv"
    with path.open("wb") as handle:
        write_csv_header(handle, [f"c{j}" for j in range(7)])
        write_csv_rows(handle, rows)
        write_csv_rows(handle, rows[:0])  # no rows: writes nothing
    lines = path.read_text().split("\n")
    assert lines[0] == ",".join(f"c{j}" for j in range(7))
    assert lines[-1] == ""
    back = np.array([[float(text) for text in line.split(",")] for line in lines[1:-1]])
    np.testing.assert_array_equal(back.view(np.uint64), rows.view(np.uint64))


def test_csv_rows_with_non_finite_values_read_back(tmp_path: Path) -> None:
    rows = np.array([[0.1, math.nan, math.inf], [-math.inf, 1e-300, -0.0]])
    path = tmp_path / "rows.csv"
    with path.open("wb") as handle:
        write_csv_rows(handle, rows)
    assert path.read_text().splitlines() == ["0.1,nan,inf", "-inf,1e-300,-0.0"]


def test_rows_are_copies(limited_run: SimulationResult) -> None:
    # A view would keep the whole result alive behind a few kept rows (pyclik.sim.stream).
    kept = limited_run.rows(slice(0, None, 10))
    np.testing.assert_array_equal(kept.joint_positions, limited_run.joint_positions[::10])
    assert not np.shares_memory(kept.joint_positions, limited_run.joint_positions)
    assert not np.shares_memory(kept.actual_rotations, limited_run.actual_rotations)


# --- bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize("q0", [np.zeros(6), np.zeros((7, 1)), [0.0] * 6 + [math.nan]])
def test_bad_q0_raises(q0: object) -> None:
    with pytest.raises(InvalidInputError, match="q0"):
        simulate(paper_controller(), ellipse_trajectory(10.0), q0, duration=0.1)


@pytest.mark.parametrize("rate", [0.0, -100.0, math.nan])
def test_bad_rate_raises(rate: float) -> None:
    with pytest.raises(InvalidInputError, match="rate_hz"):
        simulate(paper_controller(), ellipse_trajectory(10.0), rate_hz=rate, duration=0.1)


@pytest.mark.parametrize("duration", [0.0, -1.0])
def test_bad_duration_raises(duration: float) -> None:
    with pytest.raises(InvalidInputError, match="duration"):
        simulate(paper_controller(), ellipse_trajectory(10.0), duration=duration)


@pytest.mark.parametrize(("rate", "duration"), [(100.0, 1e12), (1e9, 10.0)])
def test_a_run_beyond_memory_is_refused_with_its_size_before_it_starts(
    rate: float, duration: float
) -> None:
    plant = RecordingPlant()
    size = r"samples would hold [\d.]+ [TP]B in memory at once \([\d.]+ kB each\)"
    with pytest.raises(
        InvalidInputError, match=re.escape(f"paper: {duration:g} s at {rate:g} Hz: ") + f".*{size}"
    ):
        simulate(
            paper_controller(),
            ellipse_trajectory(10.0),
            plant=plant,
            rate_hz=rate,
            duration=duration,
            label="paper",
        )
    assert plant.steps == 0
    with pytest.raises(InvalidInputError, match=rf"simulate_batch: .*{size}"):
        simulate_batch(
            [paper_controller()], [ellipse_trajectory(10.0)], rate_hz=rate, duration=duration
        )


class RecordingPlant(IdealPlant):
    def __init__(self) -> None:
        self.steps = 0

    def step(self, reference: FloatArray, dt: float) -> FloatArray:
        self.steps += 1
        return super().step(reference, dt)


def test_unreachable_trajectory_is_refused_before_any_command() -> None:
    left = humanoid_arm("left")
    plant = RecordingPlant()
    controller = ClikController(left, gains=GAINS_KP2, damping_sq=DAMPING_SQ)
    with pytest.raises(UnreachableError) as info:
        simulate(controller, ellipse_trajectory(), plant=plant)  # the right arm's ellipse
    message = str(info.value)
    assert "humanoid_left_arm" in message
    assert "t = 0 s" in message
    assert f"reach of {left.reach:.4f} m" in message
    assert plant.steps == 0


def test_left_arm_tracks_its_mirrored_ellipse() -> None:
    left = humanoid_arm("left")
    trajectory = ellipse_trajectory(side="left")
    start = forward_kinematics(left, np.zeros(7))
    np.testing.assert_allclose(trajectory.sample(0.0).position, start.position, atol=1e-12)
    np.testing.assert_allclose(trajectory.sample(10.0).position, start.position, atol=1e-12)
    controller = ClikController(left, gains=GAINS_KP2, damping_sq=DAMPING_SQ)
    assert simulate(controller, trajectory).metrics().position_error_max < 1e-3
