"""The trade-off floor of Set 2: bounds, endpoints, shape, optimality, distances and outputs."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from pyclik.cli import build_parser
from pyclik.errors import InvalidInputError
from pyclik.geometry.rotations import rotation_error
from pyclik.paper.parameters import ellipse_trajectory
from pyclik.paper.reproduce import reproduce
from pyclik.paper.runs import ExperimentSettings, paper_betas, paper_runs, right_arm
from pyclik.paper.tradeoff import (
    TRADEOFF_RUNS,
    TRADEOFF_SEED,
    WEIGHT_RATIOS,
    TradeoffFloor,
    method_distances,
    tradeoff_floor,
    weights_from_ratios,
)
from pyclik.plotting import plot_tradeoff
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.batch import simulate_batch
from pyclik.sim.simulation import SimulationResult
from pyclik.typing import FloatArray

SETTINGS = ExperimentSettings()


@pytest.fixture(scope="module")
def set2_runs() -> dict[str, SimulationResult]:
    specs = [
        spec for spec in paper_runs(SETTINGS, paper_betas(SETTINGS)) if spec.key in TRADEOFF_RUNS
    ]
    batch = simulate_batch(
        [spec.controller() for spec in specs], ellipse_trajectory(SETTINGS.duration), record=True
    )
    return {spec.key: batch.run(index) for index, spec in enumerate(specs)}


@pytest.fixture(scope="module")
def arm() -> SerialChain:
    return right_arm(SETTINGS.dimensions, theta1_limited=True)


@pytest.fixture(scope="module")
def floor(arm: SerialChain, set2_runs: dict[str, SimulationResult]) -> TradeoffFloor:
    return tradeoff_floor(arm, set2_runs[TRADEOFF_SEED])


def cost(arm: SerialChain, run: SimulationResult, k: int, weight: float, q: FloatArray) -> float:
    """The floor's objective at sample k, from the numpy reference kinematics."""
    return float(np.sum(residual(arm, run, k, weight, q) ** 2))


def residual(
    arm: SerialChain, run: SimulationResult, k: int, weight: float, q: FloatArray
) -> FloatArray:
    pose = forward_kinematics(arm, q)
    return np.concatenate(
        [
            math.sqrt(weight) * (run.desired_positions[k] - pose.position),
            math.sqrt(1.0 - weight) * rotation_error(run.desired_rotations[k], pose.rotation),
        ]
    )


def test_every_solution_is_inside_the_limits_exactly(
    floor: TradeoffFloor, arm: SerialChain
) -> None:
    q = floor.joint_positions
    assert q.shape == (WEIGHT_RATIOS.size, 1001, 7)
    assert np.all(np.isfinite(q))
    assert np.all(q >= arm.lower)
    assert np.all(q <= arm.upper)
    # The limits bind: θ1 sits on its upper bound where the pose is out of reach.
    assert np.any(q[..., 0] == arm.upper[0])


def test_endpoints_match_the_issue_reference(floor: TradeoffFloor) -> None:
    """Issue 10 measured 4.2e-2 rad for exact position and 1.28e-3 m for exact orientation.

    The tolerances are the rounding of those printed figures (half a unit in the last
    digit); the other error at each end must be negligible against any method's.
    """
    exact_position = floor.angle_error_max[-1]
    exact_orientation = floor.position_error_max[0]
    assert 4.15e-2 <= exact_position <= 4.25e-2
    assert 1.275e-3 <= exact_orientation <= 1.285e-3
    assert floor.position_error_max[-1] < 1e-6
    assert floor.angle_error_max[0] < 1e-5


def test_more_position_weight_means_less_position_and_more_angle_error(
    floor: TradeoffFloor,
) -> None:
    assert np.all(np.diff(floor.weights) > 0.0)
    assert np.all(np.diff(floor.position_error_max) < 0.0)
    assert np.all(np.diff(floor.angle_error_max) > 0.0)


def test_the_limits_bind_only_in_mid_path(floor: TradeoffFloor) -> None:
    assert floor.binds
    bound = floor.time[floor.bound_samples]
    assert 5.0 < bound[0] < bound[-1] < 7.5
    assert np.all((floor.worst_time > 6.0) & (floor.worst_time < 7.0))
    # Elsewhere every weight reaches the pose exactly.
    free = ~floor.bound_samples
    assert np.max(floor.position_errors[:, free]) < 1e-9
    assert np.max(floor.angle_errors[:, free]) < 1e-9


