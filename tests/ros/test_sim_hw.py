import math
from typing import Any

import numpy as np
import pytest

from pyclik.errors import InvalidInputError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.ros.sim_hw import ArmPlants, SimulatedJoints, physics_defaults, physics_plant
from pyclik.sim.mujoco_plant import CascadedServo

NAMES7 = tuple(humanoid_arm("right").joint_names)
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


def test_mujoco_arms_follow_commands_and_report_velocities_and_efforts() -> None:
    arms = [humanoid_arm("right"), humanoid_arm("left")]
    plant = ArmPlants(arms, CascadedServo(), 1000.0)
    names = [name for arm in arms for name in arm.joint_names]
    joints = SimulatedJoints(names, np.zeros(14), bandwidth=30.0, plant=plant)
    joints.step(0.0)
    target = np.linspace(-0.1, 0.1, 14)
    joints.command(target.tolist(), 0.0)
    moving = joints.step(0.02)
    velocities, efforts = joints.velocities_and_efforts()
    assert len(velocities) == len(efforts) == 14
    assert np.all(np.sign(velocities) == np.sign(target))
    np.testing.assert_allclose(joints.step(2.0), target, atol=1e-4)
    assert np.all(np.abs(moving) < np.abs(target))
    assert plant.plants[0].data.time == pytest.approx(2.0)
    assert plant.plants[1].data.time == pytest.approx(2.0)


def test_servo_lags_report_no_velocities_or_efforts() -> None:
    joints = SimulatedJoints(NAMES, np.zeros(3), bandwidth=10.0)
    assert joints.velocities_and_efforts() == ([], [])


def test_physics_parameters_need_mujoco() -> None:
    parameters: dict[str, Any] = {"physics": "servo", "bandwidth": 30.0, **physics_defaults()}
    assert physics_plant(parameters, [humanoid_arm("right")]) is None
    with pytest.raises(InvalidInputError, match="torque_limit: has no effect without physics"):
        physics_plant({**parameters, "torque_limit": 5.0}, [humanoid_arm("right")])
    with pytest.raises(InvalidInputError, match="parameter physics: expected one of"):
        physics_plant({**parameters, "physics": "bullet"}, [humanoid_arm("right")])
    mujoco = physics_plant({**parameters, "physics": "mujoco"}, [humanoid_arm("right")])
    assert isinstance(mujoco, ArmPlants)


def test_feedforward_servos_ramp_to_each_command_over_its_period() -> None:
    parameters: dict[str, Any] = {"physics": "mujoco", "bandwidth": 30.0, **physics_defaults()}
    parameters.update(feedforward="inertia", command_period=0.02)
    plant = physics_plant(parameters, [humanoid_arm("right")])
    assert isinstance(plant, ArmPlants)
    assert plant.plants[0].servo.feedforward == "inertia"
    joints = SimulatedJoints(NAMES7, np.zeros(7), 30.0, plant=plant, command_period=0.02)
    joints.step(0.0)
    target = np.full(7, 0.002)  # slow enough for the feed-forward to stay in the torques
    joints.command(target.tolist(), 0.0)
    # Halfway through the period the arm is near halfway along the ramp, not at the step.
    halfway = joints.step(0.01)
    np.testing.assert_allclose(halfway, target / 2, atol=3e-4)  # held: 26 % of the step
    np.testing.assert_allclose(joints.step(0.5), target, atol=1e-5)
    np.testing.assert_allclose(plant.plants[0].reference_extremes[1], target)
