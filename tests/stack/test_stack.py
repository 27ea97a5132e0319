"""Tests of pyclik.stack: the checks, the compiled step against the numpy reference, the
single arm as a stack of one task, and what a step reports when a level cannot be met."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import limited_arm, moved, random_stack
from pyclik.control.compiled import CompiledController
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.limits import JointBox, LinearLimit, SupportPolygon
from pyclik.paper import GAINS_KP2, ellipse_trajectory
from pyclik.paper.humanoid import humanoid_arm, humanoid_tree
from pyclik.robot.chain import SerialChain
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.tasks import ComTask, FrameTask, JointTask, PostureTask, RelativeFrameTask
from pyclik.tasks.base import Task
from pyclik.typing import FloatArray

DT = 0.01


def assert_steps_agree(stack: Stack, q: FloatArray, previous: FloatArray) -> None:
    compiled = CompiledStack(stack)
    reference = stack.solve(Configuration(stack.tree, q), DT, previous_velocity=previous)
    velocity = compiled.step(q, DT, previous)
    np.testing.assert_allclose(velocity, reference.joint_velocity, rtol=0.0, atol=1e-10)
    last = compiled.last
    np.testing.assert_allclose(last.level_scales, reference.level_scales, atol=1e-10)
    np.testing.assert_allclose(last.level_residuals, reference.level_residuals, atol=1e-10)
    for got, expected in zip(last.task_errors, reference.task_errors, strict=True):
        np.testing.assert_allclose(got, expected, atol=1e-12)


def test_the_compiled_step_is_the_numpy_reference_on_random_dual_arm_stacks(
    dual: KinematicTree,
) -> None:
    rng = np.random.default_rng(7)
    for q in dual.random_configurations(40, rng):
        stack = random_stack(dual, rng, q)
        assert_steps_agree(stack, q, rng.uniform(-0.5, 0.5, dual.n_v))


def test_the_compiled_step_is_the_numpy_reference_on_talos(talos: KinematicTree) -> None:
    rng = np.random.default_rng(8)
    for q in talos.random_configurations(5, rng):
        at = Configuration(talos, q)
        hands = [
            FrameTask(frame, moved(at.frame_pose(frame), rng, 0.05), gain=2.0)
            for frame in ("gripper_right_base_link", "gripper_left_base_link")
        ]
        feet = [
            FrameTask(frame, at.frame_pose(frame), gain=5.0)
            for frame in ("leg_right_6_link", "leg_left_6_link")
        ]
        stack = Stack(
            talos,
            [feet, hands, [ComTask(at.center_of_mass() + np.array([0.01, 0.0, 0.0]))]],
            limits=[JointBox()],
        )
        assert_steps_agree(stack, q, np.zeros(talos.n_v))


def test_a_joint_limit_objective_is_the_last_level_in_both_steps(dual: KinematicTree) -> None:
    rng = np.random.default_rng(9)
    q = dual.random_configurations(1, rng)[0]
    at = Configuration(dual, q)
    task = FrameTask("right_tool", moved(at.frame_pose("right_tool"), rng, 0.05), gain=2.0)
    objective = JointLimitAvoidance(dual.lower, dual.upper, gain=0.5)
    stack = Stack(dual, [[task]], limits=[JointBox()], objectives=[objective])
    assert_steps_agree(stack, q, np.zeros(dual.n_v))
    # The gradient moves the joints the task leaves free: the left arm's, here.
    assert np.any(CompiledStack(stack).step(q, DT)[7:] != 0.0)


# -- the single arm as a stack of one FrameTask -------------------------------------------


def one_arm_tree(arm: SerialChain) -> KinematicTree:
    return KinematicTree.from_chains([arm], tool_frames=["right_tool"])


@pytest.mark.parametrize("tree_of", ["one arm", "both arms"])
def test_a_stack_of_one_frame_task_is_todays_sns_step(tree_of: str, dual: KinematicTree) -> None:
    arm = limited_arm("right")
    tree = one_arm_tree(arm) if tree_of == "one arm" else dual
    trajectory = ellipse_trajectory()
    controller = ClikController(arm, solver="sns", gains=GAINS_KP2)
    compiled_controller = CompiledController(controller)
    task = FrameTask("right_tool", trajectory, gain=GAINS_KP2)
    stack = Stack(tree, [[task]], limits=[JointBox()])
    compiled = CompiledStack(stack)
    rng = np.random.default_rng(3)
    for t in np.linspace(0.0, 10.0, 25):
        q_arm = rng.uniform(-1.5, 1.5, 7)
        q = np.concatenate([q_arm, rng.uniform(-1.5, 1.5, tree.joint_count - 7)])
        sample = trajectory.sample(float(t))
        expected = controller.step(q_arm, sample, DT).joint_velocity
        got = stack.solve(Configuration(tree, q), DT, time=float(t)).joint_velocity
        np.testing.assert_allclose(got[:7], expected, rtol=0.0, atol=1e-12)
        np.testing.assert_array_equal(got[7:], 0.0)
        fast = compiled.step(q, DT, time=float(t))
        np.testing.assert_allclose(fast[:7], expected, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(
            fast[:7], compiled_controller.step(q_arm, sample, None, DT), rtol=0.0, atol=1e-12
        )


@pytest.mark.parametrize("solver", ["dls", "pinv"])
def test_a_stack_of_one_frame_task_is_the_papers_soft_step(solver: str) -> None:
    arm = humanoid_arm("right")
    tree = one_arm_tree(arm)
    trajectory = ellipse_trajectory()
    objectives = [Manipulability(0.5)]
    controller = ClikController(arm, solver=solver, gains=GAINS_KP2, objectives=objectives)
    stack = Stack(
        tree, [[FrameTask("right_tool", trajectory, gain=GAINS_KP2)]], objectives=objectives
    )
    rng = np.random.default_rng(4)
    for t in np.linspace(0.0, 10.0, 25):
        q = rng.uniform(-1.5, 1.5, 7)
        expected = controller.step(q, trajectory.sample(float(t)))
        got = stack.solve(Configuration(tree, q), solver=solver, time=float(t))
        np.testing.assert_allclose(got.joint_velocity, expected.joint_velocity, atol=1e-12)
        assert got.objective_values == pytest.approx(expected.objective_values, abs=1e-12)


def test_a_stack_of_one_frame_task_is_todays_qp_step() -> None:
    arm = limited_arm("right")
    tree = one_arm_tree(arm)
    trajectory = ellipse_trajectory()
    controller = ClikController(arm, solver="qp", gains=GAINS_KP2)
    stack = Stack(
        tree, [[FrameTask("right_tool", trajectory, gain=GAINS_KP2)]], limits=[JointBox()]
    )
    compiled = CompiledStack(stack, solver="qp")
    rng = np.random.default_rng(5)
    for t in np.linspace(0.0, 10.0, 10):
        q = rng.uniform(-1.5, 1.5, 7)
        expected = controller.step(q, trajectory.sample(float(t)), DT).joint_velocity
        got = stack.solve(Configuration(tree, q), DT, solver="qp", time=float(t))
        np.testing.assert_allclose(got.joint_velocity, expected, atol=1e-10)
        np.testing.assert_allclose(compiled.step(q, DT, time=float(t)), expected, atol=1e-10)
        np.testing.assert_allclose(compiled.last.level_residuals, got.level_residuals, atol=1e-10)


# -- limits and what a step reports --------------------------------------------------------


def test_a_level_the_box_cannot_meet_is_scaled_and_reported(dual: KinematicTree) -> None:
    q = np.full(14, 0.3)
    at = Configuration(dual, q)
    far = at.frame_pose("right_tool").copy()
    far[:3, 3] += [0.3, 0.0, 0.0]  # 0.3 m at K_p = 10: 3 m/s, beyond 1 rad/s joints
    stack = Stack(
        dual,
        [[FrameTask("right_tool", far, gain=10.0)], [PostureTask(dual, gain=1.0)]],
        limits=[JointBox()],
    )
    reference = stack.solve(at, DT)
    compiled = CompiledStack(stack)
    compiled.step(q, DT)
    for result in (reference, compiled.last):
        assert 0.0 < result.level_scales[0] < 1.0
        assert result.level_residuals[0] > 1e-3
        assert result.saturated
    assert np.max(np.abs(reference.joint_velocity)) <= 1.0 + 1e-12


def test_the_qp_keeps_linear_rows_and_reports_the_active_ones(dual: KinematicTree) -> None:
    q = np.full(14, 0.3)
    at = Configuration(dual, q)
    far = at.frame_pose("right_tool").copy()
    far[:3, 3] += [0.1, 0.0, 0.0]
    task = FrameTask("right_tool", far, gain=5.0)
    free = Stack(dual, [[task]], limits=[JointBox()]).solve(at, DT, solver="qp").joint_velocity
    # At most half of the unconstrained velocity's speed along its own direction.
    row = free[None, :] / np.linalg.norm(free)
    bound = 0.5 * float(np.linalg.norm(free))
    stack = Stack(dual, [[task]], limits=[JointBox(), LinearLimit(row, [bound], name="half speed")])
    result = stack.solve(at, DT, solver="qp")
    assert float((row @ result.joint_velocity)[0]) <= bound + 1e-9
    assert result.active_inequalities == (0,)


def with_binding_rows(
    stack: Stack, q: FloatArray, previous: FloatArray, rng: np.random.Generator
) -> Stack:
    """``stack`` with 1–3 rows ``G v ≤ h`` that bind: each cuts halfway between a point of
    the box and the QP's velocity without them, along a random direction."""
    at = Configuration(stack.tree, q)
    free = stack.solve(at, DT, solver="qp", previous_velocity=previous).joint_velocity
    (lower, upper), _ = stack.limits_at(at, DT, previous, q)
    inside = 0.5 * (np.maximum(lower, -1.0) + np.minimum(upper, 1.0))
    directions = rng.normal(size=(int(rng.integers(1, 4)), stack.tree.n_v))
    directions *= np.sign(directions @ (free - inside))[:, None]
    bound = directions @ inside + 0.5 * (directions @ (free - inside))
    rows = LinearLimit(directions, bound, name="cuts")
    return Stack(stack.tree, stack.levels, limits=[*stack.limits, rows])


