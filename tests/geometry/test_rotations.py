"""Tests of pyclik.geometry.rotations: exp/log maps, rotation error, projection, Euler angles."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pyclik.geometry.rotations import (
    euler_zyx,
    geodesic_angle,
    project_to_so3,
    quaternion_matrix,
    rotation_error,
    rpy_matrix,
    skew,
    so3_exp,
    so3_log,
    wrap_angle,
)
from pyclik.typing import FloatArray

PAPER_R_I = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])

SMALL_ANGLES = [1e-9, 1e-6, 1e-4 * (1.0 - 1e-9), 1e-4, 1e-4 * (1.0 + 1e-9)]
NEAR_PI_ANGLES = [
    math.pi - 1e-9,
    math.pi - 1e-6,
    math.pi - 1e-3 - 1e-9,
    math.pi - 1e-3,
    math.pi - 1e-3 + 1e-9,
]


def random_unit(rng: np.random.Generator) -> FloatArray:
    v = rng.normal(size=3)
    result: FloatArray = v / np.linalg.norm(v)
    return result


def rz(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def ry(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rx(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rodrigues(axis: FloatArray, angle: float) -> FloatArray:
    """Textbook Rodrigues formula, independent of pyclik (no series expansion)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    result: FloatArray = np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)
    return result


def angle_between(a: FloatArray, b: FloatArray) -> float:
    """Geodesic angle between two rotations from the trace, independent of so3_log."""
    cos_angle = 0.5 * (float(np.trace(a.T @ b)) - 1.0)
    return math.acos(min(1.0, max(-1.0, cos_angle)))


def assert_rotation(matrix: FloatArray, atol: float = 1e-12) -> None:
    np.testing.assert_allclose(matrix.T @ matrix, np.eye(3), atol=atol)
    assert np.linalg.det(matrix) == pytest.approx(1.0, abs=atol)


# --- skew ---------------------------------------------------------------------------------


def test_skew_is_cross_product() -> None:
    rng = np.random.default_rng(1)
    v, w = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(skew(v) @ w, np.cross(v, w), atol=1e-15)
    np.testing.assert_allclose(skew(v).T, -skew(v), atol=0.0)


# --- exp / log ----------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_exp_matches_scipy_at_random_vectors(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(20):
        phi = rng.uniform(-2.0, 2.0, size=3)
        expected = Rotation.from_rotvec(phi).as_matrix()
        np.testing.assert_allclose(so3_exp(phi), expected, atol=1e-14)


