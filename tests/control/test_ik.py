"""Positional IK (pyclik.control.ik): convergence inside the limits, failure, bad input."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pyclik.control.compiled import CompiledController
from pyclik.control.controller import ClikController
from pyclik.control.ik import (
    DEFAULT_DAMPING_SQ,
    DEFAULT_DAMPING_THRESHOLD,
    IkSolver,
    solve_ik,
    solve_ik_batch,
)
from pyclik.errors import InvalidInputError, NotARotationError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics, jacobian
from pyclik.trajectory.pose import TrajectorySample
from pyclik.typing import FloatArray

TARGETS = 40


def limited_arm() -> SerialChain:
    """The paper's right arm with limits that bind: ±2 rad, joint 4 only one way."""
    lower = np.full(7, -2.0)
    upper = np.full(7, 2.0)
    lower[3], upper[3] = -2.0, 0.1
    return humanoid_arm("right").with_limits(lower=lower, upper=upper)


def reachable(chain: SerialChain, rng: np.random.Generator, m: int) -> FloatArray:
    configurations = rng.uniform(chain.lower, chain.upper, (m, chain.dof))
    return np.array([forward_kinematics(chain, q).matrix for q in configurations])


def pose_errors(chain: SerialChain, q: FloatArray, target: FloatArray) -> tuple[float, float]:
    pose = forward_kinematics(chain, q)
    relative = target[:3, :3] @ pose.rotation.T
    angle = np.arccos(np.clip((np.trace(relative) - 1.0) / 2.0, -1.0, 1.0))
    return float(np.linalg.norm(target[:3, 3] - pose.position)), float(angle)


def sns_first_iterate(
    chain: SerialChain, start: FloatArray, target: FloatArray, gain: float
) -> tuple[FloatArray, tuple[int, ...]]:
    """``q + θ̇·1 s`` of the compiled SNS step with the solver's settings and K_p = ``gain``,
    clipped as the solver clips, and the joints SNS saturated."""
    controller = ClikController(
        chain,
        solver="sns",
        gains=gain,
        priorities=("position", "orientation"),
        damping_sq=DEFAULT_DAMPING_SQ,
        damping_threshold=DEFAULT_DAMPING_THRESHOLD,
        curvature_compensation=False,
    )
    desired = TrajectorySample(
        time=0.0,
        position=target[:3, 3],
        rotation=target[:3, :3],
        euler=np.zeros(3),
        twist=np.zeros(6),
    )
    compiled = CompiledController(controller)
    velocity = compiled.step(start, desired, dt=1.0)
    return np.clip(start + velocity, chain.lower, chain.upper), compiled.last.saturated


def test_converges_inside_the_limits_from_random_seeds() -> None:
    chain = limited_arm()
    rng = np.random.default_rng(12)
    targets = reachable(chain, rng, TARGETS)
    seeds = rng.uniform(chain.lower, chain.upper, (TARGETS, chain.dof))
    for target, seed in zip(targets, seeds, strict=True):
        result = solve_ik(chain, target, seed)
        assert result.success
        # Exactly inside, not within rounding.
        assert np.all(result.q >= chain.lower)
        assert np.all(result.q <= chain.upper)
        position_error, angle_error = pose_errors(chain, result.q, target)
        assert position_error <= 1e-6
        assert angle_error <= 1e-5 + 1e-8
        assert result.position_error == pytest.approx(position_error, abs=1e-12)


def test_a_seed_at_the_solution_takes_no_step() -> None:
    chain = limited_arm()
    q = np.array([0.1, -0.4, 0.3, -1.0, 0.5, 0.2, -0.3])
    result = solve_ik(chain, forward_kinematics(chain, q).matrix, q)
    assert result.success
    assert (result.iterations, result.restarts) == (0, 0)
    np.testing.assert_array_equal(result.q, q)


def test_tighter_tolerances_are_met() -> None:
    chain = limited_arm()
    rng = np.random.default_rng(3)
    target = reachable(chain, rng, 1)[0]
    result = solve_ik(chain, target, position_tolerance=1e-9, angle_tolerance=1e-9)
    assert result.success
    position_error, _ = pose_errors(chain, result.q, target)
    assert position_error <= 1e-9


