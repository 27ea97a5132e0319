"""Tests of pyclik.sim.checks: the warnings before a run, with their numbers."""

from __future__ import annotations

import numpy as np
import pytest

from pyclik.control.controller import ClikController
from pyclik.paper import ellipse_trajectory
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.checks import gain_warnings, limit_warnings, preflight, start_warnings
from pyclik.trajectory.pose import start_at

ARM = humanoid_arm("right")
ELLIPSE = ellipse_trajectory(duration=2.0)
Q0 = np.zeros(7)


def test_the_paper_run_has_no_warning() -> None:
    assert preflight(ClikController(ARM), ELLIPSE, Q0, 100.0) == []


@pytest.mark.parametrize(
    ("gain", "rate", "effect"),
    [(150.0, 100.0, "overshoots and oscillates"), (300.0, 100.0, "diverges")],
)
def test_a_gain_too_high_for_the_rate_is_named_with_kp_dt(
    gain: float, rate: float, effect: str
) -> None:
    (warning,) = gain_warnings(ClikController(ARM, gains=gain), rate)
    assert f"K_p·dt = {gain:g} 1/s × 0.01 s = {gain / rate:.3g}" in warning
    assert effect in warning
    assert "below 100 1/s" in warning
    # The same gain at 1 kHz is fine.
    assert gain_warnings(ClikController(ARM, gains=gain), 1000.0) == []


def test_a_joint_of_q0_outside_its_limit_is_named() -> None:
    limited = ARM.with_limits(lower=[0.1] + [-np.inf] * 6, upper=[0.2] + [np.inf] * 6)
    assert limit_warnings(ClikController(limited), Q0) == [
        "q0: joint1 = 0 rad is outside its limit [0.1, 0.2] rad"
    ]
    assert limit_warnings(ClikController(limited), np.array([0.15, 0, 0, 0, 0, 0, 0])) == []


def test_a_trajectory_away_from_the_tool_is_named_until_moved_to_it() -> None:
    q0 = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    tool = forward_kinematics(ARM, q0)
    distance = float(np.linalg.norm(ELLIPSE.sample(0.0).position - tool.position))
    (warning,) = start_warnings(ClikController(ARM), ELLIPSE, q0)
    assert warning.startswith(f"the trajectory starts {distance:.3g} m and ")
    assert "start: current" in warning
    moved = start_at(ELLIPSE, tool.position, tool.rotation)
    assert start_warnings(ClikController(ARM), moved, q0) == []
