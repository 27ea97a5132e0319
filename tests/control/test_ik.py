"""Positional IK (pyclik.control.ik): convergence inside the limits, failure, bad input."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers import ROBOTS_FOLDER
from pyclik.control.ik import (
    _CENTRING_GAIN,
    _CENTRING_RADIUS,
    _ERROR_DAMPING,
    _MAX_ANGLE_STEP,
    _MAX_POSITION_STEP,
    _SHORTEST_STEP,
    DEFAULT_DAMPING_SQ,
    IkSolver,
    _unpack_ik_constants,
    solve_ik,
    solve_ik_batch,
)
from pyclik.errors import InvalidInputError, NotARotationError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics, jacobian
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


def pose_error(chain: SerialChain, q: FloatArray, target: FloatArray) -> FloatArray:
    """``[p_d − p, log(R_d Rᵀ)]``, (6,), by scipy's rotation vector."""
    pose = forward_kinematics(chain, q)
    rotation = Rotation.from_matrix(target[:3, :3] @ pose.rotation.T).as_rotvec()
    return np.concatenate([target[:3, 3] - pose.position, rotation])


def damped_first_iterate(
    chain: SerialChain, start: FloatArray, target: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The solver's first step, written out in numpy: ``Jᵀ(J Jᵀ + λI)⁻¹ K_p e`` with
    ``λ = c eᵀe + w̄_N``, joints at a limit pushed outward held (their columns dropped,
    solved once more), plus the null-space term ``z − Jᵀ(J Jᵀ + λI)⁻¹ J z`` with
    ``z = k (q_mid − q)`` on the joints not held (position error above the centring
    radius), shortened to fit down to a tenth. Returns the iterate and the unshortened
    step."""
    error = pose_error(chain, start, target)
    position_error = float(np.linalg.norm(error[:3]))
    gain = min(
        1.0,
        _MAX_POSITION_STEP / position_error,
        _MAX_ANGLE_STEP / float(np.linalg.norm(error[3:])),
    )
    damping = _ERROR_DAMPING * error @ error + DEFAULT_DAMPING_SQ
    full = jacobian(chain, start)
    held = np.zeros(chain.dof, dtype=bool)
    for _ in range(2):
        free = full * ~held
        gram = free @ free.T + damping * np.eye(6)
        step = gain * free.T @ np.linalg.solve(gram, error)
        outward = ~held & (
            ((step > 0) & (start >= chain.upper)) | ((step < 0) & (start <= chain.lower))
        )
        step[outward] = 0.0
        if not outward.any():
            break
        held |= outward
    if position_error > _CENTRING_RADIUS:
        centring = _CENTRING_GAIN * (0.5 * (chain.lower + chain.upper) - start) * ~held
        step += (centring - full.T @ np.linalg.solve(gram, full @ centring)) * ~held
    room = np.where(step > 0, chain.upper - start, chain.lower - start)
    moving = step != 0
    fits = min(1.0, float(np.min(room[moving] / step[moving])))
    if fits < _SHORTEST_STEP:
        fits = 1.0
    return np.clip(start + fits * step, chain.lower, chain.upper), step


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
    ("seed", "offset", "held"),
    [
        # Two joints at their limits, pushed outward: they are held, the others solved again.
        (
            [2.0, -0.5, 0.2, 0.1, 0.4, 0.6, -0.2],
            [0.09, 0.02, -0.03, 0.04, -0.02, 0.03, 0.01],
            True,
        ),
        # In the middle: the damped step fits the box as it is.
        (
            [0.3, -0.5, 0.2, -1.0, 0.4, 0.6, -0.2],
            [0.05, 0.02, -0.03, 0.04, -0.02, 0.03, 0.01],
            False,
        ),
    ],
)
def test_the_first_step_is_the_projected_damped_step(
    seed: list[float], offset: list[float], held: bool
) -> None:
    chain = limited_arm()
    start = np.array(seed)
    target = forward_kinematics(chain, start + np.array(offset)).matrix
    expected, step = damped_first_iterate(chain, start, target)
    at_limit = (start <= chain.lower) | (start >= chain.upper)
    assert bool(np.any(at_limit & (step == 0.0))) == held
    first = solve_ik(chain, target, start, max_iterations=1, restarts=0)
    assert first.iterations == 1
    np.testing.assert_allclose(first.q, expected, atol=1e-12)
    # A step towards the solution: the pose error falls.
    assert np.linalg.norm(pose_error(chain, first.q, target)) < np.linalg.norm(
        pose_error(chain, start, target)
    )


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
            row = batch[i]
            np.testing.assert_array_equal(row.q, single.q)
            assert (row.success, row.iterations, row.restarts) == (
                single.success,
                single.iterations,
                single.restarts,
            )
            assert (row.position_error, row.angle_error) == (
                single.position_error,
                single.angle_error,
            )
            assert bool(batch.success[i]) == single.success


def test_the_packed_constants_hold_the_chain_and_the_settings() -> None:
    chain = limited_arm().with_limits(upper=[np.inf, *limited_arm().upper[1:]])
    solver = IkSolver(
        chain, position_tolerance=2e-6, angle_tolerance=3e-5, max_iterations=7, restarts=4
    )
    head, low, high, first, centre, centring, placements, axes, tool, lower, upper = (
        _unpack_ik_constants(solver.constants, chain.dof)
    )
    assert head.tolist() == [chain.reach * (1 + 1e-9), 2e-6, 3e-5, 7.0, 4.0, DEFAULT_DAMPING_SQ]
    # Restarts draw inside the limits, one turn down from the finite side where one is open.
    np.testing.assert_array_equal(low, chain.lower)
    np.testing.assert_array_equal(high, [chain.lower[0] + 2 * np.pi, *chain.upper[1:]])
    np.testing.assert_array_equal(first, chain.first_joint_position)
    # The null-space term pulls the joints with two finite limits to their midpoints.
    np.testing.assert_array_equal(centre, [0.0, *(0.5 * (chain.lower + chain.upper))[1:]])
    np.testing.assert_array_equal(centring, [0.0, *[_CENTRING_GAIN] * 6])
    np.testing.assert_array_equal(placements, chain.placements)
    np.testing.assert_array_equal(axes, chain.kernel_axes)
    np.testing.assert_array_equal(tool, chain.tool)
    np.testing.assert_array_equal(lower, chain.lower)
    np.testing.assert_array_equal(upper, chain.upper)


def test_a_result_reads_its_fields_from_the_kernels_output() -> None:
    chain = limited_arm()
    q = np.array([0.1, -0.4, 0.3, -1.0, 0.5, 0.2, -0.3])
    target = forward_kinematics(chain, q).matrix
    result = solve_ik(chain, target, q + 0.05)
    assert result.success
    assert isinstance(result.iterations, int)
    assert isinstance(result.position_error, float)
    assert result.q.shape == (7,)
    position_error, _ = pose_errors(chain, result.q, target)
    assert result.position_error == pytest.approx(position_error, abs=1e-12)
    assert f"iterations={result.iterations}" in repr(result)
    with pytest.raises(AttributeError):
        result.success = False  # type: ignore[misc]


def test_a_solution_near_a_singularity_converges() -> None:
    # The UR5 with its wrist almost straight (σ_min ≈ 1e-4): a damping floor of 1e-6
    # corrects ~1 % of the error along that direction per step, so attempts run out.
    ur5 = SerialChain.from_urdf(
        ROBOTS_FOLDER / "ur_description/urdf/ur5_robot.urdf", base="base_link", tip="tool0"
    )
    q = np.array([0.688, -4.34, -0.918, -4.72, 0.082, -1.524])
    assert np.linalg.svd(jacobian(ur5, q), compute_uv=False)[-1] < 2e-4
    # No null space on a 6-joint arm: no centring term, which would pull it off the task.
    assert not np.any(_unpack_ik_constants(IkSolver(ur5).constants, 6)[5])
    targets = np.repeat(forward_kinematics(ur5, q).matrix[None], 50, axis=0)
    seeds = q + np.random.default_rng(3).uniform(-0.3, 0.3, (50, 6))
    solved = solve_ik_batch(ur5, targets, seeds, restarts=0).success.mean()
    assert solved >= 0.9
    assert solve_ik_batch(ur5, targets, seeds, restarts=0, damping_sq=1e-6).success.mean() < 0.5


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


def test_a_float32_target_is_taken_at_its_precision() -> None:
    chain = limited_arm()
    target = forward_kinematics(
        chain, np.array([0.3, 0.3, 0.3, -0.5, 0.3, 0.3, 0.3])
    ).matrix.astype(np.float32)
    rotation = target[:3, :3].astype(np.float64)
    assert np.max(np.abs(rotation.T @ rotation - np.eye(3))) > 1e-9  # past float64's check
    result = solve_ik(chain, target)
    assert result.success
    assert pose_errors(chain, result.q, target.astype(np.float64))[0] < 1e-6
    batch = solve_ik_batch(chain, np.stack([target, target]))
    assert np.all(batch.success)
    # A float32 matrix that is no rotation at float32's precision is still refused.
    skewed = target @ np.diag([1.0, 1.0, 1.001, 1.0]).astype(np.float32)
    with pytest.raises(NotARotationError, match="float32's precision"):
        solve_ik(chain, skewed)


def test_read_only_and_strided_targets_are_solved_as_their_copies() -> None:
    chain = limited_arm()
    target = forward_kinematics(chain, np.array([0.3, 0.3, 0.3, -0.5, 0.3, 0.3, 0.3])).matrix
    expected = solve_ik(chain, target).q
    read_only = target.copy()
    read_only.flags.writeable = False
    strided = np.repeat(target, 2, axis=1)[:, ::2]
    for given in (read_only, strided, target.tolist()):
        np.testing.assert_array_equal(solve_ik(chain, given).q, expected)
        np.testing.assert_array_equal(solve_ik_batch(chain, np.stack([given])).q[0], expected)


def test_a_complex_target_or_seed_is_refused_not_truncated() -> None:
    chain = limited_arm()
    target = forward_kinematics(chain, np.zeros(7)).matrix
    with pytest.raises(InvalidInputError, match="target_pose: expected real numbers"):
        solve_ik(chain, target + 1e-3j)
    with pytest.raises(InvalidInputError, match=r"seed \[rad\]: expected real numbers"):
        solve_ik(chain, target, np.zeros(7) + 0j)
    with pytest.raises(InvalidInputError, match="targets: expected real numbers"):
        solve_ik_batch(chain, np.stack([target]).astype(complex))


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


def test_a_step_that_leaves_the_limits_is_shortened_to_fit() -> None:
    # Near the limits the full damped step leaves them; the solver shortens it until it
    # fits, so the joint that sets the length ends exactly on its bound.
    chain = limited_arm()
    start = np.array([1.9, -1.9, 1.9, 0.05, 1.9, -1.9, 1.9])
    offset = np.array([0.09, -0.09, 0.09, 0.04, 0.09, -0.09, 0.09])
    target = forward_kinematics(chain, start + offset).matrix
    expected, step = damped_first_iterate(chain, start, target)
    room = np.where(step > 0, chain.upper - start, chain.lower - start) / step
    fits = float(np.min(room))
    assert 0.1 < fits < 1.0  # the full step leaves the limits, a shortened one fits
    first = solve_ik(chain, target, start, max_iterations=1, restarts=0)
    np.testing.assert_allclose(first.q, start + fits * step, atol=1e-10)
    np.testing.assert_allclose(first.q, expected, atol=1e-12)
    bound = int(np.argmin(room))
    assert first.q[bound] in (chain.lower[bound], chain.upper[bound])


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
