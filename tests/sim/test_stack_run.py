"""simulate_stack: a stack of tasks run on a tree, its compiled and numpy steps, its verdict."""

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from helpers import limited_humanoid_tree
from pyclik.errors import InvalidInputError
from pyclik.limits import JointBox, LinearLimit
from pyclik.paper import GAINS_KP2, ellipse_trajectory
from pyclik.paper.dual_arm import carry_box
from pyclik.robot.tree import KinematicTree
from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant
from pyclik.sim.stack_run import simulate_stack, simulate_stack_to_csv
from pyclik.sim.verdict import PASSING, Verdict
from pyclik.stack import Stack
from pyclik.tasks import FrameTask, PostureTask, RelativeFrameTask
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import LinearTimeScaling


def limited_tree() -> KinematicTree:
    """The humanoid tree with θ1 ∈ [0, 0.05] rad and every speed ≤ 1 rad/s."""
    tree = limited_humanoid_tree()
    lower, upper = tree.lower.copy(), tree.upper.copy()
    lower[0], upper[0] = 0.0, 0.05
    return tree.with_limits(lower=lower, upper=upper, velocity_limits=np.ones(14))


def dual_arm_stack(tree: KinematicTree, acceleration_limit: float | None = None) -> Stack:
    """The right hand along the ellipse, the left held to it, a posture below."""
    q0 = np.zeros(14)
    grip = tree.relative_pose(q0, "right_tool", "left_tool")
    return Stack(
        tree,
        [
            [
                FrameTask("right_tool", ellipse_trajectory(), gain=GAINS_KP2, name="box"),
                RelativeFrameTask("right_tool", "left_tool", grip, gain=20.0, name="grip"),
            ],
            [PostureTask(tree, q0, gain=0.1)],
        ],
        limits=[JointBox(acceleration_limit=acceleration_limit)],
    )


@pytest.mark.parametrize("solver", ["sns", "qp"])
def test_the_compiled_and_numpy_loops_agree(solver: str) -> None:
    tree = limited_tree()
    runs = [
        simulate_stack(
            dual_arm_stack(tree, acceleration_limit=5.0),
            solver=solver,
            plant=DelayedPlant(FirstOrderServoPlant(20.0), 2),
            duration=3.0,
            engine=engine,
        )
        for engine in ("compiled", "numpy")
    ]
    compiled, numpy = (run.series for run in runs)
    assert compiled.time.shape == (301,)
    for name in ("positions", "references", "velocities", "errors", "scales", "residuals"):
        np.testing.assert_allclose(getattr(compiled, name), getattr(numpy, name), atol=1e-10)


def test_the_references_stay_inside_the_limits_behind_a_lagging_servo() -> None:
    tree = limited_tree()
    run = simulate_stack(
        dual_arm_stack(tree), plant=DelayedPlant(FirstOrderServoPlant(5.0), 3), duration=6.0
    )
    references, positions = run.series.references, run.series.positions
    assert np.max(references[:, 0]) == pytest.approx(0.05, abs=1e-9)  # the limit is reached
    assert np.all(references >= tree.lower - 1e-12)
    assert np.all(references <= tree.upper + 1e-12)
    assert np.all(np.abs(run.series.velocities) <= tree.velocity_limits + 1e-12)
    # The joints lag their references (the box is not taken at them) ...
    assert np.max(np.abs(positions - references)) > 1e-3
    assert run.summary.limit_violation_samples == 0
    assert run.summary.velocity_violation_samples == 0


def test_the_dual_arm_task_holds_the_hands_relative_pose() -> None:
    result = carry_box()
    assert result.grip_distance_max <= 1e-4
    assert result.grip_angle_max <= 1e-3
    assert result.grip_held
    assert result.box_distance_max < 0.01
    assert result.run.summary.limit_violation_samples == 0
    assert result.run.verdict.verdict is Verdict.TRACKED


def test_a_level_the_limits_cut_is_in_the_verdict() -> None:
    tree = limited_tree()
    far = tree.frame_pose(np.zeros(14), "right_tool")
    far[:3, 3] += [0.0, -0.3, 0.2]
    stack = Stack(
        tree, [[FrameTask("right_tool", far, gain=5.0, name="reach")]], limits=[JointBox()]
    )
    run = simulate_stack(stack, duration=0.5)
    verdict = run.verdict
    assert verdict.verdict is Verdict.DEGRADED
    assert run.summary.scale_min[0] < 1.0
    assert any(reason.startswith("level 0 (reach) could not be met") for reason in verdict.reasons)
    assert any(reason.startswith("task 'reach': position error") for reason in verdict.reasons)


