"""SNS: box always respected, numba equals numpy, scaling, priorities, damping, input checks."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from pyclik.control.bounds import velocity_box
from pyclik.control.compiled_sns import _undamped_inverse, compiled_sns_solve
from pyclik.control.sns import BOX_TOLERANCE, RANK_TOLERANCE, damped_inverse, sns_solve
from pyclik.errors import InvalidInputError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.kinematics import forward_kinematics_kernel, jacobian_kernel
from pyclik.stress import stretched_elbow

N = 7
ARM = humanoid_arm("right")
STRETCHED = stretched_elbow(ARM)


def random_problem(seed: int) -> dict[str, object]:
    """Two 3-D levels on 7 joints, a box that binds, θ̇₀ on odd seeds."""
    rng = np.random.default_rng(seed)
    return {
        "tasks": [
            (rng.normal(size=(3, N)), rng.normal(size=3) * rng.uniform(0.1, 3.0)) for _ in range(2)
        ],
        "lower": -rng.uniform(0.05, 1.5, N),
        "upper": rng.uniform(0.05, 1.5, N),
        "secondary": rng.normal(size=N) if seed % 2 else None,
    }


def inside(velocity: np.ndarray, lower: object, upper: object) -> bool:
    return bool(
        np.all(velocity >= np.asarray(lower) - BOX_TOLERANCE)
        and np.all(velocity <= np.asarray(upper) + BOX_TOLERANCE)
    )


@pytest.mark.parametrize("seed", range(200))
def test_box_is_respected_and_results_are_finite(seed: int) -> None:
    problem = random_problem(seed)
    for solve in (sns_solve, compiled_sns_solve):
        result = solve(**problem)  # type: ignore[arg-type]
        assert np.all(np.isfinite(result.joint_velocity))
        assert inside(result.joint_velocity, problem["lower"], problem["upper"])
        assert np.all((result.task_scales >= 0.0) & (result.task_scales <= 1.0))


def mixed_problem(seed: int) -> dict[str, object]:
    """One to three levels of 1–4 rows, boxes with and without 0, θ̇₀ on odd seeds, and
    the damping off (ε = 1e-9) on every third: where ties and rank decisions are tested."""
    rng = np.random.default_rng(50000 + seed)
    rows = rng.integers(1, 5, int(rng.integers(1, 4)))
    lower = -rng.uniform(0.0, 1.5, N)
    upper = rng.uniform(0.0, 1.5, N)
    if seed % 5 == 0:
        lower = lower + 0.2
        upper = np.maximum(upper, lower)
    return {
        "tasks": [
            (rng.normal(size=(m, N)), rng.normal(size=m) * rng.uniform(0.1, 3.0)) for m in rows
        ],
        "lower": lower,
        "upper": upper,
        "secondary": rng.normal(size=N) if seed % 2 else None,
        "threshold": 1e-9 if seed % 3 == 0 else 1e-2,
    }


def clustered_jacobian(rng: np.random.Generator, smallest: float, second: float) -> np.ndarray:
    """A 3 × 7 Jacobian with singular values (σ₁, ``second`` σ₁, ``smallest``·cut): two
    tiny and close, where the closed-form eigenvalue loses its accuracy."""
    u, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    v, _ = np.linalg.qr(rng.normal(size=(N, 3)))
    largest = rng.uniform(0.3, 1.5)
    sigma = np.array([largest, second * largest, 0.0])
    # ‖J‖_F is the norm of σ; the cut is RANK_TOLERANCE times it.
    sigma[2] = smallest * RANK_TOLERANCE * np.linalg.norm(sigma)
    jacobian: np.ndarray = (u * sigma) @ v.T
    return jacobian


def arm_problem(seed: int) -> dict[str, object]:
    """The class of the compiled step's damped rank cut (issue: reference and compiled step
    saturating different joints): the humanoid arm near its stretched elbow, position then
    orientation, the box of limits ±1 rad from positions up to 0.4 rad outside them (0 not
    in it), an acceleration window, ε = 0.2 so that damping is on, orientation requests
    that often drop level 2; on every third seed a level with two tiny singular values
    around the rank cut instead of the arm's position rows."""
    rng = np.random.default_rng(90000 + seed)
    q = rng.uniform(-1.4, 1.4, N)
    q[3] = STRETCHED + rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-4.0, -0.5)
    frames, tool = forward_kinematics_kernel(ARM.placements, ARM.axes, ARM.tool, q)
    jacobian = jacobian_kernel(frames, ARM.axes, tool)
    position = jacobian[:3]
    if seed % 3 == 2:
        position = clustered_jacobian(rng, rng.uniform(0.5, 2.0), 10.0 ** rng.uniform(-5, -2))
    previous = rng.uniform(-2.0, 2.0, N)
    lower, upper = velocity_box(q, -1.0, 1.0, 2.0, 0.01, previous_velocity=previous, a_max=40.0)
    return {
        "tasks": [
            (position, rng.normal(size=3) * rng.uniform(0.05, 2.0)),
            (jacobian[3:], rng.normal(size=3) * rng.uniform(0.1, 8.0)),
        ],
        "lower": lower,
        "upper": upper,
        "threshold": 0.2 if seed % 4 else 0.05,
    }


