"""Tests of the stack's curvature compensation: the remainder is the kinematics' second-order
term for every frame-like task, the compiled step computes it as the numpy reference does
(fixed and floating base), it is on for the hard solvers only, and it shrinks the error of
a sampled loop."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import moved
from pyclik.errors import InvalidInputError
from pyclik.limits import JointBox
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.tasks import ComTask, FrameTask, JointTask, RelativeFrameTask
from pyclik.tasks.base import Task

DT = 0.01


def dual_tasks(dual: KinematicTree, at: Configuration, rng: np.random.Generator) -> list[Task]:
    """A frame task of each row mode, a relative pose and a joint task (no remainder)."""
    return [
        FrameTask("right_tool", moved(at.frame_pose("right_tool"), rng, 0.05), gain=2.0),
        FrameTask("left_tool", moved(at.frame_pose("left_tool"), rng, 0.05), rows="position"),
        FrameTask("joint4", moved(at.frame_pose("joint4"), rng, 0.05), rows="orientation"),
        RelativeFrameTask(
            "right_tool", "left_tool", moved(at.relative_pose("right_tool", "left_tool"), rng, 0.05)
        ),
        JointTask(["joint1"], [0.1]),
    ]


def test_the_remainder_is_second_order_for_every_frame_like_task(dual: KinematicTree) -> None:
    rng = np.random.default_rng(1)
    q = dual.random_configurations(1, rng)[0]
    at = Configuration(dual, q)
    tasks = dual_tasks(dual, at, rng)
    stack = Stack(dual, [[task] for task in tasks])
    rows = stack.stacked_rows(at)
    velocity = rng.uniform(-1.0, 1.0, dual.n_v)
    coarse, fine = (stack.curvature_remainder(at, rows, velocity, dt) for dt in (1e-2, 5e-3))
    frame_rows = slice(0, rows.task_ends[-2])
    # ρ/dt = ½ vᵀ ∇²x v dt + O(dt²): halving dt halves it, and it is not zero.
    assert np.all(np.abs(coarse[frame_rows]) > 1e-6)
    np.testing.assert_allclose(
        fine[frame_rows], 0.5 * coarse[frame_rows], rtol=0.0, atol=0.03 * np.abs(coarse).max()
    )
    # The joint task's quantity is linear in q: no remainder.
    np.testing.assert_array_equal(coarse[rows.task_ends[-2] :], 0.0)


def test_the_com_remainder_is_second_order_on_a_floating_base(talos: KinematicTree) -> None:
    rng = np.random.default_rng(2)
    at = Configuration(talos, talos.random_configurations(1, rng)[0])
    stack = Stack(talos, [[ComTask(at.center_of_mass()), FrameTask("leg_left_6_link")]])
    rows = stack.stacked_rows(at)
    velocity = rng.uniform(-1.0, 1.0, talos.n_v)
    coarse, fine = (stack.curvature_remainder(at, rows, velocity, dt) for dt in (1e-2, 5e-3))
    assert np.all(np.abs(coarse) > 1e-7)
    np.testing.assert_allclose(fine, 0.5 * coarse, rtol=0.0, atol=0.03 * np.abs(coarse).max())


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_the_compiled_remainder_is_the_numpy_one_on_the_dual_arm(
    dual: KinematicTree, solver: str
) -> None:
    rng = np.random.default_rng(3)
    for q in dual.random_configurations(15, rng):
        at = Configuration(dual, q)
        tasks = dual_tasks(dual, at, rng)
        stack = Stack(dual, [tasks[:2], tasks[2:]], limits=[JointBox(acceleration_limit=30.0)])
        previous = rng.uniform(-1.0, 1.0, dual.n_v)
        reference = stack.solve(at, DT, solver=solver, previous_velocity=previous)
        compiled = CompiledStack(stack, solver=solver)
        velocity = compiled.step(q, DT, previous)
        np.testing.assert_allclose(velocity, reference.joint_velocity, rtol=0.0, atol=1e-10)
        np.testing.assert_allclose(
            compiled.last.level_residuals, reference.level_residuals, rtol=0.0, atol=1e-10
        )


def test_the_compiled_remainder_is_the_numpy_one_on_a_floating_base(talos: KinematicTree) -> None:
    rng = np.random.default_rng(4)
    for q in talos.random_configurations(5, rng):
        at = Configuration(talos, q)
        feet = [
            FrameTask(frame, at.frame_pose(frame), gain=5.0)
            for frame in ("leg_right_6_link", "leg_left_6_link")
        ]
        hand = FrameTask(
            "gripper_right_base_link", moved(at.frame_pose("gripper_right_base_link"), rng, 0.05)
        )
        stack = Stack(
            talos,
            [feet, [hand], [ComTask(at.center_of_mass() + np.array([0.01, 0.0, 0.0]))]],
            limits=[JointBox()],
        )
        # The base moves too: its twist integrates on SE(3) in both steps.
        previous = rng.uniform(-0.5, 0.5, talos.n_v)
        uncompensated = Stack(
            talos, stack.levels, limits=stack.limits, curvature_compensation=False
        ).solve(at, DT, previous_velocity=previous)
        reference = stack.solve(at, DT, previous_velocity=previous)
        assert np.max(np.abs(reference.joint_velocity - uncompensated.joint_velocity)) > 1e-6
        velocity = CompiledStack(stack).step(q, DT, previous)
        np.testing.assert_allclose(velocity, reference.joint_velocity, rtol=0.0, atol=1e-10)


def test_compensation_off_is_off_in_both_steps(dual: KinematicTree) -> None:
    rng = np.random.default_rng(5)
    q = dual.random_configurations(1, rng)[0]
    at = Configuration(dual, q)
    tasks = dual_tasks(dual, at, rng)
    previous = rng.uniform(-1.0, 1.0, dual.n_v)
    on, off = (
        Stack(dual, [tasks[:2], tasks[2:]], limits=[JointBox()], curvature_compensation=flag)
        for flag in (None, False)
    )
    reference = off.solve(at, DT, previous_velocity=previous)
    # Without a last velocity there is nothing to predict with: the step is uncompensated.
    np.testing.assert_array_equal(on.solve(at, DT).joint_velocity, off.solve(at, DT).joint_velocity)
    compensated = on.solve(at, DT, previous_velocity=previous).joint_velocity
    assert np.max(np.abs(compensated - reference.joint_velocity)) > 1e-6
    np.testing.assert_allclose(
        CompiledStack(off).step(q, DT, previous), reference.joint_velocity, rtol=0.0, atol=1e-10
    )


@pytest.mark.parametrize("solver", ["dls", "pinv"])
def test_a_soft_solver_refuses_compensation(dual: KinematicTree, solver: str) -> None:
    stack = Stack(dual, [[FrameTask("right_tool")]], curvature_compensation=True)
    with pytest.raises(InvalidInputError, match="curvature_compensation is for the hard"):
        stack.solve(Configuration(dual, np.zeros(14)), solver=solver)
    # Left at its default, it is off for them: eq. (6)-(7) unchanged.
    Stack(dual, [[FrameTask("right_tool")]]).solve(Configuration(dual, np.zeros(14)), solver=solver)


def test_a_stack_refuses_a_compensation_that_is_not_a_flag(dual: KinematicTree) -> None:
    with pytest.raises(InvalidInputError, match="curvature_compensation: expected True, False"):
        Stack(dual, [[FrameTask("right_tool")]], curvature_compensation="yes")  # type: ignore[arg-type]


def test_compensation_takes_the_curvature_off_a_held_pose(dual: KinematicTree) -> None:
    """The hand holds its pose while a joint task below drives the arm's null space fast,
    against the box: the curvature that motion leaves over each period is the steady
    error, which the compensation takes off (4.5e-5 m to 1.1e-6 m here)."""

    def worst_error(compensation: bool) -> float:
        q = np.full(14, 0.3)
        held = FrameTask("right_tool", Configuration(dual, q).frame_pose("right_tool"), gain=2.56)
        posture = JointTask(list(dual.joint_names[:7]), np.full(7, -1.0), gain=20.0)
        stack = Stack(
            dual, [[held], [posture]], limits=[JointBox()], curvature_compensation=compensation
        )
        compiled = CompiledStack(stack)
        previous = np.zeros(14)
        errors = []
        for _ in range(100):
            previous = compiled.step(q, DT, previous)
            errors.append(float(np.linalg.norm(compiled.last.task_errors[0][:3])))
            q = q + DT * previous
        return max(errors[20:])  # past the first steps, where the box ramps the motion up

    assert worst_error(True) < 0.1 * worst_error(False)
