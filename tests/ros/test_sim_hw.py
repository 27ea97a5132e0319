import math

import numpy as np
import pytest

from pyclik.errors import InvalidInputError
from pyclik.ros.sim_hw import SimulatedJoints

NAMES = ("a", "b", "c")


def test_joints_follow_as_first_order_lags() -> None:
    joints = SimulatedJoints(NAMES, np.zeros(3), bandwidth=10.0)
    joints.step(0.0)
    joints.command([1.0, -1.0, 0.5], 0.0)
    q = joints.step(0.1)
    expected = np.array([1.0, -1.0, 0.5]) * (1.0 - math.exp(-1.0))
    np.testing.assert_allclose(q, expected, rtol=1e-12)


def test_commands_wait_for_the_delay() -> None:
    joints = SimulatedJoints(NAMES, np.zeros(3), bandwidth=10.0, delay=0.05)
    joints.step(0.0)
    joints.command([1.0, 1.0, 1.0], 0.0)
    np.testing.assert_array_equal(joints.step(0.04), 0.0)  # not arrived yet
    joints.step(0.05)
    q = joints.step(0.15)
    np.testing.assert_allclose(q, 1.0 - math.exp(-1.0), rtol=1e-12)


def test_trajectory_commands_set_joints_by_name() -> None:
    joints = SimulatedJoints(NAMES, np.array([0.1, 0.2, 0.3]), bandwidth=1e6)
    joints.step(0.0)
    joints.command_by_name(["c", "a"], [3.0, 1.0], 0.0)
    np.testing.assert_allclose(joints.step(1.0), [1.0, 0.2, 3.0])
    with pytest.raises(InvalidInputError, match="expected one position per known joint"):
        joints.command_by_name(["a", "z"], [0.0, 0.0], 1.0)
    with pytest.raises(InvalidInputError, match="expected finite values"):
        joints.command_by_name(["a"], [math.nan], 1.0)


def test_bad_commands_are_refused() -> None:
    joints = SimulatedJoints(NAMES, np.zeros(3), bandwidth=10.0)
    with pytest.raises(InvalidInputError, match=r"command \[rad\]: expected shape \(3,\)"):
        joints.command([1.0, 2.0], 0.0)
    with pytest.raises(InvalidInputError, match="expected finite values"):
        joints.command([1.0, math.inf, 0.0], 0.0)


def test_noise_is_on_the_measurement_only() -> None:
    joints = SimulatedJoints(NAMES, np.zeros(3), bandwidth=10.0, noise=0.01, seed=3)
    samples = np.array([joints.step(0.001 * k) for k in range(2000)])
    assert np.std(samples) == pytest.approx(0.01, rel=0.1)
    assert abs(np.mean(samples)) < 1e-3  # the plant itself stays at rest