@pytest.mark.parametrize(
    "problem",
    [random_problem(seed) for seed in range(300)]
    + [mixed_problem(seed) for seed in range(600)]
    + [arm_problem(seed) for seed in range(300)],
)
def test_compiled_equals_reference(problem: dict[str, object]) -> None:
    """The same algorithm with the same tie-breaking: equal to 1e-9 on every problem,
    degenerate ones included (joints already on their bounds, levels left no freedom)."""
    reference = sns_solve(**problem)  # type: ignore[arg-type]
    compiled = compiled_sns_solve(**problem)  # type: ignore[arg-type]
    np.testing.assert_allclose(compiled.joint_velocity, reference.joint_velocity, atol=1e-9)
    np.testing.assert_allclose(compiled.task_scales, reference.task_scales, atol=1e-9)
    np.testing.assert_array_equal(compiled.saturated_by, reference.saturated_by)
    assert compiled.secondary_scale == pytest.approx(reference.secondary_scale, abs=1e-9)


@pytest.mark.parametrize("seed", range(200))
def test_scale_below_one_exactly_when_the_scaled_task_is_met(seed: int) -> None:
    problem = random_problem(seed)
    jacobian, velocity = problem["tasks"][0]  # type: ignore[index]
    for solve in (sns_solve, compiled_sns_solve):
        # Exactness holds undamped: keep the adaptive damping off for random Jacobians.
        result = solve([(jacobian, velocity)], problem["lower"], problem["upper"], threshold=1e-9)
        scale = result.task_scales[0]
        np.testing.assert_allclose(jacobian @ result.joint_velocity, scale * velocity, atol=1e-9)


@pytest.mark.parametrize("seed", range(100))
def test_level_one_is_met_whatever_level_two_asks(seed: int) -> None:
    problem = random_problem(seed)
    tasks: list[tuple[np.ndarray, np.ndarray]] = problem["tasks"]  # type: ignore[assignment]
    alone = sns_solve([tasks[0]], problem["lower"], problem["upper"], threshold=1e-9)
    both = sns_solve(**problem, threshold=1e-9)  # type: ignore[arg-type]
    assert both.task_scales[0] == pytest.approx(alone.task_scales[0], abs=1e-9)
    jacobian, velocity = tasks[0]
    np.testing.assert_allclose(
        jacobian @ both.joint_velocity, both.task_scales[0] * velocity, atol=1e-9
    )


def test_unconstrained_single_level_is_the_pseudoinverse() -> None:
    rng = np.random.default_rng(7)
    jacobian, velocity = rng.normal(size=(6, N)), rng.normal(size=6)
    result = sns_solve([(jacobian, velocity)], -np.inf, np.inf)
    np.testing.assert_allclose(
        result.joint_velocity, np.linalg.pinv(jacobian) @ velocity, atol=1e-12
    )
    assert result.task_scales[0] == 1.0
    assert not result.saturated.any()


def test_infeasible_level_is_scaled_and_saturates_joints() -> None:
    jacobian = np.eye(2, N)
    result = sns_solve([(jacobian, [2.0, 0.5])], -1.0, 1.0)
    assert result.task_scales[0] == pytest.approx(0.5)
    np.testing.assert_allclose(result.joint_velocity[:2], [1.0, 0.25])
    assert result.saturated_by[0] == 0