def test_the_compiled_qp_is_the_numpy_reference_with_linear_rows(dual: KinematicTree) -> None:
    """The compiled QP (the numba active-set kernel) against daqp on random dual-arm stacks,
    the box and rows G v <= h that bind, from a cold and from a warm start."""
    rng = np.random.default_rng(11)
    for q in dual.random_configurations(25, rng):
        previous = rng.uniform(-0.5, 0.5, dual.n_v)
        stack = with_binding_rows(random_stack(dual, rng, q), q, previous, rng)
        reference = stack.solve(Configuration(dual, q), DT, solver="qp", previous_velocity=previous)
        assert reference.active_inequalities
        compiled = CompiledStack(stack, solver="qp")
        for _ in range(2):  # the second step starts from the first one's active set
            velocity = compiled.step(q, DT, previous)
            np.testing.assert_allclose(velocity, reference.joint_velocity, rtol=0.0, atol=1e-9)
            last = compiled.last
            np.testing.assert_allclose(last.level_residuals, reference.level_residuals, atol=1e-9)
            assert last.active_inequalities == reference.active_inequalities
            assert last.saturated == reference.saturated


def test_the_warm_started_qp_follows_the_cold_one_along_a_motion(dual: KinematicTree) -> None:
    rng = np.random.default_rng(12)
    q = dual.random_configurations(1, rng)[0]
    stack = with_binding_rows(random_stack(dual, rng, q), q, np.zeros(dual.n_v), rng)
    warm = CompiledStack(stack, solver="qp")
    cold = CompiledStack(stack, solver="qp", warm_start=False)
    previous = np.zeros(dual.n_v)
    for _ in range(30):
        velocity = warm.step(q, DT, previous)
        np.testing.assert_allclose(velocity, cold.step(q, DT, previous), rtol=0.0, atol=1e-12)
        assert warm.last.active_inequalities == cold.last.active_inequalities
        q = q + DT * velocity
        previous = velocity


