import math
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pyclik.errors import ConfigError, InvalidInputError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.tree import KinematicTree
from pyclik.ros.sim_hw import RealTimePhysics, SimulatedJoints, commanded_tree, default_start
from pyclik.sim.mujoco_plant import MujocoPlant
from pyclik.sim.mujoco_tree import physics_parameters, tree_physics_plant

NAMES7 = tuple(humanoid_arm("right").joint_names)
NAMES = ("a", "b", "c")
MUJOCO: dict[str, Any] = {"physics": "mujoco", "bandwidth": 30.0, **physics_parameters()}
"""The node's parameters of ``physics:=mujoco``, at their defaults."""


def arms_plant(arms: list[SerialChain]) -> MujocoPlant:
    """The twin sim-hw makes of the arms: one tree, each arm a branch of the base."""
    plant = tree_physics_plant(MUJOCO, KinematicTree.from_chains(arms))
    assert plant is not None
    return plant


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
    plant = arms_plant(arms)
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
    assert plant.data.time == pytest.approx(2.0)


def test_one_model_of_every_arm_moves_each_arm_as_its_own_plant_would() -> None:
    arms = [humanoid_arm("right"), humanoid_arm("left")]
    together = arms_plant(arms)
    alone = [MujocoPlant(arm) for arm in arms]
    rng = np.random.default_rng(7)
    q0 = rng.uniform(-0.5, 0.5, 14)
    together.reset(q0)
    for k, plant in enumerate(alone):
        plant.reset(q0[7 * k : 7 * k + 7])
    for _ in range(5):
        reference = rng.uniform(-1.0, 1.0, 14)
        q = together.step(reference, 0.1)
        each = [plant.step(reference[7 * k : 7 * k + 7], 0.1) for k, plant in enumerate(alone)]
        np.testing.assert_allclose(q, np.concatenate(each), atol=1e-12)
        np.testing.assert_allclose(
            together.efforts, np.concatenate([p.efforts for p in alone]), atol=1e-9
        )


def test_arms_sharing_a_joint_name_are_refused(tmp_path: Path) -> None:
    arms = tmp_path / "arms.yaml"
    arms.write_text("arms:\n  right: {}\n  left: {model: {chain: right_arm}}\n")
    message = f"{arms}: arms: right_arm + right_arm: two joints are named 'joint1'; each arm "
    with pytest.raises(ConfigError, match=f"^{re.escape(message)}needs joints of its own$"):
        commanded_tree(str(arms), "")


def test_real_time_physics_steps_every_period_and_publishes_at_its_rate() -> None:
    arms = [humanoid_arm("right")]
    plant = arms_plant(arms)
    joints = SimulatedJoints(arms[0].joint_names, np.zeros(7), bandwidth=30.0, plant=plant)
    published: list[int] = []
    physics = RealTimePhysics(joints, plant.timestep, lambda: published.append(1), 0.004)
    assert physics.start() == "ordinary scheduling"
    time.sleep(0.3)
    physics.stop()
    physics.check()
    assert physics.steps > 100
    # Every period is stepped, late or not: the simulated time is the steps' time.
    assert plant.data.time == pytest.approx(physics.steps * 0.001, abs=1e-9)
    assert 0 <= physics.late < physics.steps
    # One state every 4 steps; a late step pushes the next one back by its period.
    assert (physics.steps - physics.late) / 4 - 1 <= len(published) <= physics.steps / 4 + 1
    assert f"{physics.steps} steps of 1 ms" in physics.report()


def test_the_twin_keeps_every_period_at_the_clock_stamps_of_a_machine_up_for_hours() -> None:
    # The physics advances to monotonic stamps: at 18 h of uptime, start + k T is off by up
    # to 4e-9 of a 1 ms step on either side, and a period short by that is still a step.
    arms = [humanoid_arm("right")]
    rng = np.random.default_rng(0)
    for _ in range(20):
        plant = arms_plant(arms)
        joints = SimulatedJoints(arms[0].joint_names, np.zeros(7), bandwidth=30.0, plant=plant)
        start = 66_806.0 + rng.uniform(0.0, 100.0)
        joints.advance(start)
        due = 0
        for _ in range(300):
            due += 1 if rng.uniform() < 0.9 else 2  # a late period now and then
            joints.advance(start + due * plant.timestep)
        assert plant.data.time == pytest.approx(due * plant.timestep, abs=1e-9), start


