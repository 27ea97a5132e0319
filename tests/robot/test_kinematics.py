"""Tests of pyclik.robot.kinematics: Jacobian, Hessian and manipulability by finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import random_rigid
from pyclik.errors import SingularityError
from pyclik.geometry.rotations import so3_log
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import (
    forward_kinematics,
    hessian_kernel,
    jacobian,
    joint_frames,
    manipulability,
    manipulability_gradient,
    singular_values,
)
from pyclik.typing import FloatArray

STEP = 1e-6


def general_chain() -> SerialChain:
    """A 7-joint chain with arbitrary placements and non-z axes."""
    rng = np.random.default_rng(99)
    return SerialChain.from_placements(
        "general",
        [random_rigid(rng, 0.3) for _ in range(7)],
        rng.normal(size=(7, 3)),
        random_rigid(rng, 0.3),
    )


def mixed_chain() -> SerialChain:
    """The general chain with joints 1, 4 and 7 prismatic (the first and last too)."""
    chain = general_chain()
    kinds = ["prismatic" if j in (0, 3, 6) else "revolute" for j in range(7)]
    return SerialChain.from_placements(
        "mixed", chain.placements, chain.axes, chain.tool, joint_kinds=kinds
    )


CHAINS = {
    "right": humanoid_arm("right"),
    "left": humanoid_arm("left"),
    "general": general_chain(),
    "mixed": mixed_chain(),
}


def fd_jacobian(chain: SerialChain, q: FloatArray, h: float = STEP) -> FloatArray:
    """Central differences of FK: positions, and so3_log(R(q+h) R(q-h)ᵀ)/(2h)."""
    n = q.shape[0]
    result = np.empty((6, n))
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = h
        plus = forward_kinematics(chain, q + dq)
        minus = forward_kinematics(chain, q - dq)
        result[:3, k] = (plus.position - minus.position) / (2 * h)
        result[3:, k] = so3_log(plus.rotation @ minus.rotation.T) / (2 * h)
    return result


def fd_manipulability(chain: SerialChain, q: FloatArray, h: float = STEP) -> FloatArray:
    n = q.shape[0]
    gradient = np.empty(n)
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = h
        gradient[k] = (manipulability(chain, q + dq) - manipulability(chain, q - dq)) / (2 * h)
    return gradient


def configurations(seed: int, count: int = 5) -> list[FloatArray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(-math.pi, math.pi, size=7) for _ in range(count)]


@pytest.mark.parametrize("name", sorted(CHAINS))
def test_jacobian_matches_finite_differences(name: str) -> None:
    chain = CHAINS[name]
    for q in configurations(1):
        np.testing.assert_allclose(jacobian(chain, q), fd_jacobian(chain, q), atol=1e-7)


@pytest.mark.parametrize("name", ["right", "left"])
def test_jacobian_at_zero_matches_finite_differences(name: str) -> None:
    chain = CHAINS[name]
    q = np.zeros(7)
    np.testing.assert_allclose(jacobian(chain, q), fd_jacobian(chain, q), atol=1e-7)


@pytest.mark.parametrize("name", sorted(CHAINS))
def test_hessian_matches_finite_differences_of_jacobian(name: str) -> None:
    chain = CHAINS[name]
    for q in configurations(2):
        hessian = hessian_kernel(jacobian(chain, q))
        assert hessian.shape == (7, 6, 7)
        for k in range(7):
            dq = np.zeros(7)
            dq[k] = STEP
            expected = (jacobian(chain, q + dq) - jacobian(chain, q - dq)) / (2 * STEP)
            np.testing.assert_allclose(hessian[k], expected, atol=1e-7)


@pytest.mark.parametrize("name", sorted(CHAINS))
def test_manipulability_is_product_of_singular_values(name: str) -> None:
    chain = CHAINS[name]
    for q in configurations(3):
        sigma = np.linalg.svd(jacobian(chain, q), compute_uv=False)
        assert manipulability(chain, q) == pytest.approx(float(np.prod(sigma)), rel=1e-10)
        np.testing.assert_allclose(singular_values(chain, q), sigma, rtol=1e-12)


@pytest.mark.parametrize("name", sorted(CHAINS))
def test_manipulability_gradient_matches_finite_differences(name: str) -> None:
    chain = CHAINS[name]
    for q in configurations(4):
        gradient = manipulability_gradient(chain, q)
        np.testing.assert_allclose(gradient, fd_manipulability(chain, q), atol=1e-7)


def test_prismatic_joint_slides_the_tool_along_its_axis_without_turning_it() -> None:
    chain = CHAINS["mixed"]
    q = configurations(5, 1)[0]
    moved = q.copy()
    moved[3] += 0.25
    before, after = forward_kinematics(chain, q), forward_kinematics(chain, moved)
    axis = joint_frames(chain, q)[3, :3, :3] @ chain.axes[3]
    np.testing.assert_allclose(after.position - before.position, 0.25 * axis, atol=1e-12)
    np.testing.assert_allclose(after.rotation, before.rotation, atol=1e-12)
    column = jacobian(chain, q)[:, 3]
    np.testing.assert_allclose(column, np.concatenate([axis, np.zeros(3)]), atol=1e-12)


def test_joint_frames_end_at_last_joint() -> None:
    chain = CHAINS["right"]
    q = configurations(5, 1)[0]
    frames = joint_frames(chain, q)
    assert frames.shape == (7, 4, 4)
    # The humanoid's tool frame is the last DH frame (no tool offset).
    np.testing.assert_allclose(frames[-1], forward_kinematics(chain, q).matrix, atol=1e-15)
    # Each joint axis is the z axis of its frame: the angular Jacobian columns.
    np.testing.assert_allclose(jacobian(chain, q)[3:], frames[:, :3, 2].T, atol=1e-15)


def elbow_straight(seed: int) -> FloatArray:
    # q4 = π/2 cancels the −π/2 offset of Table I: the elbow is fully stretched.
    rng = np.random.default_rng(seed)
    q = rng.uniform(-math.pi, math.pi, size=7)
    q[3] = math.pi / 2
    return q


def coincident_axes_chain() -> SerialChain:
    """Six joints, the first two with the same axis through the same point: rank ≤ 5."""
    rng = np.random.default_rng(7)
    placements = [np.eye(4), np.eye(4)] + [random_rigid(rng, 0.3) for _ in range(4)]
    return SerialChain.from_placements("coincident", placements, np.tile([0, 0, 1.0], (6, 1)))


SINGULAR_CASES = [(CHAINS["right"], elbow_straight(seed)) for seed in range(6)] + [
    (coincident_axes_chain(), np.random.default_rng(8).uniform(-1.0, 1.0, size=6))
]


@pytest.mark.parametrize(
    ("chain", "q"),
    SINGULAR_CASES,
    ids=[f"elbow_straight_{seed}" for seed in range(6)] + ["coincident_axes"],
)
def test_manipulability_gradient_raises_at_singularity(chain: SerialChain, q: FloatArray) -> None:
    sigma = np.linalg.svd(jacobian(chain, q), compute_uv=False)
    assert sigma[-1] < 1e-14 * sigma[0]  # the configuration really is singular
    with pytest.raises(SingularityError, match=chain.name):
        manipulability_gradient(chain, q)


def test_elbow_straight_has_one_lost_direction() -> None:
    sigma = singular_values(CHAINS["right"], elbow_straight(0))
    assert sigma[-2] > 1e-4
    assert sigma[-1] < 1e-14