@pytest.mark.parametrize("seed", range(5))
def test_log_exp_round_trip_at_random_vectors(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    for _ in range(20):
        angle = rng.uniform(0.0, math.pi - 1e-2)
        phi = angle * random_unit(rng)
        np.testing.assert_allclose(so3_log(so3_exp(phi)), phi, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_exp_log_round_trip_at_random_rotations(seed: int) -> None:
    rotations = Rotation.random(20, random_state=seed).as_matrix()
    for rotation in rotations:
        phi = so3_log(rotation)
        assert np.linalg.norm(phi) <= math.pi + 1e-15
        np.testing.assert_allclose(so3_exp(phi), rotation, atol=1e-12)


@pytest.mark.parametrize("angle", SMALL_ANGLES + NEAR_PI_ANGLES)
def test_round_trips_near_zero_and_pi(angle: float) -> None:
    rng = np.random.default_rng(7)
    for _ in range(10):
        axis = random_unit(rng)
        phi = angle * axis
        rotation = rodrigues(axis, angle)
        np.testing.assert_allclose(so3_exp(phi), rotation, atol=1e-15)
        np.testing.assert_allclose(so3_log(rotation), phi, atol=1e-12)
        np.testing.assert_allclose(so3_exp(so3_log(rotation)), rotation, atol=1e-12)


def test_log_of_identity_is_zero() -> None:
    np.testing.assert_array_equal(so3_log(np.eye(3)), np.zeros(3))
    np.testing.assert_array_equal(so3_exp(np.zeros(3)), np.eye(3))


@pytest.mark.parametrize(
    "axis",
    [
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 1.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        np.array([1.0, 2.0, -2.0]) / 3.0,
        np.array([-0.6, 0.0, 0.8]),
    ],
)
def test_log_at_exactly_pi(axis: FloatArray) -> None:
    rotation = 2.0 * np.outer(axis, axis) - np.eye(3)  # exactly a half turn about axis
    phi = so3_log(rotation)
    assert np.linalg.norm(phi) == pytest.approx(math.pi, abs=1e-12)
    # The sign of the axis is ambiguous at π: compare the rotations, and the axis up to sign.
    np.testing.assert_allclose(so3_exp(phi), rotation, atol=1e-12)
    assert abs(abs(float(phi @ axis)) - math.pi) < 1e-12


def test_log_at_pi_of_random_half_turns() -> None:
    rng = np.random.default_rng(11)
    for _ in range(20):
        axis = random_unit(rng)
        rotation = rodrigues(axis, math.pi)
        phi = so3_log(rotation)
        assert np.linalg.norm(phi) == pytest.approx(math.pi, abs=1e-12)
        np.testing.assert_allclose(so3_exp(phi), rotation, atol=1e-12)


# --- rotation error -----------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_rotation_error_turns_actual_into_desired(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    actual = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
    delta = rng.uniform(0.1, 2.5) * random_unit(rng)
    desired = rodrigues(delta / np.linalg.norm(delta), float(np.linalg.norm(delta))) @ actual
    error = rotation_error(desired, actual)
    # exp(e) R = R_d: the error is a base-frame rotation vector taking R to R_d.
    np.testing.assert_allclose(so3_exp(error), desired @ actual.T, atol=1e-12)
    np.testing.assert_allclose(error, delta, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_angular_velocity_along_rotation_error_reduces_it(seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    actual = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
    desired = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
    before = angle_between(desired, actual)
    error = rotation_error(desired, actual)
    assert np.linalg.norm(error) == pytest.approx(before, abs=1e-9)
    step = 0.1
    closer = so3_exp(step * error) @ actual
    farther = so3_exp(-step * error) @ actual
    assert angle_between(desired, closer) == pytest.approx((1.0 - step) * before, abs=1e-9)
    assert angle_between(desired, farther) > before


def test_geodesic_angle_matches_trace_formula() -> None:
    rng = np.random.default_rng(12)
    for _ in range(10):
        a = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
        b = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
        assert geodesic_angle(a, b) == pytest.approx(angle_between(a, b), abs=1e-9)


# --- projection ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_project_to_so3_returns_proper_rotation(seed: int) -> None:
    rng = np.random.default_rng(400 + seed)
    matrix = rng.normal(size=(3, 3))
    assert_rotation(project_to_so3(matrix))


@pytest.mark.parametrize("seed", range(5))
def test_project_to_so3_is_identity_on_rotations(seed: int) -> None:
    rotation = Rotation.random(random_state=seed).as_matrix()
    np.testing.assert_allclose(project_to_so3(rotation), rotation, atol=1e-14)


def test_project_to_so3_matches_polar_factor_for_nearly_orthogonal_input() -> None:
    rng = np.random.default_rng(13)
    rotation = Rotation.random(random_state=5).as_matrix()
    matrix = rotation + 1e-3 * rng.normal(size=(3, 3))
    # Nearest orthogonal matrix = polar factor M (MᵀM)^(-1/2); det > 0 here, so a rotation.
    eigenvalues, eigenvectors = np.linalg.eigh(matrix.T @ matrix)
    inverse_sqrt = eigenvectors @ np.diag(eigenvalues**-0.5) @ eigenvectors.T
    np.testing.assert_allclose(project_to_so3(matrix), matrix @ inverse_sqrt, atol=1e-12)


def test_project_to_so3_fixes_near_reflection() -> None:
    rotation = Rotation.random(random_state=21).as_matrix()
    # R·diag(1, 1, −0.9) has det < 0; the nearest rotation flips the smallest singular
    # direction, which gives back R (tr(QᵀM) is 1.1 for Q = R and 0.9 for the other flips).
    matrix = rotation @ np.diag([1.0, 1.0, -0.9])
    assert np.linalg.det(matrix) < 0.0
    projected = project_to_so3(matrix)
    assert_rotation(projected)
    np.testing.assert_allclose(projected, rotation, atol=1e-12)


def test_project_to_so3_of_noisy_reflection_has_det_plus_one() -> None:
    rng = np.random.default_rng(22)
    matrix = np.diag([1.0, 1.0, -1.0]) + 1e-3 * rng.normal(size=(3, 3))
    assert np.linalg.det(matrix) < 0.0
    assert_rotation(project_to_so3(matrix))


# --- Euler angles -------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_euler_zyx_at_random_non_singular_angles(seed: int) -> None:
    rng = np.random.default_rng(500 + seed)
    for _ in range(10):
        alpha = rng.uniform(-math.pi + 1e-3, math.pi)
        beta = rng.uniform(-math.pi / 2 + 0.05, math.pi / 2 - 0.05)
        gamma = rng.uniform(-math.pi + 1e-3, math.pi)
        rotation = rz(alpha) @ ry(beta) @ rx(gamma)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            angles = euler_zyx(rotation)
        assert angles.shape == (3,)
        np.testing.assert_allclose(angles, [alpha, beta, gamma], atol=1e-12)
        a, b, c = angles
        np.testing.assert_allclose(rz(a) @ ry(b) @ rx(c), rotation, atol=1e-12)


def test_euler_zyx_at_paper_gimbal_lock_sets_gamma_zero_without_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        angles = euler_zyx(PAPER_R_I)
    alpha, beta, gamma = angles
    assert gamma == 0.0
    assert beta == pytest.approx(math.pi / 2, abs=1e-15)
    assert alpha == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(rz(alpha) @ ry(beta) @ rx(gamma), PAPER_R_I, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.7, -2.0, math.pi])
@pytest.mark.parametrize("beta_sign", [1.0, -1.0])
def test_euler_zyx_at_gimbal_lock_both_signs(alpha: float, beta_sign: float) -> None:
    # Ry(±π/2) written exactly, so cos β is exactly zero.
    ry_lock = np.array([[0.0, 0.0, beta_sign], [0.0, 1.0, 0.0], [-beta_sign, 0.0, 0.0]])
    rotation = rz(alpha) @ ry_lock @ rx(0.4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a, b, c = euler_zyx(rotation)
    assert c == 0.0
    assert b == pytest.approx(beta_sign * math.pi / 2, abs=1e-15)
    np.testing.assert_allclose(rz(a) @ ry(b) @ rx(c), rotation, atol=1e-12)


@pytest.mark.parametrize("distance", [1e-13, 1e-10, 1e-8])
def test_euler_zyx_near_gimbal_lock_reconstructs_rotation(distance: float) -> None:
    # Close to (not at) the lock the angles are ill-conditioned but still exist: whatever
    # split of α and γ is returned must reproduce R, and no warning may escape.
    rotation = rz(0.3) @ ry(math.pi / 2 - distance) @ rx(0.7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a, b, c = euler_zyx(rotation)
    np.testing.assert_allclose(rz(a) @ ry(b) @ rx(c), rotation, atol=1e-12)


def test_euler_zyx_batch_matches_single_calls() -> None:
    rotations = np.stack(
        [*Rotation.random(4, random_state=3).as_matrix(), PAPER_R_I, rz(0.5) @ PAPER_R_I]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        batch = euler_zyx(rotations)
        singles = np.stack([euler_zyx(r) for r in rotations])
    assert batch.shape == (6, 3)
    np.testing.assert_allclose(batch, singles, atol=0.0)
    for (a, b, c), rotation in zip(batch, rotations, strict=True):
        np.testing.assert_allclose(rz(a) @ ry(b) @ rx(c), rotation, atol=1e-12)
    assert batch[4, 2] == 0.0
    assert batch[5, 0] == pytest.approx(0.5, abs=1e-15)


# --- wrap_angle ---------------------------------------------------------------------------


def test_wrap_angle_range_and_equivalence_at_random_values() -> None:
    rng = np.random.default_rng(700)
    angles = rng.uniform(-50.0, 50.0, size=10_000)
    wrapped = wrap_angle(angles)
    assert np.all(wrapped > -math.pi)
    assert np.all(wrapped <= math.pi)
    turns = (angles - wrapped) / (2.0 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
    inside = np.abs(angles) < math.pi
    np.testing.assert_allclose(wrapped[inside], angles[inside], atol=1e-14)


@pytest.mark.parametrize(
    "angle",
    [
        math.pi,
        -math.pi,
        3.0 * math.pi,
        -3.0 * math.pi,
        np.nextafter(math.pi, math.inf),
        np.nextafter(-math.pi, -math.inf),
        np.nextafter(-math.pi, math.inf),
        2.0 * math.pi,
        0.0,
    ],
)
def test_wrap_angle_edges_stay_in_half_open_interval(angle: float) -> None:
    wrapped = float(wrap_angle(np.array(angle)))
    assert -math.pi < wrapped <= math.pi
    turns = (angle - wrapped) / (2.0 * math.pi)
    assert turns == pytest.approx(round(turns), abs=1e-12)


def test_wrap_angle_maps_minus_pi_to_pi() -> None:
    assert float(wrap_angle(np.array(-math.pi))) == pytest.approx(math.pi, abs=1e-15)
    assert float(wrap_angle(np.array(math.pi))) == pytest.approx(math.pi, abs=1e-15)


def test_rpy_and_quaternion_matrices_match_scipy() -> None:
    rng = np.random.default_rng(21)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-np.pi, np.pi, 3)
        expected = Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix()
        np.testing.assert_allclose(rpy_matrix(roll, pitch, yaw), expected, atol=1e-14)
        x, y, z, w = rng.normal(size=4)
        expected = Rotation.from_quat([x, y, z, w]).as_matrix()
        np.testing.assert_allclose(quaternion_matrix(w, x, y, z), expected, atol=1e-14)