@pytest.mark.parametrize(
    ("seed", "offset", "saturates"),
    [
        # At the limits, pushed outward: not even a shortened step fits, SNS saturates.
        (
            [2.0, -2.0, 2.0, 0.1, 2.0, -2.0, 2.0],
            [0.09, -0.09, 0.09, 0.04, 0.09, -0.09, 0.09],
            True,
        ),
        # In the middle: J⁺ v fits the box (the kernel's shortcut, which must equal SNS).
        (
            [0.3, -0.5, 0.2, -1.0, 0.4, 0.6, -0.2],
            [0.05, 0.02, -0.03, 0.04, -0.02, 0.03, 0.01],
            False,
        ),
    ],
)
def test_the_first_step_is_the_sns_step_with_unit_gain_and_period(
    seed: list[float], offset: list[float], saturates: bool
) -> None:
    # The solver's step is the hard-limit step: the first iterate is q + θ̇·1 s of the
    # compiled SNS step with K_p = 1 and priorities position, orientation.
    chain = limited_arm()
    start = np.array(seed)
    target = forward_kinematics(chain, start + np.array(offset)).matrix
    error = np.linalg.norm(target[:3, 3] - forward_kinematics(chain, start).position)
    assert error < 0.2  # below the solver's largest full step, so K_p stays 1
    expected, saturated = sns_first_iterate(chain, start, target, 1.0)
    assert bool(saturated) == saturates
    first = solve_ik(chain, target, start, max_iterations=1, restarts=0)
    assert first.iterations == 1
    np.testing.assert_allclose(first.q, expected, atol=1e-12)


def test_unreachable_targets_fail_without_an_exception() -> None:
    chain = limited_arm()
    far = np.eye(4)
    far[:3, 3] = chain.first_joint_position + np.array([0.0, 0.0, 2.0 * chain.reach])
    result = solve_ik(chain, far)
    assert not result.success
    assert result.iterations == 0  # beyond the reach: no step is tried
    assert result.position_error > chain.reach
    assert np.all((result.q >= chain.lower) & (result.q <= chain.upper))
    # Within reach but outside the limits: joint 1 locked at 0 cannot turn the tool.
    locked = chain.with_limits(lower=[0.0, *chain.lower[1:]], upper=[0.0, *chain.upper[1:]])
    q = np.array([1.0, -0.4, 0.3, -1.0, 0.5, 0.2, -0.3])
    turned = forward_kinematics(chain, q).matrix
    missed = solve_ik(locked, turned, max_iterations=20, restarts=3)
    assert not missed.success
    assert missed.restarts == 3
    assert missed.q[0] == 0.0
    assert missed.position_error > 1e-6 or missed.angle_error > 1e-5


def test_batch_equals_single_solves() -> None:
    chain = limited_arm()
    rng = np.random.default_rng(8)
    targets = reachable(chain, rng, 12)
    seeds = rng.uniform(chain.lower, chain.upper, (12, chain.dof))
    for given in (seeds, None):
        batch = solve_ik_batch(chain, targets, given, random_seed=100)
        assert len(batch) == 12
        for i in range(12):
            single = solve_ik(
                chain, targets[i], None if given is None else given[i], random_seed=100 + i
            )
            np.testing.assert_array_equal(batch.q[i], single.q)
            assert batch[i].iterations == single.iterations
            assert batch[i].restarts == single.restarts
            assert bool(batch.success[i]) == single.success


def test_random_seeds_are_reproducible_and_differ_between_seeds() -> None:
    chain = limited_arm()
    target = reachable(chain, np.random.default_rng(9), 1)[0]
    first = solve_ik(chain, target, random_seed=4)
    again = IkSolver(chain).solve(target, random_seed=4)
    other = solve_ik(chain, target, random_seed=5)
    np.testing.assert_array_equal(first.q, again.q)
    assert not np.array_equal(first.q, other.q)


def test_seed_outside_the_limits_is_clipped_into_them() -> None:
    chain = limited_arm()
    target = reachable(chain, np.random.default_rng(10), 1)[0]
    result = solve_ik(chain, target, np.full(7, 5.0), max_iterations=1, restarts=0)
    assert np.all((result.q >= chain.lower) & (result.q <= chain.upper))


def test_unlimited_and_half_limited_joints_are_solved_too() -> None:
    chain = humanoid_arm("right")
    rng = np.random.default_rng(11)
    q = rng.uniform(-np.pi, np.pi, 7)
    result = solve_ik(chain, forward_kinematics(chain, q).matrix)
    assert result.success
    # Limited on one side only: restarts draw one turn inwards from the limit.
    half = chain.with_limits(lower=np.full(7, 4.0))
    for random_seed in range(5):
        target = forward_kinematics(half, rng.uniform(4.0, 4.0 + 2 * np.pi, 7)).matrix
        result = solve_ik(half, target, random_seed=random_seed)
        assert result.success
        assert np.all(result.q >= 4.0)