def test_new_linear_rows_reach_the_compiled_qp_on_refresh(dual: KinematicTree) -> None:
    q = np.full(14, 0.2)
    at = Configuration(dual, q)
    far = at.frame_pose("right_tool").copy()
    far[:3, 3] += [0.1, 0.0, 0.0]
    row = np.zeros((1, 14))
    row[0, 7:] = 1.0  # the right arm's rates summed
    rows = LinearLimit(row, [1e3], name="cap")
    stack = Stack(dual, [[FrameTask("right_tool", far, gain=5.0)]], limits=[JointBox(), rows])
    compiled = CompiledStack(stack, solver="qp")
    loose = compiled.step(q, DT)
    rows.bound = np.array([0.5 * float(row[0] @ loose)])
    compiled.refresh()
    capped = compiled.step(q, DT)
    np.testing.assert_allclose(
        capped, stack.solve(at, DT, solver="qp").joint_velocity, rtol=0.0, atol=1e-9
    )
    assert float(row[0] @ capped) == pytest.approx(rows.bound[0], abs=1e-10)
    rows.matrix, rows.bound = np.vstack([row, row]), np.array([1.0, 1.0])
    with pytest.raises(InvalidInputError, match=r"limit 'cap': .* changed in number") as caught:
        compiled.refresh()
    assert "\n" not in str(caught.value)