def test_real_time_physics_hands_its_failure_to_the_node() -> None:
    joints = SimulatedJoints(NAMES, np.zeros(3), bandwidth=10.0)

    def fail() -> None:
        raise InvalidInputError("publish failed")

    physics = RealTimePhysics(joints, 0.001, fail, 0.001)
    physics.start()
    time.sleep(0.05)
    physics.stop()
    with pytest.raises(InvalidInputError, match="publish failed"):
        physics.check()
    with pytest.raises(InvalidInputError, match="physics_priority: expected 0"):
        RealTimePhysics(joints, 0.001, fail, 0.001, priority=100)


def test_servo_lags_report_no_velocities_or_efforts() -> None:
    joints = SimulatedJoints(NAMES, np.zeros(3), bandwidth=10.0)
    assert joints.velocities_and_efforts() == ([], [])


def test_feedforward_servos_ramp_to_each_command_over_its_period() -> None:
    parameters = {**MUJOCO, "feedforward": "inertia", "command_period": 0.02}
    plant = tree_physics_plant(parameters, KinematicTree.from_chains([humanoid_arm("right")]))
    assert isinstance(plant, MujocoPlant)
    assert plant.servo.feedforward == "inertia"
    joints = SimulatedJoints(NAMES7, np.zeros(7), 30.0, plant=plant, command_period=0.02)
    joints.step(0.0)
    target = np.full(7, 0.002)  # slow enough for the feed-forward to stay in the torques
    joints.command(target.tolist(), 0.0)
    # Halfway through the period the arm is near halfway along the ramp, not at the step.
    halfway = joints.step(0.01)
    np.testing.assert_allclose(halfway, target / 2, atol=3e-4)  # held: 26 % of the step
    np.testing.assert_allclose(joints.step(0.5), target, atol=1e-5)
    np.testing.assert_allclose(plant.reference_extremes[1], target)


STACK_FILE = Path(__file__).parents[2] / "examples" / "dual_arm_box_stack.yaml"


def test_a_stack_file_gives_every_joint_of_its_tree_in_one_set() -> None:
    tree = commanded_tree("", str(STACK_FILE))
    names = [f"joint{k}" for k in range(1, 15)]
    assert list(tree.joint_names) == names
    assert tree_physics_plant({**MUJOCO, "physics": "servo"}, tree) is None
    joints = SimulatedJoints(tree.joint_names, np.zeros(14), bandwidth=10.0)
    joints.step(0.0)
    joints.command(np.linspace(0.0, 1.3, 14).tolist(), 0.0)
    expected = np.linspace(0.0, 1.3, 14) * (1.0 - math.exp(-1.0))
    np.testing.assert_allclose(joints.step(0.1), expected, rtol=1e-12)


def test_a_stack_files_tree_starts_inside_the_limits_it_plans_within() -> None:
    tree = commanded_tree("", str(STACK_FILE))
    start = default_start(tree, from_stack_file=True)
    # θ1's planned range is [margin, 0.05 - margin]: its zero moves onto the margin.
    assert start[0] == pytest.approx(9.3e-5, abs=1e-12)
    np.testing.assert_array_equal(start[1:], np.zeros(13))
    assert np.all((tree.lower <= start) & (start <= tree.upper))
    arms = commanded_tree("", "")
    np.testing.assert_array_equal(default_start(arms, from_stack_file=False), np.zeros(14))


def test_a_stack_files_tree_moves_on_its_twin() -> None:
    tree = commanded_tree("", str(STACK_FILE))
    plant = tree_physics_plant(MUJOCO, tree)
    assert isinstance(plant, MujocoPlant)
    assert repr(plant).startswith("MujocoPlant(humanoid_upper_body, bandwidth=30 rad/s")
    joints = SimulatedJoints(tree.joint_names, np.zeros(14), 30.0, plant=plant)
    joints.step(0.0)
    target = np.clip(np.linspace(-0.1, 0.1, 14), tree.lower, tree.upper)
    joints.command(target.tolist(), 0.0)
    np.testing.assert_allclose(joints.step(2.0), target, atol=1e-4)
    velocities, efforts = joints.velocities_and_efforts()
    assert len(velocities) == len(efforts) == 14
    assert any(abs(effort) > 0.1 for effort in efforts)  # against gravity


def test_both_files_are_refused() -> None:
    with pytest.raises(InvalidInputError, match=r"^parameter stack_file: .*not both$"):
        commanded_tree("arms.yaml", str(STACK_FILE))
