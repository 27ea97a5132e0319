"""The stack's SNS through null-space bases: the general kernel's step, decided the same way.

:func:`pyclik.stack.null_space.null_space_sns` against
:func:`pyclik.control.compiled_sns.sns_kernel` on the same rows, and the compiled stack
that takes it against the numpy reference along closed loops that saturate now and then.
"""

from __future__ import annotations

import numpy as np
import pytest

from helpers import limited_humanoid_tree
from pyclik.control.compiled_sns import sns_kernel
from pyclik.control.sns import DEFAULT_MAX_DAMPING_SQ, DEFAULT_THRESHOLD
from pyclik.limits import JointBox
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.null_space import null_space_sns, workspace_size
from pyclik.tasks import FrameTask, PostureTask, RelativeFrameTask
from pyclik.typing import FloatArray, IntArray

DT = 0.01
N = 14

Outputs = tuple[FloatArray, FloatArray, IntArray, FloatArray]
"""The velocity, the levels' scales, the joints' saturating level and the levels' λ²."""


def both_solvers(
    jacobians: FloatArray, velocities: FloatArray, level_ends: list[int], bound: float
) -> tuple[bool, Outputs, Outputs]:
    """Whether ``null_space_sns`` solved the rows in the box ±bound, its outputs, the kernel's."""
    ends = np.array(level_ends, dtype=np.int64)
    lower, upper = np.full(N, -bound), np.full(N, bound)
    secondary = np.zeros(N)

    def outputs() -> Outputs:
        levels = len(level_ends) + 1
        return np.empty(N), np.empty(levels), np.empty(N, dtype=np.int64), np.empty(levels)

    fast, general = outputs(), outputs()
    widest = int(np.max(np.diff(np.concatenate([[0], ends]))))
    solved = null_space_sns(
        jacobians,
        velocities,
        ends,
        lower,
        upper,
        secondary,
        False,
        DEFAULT_THRESHOLD,
        DEFAULT_MAX_DAMPING_SQ,
        0,
        fast[0],
        fast[1],
        fast[2],
        fast[3],
        np.zeros(workspace_size(N, widest, len(level_ends))),
    )
    assert sns_kernel(
        jacobians,
        velocities,
        ends,
        lower,
        upper,
        secondary,
        False,
        DEFAULT_THRESHOLD,
        DEFAULT_MAX_DAMPING_SQ,
        0,
        general[0],
        general[1],
        general[2],
        general[3],
    )
    return solved, fast, general


def assert_same(fast: Outputs, general: Outputs) -> None:
    velocity, scales, saturated_by, damping = fast
    np.testing.assert_allclose(velocity, general[0], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(scales, general[1], rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(saturated_by, general[2])
    np.testing.assert_allclose(damping, general[3], rtol=0.0, atol=1e-15)


@pytest.mark.parametrize("posture_root", [DEFAULT_THRESHOLD, 0.1, 1.0])
def test_two_hands_and_a_posture_inside_the_box_are_solved_as_the_kernel_solves_them(
    posture_root: float,
) -> None:
    # The posture's rows are posture_root × I: at ε itself its restricted σ_min is ε.
    rng = np.random.default_rng(3)
    for _ in range(50):
        jacobians = np.vstack([rng.normal(size=(12, N)), posture_root * np.eye(N)])
        velocities = 0.05 * rng.normal(size=12 + N)
        solved, fast, general = both_solvers(jacobians, velocities, [12, 12 + N], 10.0)
        assert solved
        assert_same(fast, general)


def test_a_damped_last_level_is_solved_and_a_damped_upper_one_is_left_to_the_kernel() -> None:
    rng = np.random.default_rng(4)
    hands = rng.normal(size=(12, N))
    posture = 0.5 * DEFAULT_THRESHOLD * np.eye(N)  # σ_min ε/2: λ² = 3/4 λ²_max
    velocities = 0.01 * rng.normal(size=12 + N)
    solved, fast, general = both_solvers(np.vstack([hands, posture]), velocities, [12, 26], 10.0)
    assert solved
    assert fast[3][1] == pytest.approx(0.75 * DEFAULT_MAX_DAMPING_SQ, rel=1e-12)
    assert_same(fast, general)
    near_singular = hands.copy()
    near_singular[11] = near_singular[10] + 1e-3 * rng.normal(size=N)
    solved, _, _ = both_solvers(np.vstack([near_singular, posture]), velocities, [12, 26], 10.0)
    assert not solved


def test_joints_saturated_one_at_a_time_are_the_kernels() -> None:
    rng = np.random.default_rng(5)
    solved_saturating = 0
    for _ in range(50):
        jacobians = np.vstack([rng.normal(size=(12, N)), 0.1 * np.eye(N)])
        velocities = 0.1 * rng.normal(size=12 + N)
        solved, fast, general = both_solvers(jacobians, velocities, [12, 12 + N], 0.3)
        if solved:
            assert_same(fast, general)
            solved_saturating += bool(np.any(general[2] >= 0))
    assert solved_saturating >= 25  # most of the draws saturate a joint or two


def test_a_level_the_box_cannot_meet_even_saturated_is_left_to_the_kernel() -> None:
    rng = np.random.default_rng(5)
    jacobians = np.vstack([rng.normal(size=(12, N)), np.eye(N)])
    velocities = rng.normal(size=12 + N)
    solved, _, general = both_solvers(jacobians, velocities, [12, 12 + N], 1e-3)
    assert not solved
    assert general[1][0] < 1.0  # the kernel scaled the hands' level


def two_hands_stack(tree: KinematicTree, q: FloatArray, target: FloatArray) -> Stack:
    """The box-carrying stack of the benchmarks: right hand, left in right, a light posture."""
    at = Configuration(tree, target)
    hands = [
        FrameTask("right_tool", at.frame_pose("right_tool"), gain=10.0),
        RelativeFrameTask(
            "right_tool", "left_tool", at.relative_pose("right_tool", "left_tool"), gain=10.0
        ),
    ]
    posture = PostureTask(tree, q, gain=10.0, weight=DEFAULT_THRESHOLD**2)
    return Stack(tree, [hands, [posture]], limits=[JointBox()])


def test_the_compiled_stack_follows_the_reference_along_loops_that_saturate() -> None:
    tree = limited_humanoid_tree()
    rng = np.random.default_rng(6)
    saturated_steps = 0
    for _ in range(3):
        target = rng.uniform(-1.5, 1.5, N)
        q = np.clip(target + rng.uniform(-0.6, 0.6, N), -1.9, 1.9)
        stack = two_hands_stack(tree, np.zeros(N), target)
        compiled = CompiledStack(stack)
        for _ in range(60):
            reference = stack.solve(Configuration(tree, q), DT)
            velocity = compiled.step(q, DT)
            np.testing.assert_allclose(velocity, reference.joint_velocity, rtol=0.0, atol=1e-10)
            np.testing.assert_allclose(
                compiled.last.level_scales, reference.level_scales, atol=1e-10
            )
            saturated_steps += bool(compiled.last.saturated)
            q = q + DT * velocity
    assert saturated_steps > 0  # both routes were taken
