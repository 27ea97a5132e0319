"""The whole-body stress suite at its small size: Talos and the G1 stand while their hands move.

And the checks can fail: feet left free drift off, a centre of mass left without the
support polygon leaves it.
"""

from pathlib import Path

import numpy as np
import pytest

from helpers import stress_table_counts
from pyclik.limits import JointBox
from pyclik.robot.configuration import Configuration
from pyclik.stack import Stack
from pyclik.stress_stack import SOLVERS
from pyclik.stress_wholebody import (
    G1_SOLE_POINTS,
    Standing,
    WholeBodyDraw,
    WholeBodyStressReport,
    g1_standing,
    main,
    simulate_draw,
    standing_robots,
    wholebody_stress_suite,
)
from pyclik.tasks import FrameTask


@pytest.fixture(scope="module")
def report() -> WholeBodyStressReport:
    return wholebody_stress_suite(200, seed=1)


def test_two_hundred_random_targets_keep_the_limits_and_report(
    report: WholeBodyStressReport,
) -> None:
    assert report.runs == 200
    assert not report.left_out  # the test extra installs example-robot-data
    assert {case.split()[0] for case in report.by_case} == {"talos", "g1"}
    assert {case.split()[1] for case in report.by_case} == set(SOLVERS)
    assert report.position_violations == 0
    assert report.velocity_violations == 0
    assert report.failed_steps == 0
    assert report.silent == 0
    # Both ends occur: runs that meet every target, runs whose hand level reports.
    assert report.tracking > 0
    assert report.reported > 0


def test_two_hundred_random_targets_keep_the_feet_and_the_balance(
    report: WholeBodyStressReport,
) -> None:
    assert report.contact_violations == 0
    assert report.balance_violations == 0


def test_the_g1_stands_flat_on_its_soles_contact_points() -> None:
    g1 = g1_standing()
    assert g1 is not None
    start = Configuration(g1.tree, g1.q0)
    for contact in g1.contacts:
        pose = start.frame_pose(contact.frame)
        points = pose[:3, :3] @ G1_SOLE_POINTS.T + pose[:3, 3:4]
        np.testing.assert_allclose(points[2], 0.0, atol=1e-9)
        np.testing.assert_allclose(pose[:3, 2], [0.0, 0.0, 1.0], atol=1e-9)
    assert g1.polygon.clearance(start.center_of_mass()[:2]) > 0.0


def _reaching(robot: Standing, *, contacts: bool, polygon: bool, solver: str) -> WholeBodyDraw:
    """Both hands 0.6 m forward and 0.3 m down, on a stack without its contacts or polygon."""
    start = Configuration(robot.tree, robot.q0)
    tasks = []
    for frame in robot.hands:
        target = start.frame_pose(frame).copy()
        target[:3, 3] += [0.6, 0.0, -0.3]
        tasks.append(FrameTask(frame, target, rows="position", gain=2.0, name=frame))
    stack = Stack(
        robot.tree,
        [tasks],
        constraints=list(robot.contacts) if contacts else [],
        limits=[JointBox(None), *([robot.polygon] if polygon else [])],
        damping_sq=1e-6,
    )
    return WholeBodyDraw(robot, stack, solver, tuple(task.name for task in tasks), "")


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("robot", standing_robots()[0], ids=lambda robot: robot.name)
def test_feet_left_free_are_caught_drifting(robot: Standing, solver: str) -> None:
    outcome = simulate_draw(_reaching(robot, contacts=False, polygon=True, solver=solver))
    assert outcome.contact
    assert outcome.feet_drift > 0.1
    assert "a sole drifted" in outcome.message


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("robot", standing_robots()[0], ids=lambda robot: robot.name)
def test_a_centre_of_mass_without_its_polygon_is_caught_outside(
    robot: Standing, solver: str
) -> None:
    outcome = simulate_draw(_reaching(robot, contacts=True, polygon=False, solver=solver))
    assert outcome.balance
    assert outcome.com_clearance < -0.1
    assert "outside the shrunk polygon" in outcome.message


def test_the_suite_writes_its_table_and_exits_by_its_verdict(tmp_path: Path) -> None:
    code, counts = stress_table_counts(
        main, "stress_wholebody", r"[a-z ]*violations|failed steps|silent", tmp_path
    )
    assert len(counts) == 6
    assert code == (1 if any(counts) else 0)
