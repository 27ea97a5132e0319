"""Tests of pyclik.control.objectives: joint-limit avoidance and manipulability."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from helpers import evaluate
from pyclik.control.objectives import JointLimitAvoidance, Manipulability, Sense
from pyclik.errors import InvalidInputError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import jacobian
from pyclik.typing import FloatArray

INF = math.inf
LOWER = np.array([-1.0, 0.0, -INF, -2.0, -0.5, -INF, 0.2])
UPPER = np.array([1.0, 0.05, INF, 0.5, INF, INF, 1.4])
LIMITED = np.array([True, True, False, True, False, False, True])
ARM = humanoid_arm("right")


def hand_cost(q: FloatArray) -> float:
    total = 0.0
    for qi, lo, hi in zip(q, LOWER, UPPER, strict=True):
        if math.isfinite(lo) and math.isfinite(hi):
            total += ((qi - 0.5 * (lo + hi)) / (hi - lo)) ** 2
    return total


def finite_difference(
    function: Callable[[FloatArray], float], q: FloatArray, h: float = 1e-6
) -> FloatArray:
    gradient = np.empty_like(q)
    for k in range(q.shape[0]):
        dq = np.zeros_like(q)
        dq[k] = h
        gradient[k] = (function(q + dq) - function(q - dq)) / (2 * h)
    return gradient


def svd_manipulability(chain: SerialChain, q: FloatArray) -> float:
    return float(np.prod(np.linalg.svd(jacobian(chain, q), compute_uv=False)))


@pytest.mark.parametrize("seed", range(5))
def test_joint_limit_value_matches_eq_ten(seed: int) -> None:
    q = np.random.default_rng(seed).uniform(-2.0, 2.0, size=7)
    objective = JointLimitAvoidance(LOWER, UPPER, gain=1.0)
    value, _ = evaluate(objective, q, np.zeros((6, 7)))
    assert value == pytest.approx(hand_cost(q), rel=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_joint_limit_gradient_matches_finite_differences(seed: int) -> None:
    q = np.random.default_rng(10 + seed).uniform(-2.0, 2.0, size=7)
    objective = JointLimitAvoidance(LOWER, UPPER, gain=1.0)
    _, gradient = evaluate(objective, q, np.zeros((6, 7)))
    np.testing.assert_allclose(gradient, finite_difference(hand_cost, q), atol=1e-6)


def test_joint_limit_value_at_mid_range_is_zero_and_at_limits_is_a_quarter_each() -> None:
    objective = JointLimitAvoidance(LOWER, UPPER, gain=1.0)
    mid = np.where(LIMITED, 0.5 * (np.where(LIMITED, LOWER, 0) + np.where(LIMITED, UPPER, 0)), 3.0)
    value, gradient = evaluate(objective, mid, np.zeros((6, 7)))
    assert value == 0.0
    np.testing.assert_array_equal(gradient, np.zeros(7))
    at_upper = np.where(LIMITED, UPPER, 3.0)
    value, _ = evaluate(objective, at_upper, np.zeros((6, 7)))
    assert value == pytest.approx(0.25 * int(np.sum(LIMITED)), rel=1e-12)


def test_only_limited_joints_contribute() -> None:
    objective = JointLimitAvoidance(LOWER, UPPER, gain=1.0)
    rng = np.random.default_rng(20)
    q = rng.uniform(-1.0, 1.0, size=7)
    value, gradient = evaluate(objective, q, np.zeros((6, 7)))
    np.testing.assert_array_equal(gradient[~LIMITED], np.zeros(int(np.sum(~LIMITED))))
    assert np.all(gradient[LIMITED] != 0.0)
    moved = q.copy()
    moved[~LIMITED] += rng.uniform(-50.0, 50.0, size=int(np.sum(~LIMITED)))
    moved_value, _ = evaluate(objective, moved, np.zeros((6, 7)))
    assert moved_value == value


def test_minimising_step_reduces_joint_limit_cost() -> None:
    objective = JointLimitAvoidance(LOWER, UPPER, gain=0.5)
    assert objective.sense is Sense.MINIMISE
    q = np.random.default_rng(21).uniform(-2.0, 2.0, size=7)
    value, gradient = evaluate(objective, q, np.zeros((6, 7)))
    stepped = q + 1e-3 * int(objective.sense) * objective.gain * gradient
    assert evaluate(objective, stepped, np.zeros((6, 7)))[0] < value


def test_from_chain_uses_chain_limits() -> None:
    chain = ARM.with_limits(lower=LOWER, upper=UPPER)
    objective = JointLimitAvoidance.from_chain(chain, gain=2.0)
    assert objective.dof == 7
    assert objective.gain == 2.0
    q = np.random.default_rng(22).uniform(-1.0, 1.0, size=7)
    assert evaluate(objective, q, np.zeros((6, 7)))[0] == pytest.approx(hand_cost(q), rel=1e-12)


@pytest.mark.parametrize(("index", "side"), [(0, "lower"), (3, "upper")])
def test_nan_limit_raises(index: int, side: str) -> None:
    lower, upper = LOWER.copy(), UPPER.copy()
    (lower if side == "lower" else upper)[index] = math.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        JointLimitAvoidance(lower, upper, gain=1.0)


def test_all_infinite_limits_raise() -> None:
    with pytest.raises(InvalidInputError, match="at least one joint"):
        JointLimitAvoidance(np.full(7, -INF), np.full(7, INF), gain=1.0)


def test_half_limited_joints_only_raise() -> None:
    lower = np.array([0.0, -INF])
    upper = np.array([INF, 1.0])
    with pytest.raises(InvalidInputError, match="at least one joint"):
        JointLimitAvoidance(lower, upper, gain=1.0)


@pytest.mark.parametrize("upper_value", [-1.0, -0.5])  # equal to lower, and below it
def test_upper_not_above_lower_raises(upper_value: float) -> None:
    upper = UPPER.copy()
    upper[0] = upper_value
    lower = LOWER.copy()
    lower[0] = -1.0 if upper_value == -1.0 else 0.0
    with pytest.raises(InvalidInputError, match="upper > lower"):
        JointLimitAvoidance(lower, upper, gain=1.0)


def test_mismatched_limit_lengths_raise() -> None:
    with pytest.raises(InvalidInputError, match="equal length"):
        JointLimitAvoidance(np.zeros(3), np.ones(4), gain=1.0)


@pytest.mark.parametrize("gain", [-1e-3, -2.0, math.nan])
def test_joint_limit_rejects_bad_gain(gain: float) -> None:
    with pytest.raises(InvalidInputError, match="gain"):
        JointLimitAvoidance(LOWER, UPPER, gain=gain)


@pytest.mark.parametrize("seed", range(5))
def test_manipulability_gradient_matches_finite_differences(seed: int) -> None:
    q = np.random.default_rng(30 + seed).uniform(-math.pi, math.pi, size=7)
    objective = Manipulability(gain=1.0)
    assert objective.sense is Sense.MAXIMISE
    assert objective.dof is None
    value, gradient = evaluate(objective, q, jacobian(ARM, q))
    assert value == pytest.approx(svd_manipulability(ARM, q), rel=1e-10)
    expected = finite_difference(lambda x: svd_manipulability(ARM, x), q)
    np.testing.assert_allclose(gradient, expected, atol=1e-7)


def test_maximising_step_increases_manipulability() -> None:
    q = np.random.default_rng(40).uniform(-math.pi, math.pi, size=7)
    objective = Manipulability(gain=1.0)
    value, gradient = evaluate(objective, q, jacobian(ARM, q))
    stepped = q + 1e-3 * int(objective.sense) * gradient
    assert svd_manipulability(ARM, stepped) > value


@pytest.mark.parametrize("gain", [-1e-3, -2.0, math.inf])
def test_manipulability_rejects_bad_gain(gain: float) -> None:
    with pytest.raises(InvalidInputError, match=r"Manipulability\.gain"):
        Manipulability(gain=gain)
