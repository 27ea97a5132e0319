"""Tests of pyclik.tasks: every task's Jacobian against finite differences of its error."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from pyclik.errors import InvalidInputError
from pyclik.geometry.rotations import euler_zyx, so3_exp, wrap_angle
from pyclik.limits import Limit
from pyclik.paper.humanoid import humanoid_tree
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.packing import pass_frames
from pyclik.tasks import ComTask, FrameTask, JointTask, PostureTask, RelativeFrameTask
from pyclik.tasks.base import Task
from pyclik.typing import FloatArray

CONFIGURATIONS = 20
STEP = 1e-6


@pytest.fixture(scope="module")
def humanoid() -> KinematicTree:
    return humanoid_tree()


# Each task with its target at the configuration's own value, where the log map's error is
# -J v to first order (away from its target the log map's own Jacobian multiplies it).
TaskAt = Callable[[KinematicTree, Configuration], Task]


def frame_task(frame: str, rows: str) -> TaskAt:
    return lambda tree, at: FrameTask(frame, at.frame_pose(frame), rows=rows)


def relative_task(a: str, b: str, rows: str) -> TaskAt:
    return lambda tree, at: RelativeFrameTask(a, b, at.relative_pose(a, b), rows=rows)


HUMANOID_TASKS: dict[str, TaskAt] = {
    "right tool pose": frame_task("right_tool", "pose"),
    "left tool position": frame_task("left_tool", "position"),
    "elbow orientation": frame_task("joint4", "orientation"),
    "hands relative pose": relative_task("right_tool", "left_tool", "pose"),
    "joint5 in joint2 orientation": relative_task("joint2", "joint5", "orientation"),
    "posture": lambda tree, at: PostureTask(tree, at.joint_positions),
    "two joints": lambda tree, at: JointTask(["joint3", "joint12"], at.joint_positions[[2, 11]]),
}

TALOS_TASKS: dict[str, TaskAt] = {
    "gripper pose": frame_task("gripper_right_base_link", "pose"),
    "foot orientation": frame_task("leg_left_6_link", "orientation"),
    "hands relative pose": relative_task("arm_right_7_link", "arm_left_7_link", "pose"),
    "foot in base position": relative_task("base_link", "leg_left_6_link", "position"),
    "centre of mass": lambda tree, at: ComTask(at.center_of_mass()),
    "posture": lambda tree, at: PostureTask(tree, at.joint_positions),
    "head joints": lambda tree, at: JointTask(
        ["head_1_joint", "head_2_joint"],
        at.joint_positions[[tree.joint_index("head_1_joint"), tree.joint_index("head_2_joint")]],
    ),
}


def error_derivative(tree: KinematicTree, make: TaskAt, q: FloatArray, v: FloatArray) -> FloatArray:
    """d e(q ⊕ t v)/dt at t = 0 by central differences, the task's target fixed at q."""
    task = make(tree, Configuration(tree, q))
    ahead = task.error(Configuration(tree, tree.integrate(q, STEP * v)))
    behind = task.error(Configuration(tree, tree.integrate(q, -STEP * v)))
    result: FloatArray = (ahead - behind) / (2.0 * STEP)
    return result


def check_jacobians(tree: KinematicTree, tasks: dict[str, TaskAt], seed: int) -> None:
    rng = np.random.default_rng(seed)
    for q in tree.random_configurations(CONFIGURATIONS, rng):
        at = Configuration(tree, q)
        for label, make in tasks.items():
            task = make(tree, at)
            task.check(tree)
            jacobian = task.jacobian(at)
            assert jacobian.shape == (task.rows, tree.n_v), label
            np.testing.assert_allclose(task.error(at), 0.0, atol=1e-12, err_msg=label)
            v = rng.normal(size=tree.n_v)
            np.testing.assert_allclose(
                error_derivative(tree, make, q, v), -jacobian @ v, atol=1e-7, err_msg=label
            )


def test_humanoid_task_jacobians_are_the_derivatives_of_their_errors(
    humanoid: KinematicTree,
) -> None:
    check_jacobians(humanoid, HUMANOID_TASKS, seed=1)


