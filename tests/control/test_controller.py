"""Tests of pyclik.control.controller: convergence, null-space motion, input checks, divergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helpers import evaluate
from pyclik.control.controller import ChainConfiguration, ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.geometry.rotations import euler_zyx, so3_exp, so3_log, wrap_angle
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.configuration import Configuration
from pyclik.robot.kinematics import forward_kinematics, jacobian
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory, TrajectorySample
from pyclik.trajectory.timing import LinearTimeScaling
from pyclik.typing import FloatArray

ARM = humanoid_arm("right")
DT = 0.01


def stationary(position: FloatArray, rotation: FloatArray) -> PoseTrajectory:
    return PoseTrajectory(
        LinePath(position, position), GeodesicRotation(rotation, rotation), LinearTimeScaling(1.0)
    )


def target_configuration(seed: int) -> FloatArray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1.2, 1.2, size=7)
    q[3] = rng.uniform(-1.0, 0.6)  # keep the elbow away from straight (q4 = π/2)
    return q


def angle_between(a: FloatArray, b: FloatArray) -> float:
    cos_angle = 0.5 * (float(np.trace(a.T @ b)) - 1.0)
    return math.acos(min(1.0, max(-1.0, cos_angle)))


def run(
    controller: ClikController, trajectory: PoseTrajectory, q0: FloatArray, seconds: float
) -> FloatArray:
    q = q0.copy()
    for k in range(round(seconds / DT)):
        q = q + controller.step(q, trajectory.sample(k * DT)).joint_velocity * DT
    return q


def svd_manipulability(q: FloatArray) -> float:
    return float(np.prod(np.linalg.svd(jacobian(ARM, q), compute_uv=False)))


@pytest.mark.parametrize(("solver", "damping_sq"), [("pinv", 0.0), ("dls", 1e-6)])
@pytest.mark.parametrize("seed", [0, 1])
def test_converges_on_reachable_constant_pose(solver: str, damping_sq: float, seed: int) -> None:
    q_target = target_configuration(seed)
    target = forward_kinematics(ARM, q_target)
    q0 = q_target + np.random.default_rng(100 + seed).normal(scale=0.1, size=7)
    controller = ClikController(ARM, solver=solver, gains=5.0, damping_sq=damping_sq)
    trajectory = stationary(target.position, target.rotation)
    start = forward_kinematics(ARM, q0)
    assert np.linalg.norm(start.position - target.position) > 1e-2  # there is work to do
    final = forward_kinematics(ARM, run(controller, trajectory, q0, seconds=4.0))
    assert np.linalg.norm(final.position - target.position) < 1e-6
    assert angle_between(final.rotation, target.rotation) < 1e-6


def test_step_reports_errors_and_pose() -> None:
    q_target = target_configuration(2)
    target = forward_kinematics(ARM, q_target)
    q = q_target + 0.05
    here = forward_kinematics(ARM, q)
    controller = ClikController(ARM, solver="pinv", gains=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    result = controller.step(q, stationary(target.position, target.rotation).sample(0.5))
    np.testing.assert_allclose(result.position, here.position, atol=1e-15)
    np.testing.assert_allclose(result.rotation, here.rotation, atol=1e-15)
    np.testing.assert_allclose(result.position_error, target.position - here.position, atol=1e-15)
    assert np.linalg.norm(result.orientation_error) == pytest.approx(
        angle_between(target.rotation, here.rotation), abs=1e-9
    )
    sigma = np.linalg.svd(jacobian(ARM, q), compute_uv=False)
    assert result.manipulability == pytest.approx(float(np.prod(sigma)), rel=1e-10)
    assert result.min_singular_value == pytest.approx(float(sigma[-1]), rel=1e-10)
    # A constant pose has no feed-forward twist, so θ̇ = J⁺ K_p e.
    error = np.concatenate([result.position_error, result.orientation_error])
    expected = np.linalg.pinv(jacobian(ARM, q)) @ (np.array([1.0, 2, 3, 4, 5, 6]) * error)
    np.testing.assert_allclose(result.joint_velocity, expected, atol=1e-10)
    np.testing.assert_array_equal(result.null_space_velocity, np.zeros(7))
    assert result.objective_values == ()


def test_feed_forward_twist_is_tracked_exactly_on_the_path() -> None:
    q = target_configuration(3)
    here = forward_kinematics(ARM, q)
    twist = np.array([0.01, -0.02, 0.03, 0.1, -0.05, 0.02])
    desired = TrajectorySample(
        time=0.0, position=here.position, rotation=here.rotation, euler=np.zeros(3), twist=twist
    )
    result = ClikController(ARM, solver="pinv", gains=5.0).step(q, desired)
    np.testing.assert_allclose(jacobian(ARM, q) @ result.joint_velocity, twist, atol=1e-12)


@pytest.mark.parametrize("solver", ["pinv", "dls"])
@pytest.mark.parametrize(
    "objective",
    [Manipulability(gain=2.0), JointLimitAvoidance(np.full(7, -0.5), np.full(7, 0.5), gain=3.0)],
    ids=["manipulability", "joint_limits"],
)
def test_null_space_term_does_not_move_the_task(
    solver: str, objective: Manipulability | JointLimitAvoidance
) -> None:
    q = target_configuration(9)  # the self-motion changes w noticeably here
    target = forward_kinematics(ARM, target_configuration(5))
    sample = stationary(target.position, target.rotation).sample(0.3)
    with_objective = ClikController(ARM, solver=solver, gains=2.0, objectives=[objective])
    without = ClikController(ARM, solver=solver, gains=2.0)
    result = with_objective.step(q, sample)
    plain = without.step(q, sample)
    assert np.linalg.norm(result.null_space_velocity) > 1e-3
    j = jacobian(ARM, q)
    np.testing.assert_allclose(j @ result.null_space_velocity, np.zeros(6), atol=1e-12)
    np.testing.assert_allclose(
        result.joint_velocity - result.null_space_velocity, plain.joint_velocity, atol=1e-12
    )
    value, _ = evaluate(objective, q, j)
    assert result.objective_values == pytest.approx((value,), rel=1e-12)


def test_manipulability_objective_raises_manipulability_at_stationary_target() -> None:
    q0 = target_configuration(18)  # not at a maximum of w along the self-motion
    target = forward_kinematics(ARM, q0)
    trajectory = stationary(target.position, target.rotation)
    finals = {}
    for beta in (0.0, 5.0):
        controller = ClikController(
            ARM, solver="pinv", gains=5.0, objectives=[Manipulability(gain=beta)]
        )
        finals[beta] = run(controller, trajectory, q0, seconds=2.0)
    assert svd_manipulability(finals[5.0]) > svd_manipulability(finals[0.0]) * 1.02
    # The task is held while the arm moves in its null space.
    pose = forward_kinematics(ARM, finals[5.0])
    assert np.linalg.norm(pose.position - target.position) < 1e-3
    assert angle_between(pose.rotation, target.rotation) < 1e-3
    assert np.linalg.norm(finals[5.0] - q0) > 1e-2
    # Without the objective nothing moves: the target is where the arm already is.
    np.testing.assert_allclose(finals[0.0], q0, atol=1e-12)


def test_joint_limit_objective_moves_joints_towards_mid_range() -> None:
    q0 = target_configuration(7)
    target = forward_kinematics(ARM, q0)
    objective = JointLimitAvoidance(q0 - 0.1, q0 + 0.9, gain=0.5)  # q0 is near the lower limits
    controller = ClikController(ARM, solver="pinv", gains=5.0, objectives=[objective])
    final = run(controller, stationary(target.position, target.rotation), q0, seconds=1.0)
    j = jacobian(ARM, q0)
    assert evaluate(objective, final, j)[0] < evaluate(objective, q0, j)[0]


# --- input checks -------------------------------------------------------------------------


def test_unknown_solver_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"solver.*pinv, dls.*'foo'"):
        ClikController(ARM, solver="foo")


def test_unknown_orientation_feedback_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"orientation_feedback.*log, euler"):
        ClikController(ARM, orientation_feedback="quaternion")


def test_gains_of_wrong_length_raise() -> None:
    with pytest.raises(InvalidInputError, match=r"gains.*\(6,\).*\(5,\)"):
        ClikController(ARM, gains=[1.0] * 5)


@pytest.mark.parametrize("gains", [-1.0, [1.0, 1.0, 1.0, 1.0, -0.5, 1.0]])
def test_negative_gains_raise(gains: float | list[float]) -> None:
    with pytest.raises(InvalidInputError, match=r"gains.*non-negative"):
        ClikController(ARM, gains=gains)


def test_nan_gain_raises() -> None:
    with pytest.raises(InvalidInputError, match="gains"):
        ClikController(ARM, gains=math.nan)


@pytest.mark.parametrize("damping_sq", [-1e-3, math.nan])
def test_bad_damping_raises(damping_sq: float) -> None:
    with pytest.raises(InvalidInputError, match="damping_sq"):
        ClikController(ARM, damping_sq=damping_sq)


def test_objective_for_another_number_of_joints_raises() -> None:
    objective = JointLimitAvoidance(np.full(6, -1.0), np.full(6, 1.0), gain=1.0)
    with pytest.raises(InvalidInputError, match=r"objectives.*6 joints.*7"):
        ClikController(ARM, objectives=[objective])


def test_objective_for_same_number_of_joints_is_accepted() -> None:
    chain: SerialChain = ARM
    objective = JointLimitAvoidance(np.full(7, -1.0), np.full(7, 1.0), gain=1.0)
    controller = ClikController(chain, objectives=[objective, Manipulability(0.1)])
    assert len(controller.objectives) == 2


# --- divergence ---------------------------------------------------------------------------


def far_target_sample() -> TrajectorySample:
    target = forward_kinematics(ARM, target_configuration(8))
    return stationary(target.position + 10.0, target.rotation).sample(0.5)


def test_absurd_gain_raises_numerical_error() -> None:
    controller = ClikController(ARM, gains=1e308)
    with (
        np.errstate(over="ignore", invalid="ignore"),
        pytest.raises(NumericalError, match=r"t = 0\.5 s"),
    ):
        controller.step(target_configuration(9), far_target_sample())


def test_absurd_null_space_gain_raises_numerical_error() -> None:
    # A narrow limit range far from q makes ∂W/∂θ ~ 1e6; times β = 1e308 it overflows.
    objective = JointLimitAvoidance(np.full(7, 3.0), np.full(7, 3.001), gain=1e308)
    controller = ClikController(ARM, objectives=[objective], gains=1.0)
    with (
        np.errstate(over="ignore", invalid="ignore"),
        pytest.raises(NumericalError, match="non-finite"),
    ):
        controller.step(target_configuration(10), far_target_sample())


@pytest.mark.parametrize("feedback", ["log", "euler"])
def test_task_velocity_is_feedforward_plus_gain_times_error(feedback: str) -> None:
    """Eq. (6) with J J⁺ = I at a full-rank configuration: J θ̇ = V_d + K_p (X_d − X)."""
    rng = np.random.default_rng(21)
    q = target_configuration(21)
    here = forward_kinematics(ARM, q)
    desired_rotation = so3_exp(rng.normal(scale=0.2, size=3)) @ here.rotation
    desired = TrajectorySample(
        time=0.0,
        position=here.position + rng.normal(scale=0.01, size=3),
        rotation=desired_rotation,
        euler=euler_zyx(desired_rotation),
        twist=rng.normal(size=6),
    )
    gains = np.array([1.0, 2.0, 3.0, 0.5, 0.7, 0.9])
    controller = ClikController(ARM, solver="pinv", gains=gains, orientation_feedback=feedback)
    result = controller.step(q, desired)
    if feedback == "log":
        orientation = so3_log(desired_rotation @ here.rotation.T)
    else:
        orientation = wrap_angle(euler_zyx(desired_rotation) - euler_zyx(here.rotation))
    error = np.concatenate([desired.position - here.position, orientation])
    np.testing.assert_allclose(
        jacobian(ARM, q) @ result.joint_velocity, desired.twist + gains * error, atol=1e-9
    )


def test_the_controllers_configuration_is_the_trees_own_pass_to_rounding() -> None:
    """The stack reads the chain's forward pass laid out as the tree's: every joint and
    frame pose, and the tool's Jacobian, agree with the tree's own pass."""
    controller = ClikController(ARM)
    tree = controller.tree
    rng = np.random.default_rng(21)
    for q in rng.uniform(-2.0, 2.0, (20, 7)):
        chain_pass = ChainConfiguration(tree, ARM, q)
        tree_pass = Configuration(tree, q)
        np.testing.assert_allclose(chain_pass.joint_poses, tree_pass.joint_poses, atol=1e-14)
        np.testing.assert_allclose(chain_pass.frame_poses, tree_pass.frame_poses, atol=1e-14)
        tool = tree.frame_names[-1]
        np.testing.assert_array_equal(chain_pass.frame_jacobian(tool), jacobian(ARM, q))
        moved = chain_pass.integrate(0.01 * np.ones(7))
        np.testing.assert_allclose(
            moved.tool_pose, Configuration(tree, q + 0.01).frame_pose(tool), atol=1e-14
        )


def test_a_chain_with_joints_named_base_and_tool_keeps_its_frames_apart() -> None:
    names = ("base", "tool", "tool_", "j4", "j5", "j6", "j7")
    arm = SerialChain.from_placements("arm", list(ARM.placements), ARM.axes, joint_names=names)
    controller = ClikController(arm)
    assert controller.tree.frame_names[0] == "base_"
    assert controller.tree.frame_names[-1] == "tool__"
    held = TrajectorySample(0.0, np.full(3, 0.3), np.eye(3), np.zeros(3), np.zeros(6))
    result = controller.step(np.full(7, 0.2), held)
    assert np.all(np.isfinite(result.joint_velocity))
