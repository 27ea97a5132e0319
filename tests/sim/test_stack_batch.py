"""simulate_stack_batch: many stack runs in one compiled loop, each as simulate_stack runs it."""

from pathlib import Path

import numpy as np
import pytest

from helpers import limited_humanoid_tree
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.limits import JointBox, LinearLimit
from pyclik.paper import GAINS_KP2, ellipse_trajectory
from pyclik.robot.tree import KinematicTree
from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant, IdealPlant, Plant
from pyclik.sim.stack_batch import simulate_stack_batch
from pyclik.sim.stack_run import simulate_stack, simulate_stack_to_csv
from pyclik.sim.verdict import Verdict
from pyclik.stack import Stack
from pyclik.tasks import FrameTask, PostureTask, RelativeFrameTask


def limited_tree() -> KinematicTree:
    """The humanoid tree with θ1 ∈ [0, 0.05] rad and every speed ≤ 1 rad/s."""
    tree = limited_humanoid_tree()
    lower, upper = tree.lower.copy(), tree.upper.copy()
    lower[0], upper[0] = 0.0, 0.05
    return tree.with_limits(lower=lower, upper=upper, velocity_limits=np.ones(14))


def carry(tree: KinematicTree, grip_gain: float = 20.0, acceleration: float | None = 5.0) -> Stack:
    """The right hand along the ellipse, the left held to it, a posture below."""
    q0 = np.zeros(14)
    grip = tree.relative_pose(q0, "right_tool", "left_tool")
    return Stack(
        tree,
        [
            [
                FrameTask("right_tool", ellipse_trajectory(), gain=GAINS_KP2, name="box"),
                RelativeFrameTask("right_tool", "left_tool", grip, gain=grip_gain, name="grip"),
            ],
            [PostureTask(tree, q0, gain=0.1)],
        ],
        limits=[JointBox(acceleration_limit=acceleration)],
    )


SETUPS: list[tuple[str, float, Plant, float]] = [
    ("sns", 20.0, IdealPlant(), 0.0),
    ("sns", 5.0, DelayedPlant(FirstOrderServoPlant(20.0), 2), 0.02),
    ("qp", 20.0, FirstOrderServoPlant(8.0), -0.01),
    ("qp", 40.0, DelayedPlant(IdealPlant(), 3), 0.03),
]
"""Solver, grip gain, plant and the offset of every joint's start from 0 [rad]."""


def test_each_run_is_the_run_simulate_stack_gives() -> None:
    tree = limited_tree()
    batch = simulate_stack_batch(
        [carry(tree, gain) for _, gain, _, _ in SETUPS],
        [np.full(14, offset) for *_, offset in SETUPS],
        solver=[solver for solver, *_ in SETUPS],
        plants=[plant for _, _, plant, _ in SETUPS],
        duration=2.0,
        record=True,
    )
    assert batch.runs == len(SETUPS)
    for i, (solver, gain, plant, offset) in enumerate(SETUPS):
        alone = simulate_stack(
            carry(tree, gain), np.full(14, offset), solver=solver, plant=plant, duration=2.0
        )
        run = batch.run(i)
        for name in ("positions", "references", "velocities", "errors", "scales", "residuals"):
            np.testing.assert_allclose(
                getattr(run.series, name), getattr(alone.series, name), atol=1e-10, rtol=0
            )
        np.testing.assert_array_equal(run.series.time, alone.series.time)
        mine, theirs = run.summary, alone.summary
        np.testing.assert_allclose(mine.error_max, theirs.error_max, atol=1e-10, rtol=0)
        assert mine.error_max_time == theirs.error_max_time
        assert mine.scale_min_time == theirs.scale_min_time
        assert mine.limit_violation_samples == theirs.limit_violation_samples
        assert mine.velocity_violation_samples == theirs.velocity_violation_samples
        assert run.verdict == alone.verdict
        np.testing.assert_allclose(
            batch.final_errors(i), alone.series.errors[-1], atol=1e-10, rtol=0
        )


