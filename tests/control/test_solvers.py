"""Tests of pyclik.control.solvers: pseudoinverse, damped least squares and null-space projector."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from pyclik.control.solvers import damped_least_squares, null_space_projector, pseudoinverse
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.kinematics import jacobian, thin_svd
from pyclik.typing import FloatArray


def random_jacobian(seed: int) -> FloatArray:
    result: FloatArray = np.random.default_rng(seed).normal(size=(6, 7))
    return result


def rank_five_jacobian(seed: int) -> FloatArray:
    rng = np.random.default_rng(seed)
    result: FloatArray = rng.normal(size=(6, 5)) @ rng.normal(size=(5, 7))
    return result


def humanoid_jacobian(seed: int) -> FloatArray:
    q = np.random.default_rng(seed).uniform(-math.pi, math.pi, size=7)
    return jacobian(humanoid_arm("right"), q)


def assert_projector_onto_null_space(j: FloatArray, n: FloatArray, rank: int) -> None:
    scale = float(np.linalg.norm(j))
    np.testing.assert_allclose(j @ n, np.zeros_like(j), atol=1e-12 * scale)
    np.testing.assert_allclose(n @ n, n, atol=1e-12)
    np.testing.assert_allclose(n, n.T, atol=1e-14)
    assert np.trace(n) == pytest.approx(j.shape[1] - rank, abs=1e-12)
    assert np.linalg.matrix_rank(n, tol=1e-9) == j.shape[1] - rank


def test_thin_svd_reconstructs_and_sorts() -> None:
    j = random_jacobian(0)
    u, sigma, vt = thin_svd(j)
    assert u.shape == (6, 6)
    assert sigma.shape == (6,)
    assert vt.shape == (6, 7)
    np.testing.assert_allclose((u * sigma) @ vt, j, atol=1e-13)
    assert np.all(np.diff(sigma) <= 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_pseudoinverse_equals_right_inverse_formula(seed: int) -> None:
    j = random_jacobian(seed)
    expected = j.T @ np.linalg.inv(j @ j.T)
    np.testing.assert_allclose(pseudoinverse(thin_svd(j)), expected, atol=1e-12)
    np.testing.assert_allclose(j @ pseudoinverse(thin_svd(j)), np.eye(6), atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_pseudoinverse_of_humanoid_jacobian(seed: int) -> None:
    j = humanoid_jacobian(seed)
    expected = j.T @ np.linalg.solve(j @ j.T, np.eye(6))
    np.testing.assert_allclose(pseudoinverse(thin_svd(j)), expected, atol=1e-9)


@pytest.mark.parametrize("seed", range(3))
def test_pseudoinverse_of_rank_deficient_matrix_is_moore_penrose(seed: int) -> None:
    j = rank_five_jacobian(seed)
    pinv = pseudoinverse(thin_svd(j))
    # The four Penrose conditions.
    np.testing.assert_allclose(j @ pinv @ j, j, atol=1e-11)
    np.testing.assert_allclose(pinv @ j @ pinv, pinv, atol=1e-11)
    np.testing.assert_allclose((j @ pinv).T, j @ pinv, atol=1e-11)
    np.testing.assert_allclose((pinv @ j).T, pinv @ j, atol=1e-11)
    assert np.all(np.isfinite(pinv))


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("damping_sq", [1e-3, 0.1, 2.0])
def test_damped_least_squares_equals_formula(seed: int, damping_sq: float) -> None:
    j = random_jacobian(seed)
    expected = np.linalg.solve(j.T @ j + damping_sq * np.eye(7), j.T)
    np.testing.assert_allclose(damped_least_squares(thin_svd(j), damping_sq), expected, atol=1e-12)
    # Equivalent right form Jᵀ(JJᵀ + λ²I)⁻¹.
    right = j.T @ np.linalg.inv(j @ j.T + damping_sq * np.eye(6))
    np.testing.assert_allclose(damped_least_squares(thin_svd(j), damping_sq), right, atol=1e-12)


def test_damped_least_squares_of_humanoid_jacobian() -> None:
    j = humanoid_jacobian(4)
    expected = np.linalg.solve(j.T @ j + 1e-3 * np.eye(7), j.T)
    np.testing.assert_allclose(damped_least_squares(thin_svd(j), 1e-3), expected, atol=1e-10)


@pytest.mark.parametrize("seed", range(3))
def test_damped_least_squares_tends_to_pseudoinverse(seed: int) -> None:
    j = random_jacobian(seed)
    svd = thin_svd(j)
    pinv = j.T @ np.linalg.inv(j @ j.T)
    errors = [
        float(np.max(np.abs(damped_least_squares(svd, damping_sq) - pinv)))
        for damping_sq in (1e-2, 1e-4, 1e-6, 1e-8)
    ]
    assert all(later < earlier for earlier, later in itertools.pairwise(errors))
    assert errors[-1] < 1e-6
    np.testing.assert_allclose(damped_least_squares(svd, 0.0), pinv, atol=1e-12)


def test_damped_least_squares_is_bounded_at_singularity() -> None:
    j = rank_five_jacobian(7)
    dls = damped_least_squares(thin_svd(j), 1e-3)
    assert np.all(np.isfinite(dls))
    # ‖J*‖ ≤ max σ/(σ² + λ²) ≤ 1/(2λ).
    assert np.linalg.norm(dls, 2) <= 1.0 / (2.0 * math.sqrt(1e-3)) + 1e-12


@pytest.mark.parametrize("seed", range(5))
def test_null_space_projector_of_random_jacobian(seed: int) -> None:
    j = random_jacobian(seed)
    n = null_space_projector(thin_svd(j))
    assert_projector_onto_null_space(j, n, rank=6)
    np.testing.assert_allclose(n, np.eye(7) - np.linalg.pinv(j) @ j, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_null_space_projector_of_humanoid_jacobian(seed: int) -> None:
    j = humanoid_jacobian(10 + seed)
    n = null_space_projector(thin_svd(j))
    assert_projector_onto_null_space(j, n, rank=6)


@pytest.mark.parametrize("seed", range(3))
def test_null_space_projector_of_rank_deficient_jacobian_has_rank_two(seed: int) -> None:
    j = rank_five_jacobian(20 + seed)
    assert np.linalg.matrix_rank(j) == 5
    n = null_space_projector(thin_svd(j))
    assert_projector_onto_null_space(j, n, rank=5)


def test_projected_vector_does_not_move_task() -> None:
    rng = np.random.default_rng(30)
    j = random_jacobian(30)
    v = rng.normal(size=7)
    projected = null_space_projector(thin_svd(j)) @ v
    np.testing.assert_allclose(j @ projected, np.zeros(6), atol=1e-12)
    # The projection removes exactly the row-space component.
    row_component = np.linalg.pinv(j) @ (j @ v)
    np.testing.assert_allclose(projected + row_component, v, atol=1e-12)