def test_rows_the_box_cannot_meet_fail_the_compiled_qp_in_one_line(dual: KinematicTree) -> None:
    rows = LinearLimit([np.eye(14)[0], -np.eye(14)[0]], [-1.0, -1.0], name="contradiction")
    stack = Stack(dual, [[FrameTask("right_tool")]], limits=[JointBox(), rows])
    with pytest.raises(NumericalError, match="no optimal solution") as caught:
        CompiledStack(stack, solver="qp").step(np.zeros(14), DT)
    assert "INFEASIBLE" in str(caught.value)
    assert "\n" not in str(caught.value)


# -- bad input: one line, naming the task or frame, before the first step -------------------


def build_error(tree: KinematicTree, levels: list[list[Task]], **kwargs: object) -> str:
    with pytest.raises(InvalidInputError) as caught:
        Stack(tree, levels, **kwargs)  # type: ignore[arg-type]
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_a_task_on_an_unknown_frame_is_refused(dual: KinematicTree) -> None:
    message = build_error(dual, [[FrameTask("right_hand")]])
    assert "'right_hand'" in message
    assert "task 'right_hand pose'" in message


def test_a_trajectory_on_an_unknown_frame_is_refused(dual: KinematicTree) -> None:
    message = build_error(dual, [[FrameTask("box", ellipse_trajectory(), name="carry")]])
    assert "task 'carry'" in message
    assert "trajectory" in message
    assert "'box'" in message


def test_a_relative_task_between_frames_no_joint_connects_is_refused(
    dual: KinematicTree,
) -> None:
    # The tool is fixed to the last joint's frame: nothing moves one relative to the other.
    message = build_error(dual, [[RelativeFrameTask("joint7", "right_tool")]])
    assert "no joint connects frames 'joint7' and 'right_tool'" in message


def test_a_level_with_more_rows_than_its_joints_is_refused(dual: KinematicTree) -> None:
    level: list[Task] = [FrameTask("right_tool"), FrameTask("joint4", rows="position")]
    message = build_error(dual, [level])
    assert message.startswith("level 0 ('right_tool pose', 'joint4 position'): 9 equality rows")
    assert "only 7 joint velocities" in message
    # Below a level of its own, the same rows are fine.
    Stack(dual, [[FrameTask("right_tool")], [FrameTask("joint4", rows="position")]])


