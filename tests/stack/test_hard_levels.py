"""SNS's hard levels: the equalities a stack must meet (its contacts, the limits' held rows)
are never damped, by the numpy reference and both compiled kernels alike.

Each case is a hard row ``[1, 0.005, 0.005] v = v_0`` whose big column's joint the box
pins, so that the joints left free meet it only through columns of 0.005 (σ = 0.007 < ε):
a damped inverse would miss it by a residual while SNS reports scale 1.
"""

from __future__ import annotations

import numpy as np
import pytest

from pyclik.control.compiled_sns import sns_kernel
from pyclik.control.sns import SnsResult, sns_solve
from pyclik.errors import InvalidInputError
from pyclik.stack.null_space import null_space_sns, workspace_size
from pyclik.stack.solvers import solve_sns
from pyclik.stack.stack import StackedRows
from pyclik.typing import FloatArray

THRESHOLD = 0.01
MAX_DAMPING_SQ = 1e-3
HARD_ROW = np.array([[1.0, 0.005, 0.005]])

Case = tuple[list[tuple[FloatArray, FloatArray]], FloatArray, FloatArray]

CASES: dict[str, Case] = {
    # The hard level saturates its big joint itself, and meets the rest with the others.
    "in its own solve": (
        [(HARD_ROW, np.array([0.01])), (np.array([[0.0, 1.0, -1.0]]), np.array([0.0]))],
        np.array([-1e-3, -10.0, -10.0]),
        np.array([1e-3, 10.0, 10.0]),
    ),
    # The level below saturates the big joint and compensates its move through the hard row.
    "in the compensation of a level below": (
        [(HARD_ROW, np.array([0.0])), (np.array([[0.0, 1.0, 0.0]]), np.array([5.0]))],
        np.array([-1e-4, -10.0, -10.0]),
        np.array([1e-4, 10.0, 10.0]),
    ),
}

TOO_FAR: Case = (
    [(HARD_ROW, np.array([0.2])), (np.array([[0.0, 1.0, 0.0]]), np.array([5.0]))],
    np.array([-1e-3, -10.0, -10.0]),
    np.array([1e-3, 10.0, 10.0]),
)
"""A hard row the box cannot meet: the free joints reach 0.101 of its 0.2."""


def reference(case: Case, hard_levels: int) -> SnsResult:
    tasks, lower, upper = case
    return sns_solve(
        tasks,
        lower,
        upper,
        threshold=THRESHOLD,
        max_damping_sq=MAX_DAMPING_SQ,
        hard_levels=hard_levels,
    )


def hard_residual(case: Case, velocity: FloatArray) -> float:
    (jacobian, target), *_ = case[0]
    return float(np.max(np.abs(jacobian @ velocity - target)))


@pytest.mark.parametrize("name", CASES)
def test_a_hard_level_is_met_exactly_where_the_free_joints_meet_it_ill_conditioned(
    name: str,
) -> None:
    case = CASES[name]
    result = reference(case, 1)
    assert result.task_scales[0] == 1.0
    assert result.damping_sq[0] == 0.0
    assert hard_residual(case, result.joint_velocity) <= 1e-12
    lower, upper = case[1], case[2]
    assert np.all(result.joint_velocity >= lower)
    assert np.all(result.joint_velocity <= upper)


@pytest.mark.parametrize("name", CASES)
def test_a_stacks_constraints_are_its_hard_level(name: str) -> None:
    tasks, lower, upper = CASES[name]
    rows = StackedRows(
        jacobian=np.vstack([jacobian for jacobian, _ in tasks]),
        velocity=np.concatenate([target for _, target in tasks]),
        weights=np.ones(len(tasks)),
        error=np.zeros(len(tasks)),
        level_ends=(1, 2),
        task_ends=(1, 2),
    )
    args = (rows, (lower, upper), None, THRESHOLD, MAX_DAMPING_SQ)
    constrained, _ = solve_sns(*args, constrained=True)
    assert hard_residual(CASES[name], constrained.joint_velocity) <= 1e-12
    # A stack without constraints keeps its first level a task level, damped as before.
    free, _ = solve_sns(*args)
    soft = reference(CASES[name], 0)
    np.testing.assert_array_equal(free.joint_velocity, soft.joint_velocity)
    assert hard_residual(CASES[name], soft.joint_velocity) > 1e-3


def test_a_hard_level_the_box_cannot_meet_is_scaled_not_damped() -> None:
    result = reference(TOO_FAR, 1)
    assert result.damping_sq[0] == 0.0
    assert 0.0 < result.task_scales[0] < 1.0
    # Met to its scale: the missing part is the one the scale reports, no damped residual.
    (jacobian, target), *_ = TOO_FAR[0]
    np.testing.assert_allclose(
        jacobian @ result.joint_velocity, result.task_scales[0] * target, rtol=0.0, atol=1e-12
    )


@pytest.mark.parametrize("name", [*CASES, "too far"])
def test_the_compiled_kernels_keep_the_hard_level_as_the_reference(name: str) -> None:
    case = CASES.get(name, TOO_FAR)
    tasks, lower, upper = case
    expected = reference(case, 1)
    jacobians = np.ascontiguousarray(np.vstack([jacobian for jacobian, _ in tasks]))
    velocities = np.concatenate([target for _, target in tasks])
    ends = np.array([1, 2], dtype=np.int64)
    n = lower.shape[0]
    secondary = np.zeros(n)
    settings = (lower, upper, secondary, False, THRESHOLD, MAX_DAMPING_SQ, 1)
    velocity, scales, damping = np.empty(n), np.empty(3), np.empty(3)
    saturated_by = np.empty(n, dtype=np.int64)
    outputs = (velocity, scales, saturated_by, damping)
    assert sns_kernel(jacobians, velocities, ends, *settings, *outputs)
    np.testing.assert_allclose(velocity, expected.joint_velocity, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(scales[:2], expected.task_scales, rtol=0.0, atol=1e-12)
    assert damping[0] == 0.0
    scratch = np.zeros(workspace_size(n, 1, 2))
    if null_space_sns(jacobians, velocities, ends, *settings, *outputs, scratch):
        np.testing.assert_allclose(velocity, expected.joint_velocity, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(scales[:2], expected.task_scales, rtol=0.0, atol=1e-12)
        assert damping[0] == 0.0


@pytest.mark.parametrize("hard_levels", [-1, 3, 0.5, True])
def test_a_count_of_hard_levels_that_is_not_one_is_refused(hard_levels: object) -> None:
    tasks, lower, upper = CASES["in its own solve"]
    with pytest.raises(InvalidInputError, match="hard_levels: expected a count from 0 to 2"):
        sns_solve(tasks, lower, upper, hard_levels=hard_levels)  # type: ignore[arg-type]