def test_the_streamed_run_matches_the_run_in_memory(tmp_path: Path) -> None:
    tree = limited_tree()
    whole = simulate_stack(dual_arm_stack(tree), duration=2.0)
    path = tmp_path / "run.csv"
    streamed = simulate_stack_to_csv(dual_arm_stack(tree), path, duration=2.0, chunk_steps=37)
    # Extremes and counts are the same; the sums of squares to rounding (summed by chunk).
    assert replace(streamed.summary, error_sum_sq=()) == replace(whole.summary, error_sum_sq=())
    assert streamed.summary.error_sum_sq == pytest.approx(whole.summary.error_sum_sq, rel=1e-12)
    rows = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(rows, whole.series.csv_rows())
    header = path.read_text().splitlines()[0].split(",")
    assert header[:3] == ["time_s", "box position_m", "box angle_rad"]
    assert len(header) == rows.shape[1]


def test_what_the_loop_cannot_run_is_refused_before_the_first_step() -> None:
    tree = limited_tree()
    fixed = FrameTask("right_tool", tree.frame_pose(np.zeros(14), "right_tool"))
    with pytest.raises(InvalidInputError, match="expected a duration"):
        simulate_stack(Stack(tree, [[fixed]]))
    twins = Stack(
        tree, [[FrameTask("right_tool", name="hand")], [FrameTask("left_tool", name="hand")]]
    )
    with pytest.raises(InvalidInputError, match=r"tasks \['hand'\] share a name"):
        simulate_stack(twins, duration=1.0)


def test_the_loop_runs_sns_with_fixed_rows_and_holds_them() -> None:
    tree = limited_tree()
    goal = tree.frame_pose(np.zeros(14), "right_tool")
    goal[:3, 3] += [0.05, -0.05, 0.05]
    cap = np.zeros((1, 14))
    cap[0, [0, 3]] = 1.0  # joints 1 and 4 of the right arm, which the goal moves up to 1 rad/s
    rows = LinearLimit(cap, [0.2], name="cap")
    stack = Stack(tree, [[FrameTask("right_tool", goal, gain=5.0)]], limits=[JointBox(), rows])
    velocities = simulate_stack(stack, duration=0.5, solver="sns").series.velocities
    assert np.all(velocities @ cap[0] <= 0.2 + 1e-10)
    assert np.max(velocities @ cap[0]) == pytest.approx(0.2, abs=1e-10)


def reach_out(tree: KinematicTree, rows: LinearLimit, gain: float) -> Stack:
    """The right hand 10 cm forward over 1 s, inside ``rows``."""
    start = tree.frame_pose(np.zeros(14), "right_tool")
    end = start[:3, 3] + [0.1, 0.0, 0.0]
    rotation = GeodesicRotation(start[:3, :3], start[:3, :3])
    line = PoseTrajectory(LinePath(start[:3, 3], end), rotation, LinearTimeScaling(1.0))
    hand = FrameTask("right_tool", line, gain=gain, rows="position", name="hand")
    return Stack(tree, [[hand]], limits=[rows])


def test_a_task_rows_hold_short_of_its_target_is_held_by_them() -> None:
    # Rows that keep every joint still: the hand's error grows from zero to the line's
    # length, where the rows bind at every sample (the growth's: the crossing's tests).
    tree = limited_humanoid_tree()
    still = LinearLimit(np.vstack([np.eye(14), -np.eye(14)]), np.zeros(28), name="still")
    verdict = simulate_stack(reach_out(tree, still, 10.0), duration=1.5).verdict
    assert verdict.verdict is Verdict.HELD
    assert verdict.verdict in PASSING
    [reason] = verdict.reasons
    assert re.match(
        r"task 'hand' held by limit 'still': position error up to 0\.1 m at t = 1 s \(tracked: "
        r"≤ 0\.01 m\), where the limit's rows bound$",
        reason,
    )


def test_a_diverging_run_beside_rows_that_never_bind_is_diverged() -> None:
    # A gain past 2/dt: each period overshoots the target by more than the last. A row
    # far from its bound holds nothing.
    tree = limited_humanoid_tree()
    loose = LinearLimit(np.eye(14)[:1], [1e3], name="loose")
    verdict = simulate_stack(reach_out(tree, loose, 210.0), duration=1.5).verdict
    assert verdict.verdict is Verdict.DIVERGED
    assert any(
        reason.startswith("task 'hand': its position error grew from") for reason in verdict.reasons
    )
    assert not any("held" in reason for reason in verdict.reasons)