def test_dropped_level_is_reported() -> None:
    # Level 2 asks joint 0 to move up, where its box ends at 0.
    upper = np.ones(N)
    upper[0] = 0.0
    tasks = [(np.eye(N)[1:2], [0.5]), (np.eye(1, N), [1.0])]
    for solve in (sns_solve, compiled_sns_solve):
        result = solve(tasks, -1.0, upper)
        assert result.dropped_levels == (1,)
        np.testing.assert_allclose(result.joint_velocity, 0.5 * np.eye(N)[1], atol=1e-15)


@pytest.mark.xfail(strict=True, reason="known: the level is dropped (see test_hard_controller)")
def test_a_level_left_rank_deficient_by_its_saturation_keeps_what_it_can() -> None:
    # Row 0 asks joint 0 up, where its box ends at 0, and no other joint moves row 0: held at
    # its bound, joint 0 leaves the level rank 1. Row 1 should still be met, not the whole
    # level dropped (which, with Δ = 0 leaving q as it is, would repeat at every later step).
    upper = np.ones(N)
    upper[0] = 0.0
    tasks = [(np.eye(2, N), [1.0, 0.5])]
    for solve in (sns_solve, compiled_sns_solve):
        result = solve(tasks, -1.0, upper)
        assert result.dropped_levels == ()
        np.testing.assert_allclose(result.joint_velocity, 0.5 * np.eye(N)[1], atol=1e-15)


def test_secondary_velocity_stays_in_the_null_space() -> None:
    rng = np.random.default_rng(3)
    jacobian, velocity = rng.normal(size=(3, N)), rng.normal(size=3) * 0.1
    secondary = rng.normal(size=N)
    for solve in (sns_solve, compiled_sns_solve):
        result = solve([(jacobian, velocity)], -0.5, 0.5, secondary=secondary)
        np.testing.assert_allclose(jacobian @ result.joint_velocity, velocity, atol=1e-9)
        assert result.secondary_scale is not None
        assert inside(result.joint_velocity, -0.5, 0.5)


def test_adaptive_damping_at_a_straight_elbow() -> None:
    """At the elbow singularity (θ4 = π/2 straightens the arm) velocities stay bounded."""
    chain = humanoid_arm()
    q = np.zeros(N)
    q[3] = np.pi / 2
    frames, tool = forward_kinematics_kernel(chain.placements, chain.axes, chain.tool, q)
    jacobian = jacobian_kernel(frames, chain.axes, tool)
    sigma = np.linalg.svd(jacobian[:3], compute_uv=False)
    assert sigma[-1] < 1e-9  # singular indeed: the wrist cannot move along the arm
    # Ask for motion along the arm, the direction it has lost.
    along = tool[:3, 3] / np.linalg.norm(tool[:3, 3])
    for solve in (sns_solve, compiled_sns_solve):
        result = solve([(jacobian[:3], 0.1 * along), (jacobian[3:], np.zeros(3))], -np.inf, np.inf)
        assert np.all(np.isfinite(result.joint_velocity))
        assert np.max(np.abs(result.joint_velocity)) < 10.0
    # Near (not at) the singularity the damping is on, and grows as σ_min falls.
    damping = []
    for angle in (0.3, 0.1, 0.01):
        q[3] = np.pi / 2 - angle
        frames, tool = forward_kinematics_kernel(chain.placements, chain.axes, chain.tool, q)
        jacobian = jacobian_kernel(frames, chain.axes, tool)
        result = sns_solve([(jacobian[:3], 0.1 * along)], -np.inf, np.inf, threshold=0.05)
        damping.append(result.damping_sq[0])
    assert damping[0] <= damping[1] <= damping[2]
    assert damping[2] > 0.0


