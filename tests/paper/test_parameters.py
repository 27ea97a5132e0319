"""Tests of pyclik.paper.parameters: Table II's ellipse and rotations, read as in docs/paper.md."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers import nearest_rotation
from pyclik.errors import InvalidInputError
from pyclik.geometry.rotations import so3_log
from pyclik.paper import R_FINAL_PRINTED, ellipse_trajectory
from pyclik.trajectory.pose import GeodesicRotation
from pyclik.trajectory.timing import TIMINGS

PAPER_P_I = np.array([0.386, -0.325, -0.244])
PAPER_R_I = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
STEP = 1e-6


@pytest.mark.parametrize("timing", sorted(TIMINGS))
@pytest.mark.parametrize("fraction", [0.2, 0.6])
def test_paper_ellipse_twist_matches_finite_differences(timing: str, fraction: float) -> None:
    trajectory = ellipse_trajectory(10.0, timing)
    t = fraction * 10.0
    plus, minus = trajectory.sample(t + STEP), trajectory.sample(t - STEP)
    twist = trajectory.sample(t).twist
    np.testing.assert_allclose(twist[:3], (plus.position - minus.position) / (2 * STEP), atol=1e-8)
    np.testing.assert_allclose(
        twist[3:], so3_log(plus.rotation @ minus.rotation.T) / (2 * STEP), atol=1e-8
    )


@pytest.mark.parametrize("timing", ["linear", "quintic"])
def test_paper_ellipse_starts_and_ends_at_table_two_poses(timing: str) -> None:
    trajectory = ellipse_trajectory(10.0, timing)
    start, end = trajectory.sample(0.0), trajectory.sample(10.0)
    np.testing.assert_allclose(start.position, PAPER_P_I, atol=1e-15)
    np.testing.assert_allclose(end.position, PAPER_P_I, atol=1e-15)  # P_f = P_i
    np.testing.assert_allclose(start.rotation, PAPER_R_I, atol=1e-15)
    r_f = nearest_rotation(R_FINAL_PRINTED)
    np.testing.assert_allclose(end.rotation, r_f, atol=1e-12)
    np.testing.assert_allclose(trajectory.orientation.end, r_f, atol=1e-12)


def test_paper_ellipse_lies_on_table_two_ellipse() -> None:
    trajectory = ellipse_trajectory(10.0)
    h, k, a, b = -0.405, -0.244, 0.08, 0.05
    for t in np.linspace(0.0, 10.0, 23):
        x, y, z = trajectory.sample(float(t)).position
        assert x == pytest.approx(0.386, abs=1e-15)
        assert ((y - h) / a) ** 2 + ((z - k) / b) ** 2 == pytest.approx(1.0, abs=1e-12)
    # Half way round it is at the far end of the major axis.
    np.testing.assert_allclose(trajectory.sample(5.0).position, [0.386, h - a, k], atol=1e-15)


def test_paper_rotation_path_follows_section_three() -> None:
    trajectory = ellipse_trajectory(10.0)
    r_f = nearest_rotation(R_FINAL_PRINTED)
    body = Rotation.from_matrix(PAPER_R_I.T @ r_f).as_rotvec()
    for s in (0.25, 0.5, 0.75):
        expected = PAPER_R_I @ Rotation.from_rotvec(s * body).as_matrix()
        np.testing.assert_allclose(trajectory.sample(10.0 * s).rotation, expected, atol=1e-12)


def test_paper_ellipse_rejects_negative_duration() -> None:
    with pytest.raises(InvalidInputError, match=r"duration.*-2\.0"):
        ellipse_trajectory(-2.0)


def test_paper_ellipse_rejects_unknown_timing() -> None:
    with pytest.raises(InvalidInputError, match=r"timing.*linear, quintic.*'cubic'"):
        ellipse_trajectory(10.0, "cubic")


def test_printed_r_f_is_accepted_and_projected() -> None:
    orientation = GeodesicRotation(PAPER_R_I, R_FINAL_PRINTED)
    end = orientation.end
    np.testing.assert_allclose(end.T @ end, np.eye(3), atol=1e-15)
    assert np.max(np.abs(end - R_FINAL_PRINTED)) < 1e-3