@pytest.mark.parametrize("index", [4, WEIGHT_RATIOS.size // 2, WEIGHT_RATIOS.size - 1])
def test_solutions_are_as_good_as_scipy_at_the_worst_sample(
    floor: TradeoffFloor,
    arm: SerialChain,
    set2_runs: dict[str, SimulationResult],
    index: int,
) -> None:
    """An independent solver (scipy's trust-region reflective) from the same seed.

    Weights where scipy converges in under a second: at the ill-conditioned ends it can
    need 10,000 evaluations, or stop short of the floor's cost.
    """
    run = set2_runs[TRADEOFF_SEED]
    weight = float(floor.weights[index])
    k = int(np.argmax(floor.angle_errors[index]))
    seed = np.clip(run.joint_positions[k], arm.lower, arm.upper)

    def at(q: FloatArray) -> FloatArray:
        return residual(arm, run, k, weight, q)

    oracle = least_squares(
        at,
        seed,
        bounds=(arm.lower, arm.upper),
        method="trf",
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
        max_nfev=20_000,
    )
    ours = cost(arm, run, k, weight, floor.joint_positions[index, k])
    assert oracle.status > 0
    assert ours <= 2.0 * oracle.cost * (1.0 + 1e-9)  # scipy's cost is half the sum of squares


@pytest.mark.parametrize("index", [3, WEIGHT_RATIOS.size // 2, WEIGHT_RATIOS.size - 4])
def test_no_feasible_perturbation_lowers_the_cost(
    floor: TradeoffFloor,
    arm: SerialChain,
    set2_runs: dict[str, SimulationResult],
    index: int,
) -> None:
    run = set2_runs[TRADEOFF_SEED]
    weight = float(floor.weights[index])
    k = int(np.argmax(floor.angle_errors[index]))
    q = floor.joint_positions[index, k]
    best = cost(arm, run, k, weight, q)
    rng = np.random.default_rng(3)
    directions = [*np.eye(7), *-np.eye(7), *rng.normal(size=(20, 7))]
    for direction in directions:
        for h in (1e-4, 1e-6):
            moved = np.clip(q + h * direction, arm.lower, arm.upper)
            assert cost(arm, run, k, weight, moved) >= best * (1.0 - 1e-9)


def test_the_seed_run_does_not_change_the_floor(
    floor: TradeoffFloor, arm: SerialChain, set2_runs: dict[str, SimulationResult]
) -> None:
    other = tradeoff_floor(arm, set2_runs["set2_kp1_without"])
    np.testing.assert_allclose(other.position_error_max, floor.position_error_max, rtol=1e-6)
    np.testing.assert_allclose(other.angle_error_max, floor.angle_error_max, rtol=1e-6)


def test_factor_is_one_on_the_curve_and_scales_with_the_errors(floor: TradeoffFloor) -> None:
    for p, a in zip(floor.position_error_max, floor.angle_error_max, strict=True):
        assert floor.factor(p, a) == pytest.approx(1.0, rel=1e-9)
        assert floor.factor(2.0 * p, 2.0 * a) == pytest.approx(2.0, rel=1e-9)
    # Between two points, on the log-space segment joining them.
    p0, p1 = floor.position_error_max[8:10]
    a0, a1 = floor.angle_error_max[8:10]
    assert floor.factor(3.0 * math.sqrt(p0 * p1), 3.0 * math.sqrt(a0 * a1)) == pytest.approx(3.0)
    # Past the ends: the flat extensions of exact position and exact orientation.
    assert floor.factor(1e-12, 0.1) == pytest.approx(0.1 / floor.angle_error_max[-1])
    assert floor.factor(1e-2, 1e-12) == pytest.approx(1e-2 / floor.position_error_max[0])


def test_factor_rejects_errors_it_cannot_place(floor: TradeoffFloor) -> None:
    for position, angle in ((0.0, 1e-3), (1e-3, -1.0), (math.nan, 1e-3), (1e-3, math.inf)):
        with pytest.raises(InvalidInputError, match="finite positive"):
            floor.factor(position, angle)


def test_a_floor_that_never_binds_is_zero_and_every_run_infinitely_far(
    floor: TradeoffFloor,
) -> None:
    exact = replace(
        floor,
        position_errors=np.full_like(floor.position_errors, 1e-16),
        angle_errors=np.full_like(floor.angle_errors, 1e-16),
    )
    assert not exact.binds
    assert not np.any(exact.bound_samples)
    assert exact.factor(1e-3, 1e-3) == math.inf


@pytest.mark.parametrize("weights", [[0.5], [0.2, 0.1], [-0.1, 0.5], [0.5, 1.5]])
def test_bad_weights_are_refused(
    arm: SerialChain, set2_runs: dict[str, SimulationResult], weights: list[float]
) -> None:
    with pytest.raises(InvalidInputError, match="weights"):
        tradeoff_floor(arm, set2_runs[TRADEOFF_SEED], np.array(weights))


def test_weights_from_ratios() -> None:
    np.testing.assert_allclose(
        weights_from_ratios(np.array([1e-2, 1.0, 1e7])), [1 / 101, 0.5, 1e7 / (1e7 + 1)]
    )


def test_method_distances_follow_the_runs(
    floor: TradeoffFloor, set2_runs: dict[str, SimulationResult], tmp_path: Path
) -> None:
    methods = [(label, set2_runs[key]) for key, label in TRADEOFF_RUNS.items()]
    placed = method_distances(floor, methods)
    assert [m.label for m in placed] == list(TRADEOFF_RUNS.values())
    for m, (_, run) in zip(placed, methods, strict=True):
        metrics = run.metrics()
        assert m.position_error_max == metrics.position_error_max
        assert m.angle_error_max == metrics.angle_error_max
        assert m.inside_limits == (metrics.limit_violation_samples == 0)
    by_label = {m.label: m for m in placed}
    # K_p2 leaves the limits, and only so beats the floor; K_p1 is well above it.
    assert not by_label["soft: K_p2, avoidance"].inside_limits
    assert by_label["soft: K_p2, avoidance"].factor < 1.0
    assert by_label["soft: K_p1, avoidance"].factor > 1.0
    path = plot_tradeoff(floor, placed, tmp_path / "tradeoff.png", "trade-off")
    assert path.stat().st_size > 30_000


def test_reproduce_can_skip_the_floor(tmp_path: Path) -> None:
    result = reproduce(tmp_path, SETTINGS, sweep=False, tuning=False, floor=False)
    assert result.tradeoff is None
    assert result.tradeoff_methods == []
    assert json.loads((tmp_path / "metrics.json").read_text())["tradeoff_floor"] is None
    assert not (tmp_path / "tradeoff.png").exists()
    assert "Trade-off floor" not in (tmp_path / "report.md").read_text()


def test_cli_has_a_no_floor_flag() -> None:
    assert build_parser().parse_args(["reproduce", "--no-floor"]).no_floor
    assert not build_parser().parse_args(["reproduce"]).no_floor