@pytest.mark.parametrize("scale", [1e-150, 1e150])
def test_extreme_inputs_stay_in_the_box_and_finite(scale: float) -> None:
    rng = np.random.default_rng(11)
    tasks = [
        (rng.normal(size=(3, N)) * scale, rng.normal(size=3) / scale),
        (rng.normal(size=(3, N)), rng.normal(size=3) * scale),
    ]
    for solve in (sns_solve, compiled_sns_solve):
        result = solve(tasks, -1.0, 1.0, secondary=rng.normal(size=N) * scale)
        assert np.all(np.isfinite(result.joint_velocity))
        assert inside(result.joint_velocity, -1.0, 1.0)


def test_box_without_zero_is_still_respected() -> None:
    rng = np.random.default_rng(5)
    lower = rng.uniform(0.1, 0.2, N)
    for solve in (sns_solve, compiled_sns_solve):
        result = solve([(rng.normal(size=(3, N)), rng.normal(size=3))], lower, lower + 0.1)
        assert inside(result.joint_velocity, lower, lower + 0.1)


@pytest.mark.parametrize(
    ("tasks", "lower", "message"),
    [
        ([], -1.0, "tasks: expected a non-empty sequence"),
        ([(np.zeros((3, N)), np.zeros(2))], -1.0, "tasks\\[0\\] velocity: expected shape"),
        ([(np.zeros(N), np.zeros(1))], -1.0, "tasks\\[0\\] Jacobian: expected shape"),
        ([(np.full((1, N), np.nan), np.zeros(1))], -1.0, "tasks\\[0\\] Jacobian: expected finite"),
        (
            [(np.zeros((1, N)), np.zeros(1)), (np.zeros((1, 3)), np.zeros(1))],
            -1.0,
            "tasks\\[1\\] Jacobian: expected shape \\(any, 7\\)",
        ),
        ([(np.zeros((1, N)), np.zeros(1))], np.nan, "lower \\[rad/s\\]: expected numbers"),
        ([(np.zeros((1, N)), np.zeros(1))], 2.0, "expected lower \\[rad/s\\] <= upper"),
    ],
)
def test_invalid_input_names_what_is_wrong(tasks: object, lower: object, message: str) -> None:
    for solve in (sns_solve, compiled_sns_solve):
        with pytest.raises(InvalidInputError, match=message):
            solve(tasks, lower, 1.0)  # type: ignore[arg-type]


def test_invalid_secondary_and_damping() -> None:
    task = [(np.zeros((1, N)), np.zeros(1))]
    with pytest.raises(InvalidInputError, match="secondary \\(θ̇₀\\) \\[rad/s\\]"):
        sns_solve(task, -1.0, 1.0, secondary=np.zeros(3))
    with pytest.raises(InvalidInputError, match="threshold \\(ε\\)"):
        compiled_sns_solve(task, -1.0, 1.0, threshold=0.0)


