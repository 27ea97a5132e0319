import math

import numpy as np
import pytest

from pyclik import humanoid_arm
from pyclik.control.safety import (
    CLAMP_TOLERANCE,
    CommandLimiter,
    JointStateReader,
    StaleWatchdog,
    check_start,
)
from pyclik.errors import SafetyError
from pyclik.robot.kinematics import Pose, forward_kinematics

ARM = humanoid_arm("right").with_limits(lower=[-1.0] * 7, upper=[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.2])
NAMES = ARM.joint_names


def limited_arm(speeds: list[float]) -> CommandLimiter:
    return CommandLimiter(
        humanoid_arm("right").with_limits(
            lower=ARM.lower, upper=ARM.upper, velocity_limits=np.array(speeds)
        )
    )


def test_reader_maps_by_name_and_ignores_extra_joints() -> None:
    reader = JointStateReader(NAMES, ARM.lower, ARM.upper)
    names = ["joint9", *reversed(NAMES), "gripper"]
    positions = [5.0, *(0.02 * np.arange(7, 0, -1)), 7.0]
    np.testing.assert_allclose(reader.read(names, positions), 0.02 * np.arange(1, 8))
    # The index map is cached per name order; another order must not reuse it.
    other = [0.01 * j for j in range(7)]
    np.testing.assert_allclose(reader.read(list(NAMES), other), other)


def test_reader_names_the_missing_joints() -> None:
    reader = JointStateReader(NAMES, ARM.lower, ARM.upper)
    with pytest.raises(SafetyError, match=r"missing joint\(s\) joint3, joint7; expected all of"):
        reader.read(["joint1", "joint2", "joint4", "joint5", "joint6"], [0.0] * 5)
    with pytest.raises(SafetyError, match="got 2 names and 1 positions"):
        reader.read(["joint1", "joint2"], [0.0])


@pytest.mark.parametrize(
    ("value", "joint"), [(math.nan, 0), (math.inf, 3), (1.06, 2), (0.26, 6), (-1.2, 1)]
)
def test_reader_rejects_non_finite_and_out_of_range_feedback(value: float, joint: int) -> None:
    reader = JointStateReader(NAMES, ARM.lower, ARM.upper, margin=0.05)
    positions = [0.0] * 7
    positions[joint] = value
    with pytest.raises(SafetyError, match=rf"{NAMES[joint]} = {value} rad rejected"):
        reader.read(NAMES, positions)


def test_reader_accepts_the_margin() -> None:
    reader = JointStateReader(NAMES, ARM.lower, ARM.upper, margin=0.05)
    q = reader.read(NAMES, [1.04, -1.04, 0, 0, 0, 0, 0.24])
    assert q[0] == 1.04


def test_watchdog() -> None:
    watchdog = StaleWatchdog(0.1)
    assert watchdog.is_stale(0.0)  # never fed
    watchdog.feed(1.0)
    assert not watchdog.is_stale(1.099)
    assert watchdog.is_stale(1.101)
    assert watchdog.age(1.5) == pytest.approx(0.5)
    watchdog.feed(0.9)  # an older message processed late does not make the feedback younger
    assert watchdog.age(1.5) == pytest.approx(0.5)


def test_velocity_is_scaled_as_a_whole_keeping_its_direction() -> None:
    limiter = limited_arm([1.0, 1.0, 0.5, 1.0, 1.0, 1.0, 1.0])
    velocity = np.array([0.5, -2.0, 1.0, 0.0, 0.0, 0.0, 0.1])
    command = limiter.limit(np.zeros(7), velocity, 0.01)
    # Joint 2 asks for 2× its limit, joint 3 for 2×: the whole vector is halved.
    assert command.velocity_scale == pytest.approx(0.5)
    np.testing.assert_allclose(command.velocity, 0.5 * velocity, rtol=1e-12)
    np.testing.assert_allclose(command.reference, 0.005 * velocity, rtol=1e-12)
    assert np.all(np.abs(command.velocity) <= limiter.velocity_limits + 1e-12)
    assert command.clamped == ()


def test_within_limits_nothing_changes() -> None:
    limiter = limited_arm([1.0] * 7)
    velocity = np.full(7, 0.3)
    command = limiter.limit(np.full(7, 0.1), velocity, 0.01)
    assert command.velocity_scale == 1.0
    assert not command.acted
    np.testing.assert_allclose(command.reference, 0.1 + 0.003)


def test_reference_is_clamped_to_the_position_limits() -> None:
    limiter = limited_arm([10.0] * 7)
    reference = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.195])
    command = limiter.limit(reference, np.array([0, 0, 0, 0, 0, -1.0, 1.0]), 0.01)
    assert command.reference[6] == 0.2
    assert command.clamped == ("joint7",)
    assert command.acted
    assert command.velocity[6] == pytest.approx(0.5)  # what was applied, not what was asked
    assert command.reference[5] == pytest.approx(-0.01)


def test_a_box_bound_met_to_rounding_does_not_count_as_acting() -> None:
    # A hard solver that saturates joint7 at its box gives r + θ̇ dt at the limit up to
    # rounding: 1e-14 rad past it here. The limiter corrects it, and that is not acting.
    limiter = limited_arm([10.0] * 7)
    reference = np.full(7, 0.1)
    reference[6] = 0.2 - 0.0123456789
    velocity = np.zeros(7)
    velocity[6] = (0.2 - reference[6]) / 0.01 + 1e-12
    assert reference[6] + 0.01 * velocity[6] > 0.2
    command = limiter.limit(reference, velocity, 0.01)
    assert command.reference[6] == 0.2
    assert command.clamped == ()
    assert not command.acted
    velocity[6] += 2 * CLAMP_TOLERANCE / 0.01
    assert limiter.limit(reference, velocity, 0.01).acted


def test_reference_past_a_limit_comes_back_at_the_speed_limit() -> None:
    # Measured 0.03 rad past joint7's upper limit (inside the feedback margin).
    limiter = limited_arm([1.0] * 7)
    reference = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.23])
    outwards = np.array([0, 0, 0, 0, 0, 0, 1.0])
    seen = []
    for _ in range(5):
        command = limiter.limit(reference, outwards, 0.01)
        assert np.all(np.abs(command.velocity) <= 1.0 + 1e-12)
        assert command.reference[6] <= max(reference[6], 0.2)
        reference = command.reference
        seen.append(reference[6])
    np.testing.assert_allclose(seen, [0.22, 0.21, 0.2, 0.2, 0.2], atol=1e-12)


def test_start_far_from_the_measured_pose_is_refused() -> None:
    q = np.zeros(7)
    home = forward_kinematics(ARM, q)
    assert check_start(ARM, q, home, 0.01, 0.05).position == pytest.approx(home.position)
    near = Pose(home.position + np.array([0.0, 0.005, 0.0]), home.rotation)
    check_start(ARM, q, near, 0.01, 0.05)
    far = Pose(home.position + np.array([0.0, 0.02, 0.0]), home.rotation)
    with pytest.raises(
        SafetyError,
        match=r"^humanoid_right_arm: the motion's start .* is 0.0200 m and 0.0000 rad from",
    ):
        check_start(ARM, q, far, 0.01, 0.05)
    turned = Pose(home.position, forward_kinematics(ARM, np.full(7, 0.1)).rotation)
    with pytest.raises(SafetyError, match=r"expected within 0.01 m and 0.05 rad"):
        check_start(ARM, q, turned, 0.01, 0.05)
