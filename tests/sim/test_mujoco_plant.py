"""Tests of pyclik.sim.mujoco_plant: the MJCF's kinematics and masses, the servo, the limits."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from helpers import PANDA_URDF, TALOS_URDF, random_rigid
from pyclik.errors import InvalidInputError
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import PRISMATIC, REVOLUTE, SerialChain
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.mujoco_plant import (
    URDF_ARMATURE,
    CascadedServo,
    JointDynamics,
    MujocoPlant,
    chain_mjcf,
    default_link_inertias,
)

ARM = humanoid_arm("right")


def random_chain(rng: np.random.Generator, n: int) -> SerialChain:
    """Random placements and axes, about one joint in three prismatic (MJCF slide joints)."""
    placements = [random_rigid(rng, 0.2) for _ in range(n)]
    kinds = [PRISMATIC if rng.random() < 1 / 3 else REVOLUTE for _ in range(n)]
    kinds[0] = PRISMATIC
    return SerialChain.from_placements(
        "random",
        placements,
        rng.normal(size=(n, 3)),
        random_rigid(rng, 0.1),
        joint_kinds=kinds,
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tool_pose_agrees_with_the_chains_forward_kinematics(seed: int) -> None:
    rng = np.random.default_rng(seed)
    chain = ARM if seed == 0 else random_chain(rng, 4 + seed)
    plant = MujocoPlant(chain)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, chain.dof)
        pose = forward_kinematics(chain, q)
        mujoco_pose = plant.tool_pose(q)
        np.testing.assert_allclose(mujoco_pose[:3, 3], pose.position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(mujoco_pose[:3, :3], pose.rotation, rtol=0, atol=1e-12)


def test_generated_model_carries_the_given_masses_and_centres() -> None:
    links = default_link_inertias(ARM)
    plant = MujocoPlant(ARM)
    bodies = [plant.model.body(f"{name}_link") for name in ARM.joint_names]
    np.testing.assert_allclose([b.mass[0] for b in bodies], [link.mass for link in links])
    np.testing.assert_allclose(
        [b.ipos for b in bodies], [link.center for link in links], atol=1e-12
    )
    # 7 actuators of 0.25 kg and the tubes of l2 + l3 + l4 = 0.63 m at 4 kg/m.
    assert sum(link.mass for link in links) == pytest.approx(7 * 0.25 + 4.0 * 0.63)


def test_a_loaded_mjcf_file_gives_the_same_kinematics(tmp_path: Path) -> None:
    path = tmp_path / "arm.xml"
    path.write_text(chain_mjcf(ARM))
    plant = MujocoPlant(ARM, mjcf=path)
    q = np.linspace(-1.0, 1.0, ARM.dof)
    np.testing.assert_allclose(plant.tool_pose(q), forward_kinematics(ARM, q).matrix, atol=1e-12)


def test_servo_holds_the_arm_against_gravity_and_reaches_a_step() -> None:
    plant = MujocoPlant(ARM)
    q0 = np.array([0.3, -0.2, 0.1, 0.4, 0.0, 0.2, 0.0])
    plant.reset(q0)
    target = q0 + 0.01
    q = plant.step(target, 1.0)
    np.testing.assert_allclose(q, target, atol=1e-5)
    assert np.all(np.abs(plant.velocities) < 1e-3)
    # Gravity loads the shoulder: the servo's torque is not zero at rest.
    assert abs(plant.efforts[0]) + abs(plant.efforts[1]) > 0.5


def test_position_loop_tracks_like_a_first_order_lag_at_its_bandwidth() -> None:
    bandwidth = 20.0
    # Without Coulomb friction, which holds the light wrist back on small steps.
    frictionless = JointDynamics(friction=0.0)
    plant = MujocoPlant(ARM, joints=frictionless, servo=CascadedServo(bandwidth=bandwidth))
    plant.reset(np.zeros(ARM.dof))
    step = np.full(ARM.dof, 1e-3)
    q = plant.step(step, 1.0 / bandwidth)
    # After one time constant a first-order lag has covered 1 − e⁻¹ = 63 % of the step;
    # the PI velocity loop and the coupling of the joints' inertias move that a little.
    covered = q / step
    assert np.all((covered > 0.55) & (covered < 0.8))


def test_torque_limit_caps_every_effort_and_the_arm_sags() -> None:
    limit = 1.0
    plant = MujocoPlant(ARM, servo=CascadedServo(torque_limit=limit))
    q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    plant.reset(q0)
    q = plant.step(q0, 0.5)
    assert np.max(plant.peak_efforts) == pytest.approx(limit)
    assert np.all(plant.peak_efforts <= limit)
    # The forearm sticks out at q = 0; 1 N·m cannot hold it, so the held reference is lost.
    assert np.max(np.abs(q - q0)) > 0.05
    strong = MujocoPlant(ARM)
    strong.reset(q0)
    assert np.max(np.abs(strong.step(q0, 0.5) - q0)) < 1e-3


def test_steps_of_any_length_add_up_to_the_simulated_time() -> None:
    plant = MujocoPlant(ARM)
    q0 = np.zeros(ARM.dof)
    plant.reset(q0)
    for _ in range(4):
        plant.step(q0, 0.0015)
    assert plant.data.time == pytest.approx(0.006)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="velocity_bandwidth"):
        MujocoPlant(ARM, servo=CascadedServo(velocity_bandwidth=800.0))
    with pytest.raises(InvalidInputError, match="joint named 'joint1'"):
        MujocoPlant(ARM, mjcf=chain_mjcf(humanoid_arm("left")))
    with pytest.raises(InvalidInputError, match="inertias"):
        MujocoPlant(ARM, mjcf=chain_mjcf(ARM), inertias=default_link_inertias(ARM))
    with pytest.raises(InvalidInputError, match="torque_limit"):
        MujocoPlant(ARM, servo=CascadedServo(torque_limit=0.0))
    with pytest.raises(InvalidInputError, match="cannot read the MJCF file"):
        MujocoPlant(ARM, mjcf=Path("/nonexistent/arm.xml"))
    device = "/dev/zero: expected a regular file, got a character device"
    with pytest.raises(InvalidInputError, match=f"cannot read the MJCF file {device}"):
        MujocoPlant(ARM, mjcf=Path("/dev/zero"))
    with pytest.raises(InvalidInputError, match=f"cannot read the URDF file {device}"):
        MujocoPlant(ARM, urdf=Path("/dev/zero"))
    with pytest.raises(InvalidInputError, match="site named 'hand'"):
        MujocoPlant(ARM, mjcf=chain_mjcf(ARM), tool_site="hand")
    plant = MujocoPlant(ARM)
    with pytest.raises(InvalidInputError, match="reference"):
        plant.step(np.full(ARM.dof, np.nan), 0.01)


def test_a_urdf_robot_keeps_its_kinematics_inertias_and_effort_limits() -> None:
    # Talos's right arm hangs off its torso, with the other arm, legs and grippers welded:
    # the tool pose is in the frame of the chain's base link, not MuJoCo's world.
    for urdf, base, tip in (
        (PANDA_URDF, "panda_link0", "panda_hand"),
        (TALOS_URDF, "torso_2_link", "arm_right_7_link"),
    ):
        chain = SerialChain.from_urdf(urdf, base=base, tip=tip)
        plant = MujocoPlant(chain, urdf=urdf)
        rng = np.random.default_rng(4)
        for q in chain.random_configurations(20, rng):
            pose = forward_kinematics(chain, q)
            mujoco_pose = plant.tool_pose(q)
            np.testing.assert_allclose(mujoco_pose[:3, 3], pose.position, rtol=0, atol=1e-12)
            np.testing.assert_allclose(mujoco_pose[:3, :3], pose.rotation, rtol=0, atol=1e-12)
        assert plant.model.nv == chain.dof  # the fingers and the rest are welded
    # The Panda's masses are its URDF's <inertial> ones; its drives stop at its efforts.
    panda = SerialChain.from_urdf(PANDA_URDF, base="panda_link0", tip="panda_hand")
    plant = MujocoPlant(panda, urdf=PANDA_URDF, servo=CascadedServo(torque_limit=math.inf))
    assert plant.model.body("panda_link1").mass[0] == pytest.approx(4.970684)
    np.testing.assert_allclose(plant.torque_limits, [87.0] * 4 + [12.0] * 3)
    np.testing.assert_allclose(plant.model.dof_armature, URDF_ARMATURE)
    np.testing.assert_allclose(plant.model.dof_damping, 0.003)  # the URDF's <dynamics>
    geared = MujocoPlant(panda, urdf=PANDA_URDF, joints=JointDynamics(armature=0.3, damping=1))
    np.testing.assert_allclose(geared.model.dof_armature, 0.3)
    np.testing.assert_allclose(geared.model.dof_damping, 1.0)
    with pytest.raises(InvalidInputError, match="a loaded urdf has its own"):
        MujocoPlant(panda, urdf=PANDA_URDF, inertias=default_link_inertias(panda))


PANDA_SERVO = CascadedServo(velocity_bandwidth=100.0)
"""Servos for the Panda: its light wrist behind a heavy shoulder couples the velocity loops
into ones 13× faster than ω_v, unstable at 1 kHz with the default ω_v = 200 rad/s."""


def test_the_panda_with_its_real_inertias_holds_a_pose_and_follows_a_step() -> None:
    panda = SerialChain.from_urdf(PANDA_URDF, base="panda_link0", tip="panda_hand")
    q0 = (panda.lower + panda.upper) / 2.0
    with pytest.raises(InvalidInputError, match=r"unstable at 1000 Hz: .* below 1\d\d rad/s"):
        MujocoPlant(panda, urdf=PANDA_URDF).reset(q0)
    plant = MujocoPlant(panda, urdf=PANDA_URDF, servo=PANDA_SERVO)
    plant.reset(q0)
    held = plant.step(q0, 1.0)
    np.testing.assert_allclose(held, q0, atol=1e-4)
    assert abs(plant.efforts[1]) > 1.0  # the shoulder holds the arm against gravity
    goal = q0 + 0.05
    reached = plant.step(goal, 1.0)
    np.testing.assert_allclose(reached, goal, atol=1e-4)