@pytest.mark.parametrize(
    ("change", "error", "words"),
    [
        (lambda t: t[:3], InvalidInputError, "shape (4, 4)"),
        (lambda t: np.where(np.eye(4) == 1, np.nan, t), InvalidInputError, "finite"),
        (lambda t: t + np.diag([0, 0, 0, 1.0]), InvalidInputError, "last row"),
        (lambda t: t @ np.diag([1.0, 1.0, 1.01, 1.0]), NotARotationError, "rotation"),
        (lambda t: t @ np.diag([1.0, 1.0, -1.0, 1.0]), NotARotationError, "det"),
        (lambda t: "pose", InvalidInputError, "numbers"),
    ],
)
def test_bad_targets_get_a_clear_error(change, error, words) -> None:  # type: ignore[no-untyped-def]
    chain = limited_arm()
    target = forward_kinematics(chain, np.zeros(7)).matrix
    with pytest.raises(error, match="target_pose") as raised:
        solve_ik(chain, change(target))
    assert words in str(raised.value)


def test_bad_seeds_and_settings_get_a_clear_error() -> None:
    chain = limited_arm()
    target = forward_kinematics(chain, np.zeros(7)).matrix
    with pytest.raises(InvalidInputError, match=r"seed \[rad\]: expected shape \(7,\)"):
        solve_ik(chain, target, np.zeros(6))
    with pytest.raises(InvalidInputError, match=r"seed.*finite"):
        solve_ik(chain, target, np.full(7, np.nan))
    with pytest.raises(InvalidInputError, match="position_tolerance"):
        solve_ik(chain, target, position_tolerance=0.0)
    with pytest.raises(InvalidInputError, match="restarts"):
        solve_ik(chain, target, restarts=-1)
    with pytest.raises(InvalidInputError, match="random_seed"):
        solve_ik(chain, target, random_seed=-2)
    with pytest.raises(InvalidInputError, match="chain"):
        IkSolver("arm")  # type: ignore[arg-type]
    targets = np.stack([target, target])
    targets[1, 0, 0] = np.inf
    with pytest.raises(InvalidInputError, match=r"targets\[1\]"):
        solve_ik_batch(chain, targets)
    with pytest.raises(InvalidInputError, match=r"seeds \[rad\]: expected shape \(2, 7\)"):
        solve_ik_batch(chain, np.stack([target, target]), np.zeros((3, 7)))


def test_a_shortened_step_is_the_sns_step_with_a_lower_gain() -> None:
    # Near the limits the full Newton step leaves them; the solver lowers K_p until the
    # step fits, and that step is what SNS returns with that K_p.
    chain = limited_arm()
    start = np.array([1.9, -1.9, 1.9, 0.05, 1.9, -1.9, 1.9])
    offset = np.array([0.09, -0.09, 0.09, 0.04, 0.09, -0.09, 0.09])
    target = forward_kinematics(chain, start + offset).matrix
    pose = forward_kinematics(chain, start)
    error = np.concatenate(
        [
            target[:3, 3] - pose.position,
            Rotation.from_matrix(target[:3, :3] @ pose.rotation.T).as_rotvec(),
        ]
    )
    newton = np.linalg.pinv(jacobian(chain, start)) @ error
    room = np.where(newton > 0, chain.upper - start, chain.lower - start) / newton
    gain = float(np.min(room))
    assert 0.1 < gain < 1.0  # the full step leaves the limits, a shortened one fits
    first = solve_ik(chain, target, start, max_iterations=1, restarts=0)
    np.testing.assert_allclose(first.q, start + gain * newton, atol=1e-10)
    expected, saturated = sns_first_iterate(chain, start, target, gain)
    # Only the joint that sets K_p is at a bound: it ends exactly on it.
    assert saturated == (int(np.argmin(room)),)
    np.testing.assert_allclose(first.q, expected, atol=1e-10)


def test_prismatic_joints_are_solved_and_need_limits() -> None:
    arm = limited_arm()
    kinds = ["revolute"] * 6 + ["prismatic"]
    slider = SerialChain.from_placements(
        "slider",
        arm.placements,
        arm.axes,
        arm.tool,
        joint_kinds=kinds,
        lower=[*arm.lower[:6], 0.0],
        upper=[*arm.upper[:6], 0.3],
    )
    rng = np.random.default_rng(13)
    for random_seed in range(5):
        target = forward_kinematics(slider, slider.random_configurations(1, rng)[0]).matrix
        result = solve_ik(slider, target, random_seed=random_seed)
        assert result.success
        assert 0.0 <= result.q[6] <= 0.3
    with pytest.raises(InvalidInputError, match="prismatic joint joint7"):
        IkSolver(slider.with_limits(upper=[*arm.upper[:6], np.inf]))
