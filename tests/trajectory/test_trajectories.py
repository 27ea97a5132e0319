"""Tests of pyclik.trajectory.timing, paths and pose: scalings, twists by finite differences."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pyclik.errors import InvalidInputError, NotARotationError
from pyclik.geometry.rotations import so3_exp, so3_exp_many, so3_log, so3_log_many
from pyclik.paper import ellipse_trajectory
from pyclik.trajectory.paths import EllipsePath, LinePath, Path, PolylinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory, start_at
from pyclik.trajectory.sampling import chunk_times, sample_count, sample_times
from pyclik.trajectory.timing import LinearTimeScaling, QuinticTimeScaling, TimeScaling
from pyclik.typing import FloatArray

PAPER_P_I = np.array([0.386, -0.325, -0.244])
PAPER_R_I = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
DURATION = 4.0
STEP = 1e-6


def line_path() -> Path:
    return LinePath(np.array([0.1, -0.2, 0.3]), np.array([-0.4, 0.5, 0.2]))


def tilted_frame() -> tuple[FloatArray, FloatArray]:
    rotation = Rotation.from_rotvec([0.3, -0.5, 0.8]).as_matrix()
    return rotation[:, 0].copy(), rotation[:, 1].copy()


def ellipse_path() -> Path:
    u, v = tilted_frame()
    return EllipsePath(np.array([0.3, -0.1, 0.2]), 0.12, 0.05, u, v)


def circle_path() -> Path:
    u, v = tilted_frame()
    return EllipsePath.circle(np.array([0.2, 0.0, -0.1]), 0.07, u, v)


PATHS: dict[str, Callable[[], Path]] = {
    "line": line_path,
    "ellipse": ellipse_path,
    "circle": circle_path,
    "circle_yz": lambda: EllipsePath.circle(np.zeros(3), 0.1),
}
TIMINGS: dict[str, Callable[[float], TimeScaling]] = {
    "linear": LinearTimeScaling,
    "quintic": QuinticTimeScaling,
}


def random_orientation() -> GeodesicRotation:
    start = Rotation.from_rotvec([0.4, 0.1, -0.3]).as_matrix()
    end = Rotation.from_rotvec([-0.5, 1.2, 0.6]).as_matrix()
    return GeodesicRotation(start, end)


def build(path: str, timing: str) -> PoseTrajectory:
    return PoseTrajectory(PATHS[path](), random_orientation(), TIMINGS[timing](DURATION))


# --- twist vs finite differences ----------------------------------------------------------


@pytest.mark.parametrize("path", sorted(PATHS))
@pytest.mark.parametrize("timing", sorted(TIMINGS))
@pytest.mark.parametrize("fraction", [0.1, 0.37, 0.5, 0.81, 0.95])
def test_twist_matches_finite_differences(path: str, timing: str, fraction: float) -> None:
    trajectory = build(path, timing)
    t = fraction * DURATION
    plus, minus = trajectory.sample(t + STEP), trajectory.sample(t - STEP)
    twist = trajectory.sample(t).twist
    linear = (plus.position - minus.position) / (2 * STEP)
    angular = so3_log(plus.rotation @ minus.rotation.T) / (2 * STEP)
    np.testing.assert_allclose(twist[:3], linear, atol=1e-8)
    np.testing.assert_allclose(twist[3:], angular, atol=1e-8)
    assert np.linalg.norm(twist) > 1e-3  # interior samples are moving


# --- the paper's ellipse ------------------------------------------------------------------


def test_rotation_end_is_exact_for_rotations() -> None:
    orientation = random_orientation()
    end = Rotation.from_rotvec([-0.5, 1.2, 0.6]).as_matrix()
    np.testing.assert_allclose(orientation.rotation(1.0), end, atol=1e-12)
    np.testing.assert_allclose(orientation.rotation(0.0), orientation.start, atol=1e-15)


# --- timing -------------------------------------------------------------------------------


@pytest.mark.parametrize("path", sorted(PATHS))
def test_quintic_timing_has_zero_twist_at_ends(path: str) -> None:
    trajectory = build(path, "quintic")
    np.testing.assert_allclose(trajectory.sample(0.0).twist, np.zeros(6), atol=1e-15)
    np.testing.assert_allclose(trajectory.sample(DURATION).twist, np.zeros(6), atol=1e-15)
    assert np.linalg.norm(trajectory.sample(0.5 * DURATION).twist) > 1e-2


def test_quintic_time_scaling_values() -> None:
    timing = QuinticTimeScaling(2.0)
    for t in (0.0, 0.3, 1.0, 1.7, 2.0):
        tau = t / 2.0
        s, rate = timing(t)
        assert s == pytest.approx(10 * tau**3 - 15 * tau**4 + 6 * tau**5, abs=1e-13)
        expected_rate = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / 2.0
        assert rate == pytest.approx(expected_rate, abs=1e-13)


@pytest.mark.parametrize("path", sorted(PATHS))
@pytest.mark.parametrize("timing", sorted(TIMINGS))
def test_samples_outside_duration_are_held(path: str, timing: str) -> None:
    trajectory = build(path, timing)
    for t, end in (
        (-1.0, 0.0),
        (-1e-9, 0.0),
        (DURATION + 1e-9, DURATION),
        (DURATION + 5, DURATION),
    ):
        outside, at_end = trajectory.sample(t), trajectory.sample(end)
        assert outside.time == t
        np.testing.assert_allclose(outside.position, at_end.position, atol=1e-15)
        np.testing.assert_allclose(outside.rotation, at_end.rotation, atol=1e-15)
        np.testing.assert_array_equal(outside.twist, np.zeros(6))


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.5, 0.9, 1.0])
def test_linear_timing_angular_velocity_is_constant(fraction: float) -> None:
    trajectory = build("line", "linear")
    orientation = random_orientation()
    body = Rotation.from_matrix(orientation.start.T @ orientation.end).as_rotvec()
    expected = orientation.start @ body / DURATION  # ω = R_i log(R_iᵀ R_f) ṡ, ṡ = 1/T
    twist = trajectory.sample(fraction * DURATION).twist
    np.testing.assert_allclose(twist[3:], expected, atol=1e-12)


@pytest.mark.parametrize("fraction", [0.0, 0.3, 1.0])
def test_line_with_linear_timing_has_constant_linear_velocity(fraction: float) -> None:
    start, end = np.array([0.1, -0.2, 0.3]), np.array([-0.4, 0.5, 0.2])
    trajectory = build("line", "linear")
    twist = trajectory.sample(fraction * DURATION).twist
    np.testing.assert_allclose(twist[:3], (end - start) / DURATION, atol=1e-15)


def test_linear_time_scaling_values() -> None:
    timing = LinearTimeScaling(4.0)
    assert timing(1.0) == (0.25, 0.25)
    assert timing(4.0)[0] == 1.0
    assert timing(-1.0) == (0.0, 0.0)
    assert timing(5.0) == (1.0, 0.0)


def test_euler_of_sample_is_reported() -> None:
    sample = ellipse_trajectory(10.0).sample(0.0)
    np.testing.assert_allclose(sample.euler, [0.0, math.pi / 2, 0.0], atol=1e-15)


# --- bad input ----------------------------------------------------------------------------


@pytest.mark.parametrize("duration", [0.0, -1.5])
@pytest.mark.parametrize("timing", sorted(TIMINGS))
def test_non_positive_duration_raises(duration: float, timing: str) -> None:
    with pytest.raises(InvalidInputError, match=rf"duration.*{duration}"):
        TIMINGS[timing](duration)


@pytest.mark.parametrize(
    ("matrix", "pattern"),
    [
        (np.diag([1.0, 1.0, 2.0]), r"R_f.*= 3.*det = 2"),
        (np.diag([1.0, 1.0, -1.0]), r"R_f.*det = -1"),
        (np.zeros((3, 3)), r"R_f.*det = 0"),
    ],
)
def test_non_rotation_end_raises(matrix: FloatArray, pattern: str) -> None:
    with pytest.raises(NotARotationError, match=pattern):
        GeodesicRotation(PAPER_R_I, matrix)


def test_non_rotation_start_raises() -> None:
    with pytest.raises(NotARotationError, match="R_i"):
        GeodesicRotation(np.diag([1.0, -1.0, 1.0]), PAPER_R_I)


def test_rotation_of_wrong_shape_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"R_f.*\(3, 3\)"):
        GeodesicRotation(PAPER_R_I, np.eye(4))


def test_non_unit_ellipse_axis_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"first_axis.*unit.*norm 2"):
        EllipsePath(np.zeros(3), 0.1, 0.1, np.array([0.0, 2.0, 0.0]), np.array([0.0, 0.0, 1.0]))


def test_non_orthogonal_ellipse_axes_raise() -> None:
    with pytest.raises(InvalidInputError, match=r"second_axis.*orthogonal.*0\.6"):
        EllipsePath(np.zeros(3), 0.1, 0.1, np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.6, 0.8]))


@pytest.mark.parametrize("field", ["semi_axis_a", "semi_axis_b"])
def test_non_positive_semi_axis_raises(field: str) -> None:
    axes = {"semi_axis_a": 0.1, "semi_axis_b": 0.1, field: -0.2}
    with pytest.raises(InvalidInputError, match=rf"{field}.*-0\.2"):
        EllipsePath(np.zeros(3), axes["semi_axis_a"], axes["semi_axis_b"])


def test_line_endpoint_with_nan_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"P_f.*nan"):
        LinePath(np.zeros(3), np.array([0.0, math.nan, 0.0]))


@pytest.mark.parametrize("t", [math.nan, math.inf, -math.inf])
def test_non_finite_time_raises(t: float) -> None:
    trajectory = build("line", "linear")
    with pytest.raises(InvalidInputError, match=rf"t \[s\].*{t}"):
        trajectory.sample(t)


# --- whole arrays of t against the per-sample reference -------------------------------------


def _moved(path: str, timing: str) -> PoseTrajectory:
    """``build`` on a polyline through the path's points and moved, for the other paths."""
    trajectory = build(path, timing)
    corners = trajectory.path.positions(np.linspace(0.0, 1.0, 5))
    return start_at(
        PoseTrajectory(PolylinePath(corners), trajectory.orientation, trajectory.timing),
        np.array([0.1, -0.2, 0.05]),
        trajectory.orientation.end,
    )


