"""Tests of pyclik.paper.twin: Set 2 on the physics twin, the servo sweep, the report."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from helpers import PANDA_URDF
from pyclik.config import build_simulation
from pyclik.errors import InvalidInputError
from pyclik.paper.runs import ExperimentSettings
from pyclik.paper.twin import (
    GOAL,
    URDF_FIRST_JOINT_LIMITS,
    TwinReport,
    breakdown_bandwidth,
    twin_report,
    urdf_twin,
    write_twin,
)


@pytest.fixture(scope="module")
def report() -> TwinReport:
    return twin_report(replace(ExperimentSettings(), duration=2.0), bandwidths=(2.0, 30.0))


def test_rows_put_each_method_on_both_plants(report: TwinReport) -> None:
    soft, hard, velocity, inertia, margin = report.rows
    for row in report.rows:
        assert row.ideal.time.shape == row.physics.result.time.shape
        # The servos' lag costs tracking; the ideal plant has none.
        ideal = row.ideal.metrics().position_distance_max
        assert row.physics.result.metrics().position_distance_max > ideal
    # The arm starts at θ1's lower limit: behind the servos it dips below it as the other
    # joints accelerate. Fed forward, the servos track better; on this 5× faster ellipse,
    # which starts at speed, the feed-forward's first step saturates the torques and θ1
    # dips further (tests/sim/test_twin.py shows the opposite at the paper's speed).
    assert hard.physics.lowest[0] < 0.0
    for fed in (velocity, inertia):
        tracking = fed.physics.result.metrics().position_distance_max
        assert tracking < hard.physics.result.metrics().position_distance_max
    # The margin row plans inside the margin the hard row measured, from as far inside.
    planned = hard.physics.suggested_limit_margin
    assert planned > 0.0
    assert margin.physics.result.joint_references[:, 0].min() >= planned - 1e-12
    assert margin.physics.lowest[0] > hard.physics.lowest[0]
    assert soft.key == "set2_kp2_with"
    assert report.real_time_factor > 1.0


def test_sweep_tracks_worse_at_a_low_bandwidth(report: TwinReport) -> None:
    slow, fast = report.sweep
    for key in slow.physics:
        assert slow.physics[key] > 2.0 * fast.physics[key]
        assert slow.first_order[key] > 2.0 * fast.first_order[key]
    # On this fast ellipse even 30 rad/s misses 2 mm: no bandwidth swept tracks within it.
    assert fast.physics["set2_kp2_with"] > GOAL
    assert breakdown_bandwidth(report, "set2_kp2_with") is None
    tracked = replace(report, sweep=[slow, replace(fast, physics={"set2_kp2_with": GOAL})])
    assert breakdown_bandwidth(tracked, "set2_kp2_with") == 30.0


def test_heavier_arms_need_more_torque(report: TwinReport) -> None:
    light, heavy = report.sensitivity[0.5], report.sensitivity[2.0]
    assert light.keys() == {"set2_kp2_with", "set2_kp2_hard_position_first"}
    for key in light:
        assert heavy[key]["peak_effort_nm"] > 3.0 * light[key]["peak_effort_nm"]


def test_outputs_say_what_depends_on_the_inertias(report: TwinReport, tmp_path: Path) -> None:
    write_twin(report, tmp_path)
    text = (tmp_path / "twin.md").read_text()
    assert "What depends on the assumed inertias" in text
    assert "default_link_inertias" in text
    record = json.loads((tmp_path / "twin.json").read_text())
    assert set(record["rows"]) == {row.key for row in report.rows}
    assert record["mass_sensitivity"].keys() == {"0.5", "2"}
    assert (tmp_path / "twin.png").stat().st_size > 10_000


def test_a_urdf_robot_runs_with_its_real_inertias_into_the_report(
    report: TwinReport, tmp_path: Path
) -> None:
    setup = build_simulation(
        {
            "model": {
                "urdf": str(PANDA_URDF),
                "base": "panda_link0",
                "tip": "panda_hand",
                "velocity_limits": 1.0,
                "limits": {"panda_joint1": list(URDF_FIRST_JOINT_LIMITS)},
            },
            "trajectory": {"path": "ellipse", "duration": 2.0},
            "controller": {"solver": "sns", "gains": "kp2", "tasks": ["position", "orientation"]},
        }
    )
    robot = urdf_twin(setup.controller, setup.trajectory, setup.q0, PANDA_URDF, rate_hz=100.0)
    physics = robot.physics
    ideal_error = robot.ideal.metrics().position_distance_max
    # On this 5× faster ellipse the servos lag by millimetres (twin.md's 10 s: under 1 mm).
    assert ideal_error < physics.result.metrics().position_distance_max < ideal_error + 1e-2
    np.testing.assert_allclose(physics.torque_limits, [87.0] * 4 + [12.0] * 3)
    assert np.all(physics.peak_efforts < physics.torque_limits)
    assert physics.peak_efforts[1] > 10.0  # the shoulder carries the arm's real weight
    # The ellipse leaves joint 1's Set 2 range: its references stay in it, the state
    # passes them by a little, which the suggested margin covers.
    assert physics.reference_highest[0] <= URDF_FIRST_JOINT_LIMITS[1] + 1e-12
    assert physics.suggested_limit_margin >= -physics.limit_margin
    write_twin(replace(report, urdf=robot), tmp_path)
    assert "A URDF robot with its real inertias: panda.urdf" in (tmp_path / "twin.md").read_text()
    record = json.loads((tmp_path / "twin.json").read_text())
    assert record["urdf_robot"]["torque_limits_nm"] == physics.torque_limits.tolist()


def test_a_given_limit_margin_replaces_the_calibration_in_the_last_row() -> None:
    given = twin_report(
        replace(ExperimentSettings(), duration=1.0), bandwidths=(30.0,), limit_margin=2e-4
    )
    margin = given.rows[-1]
    assert margin.label == "hard: SNS, limit_margin 0.2000 mrad (given)"
    assert margin.physics.result.joint_references[:, 0].min() >= 2e-4 - 1e-12


@pytest.mark.parametrize("margin", [-1e-3, 0.03])
def test_a_limit_margin_that_leaves_no_range_is_refused_before_any_run(margin: float) -> None:
    with pytest.raises(InvalidInputError, match="limit_margin"):
        twin_report(limit_margin=margin)
