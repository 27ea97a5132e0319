"""The stress suite of stacks at its small size: 1,000 random stacks keep every hard limit.

And the checks can fail: a real stack without the joint box breaks the limits, and a task
whose gain the sampled loop cannot follow (K_p dt past 2) stalls silently without one.
"""

from dataclasses import replace

import numpy as np
import pytest

from pyclik.paper.humanoid import humanoid_tree
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stress_stack import SOLVERS, StackStressReport, simulate_stack, stack_stress_suite
from pyclik.tasks import JointTask


def test_thousand_random_stacks_keep_the_limits_and_report() -> None:
    report = stack_stress_suite(1000, seed=1, steps=80)
    assert isinstance(report, StackStressReport)
    assert report.runs == 1000
    assert not report.left_out  # the test extra installs example-robot-data
    assert {case.split()[0] for case in report.by_case} == {
        "humanoid_upper_body",
        "talos_arms",
        "panda",
    }
    assert {case.split()[1] for case in report.by_case} == set(SOLVERS)
    assert report.outside_starts > 0
    assert report.position_violations == 0
    assert report.velocity_violations == 0
    assert report.acceleration_violations == 0
    assert report.non_finite == 0
    assert report.silent == 0
    # Both ends occur: runs that meet or approach every task, runs that report a level.
    assert report.tracking + report.converging > 0
    assert report.reported_by_scale > 0
    assert report.reported_by_residual > 0
    assert "| silent (a task neither met nor converging, no level reported) | 0 |" in report.table()


def _limited_humanoid() -> KinematicTree:
    tree = humanoid_tree()
    n = tree.joint_count
    return replace(
        tree, lower=np.full(n, -0.5), upper=np.full(n, 0.5), velocity_limits=np.full(n, 0.5)
    )


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_stack_without_the_box_is_caught_past_the_limits(solver: str) -> None:
    tree = _limited_humanoid()
    joints = JointTask(["joint1", "joint2"], [1.5, -1.5], gain=20.0)
    stack = Stack(tree, [[joints]], damping_sq=1e-9)
    outcome = simulate_stack(stack, solver, np.zeros(tree.joint_count), 0.01, 50)
    assert outcome.position
    assert outcome.velocity
    assert not outcome.silent  # the task is met: it drove the joints there


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_loop_past_its_stability_limit_without_a_box_is_silent(solver: str) -> None:
    tree = humanoid_tree()
    dt = 0.01
    joints = JointTask(["joint1"], [0.1], gain=2.5 / dt)  # e is multiplied by -1.5 each step
    stack = Stack(tree, [[joints]], damping_sq=1e-9)
    outcome = simulate_stack(stack, solver, np.zeros(tree.joint_count), dt, 30)
    assert not outcome.non_finite
    assert outcome.silent
    assert not outcome.tracking