def test_other_bad_stacks_are_refused(dual: KinematicTree) -> None:
    task = FrameTask("right_tool")
    assert "twice" in build_error(dual, [[task], [task]])
    assert "has no centre of mass" in build_error(dual, [[ComTask()]])
    assert "unknown joint 'joint99'" in build_error(dual, [[JointTask(["joint99"])]])
    assert "G has 3 columns" in build_error(
        dual, [[FrameTask("right_tool")]], limits=[LinearLimit(np.ones((1, 3)), [1.0])]
    )
    assert "at most one box" in build_error(
        dual, [[FrameTask("right_tool")]], limits=[JointBox(), JointBox()]
    )


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_the_compiled_step_takes_fixed_rows_and_rows_that_follow_the_state(
    talos: KinematicTree, solver: str
) -> None:
    """The support polygon's rows follow the centre of mass: the step's kernel fills them,
    beside fixed ones, and the compiled step is the reference's."""
    at = Configuration(talos, talos.neutral())
    polygon = SupportPolygon([[-1.0, -1.0], [1.0, -1.0], [0.0, 1.0]], margin=0.1, name="polygon")
    fixed = LinearLimit(np.ones((1, talos.n_v)), [1.0], name="fixed")
    goal = at.frame_pose("gripper_right_base_link").copy()
    goal[:3, 3] += [0.2, 0.0, -0.1]
    hand = FrameTask("gripper_right_base_link", goal, gain=5.0)
    stack = Stack(talos, [[hand]], limits=[JointBox(), fixed, polygon])
    compiled = CompiledStack(stack, solver)
    q = talos.neutral()
    for _ in range(20):
        v = compiled.step(q, DT)
        expected = stack.solve(Configuration(talos, q), DT, solver=solver).joint_velocity
        np.testing.assert_allclose(v, expected, atol=1e-8)
        q = talos.integrate(q, v * DT)


def test_the_papers_humanoid_tree_takes_a_stack_without_limits() -> None:
    # No limits are printed for the humanoid: a soft solver runs it as eq. (7) with priorities.
    tree = humanoid_tree()
    at = Configuration(tree, np.full(14, 0.2))
    hands = [
        FrameTask(f, moved(at.frame_pose(f), np.random.default_rng(0), 0.02))
        for f in ("right_tool", "left_tool")
    ]
    result = Stack(tree, [hands]).solve(at, solver="dls")
    assert result.level_residuals[0] < 1e-2
    assert np.all(np.isfinite(result.joint_velocity))


def hand_over_weighted_level(dual: KinematicTree, weights: tuple[float, ...]) -> Stack:
    """The right tool moved, and below it one level weighted ``weights``: a posture alone,
    or the left tool's pose and three of the right arm's joints."""
    q = np.full(14, 0.2)
    at = Configuration(dual, q)
    rng = np.random.default_rng(11)
    hand = FrameTask("right_tool", moved(at.frame_pose("right_tool"), rng, 0.1), gain=4.0)
    if len(weights) == 1:
        below: list[Task] = [PostureTask(dual, np.zeros(14), gain=0.5, weight=weights[0])]
    else:
        left = moved(at.frame_pose("left_tool"), rng, 0.1)
        joints = dual.joint_names[:3]
        below = [
            FrameTask("left_tool", left, gain=2.0, weight=weights[0]),
            JointTask(joints, np.zeros(3), gain=0.5, weight=weights[1]),
        ]
    return Stack(dual, [[hand], below], limits=[JointBox()])


@pytest.mark.parametrize(
    ("light", "heavy"), [((1e-4,), (1.0,)), ((2e-4, 1e-4), (1.0, 0.5))], ids=["one", "two"]
)
def test_sns_weighs_a_levels_tasks_against_its_heaviest_and_the_qp_by_their_weights(
    dual: KinematicTree, light: tuple[float, ...], heavy: tuple[float, ...]
) -> None:
    """A level weighted 1e-4 solves as weighted 1 in SNS (its weights only say how its tasks
    trade), bit for bit in the reference and compiled; the QP weighs it against the hand."""
    q = np.full(14, 0.2)
    at = Configuration(dual, q)
    previous = np.full(14, 0.05)
    scaled, unscaled = (hand_over_weighted_level(dual, w) for w in (light, heavy))
    for solver in ("sns", "qp"):
        got = [
            s.solve(at, DT, solver=solver, previous_velocity=previous) for s in (scaled, unscaled)
        ]
        compiled = [CompiledStack(s, solver).step(q, DT, previous) for s in (scaled, unscaled)]
        if solver == "sns":
            np.testing.assert_array_equal(got[0].joint_velocity, got[1].joint_velocity)
            np.testing.assert_array_equal(got[0].level_residuals, got[1].level_residuals)
            np.testing.assert_array_equal(compiled[0], compiled[1])
        else:
            assert np.max(np.abs(got[0].joint_velocity - got[1].joint_velocity)) > 1e-6
            np.testing.assert_allclose(compiled[0], got[0].joint_velocity, rtol=0.0, atol=1e-10)