def test_talos_task_jacobians_are_the_derivatives_of_their_errors(talos: KinematicTree) -> None:
    check_jacobians(talos, TALOS_TASKS, seed=2)


def test_a_task_only_has_columns_where_its_joints_are(humanoid: KinematicTree) -> None:
    at = Configuration(humanoid, np.full(14, 0.3))
    for label, make in HUMANOID_TASKS.items():
        task = make(humanoid, at)
        moving = np.flatnonzero(np.any(task.jacobian(at) != 0.0, axis=0))
        assert set(moving) <= set(task.columns(humanoid)), label


def test_frame_task_error_is_the_controllers_pose_error(humanoid: KinematicTree) -> None:
    # Position p_d − p and log(R_d Rᵀ) in the world frame, as the single-arm controller.
    at = Configuration(humanoid, np.full(14, 0.2))
    target = at.frame_pose("right_tool").copy()
    target[:3, 3] += [0.01, -0.02, 0.03]
    turn = 0.1
    target[:3, :3] = (
        np.array([[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0], [0, 0, 1]])
        @ target[:3, :3]
    )
    error = FrameTask("right_tool", target).error(at)
    np.testing.assert_allclose(error[:3], [0.01, -0.02, 0.03], atol=1e-15)
    np.testing.assert_allclose(error[3:], [0.0, 0.0, turn], atol=1e-15)


def test_euler_feedback_is_the_papers_wrapped_angle_difference(humanoid: KinematicTree) -> None:
    at = Configuration(humanoid, np.full(14, 0.2))
    target = at.frame_pose("right_tool").copy()
    target[:3, :3] = so3_exp(np.array([0.05, -0.1, 0.2])) @ target[:3, :3]
    for rows in ("pose", "orientation"):
        task = FrameTask("right_tool", target, rows=rows, orientation_feedback="euler")
        expected = wrap_angle(euler_zyx(target[:3, :3]) - euler_zyx(at.frame_pose("right_tool")))
        np.testing.assert_allclose(task.error(at)[-3:], expected, rtol=0.0, atol=1e-15)
        # Not the log map: the two differ away from the target.
        assert np.max(np.abs(expected - FrameTask("right_tool", target).error(at)[3:])) > 1e-3


def test_the_compiled_stack_refuses_euler_feedback(humanoid: KinematicTree) -> None:
    task = FrameTask("right_tool", orientation_feedback="euler")
    with pytest.raises(InvalidInputError, match="orientation_feedback 'euler' is for the numpy"):
        CompiledStack(Stack(humanoid, [[task]]))
    with pytest.raises(InvalidInputError, match="orientation_feedback"):
        FrameTask("right_tool", orientation_feedback="quaternion")


def test_the_compiled_pass_computes_the_frames_its_kernels_read(humanoid: KinematicTree) -> None:
    q = np.full(humanoid.n_q, 0.3)
    at = Configuration(humanoid, q)
    relative = relative_task("left_tool", "right_tool", "position")(humanoid, at)
    hand = FrameTask("right_tool", at.frame_pose("right_tool"))
    stack = Stack(humanoid, [[hand], [relative], [JointTask(["joint3"], [0.1])]])
    frames = sorted({humanoid.frame_index("left_tool"), humanoid.frame_index("right_tool")})
    assert pass_frames(stack).tolist() == frames
    # A kind that does not list its frames reads any: the pass computes every frame.
    unlisted = Stack(humanoid, [[relative], [PostureTask(humanoid)]], limits=[Unlisted("any")])
    assert pass_frames(unlisted).tolist() == list(range(len(humanoid.frame_names)))
    velocity = CompiledStack(stack).step(q, 0.01)
    np.testing.assert_allclose(velocity, stack.solve(at, 0.01).joint_velocity, atol=1e-10)


class Unlisted(Limit):
    """A row limit whose kernel frames are the base class's: not said."""

    def check(self, tree: KinematicTree) -> None:
        del tree