def test_a_run_does_not_depend_on_the_batch_it_is_in() -> None:
    tree = limited_tree()
    stacks = [carry(tree, gain) for _, gain, _, _ in SETUPS]
    plants = [plant for _, _, plant, _ in SETUPS]
    solvers = [solver for solver, *_ in SETUPS]
    starts = [np.full(14, offset) for *_, offset in SETUPS]
    together = simulate_stack_batch(
        stacks, starts, solver=solvers, plants=plants, duration=1.0, record=True
    )
    for i in (1, 2):
        alone = simulate_stack_batch(
            [carry(tree, SETUPS[i][1])],
            [starts[i]],
            solver=solvers[i],
            plants=plants[i],
            duration=1.0,
            record=True,
        )
        np.testing.assert_array_equal(
            alone.run(0).series.positions, together.run(i).series.positions
        )
        assert alone.summary(0) == together.summary(i)
    # One stack for two runs: each packs its own buffers.
    shared = carry(tree, SETUPS[2][1])
    twice = simulate_stack_batch(
        [shared, shared], [starts[2], starts[1]], solver="qp", duration=1.0, record=True
    )
    for run, i in ((0, 2), (1, 1)):
        alone = simulate_stack_batch(
            [carry(tree, SETUPS[2][1])], [starts[i]], solver="qp", duration=1.0, record=True
        )
        np.testing.assert_array_equal(
            twice.run(run).series.positions, alone.run(0).series.positions
        )


def test_without_recording_the_summary_and_verdict_are_kept() -> None:
    tree = limited_tree()
    far = tree.frame_pose(np.zeros(14), "right_tool")
    far[:3, 3] += [0.0, -0.3, 0.2]
    reach = Stack(
        tree, [[FrameTask("right_tool", far, gain=5.0, name="reach")]], limits=[JointBox()]
    )
    batch = simulate_stack_batch([reach, carry(tree)], duration=0.5)
    assert batch.verdict(0).verdict is Verdict.DEGRADED
    assert batch.verdict(0) == simulate_stack(reach, duration=0.5).verdict
    assert batch.summary(0).scale_min[0] < 1.0
    assert batch.verdict(1) == simulate_stack(carry(tree), duration=0.5).verdict
    with pytest.raises(InvalidInputError, match="record=True"):
        batch.run(0)


def test_a_recording_without_poses_keeps_the_rest_of_the_series() -> None:
    stack = carry(limited_tree())
    full = simulate_stack_batch([stack], duration=0.3, record=True).run(0).series
    bare = simulate_stack_batch([stack], duration=0.3, record=True, record_poses=False)
    series = bare.run(0).series
    assert full.poses.shape == (full.time.shape[0], 24)
    assert series.poses.shape == (full.time.shape[0], 0)
    for name in ("time", "positions", "references", "velocities", "errors", "scales"):
        np.testing.assert_array_equal(getattr(series, name), getattr(full, name))


def test_a_run_whose_step_fails_is_reported_and_the_others_finish() -> None:
    tree = limited_tree()
    # v_1 <= -2 rad/s with every speed at most 1 rad/s: the QP has no solution.
    rows = np.zeros((1, 14))
    rows[0, 1] = 1.0
    impossible = Stack(
        tree,
        [[PostureTask(tree, gain=1.0)]],
        limits=[JointBox(), LinearLimit(rows, [-2.0], name="too fast")],
    )
    batch = simulate_stack_batch([impossible, carry(tree)], solver="qp", duration=0.2)
    failure = batch.failure(0)
    assert failure is not None
    assert "no optimal solution" in failure
    assert "t = 0 s" in failure
    with pytest.raises(NumericalError, match="no optimal solution"):
        simulate_stack(impossible, solver="qp", duration=0.2)
    assert batch.failure(1) is None
    assert batch.verdict(1) == simulate_stack(carry(tree), solver="qp", duration=0.2).verdict
    assert batch.verdict(0).verdict is Verdict.DIVERGED


def test_bad_batches_are_refused_with_one_line() -> None:
    tree = limited_tree()
    with pytest.raises(InvalidInputError, match="at least one stack"):
        simulate_stack_batch([], duration=1.0)
    with pytest.raises(InvalidInputError, match="solver: expected one for all runs or 2"):
        simulate_stack_batch([carry(tree), carry(tree)], solver=["sns"], duration=1.0)
    with pytest.raises(InvalidInputError, match=r"q0\[1\]"):
        simulate_stack_batch([carry(tree), carry(tree)], [np.zeros(14), np.zeros(3)], duration=1.0)
    with pytest.raises(InvalidInputError, match="expected a duration"):
        simulate_stack_batch([Stack(tree, [[PostureTask(tree, gain=1.0)]])])


def test_the_streamed_run_goes_through_the_loop_and_names_when_a_step_fails(
    tmp_path: Path,
) -> None:
    tree = limited_tree()
    rows = np.zeros((1, 14))
    rows[0, 1] = 1.0
    impossible = Stack(
        tree,
        [[PostureTask(tree, gain=1.0)]],
        limits=[JointBox(), LinearLimit(rows, [-2.0], name="too fast")],
    )
    path = tmp_path / "run.csv"
    with pytest.raises(NumericalError, match=r"no optimal solution \(\w+\) at t = 0 s"):
        simulate_stack_to_csv(impossible, path, solver="qp", engine="compiled", duration=0.2)
