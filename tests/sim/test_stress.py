"""The stress suite at its small size: 1,000 random SNS runs keep every hard limit."""

import numpy as np

from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.kinematics import jacobian
from pyclik.stress import StressReport, stress_suite, stretched_elbow


def test_stretched_elbow_is_singular() -> None:
    arm = humanoid_arm("right")
    q = np.zeros(arm.dof)
    q[3] = stretched_elbow(arm)
    sigma = np.linalg.svd(jacobian(arm, q)[:3], compute_uv=False)
    assert sigma[-1] < 1e-6 * sigma[0]


def test_thousand_random_runs_keep_the_limits() -> None:
    report = stress_suite(1000, seed=1, steps=100)
    assert isinstance(report, StressReport)
    assert report.runs == 1000
    assert report.steps > 0
    assert report.refused > 0  # targets beyond the reach are drawn and refused
    assert report.outside_starts > 0
    assert report.scaled > 0
    assert report.position_violations == 0
    assert report.velocity_violations == 0
    assert report.acceleration_violations == 0
    assert report.non_finite == 0
    assert "| position violations | 0 |" in report.table()