@pytest.mark.parametrize("ratio", [0.5, 0.99, 1.01, 1.5, 3.0, 10.0, 100.0])
def test_damping_near_the_threshold_is_decided_as_the_reference(ratio: float) -> None:
    """σ_min of a 3-row level at ``ratio`` times ε: the compiled shortcut that skips the
    cubic well above ε takes the reference's decision on each side of it."""
    rng = np.random.default_rng(int(ratio * 100))
    threshold = 1e-2
    u, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    v, _ = np.linalg.qr(rng.normal(size=(N, 3)))
    jacobian = u @ np.diag([1.0, 0.3, ratio * threshold]) @ v.T
    task = [(jacobian, rng.normal(size=3) * 0.01)]
    reference = sns_solve(task, -1.0, 1.0, threshold=threshold)
    compiled = compiled_sns_solve(task, -1.0, 1.0, threshold=threshold)
    assert (reference.damping_sq[0] > 0.0) == (ratio < 1.0)
    np.testing.assert_allclose(compiled.damping_sq, reference.damping_sq, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(compiled.joint_velocity, reference.joint_velocity, atol=1e-9)


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("smallest", [0.5, 0.9, 1.1, 2.0])
def test_rank_cut_between_two_tiny_singular_values_is_decided_as_the_reference(
    seed: int, smallest: float
) -> None:
    """σ₃ at ``smallest`` times the rank cut with σ₂ ≈ 1e-4 σ₁ beside it: the compiled
    closed form for 3 rows, whose error grows as the two meet, counted σ₃ above the cut
    where the reference's SVD counts it below (the reproducer's step 17: the compiled step
    kept saturating with a rank the reference had lost). Its accuracy is now checked and the
    level goes to Jacobi where it is not enough."""
    rng = np.random.default_rng(seed)
    jacobian = clustered_jacobian(rng, smallest, 2e-4)
    task = [(jacobian, rng.normal(size=3))]
    reference = sns_solve(task, -2.0, 2.0, threshold=0.2)
    compiled = compiled_sns_solve(task, -2.0, 2.0, threshold=0.2)
    np.testing.assert_allclose(compiled.damping_sq, reference.damping_sq, rtol=1e-12)
    np.testing.assert_allclose(compiled.joint_velocity, reference.joint_velocity, atol=1e-9)


# -- levels of more than CHOLESKY_ROWS rows: the Cholesky route -----------------------------

WIDE = 14
"""Joints of the stack's dual-arm levels (two hands' poses, a posture)."""


def with_singular_values(rng: np.random.Generator, rows: int, sigma: np.ndarray) -> np.ndarray:
    """A rows × WIDE matrix with the singular values ``sigma`` (rows of them)."""
    u, _ = np.linalg.qr(rng.normal(size=(rows, rows)))
    v, _ = np.linalg.qr(rng.normal(size=(WIDE, rows)))
    matrix: np.ndarray = (u * sigma) @ v.T
    return matrix


def undamped_inverse(matrix: np.ndarray, threshold: float) -> tuple[int, np.ndarray]:
    """The compiled Cholesky route on ``matrix``: its rank (−1: declined) and inverse."""
    rows = matrix.shape[0]
    inverse = np.zeros(matrix.shape)
    rank = _undamped_inverse(
        matrix,
        0,
        rows,
        float(np.linalg.norm(matrix)),
        threshold,
        1e-3,
        inverse,
        matrix @ matrix.T,
        np.zeros((rows, rows)),
        np.zeros(8 * rows * rows),
        np.zeros(rows, dtype=np.int64),
    )
    return int(rank), inverse.T


def accepted_levels() -> list[np.ndarray]:
    """Large levels the route must take: full rank, and rank-deficient as the stack makes
    them (a posture restricted to what two hands leave, a low-rank product)."""
    rng = np.random.default_rng(3)
    hands = rng.normal(size=(12, WIDE))
    posture = np.eye(WIDE) - np.linalg.pinv(hands) @ hands
    low_rank = rng.normal(size=(9, 3)) @ rng.normal(size=(3, WIDE))
    return [rng.normal(size=(rows, WIDE)) for rows in (7, 12, 14)] + [posture, low_rank]


@pytest.mark.parametrize("matrix", accepted_levels())
def test_a_large_level_clear_of_the_cut_and_eps_is_inverted_by_cholesky(
    matrix: np.ndarray,
) -> None:
    threshold = 1e-2
    size = float(np.linalg.norm(matrix))
    reference, rank, damping_sq = damped_inverse(matrix, size, threshold, 1e-3)
    got_rank, inverse = undamped_inverse(matrix, threshold)
    assert (got_rank, damping_sq) == (rank, 0.0)
    np.testing.assert_allclose(inverse, reference, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize(("where", "ratio"), [("cut", 0.9), ("cut", 1.1), ("eps", 0.99)])
def test_a_large_level_near_the_cut_or_eps_is_left_to_jacobi(
    seed: int, where: str, ratio: float
) -> None:
    """σ_min at ``ratio`` times the rank cut or ε: the Cholesky bounds cannot tell which side
    it is on, so the route declines (and the solve takes Jacobi, as the reference's SVD)."""
    rng = np.random.default_rng(seed)
    threshold = 1e-2
    sigma = rng.uniform(0.5, 2.0, 8)
    if where == "cut":
        sigma[-1] = 0.0
        sigma[-1] = ratio * RANK_TOLERANCE * np.linalg.norm(sigma)
    else:
        sigma[-1] = ratio * threshold
    matrix = with_singular_values(rng, 8, sigma)
    assert undamped_inverse(matrix, threshold)[0] == -1
    task = [(matrix, rng.normal(size=8))]
    reference = sns_solve(task, -np.inf, np.inf, threshold=threshold)
    compiled = compiled_sns_solve(task, -np.inf, np.inf, threshold=threshold)
    np.testing.assert_allclose(compiled.damping_sq, reference.damping_sq, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(compiled.joint_velocity, reference.joint_velocity, atol=1e-9)


def large_level_problem(seed: int) -> dict[str, object]:
    """Two levels of 7–14 rows on 14 joints, as a dual-arm stack gives them: random rows, a
    posture below them, or a level with a singular value near the rank cut or ε (every
    third seed); boxes that bind (the saturated joints leave the levels rank-deficient),
    θ̇₀ on odd seeds."""
    rng = np.random.default_rng(70000 + seed)
    rows = int(rng.integers(7, 13))
    first = rng.normal(size=(rows, WIDE))
    if seed % 3 == 2:
        sigma = rng.uniform(0.3, 2.0, rows)
        cut = RANK_TOLERANCE * float(np.linalg.norm(sigma))
        sigma[-1] = (cut if rng.random() < 0.5 else 1e-2) * rng.uniform(0.5, 2.0)
        first = with_singular_values(rng, rows, sigma)
    second = (
        np.sqrt(rng.uniform(0.1, 1.0)) * np.eye(WIDE)
        if seed % 2
        else rng.normal(size=(int(rng.integers(7, 15)), WIDE))
    )
    return {
        "tasks": [
            (first, rng.normal(size=rows) * rng.uniform(0.1, 3.0)),
            (second, rng.normal(size=second.shape[0]) * rng.uniform(0.1, 2.0)),
        ],
        "lower": -rng.uniform(0.1, 2.0, WIDE),
        "upper": rng.uniform(0.1, 2.0, WIDE),
        "secondary": rng.normal(size=WIDE) if seed % 2 else None,
    }


@pytest.mark.parametrize("seed", range(300))
def test_compiled_equals_reference_on_large_levels(seed: int) -> None:
    """1e-9 as on small levels where every level is undamped (the Cholesky route's; 7e-12
    seen over 1000 seeds), 1e-7 where one is damped: those take Jacobi on ``M Mᵀ``, which
    resolves σ only to ``sqrt(ε_machine) σ_max`` (module docstring of compiled_sns), and a
    damped, nearly rank-deficient level of 14 rows turns that into 3e-8 (seen, the same
    with the Cholesky route off)."""
    problem = large_level_problem(seed)
    reference = sns_solve(**problem)  # type: ignore[arg-type]
    compiled = compiled_sns_solve(**problem)  # type: ignore[arg-type]
    tolerance = 1e-7 if np.any(reference.damping_sq > 0.0) else 1e-9
    np.testing.assert_allclose(compiled.joint_velocity, reference.joint_velocity, atol=tolerance)
    np.testing.assert_allclose(compiled.task_scales, reference.task_scales, atol=tolerance)
    np.testing.assert_allclose(compiled.damping_sq, reference.damping_sq, rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(compiled.saturated_by, reference.saturated_by)


@pytest.mark.xfail(
    strict=True,
    reason="the compiled kernel and the reference part ways on this stack (a level of 2 rows, "
    "a 3-row level scaled to 0.16, a damped 6-row level): the last level's scale and λ² differ",
)
def test_compiled_equals_reference_below_a_scaled_level_and_damped() -> None:
    """A stack the compiled stack's random rows found (its held rows a level in front of
    two task levels); the first level's rows in the other order part ways as much."""
    case = np.load(Path(__file__).with_name("data") / "sns_kernel_disagreement.npz")
    ends = [0, *case["level_ends"]]
    jacobian, velocity = case["jacobian"], case["velocity"]
    levels = [(jacobian[a:b], velocity[a:b]) for a, b in pairwise(ends)]
    threshold, max_damping_sq = float(case["threshold"]), float(case["max_damping_sq"])
    expected = sns_solve(
        levels, case["lower"], case["upper"], threshold=threshold, max_damping_sq=max_damping_sq
    ).joint_velocity
    result = compiled_sns_solve(
        levels, case["lower"], case["upper"], threshold=threshold, max_damping_sq=max_damping_sq
    )
    np.testing.assert_allclose(result.joint_velocity, expected, atol=1e-10)
