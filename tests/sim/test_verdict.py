"""Run verdicts: the rules on their own, and the issue's runs through simulate and batches."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pyclik.control.controller import ClikController
from pyclik.control.objectives import Manipulability
from pyclik.paper import ellipse_trajectory
from pyclik.paper.humanoid import humanoid_arm
from pyclik.paper.runs import HARD_POSITION_FIRST, ExperimentSettings, hard_runs
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.batch import simulate_batch
from pyclik.sim.simulation import simulate
from pyclik.sim.stream import simulate_to_csv
from pyclik.sim.verdict import (
    SPEED_BOUND,
    TRACKED_DISTANCE,
    Evidence,
    Verdict,
    divergence_speeds,
    judge,
)
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import LinearTimeScaling

ARM = humanoid_arm("right")
ELLIPSE = ellipse_trajectory(duration=2.0)
STRETCHED = np.array([0.0, 0.0, 0.0, np.pi / 2, 0.0, 0.0, 0.0])
GOOD = Evidence(True, 1e-3, 1e-4, 1e-3, 1e-3, 0.01, 0.1, 0, 0)


def _with(**changes: object) -> Evidence:
    return Evidence(**{**GOOD.__dict__, **changes})


@pytest.mark.parametrize(
    ("evidence", "verdict"),
    [
        (GOOD, Verdict.TRACKED),
        (_with(finite=False), Verdict.DIVERGED),
        (_with(speed_ratio_max=1.01), Verdict.DIVERGED),
        (_with(early_distance=0.02, late_distance=0.21, distance_max=0.21), Verdict.DIVERGED),
        (_with(early_distance=0.03, late_distance=0.21, distance_max=0.21), Verdict.DEGRADED),
        (_with(distance_max=0.05, singular_value=1e-9), Verdict.STALLED),
        (_with(distance_max=0.05), Verdict.DEGRADED),
        (_with(singular_value=1e-9), Verdict.TRACKED),
        (_with(angle_max=0.06), Verdict.DEGRADED),
        (_with(limit_violation_samples=3), Verdict.DEGRADED),
        (_with(velocity_violation_samples=3), Verdict.DEGRADED),
        # Scaled, yet within the tolerances: the limits acted, nothing was missed.
        (_with(task_scales={"pose": 0.5}), Verdict.LIMITED),
        (_with(task_scales={"position": 0.9, "orientation": 0.15}), Verdict.LIMITED),
        # The highest level has none to give way to: a miss there is degraded.
        (_with(task_scales={"pose": 0.5}, angle_max=0.06), Verdict.DEGRADED),
        (
            _with(task_scales={"position": 0.9, "orientation": 1.0}, distance_max=0.05),
            Verdict.DEGRADED,
        ),
        (_with(task_scales={"position": 1.0, "orientation": 1.0}), Verdict.TRACKED),
        # The limits made the lower level give way; the higher one and the limits held.
        (_with(task_scales={"position": 1.0, "orientation": 0.15}), Verdict.LIMITED),
        (_with(task_scales={"position": 1.0, "orientation": 0.15}, angle_max=0.3), Verdict.LIMITED),
        (
            _with(task_scales={"orientation": 1.0, "position": 0.5}, distance_max=0.05),
            Verdict.LIMITED,
        ),
        # A higher level missed: degraded.
        (
            _with(task_scales={"position": 1.0, "orientation": 0.15}, distance_max=0.05),
            Verdict.DEGRADED,
        ),
        # A level missed that the limits never scaled: not their doing.
        (
            _with(task_scales={"position": 1.0, "orientation": 1.0}, angle_max=0.06),
            Verdict.DEGRADED,
        ),
        # A limit crossed is degraded whatever gave way.
        (
            _with(task_scales={"position": 1.0, "orientation": 0.15}, limit_violation_samples=2),
            Verdict.DEGRADED,
        ),
    ],
)
def test_rules(evidence: Evidence, verdict: Verdict) -> None:
    result = judge(evidence)
    assert result.verdict is verdict
    assert bool(result.reasons) == (verdict is not Verdict.TRACKED)
    assert bool(result.gave_way) == (verdict is Verdict.LIMITED)


def test_a_limited_verdict_names_the_levels_that_gave_way_and_those_that_held() -> None:
    result = judge(_with(task_scales={"position": 1.0, "orientation": 0.15}))
    assert result.gave_way == {"orientation": 0.15}
    assert result.reasons == (
        "orientation (level 2 of 2) gave way to the limits: scaled down to 0.15 by the joint box",
        "position, orientation within tolerance; every limit held",
    )
    assert result.to_dict() == {
        "verdict": "limited",
        "reasons": list(result.reasons),
        "gave_way": {"orientation": 0.15},
    }


def test_divergence_speed_is_ten_times_the_limit_or_the_bound() -> None:
    speeds = divergence_speeds(np.array([1.0, np.inf]))
    np.testing.assert_array_equal(speeds, [10.0, SPEED_BOUND])


def test_the_paper_run_tracks_in_simulate_and_in_a_batch() -> None:
    controller = ClikController(ARM, objectives=[Manipulability(10.0)])
    assert simulate(controller, ELLIPSE).verdict().verdict is Verdict.TRACKED
    batch = simulate_batch([controller], ELLIPSE)
    assert batch.verdicts[0].verdict is Verdict.TRACKED
    assert batch.metrics.diverged_at[0] == -1


@pytest.mark.parametrize(
    "controller",
    [
        # K_p·dt = 3 at 100 Hz: finite to the end, joints far past any real range.
        ClikController(ARM, gains=300.0),
        ClikController(ARM, gains=1.0, objectives=[Manipulability(1e6)]),
    ],
    ids=["gains", "beta"],
)
@pytest.mark.filterwarnings("ignore::pyclik.errors.GainWarning")  # the gain is the point
def test_runs_that_blow_up_while_finite_are_diverged(controller: ClikController) -> None:
    run = simulate(controller, ELLIPSE)
    assert np.all(np.isfinite(run.joint_velocities))
    assert run.verdict().verdict is Verdict.DIVERGED
    batch = simulate_batch([controller], ELLIPSE)
    assert batch.verdicts[0].verdict is Verdict.DIVERGED
    assert batch.metrics.diverged_at[0] >= 0


def _line_from_tool(q: np.ndarray, length: float) -> PoseTrajectory:
    pose = forward_kinematics(ARM, q)
    start = pose.position
    end = start + np.array([0.0, length, 0.0])  # along y, toward the shoulder
    rotation = GeodesicRotation(pose.rotation, pose.rotation)
    return PoseTrajectory(LinePath(start, end), rotation, LinearTimeScaling(2.0))


@pytest.mark.parametrize("solver", ["pinv", "dls"])
def test_a_stretched_arm_that_does_not_move_has_stalled(solver: str) -> None:
    # Pulling the stretched arm's tool 10 cm inward needs the lost direction.
    trajectory = _line_from_tool(STRETCHED, 0.1)
    controller = ClikController(ARM, solver=solver)
    run = simulate(controller, trajectory, STRETCHED)
    assert run.metrics().position_distance_max > TRACKED_DISTANCE
    assert run.verdict().verdict is Verdict.STALLED
    if solver == "dls":
        batch = simulate_batch([controller], trajectory, STRETCHED)
        assert batch.verdicts[0].verdict is Verdict.STALLED


def test_pinv_next_to_a_singularity_has_diverged() -> None:
    q0 = STRETCHED - np.array([0, 0, 0, 1e-7, 0, 0, 0])
    run = simulate(ClikController(ARM, solver="pinv"), _line_from_tool(q0, 0.1), q0)
    assert run.verdict().verdict is Verdict.DIVERGED


def test_set2_under_hard_limits_is_limited_by_simulate_the_stream_and_a_batch(
    tmp_path: Path,
) -> None:
    # The paper's Set 2 with SNS, position before orientation: θ1 holds [0, 0.05] rad, the
    # position is met and the orientation gives way, as claim 3-hard says.
    spec = next(s for s in hard_runs(ExperimentSettings()) if s.key == HARD_POSITION_FIRST)
    trajectory = ellipse_trajectory(duration=10.0)
    controller = spec.controller()
    run = simulate(controller, trajectory)
    streamed = simulate_to_csv(controller, trajectory, tmp_path / "run.csv")
    batch = simulate_batch([controller], trajectory, record=True)
    assert run.metrics().limit_violation_samples == 0
    for verdict in (run.verdict(), streamed.verdict, batch.verdicts[0], batch.run(0).verdict()):
        assert verdict.verdict is Verdict.LIMITED
        assert list(verdict.gave_way) == ["orientation"]
        assert verdict.gave_way["orientation"] == pytest.approx(0.15, abs=0.01)
    assert run.task_scales["position"] == 1.0
    assert batch.metrics.task_scales[0, 1] == pytest.approx(run.task_scales["orientation"])


def test_a_task_the_sns_box_scaled_down_is_degraded() -> None:
    # 0.05 rad/s per joint cannot follow the ellipse: SNS scales the pose task below 1.
    slow = ARM.with_limits(velocity_limits=[0.05] * ARM.dof)
    controller = ClikController(slow, solver="sns")
    run = simulate(controller, ELLIPSE)
    batch = simulate_batch([controller], ELLIPSE)
    assert run.task_scale_min < 1.0
    assert batch.metrics.task_scale_min[0] == pytest.approx(run.task_scale_min, abs=1e-9)
    for verdict in (run.verdict(), batch.verdicts[0]):
        assert verdict.verdict is Verdict.DEGRADED
        assert any("scaled down" in reason for reason in verdict.reasons)
