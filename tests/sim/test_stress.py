"""The stress suite at its small size: 1,000 random SNS runs keep every hard limit.

Behind lagging plants too: the same suite with the box taken at the measured joints instead
of the reference counted 253 position and 13 acceleration violations among its lagged runs.
"""

import numpy as np

from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.kinematics import jacobian
from pyclik.stress import StressReport, contracts, stress_suite, stretched_elbow


def test_stretched_elbow_is_singular() -> None:
    arm = humanoid_arm("right")
    q = np.zeros(arm.dof)
    q[3] = stretched_elbow(arm)
    sigma = np.linalg.svd(jacobian(arm, q)[:3], compute_uv=False)
    assert sigma[-1] < 1e-6 * sigma[0]


def test_thousand_random_runs_keep_the_limits() -> None:
    report = stress_suite(1000, seed=0, steps=100)
    assert isinstance(report, StressReport)
    assert report.runs == 1000
    assert report.steps > 0
    assert report.refused > 0  # targets beyond the reach are drawn and refused
    assert report.outside_starts > 0
    assert report.scaled > 0
    assert report.lagged > 300  # every other run again behind a servo, half of them delayed
    assert report.position_violations == 0
    assert report.velocity_violations == 0
    assert report.acceleration_violations == 0
    assert report.non_finite == 0
    # Every run ends tracking or with a report; both kinds of each occur.
    assert report.silent == 0
    assert report.tracking + report.converging > 0
    assert sum(report.verdicts.values()) == report.runs - report.refused
    assert report.reported > report.damped_at_end > 0
    assert "| position violations | 0 |" in report.table()


def test_contraction_at_half_the_designed_rate() -> None:
    gain_dt = np.array([0.02, 0.02, 0.02, 1.5, 2.0, 3.0])
    window = 30
    start = np.ones(6)
    designed = start * np.abs(1.0 - gain_dt) ** (window - 1)
    # Decaying as designed, or at 60 % of that rate, passes; stuck, slower, or a gain past
    # the loop's stability limit (K_p dt >= 2) does not.
    final = np.array([designed[0], (1.0 - 0.6 * 0.02) ** (window - 1), 1.0, designed[3], 0.0, 0.0])
    assert contracts(final, start, gain_dt, window).tolist() == [
        True,
        True,
        False,
        True,
        False,
        False,
    ]
    slower = np.full(1, (1.0 - 0.4 * 0.02) ** (window - 1))
    assert not contracts(slower, np.ones(1), np.full(1, 0.02), window)[0]