@pytest.mark.parametrize("path", sorted(PATHS))
@pytest.mark.parametrize("timing", sorted(TIMINGS))
@pytest.mark.parametrize("moved", [False, True], ids=["path", "polyline_moved"])
def test_sample_many_matches_sample(path: str, timing: str, moved: bool) -> None:
    trajectory = _moved(path, timing) if moved else build(path, timing)
    # Before, inside and after [0, T], both ends exactly.
    times = np.concatenate([[-1.0, 0.0, DURATION, DURATION + 1.0], np.linspace(0, DURATION, 97)])
    many = trajectory.sample_many(times)
    for k, t in enumerate(times):
        one = trajectory.sample(float(t))
        for name, value in (
            ("positions", one.position),
            ("rotations", one.rotation),
            ("eulers", one.euler),
            ("twists", one.twist),
        ):
            np.testing.assert_allclose(getattr(many, name)[k], value, rtol=0, atol=1e-12)


def test_so3_exp_and_log_of_many_match_one_at_a_time() -> None:
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    # Zero, tiny, ordinary, near π and π itself.
    angles = np.concatenate(
        [[0.0, 1e-9, 1e-5], rng.uniform(0, np.pi, 32), np.pi - np.array([1e-4, 1e-7, 0.0])]
    )
    vectors = axes[: len(angles)] * angles[:, None]
    rotations = so3_exp_many(vectors)
    for vector, rotation, log in zip(vectors, rotations, so3_log_many(rotations), strict=True):
        np.testing.assert_allclose(rotation, so3_exp(vector), rtol=0, atol=1e-12)
        np.testing.assert_allclose(log, so3_log(rotation), rtol=0, atol=1e-12)


def test_sample_many_refuses_a_non_finite_time() -> None:
    with pytest.raises(InvalidInputError, match="finite"):
        build("line", "linear").sample_many(np.array([0.0, np.nan]))


@pytest.mark.parametrize(
    ("duration", "rate_hz", "message"),
    [
        (10.0, 1e-6, r"one sample, at t = 0; expected at least two \(a rate of at least 0\.1 Hz\)"),
        (1e300, 100.0, r"1e\+302 samples; expected at most 2\^53"),
        (1e308, 1e10, r"inf samples; expected at most 2\^53"),
    ],
)
def test_sample_count_refuses_one_sample_and_inexact_times(
    duration: float, rate_hz: float, message: str
) -> None:
    with pytest.raises(InvalidInputError, match=message):
        sample_count(duration, rate_hz)


def test_sample_count_counts_both_ends() -> None:
    assert sample_count(10.0, 100.0) == 1001
    assert sample_count(1.0, 1.0) == 2


def test_sample_times_refuses_what_would_not_fit_in_memory_and_says_its_size() -> None:
    message = (
        r"run: 1e\+12 s at 100 Hz: 100,000,000,000,001 samples would hold 108 PB in memory "
        r"at once \(1\.08 kB each\); expected at most .* half of this machine's memory"
    )
    with pytest.raises(InvalidInputError, match=message):
        sample_times(1e12, 100.0, 1072)
    np.testing.assert_array_equal(
        sample_times(0.05, 100.0, 1072), [0.0, 0.01, 0.02, 0.03, 0.04, 0.05]
    )


def test_chunk_times_are_the_rows_of_the_whole_runs_times() -> None:
    whole = sample_times(12.345, 1000.0, 0)
    np.testing.assert_array_equal(chunk_times(7000, 5346, 1000.0), whole[7000:])
