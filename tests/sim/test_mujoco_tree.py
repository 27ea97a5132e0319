"""Tests of pyclik.sim.mujoco_tree: a kinematic tree's MuJoCo model and its servos."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from helpers import TALOS_URDF, random_tree
from pyclik.errors import InvalidInputError
from pyclik.paper.dual_arm import dual_arm_tree
from pyclik.paper.humanoid import humanoid_tree, humanoid_upper_body
from pyclik.robot.tree import KinematicTree
from pyclik.sim.mujoco_plant import (
    URDF_ARMATURE,
    CascadedServo,
    JointDynamics,
    MujocoPlant,
    default_link_inertias,
)
from pyclik.sim.mujoco_tree import (
    body_name,
    physics_parameters,
    tree_link_inertias,
    tree_mjcf,
    tree_physics_plant,
)

COUPLED = CascadedServo(bandwidth=10.0, velocity_bandwidth=50.0)
"""Servos slow enough for the random tree, whose joints' coupling is 30× ω_v at q = 0."""


def body_poses(plant: MujocoPlant, tree: KinematicTree, q: np.ndarray) -> np.ndarray:
    """MuJoCo's world pose of each joint's body at ``q``, (n, 4, 4)."""
    plant.data.qpos[:] = 0.0
    for j, joint in enumerate(tree.joint_names):
        plant.data.qpos[plant.model.joint(joint).qposadr[0]] = q[j]
    mujoco.mj_kinematics(plant.model, plant.data)
    poses = np.tile(np.eye(4), (tree.joint_count, 1, 1))
    for j, joint in enumerate(tree.joint_names):
        body = plant.model.body(body_name(joint)).id
        poses[j, :3, :3] = plant.data.xmat[body].reshape(3, 3)
        poses[j, :3, 3] = plant.data.xpos[body]
    return poses


@pytest.mark.parametrize("robot", ["dual arm", "random", "talos"])
def test_body_and_frame_poses_agree_with_the_trees_forward_kinematics(robot: str) -> None:
    rng = np.random.default_rng(3)
    if robot == "dual arm":
        tree = dual_arm_tree()
    elif robot == "random":
        tree = random_tree(np.random.default_rng(11), False)
    else:
        tree = KinematicTree.from_urdf(TALOS_URDF)
    plant = MujocoPlant(tree, servo=COUPLED)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, tree.joint_count)
        joint_poses, frame_poses = tree.forward_kinematics(q)
        np.testing.assert_allclose(body_poses(plant, tree, q), joint_poses[:-1], atol=1e-9)
        for f, frame in enumerate(tree.frame_names):
            np.testing.assert_allclose(plant.frame_pose(q, frame), frame_poses[f], atol=1e-9)


def test_a_loaded_mjcf_of_a_tree_gives_the_same_frames(tmp_path: Path) -> None:
    tree = dual_arm_tree()
    path = tmp_path / "humanoid.xml"
    path.write_text(tree_mjcf(tree))
    plant = MujocoPlant(tree, mjcf=path)
    q = np.linspace(-1.0, 1.0, tree.joint_count)
    np.testing.assert_allclose(plant.frame_pose(q, "box"), tree.frame_pose(q, "box"), atol=1e-12)
    with pytest.raises(InvalidInputError, match="site named 'nose'"):
        plant.frame_pose(q, "nose")


def test_a_urdf_tree_keeps_its_inertials_and_a_tree_of_chains_gets_the_arms_masses() -> None:
    talos = KinematicTree.from_urdf(TALOS_URDF)
    plant = MujocoPlant(talos)
    bodies = [plant.model.body(body_name(joint)) for joint in talos.joint_names]
    np.testing.assert_allclose([b.mass[0] for b in bodies], talos.body_masses[:-1])
    np.testing.assert_allclose([b.ipos for b in bodies], talos.body_coms[:-1], atol=1e-12)
    assert np.all(plant.model.dof_armature == URDF_ARMATURE)
    # The paper's humanoid has no inertials: each arm's bodies are its own chain's twin's.
    body = humanoid_upper_body()
    tree = dual_arm_tree()
    arm = MujocoPlant(body.right)
    links = tree_link_inertias(tree)
    for j, joint in enumerate(body.right.joint_names):
        chain_body = arm.model.body(body_name(joint))
        assert links[j].mass == chain_body.mass[0]
        np.testing.assert_array_equal(links[j].center, chain_body.ipos)
        np.testing.assert_array_equal(
            links[j].inertia, default_link_inertias(body.right)[j].inertia
        )


def test_the_humanoid_trees_twin_moves_as_its_two_arms_twins() -> None:
    body = humanoid_upper_body()
    tree = humanoid_tree()
    both = MujocoPlant(tree)
    arms = [MujocoPlant(body.right), MujocoPlant(body.left)]
    q0 = np.linspace(-0.3, 0.3, tree.joint_count)
    reference = q0 + 0.05
    both.reset(q0)
    for k, arm in enumerate(arms):
        arm.reset(q0[7 * k : 7 * k + 7])
    for _ in range(20):
        q = both.step(reference, 0.01)
        each = [arm.step(reference[7 * k : 7 * k + 7], 0.01) for k, arm in enumerate(arms)]
    np.testing.assert_allclose(q, np.concatenate(each), atol=1e-12)
    np.testing.assert_allclose(both.efforts, np.concatenate([a.efforts for a in arms]), atol=1e-9)


def test_every_joint_of_a_tree_follows_its_reference_by_name() -> None:
    tree = random_tree(np.random.default_rng(11), False)
    plant = MujocoPlant(tree, joints=JointDynamics(friction=0.0), servo=COUPLED)
    q0 = np.zeros(tree.joint_count)
    plant.reset(q0)
    target = q0 + 0.01
    q = plant.step(target, 2.0)
    np.testing.assert_allclose(q, target, atol=1e-5)
    assert np.all(np.abs(plant.velocities) < 1e-3)
    # Gravity loads the joints: the servos hold the tree with torques, not at zero effort.
    assert np.max(np.abs(plant.efforts)) > 0.1


def test_a_tree_the_twin_cannot_hold_is_a_one_line_error() -> None:
    floating = KinematicTree.from_urdf(TALOS_URDF, floating_base=True)
    with pytest.raises(InvalidInputError, match="floating base") as caught:
        MujocoPlant(floating)
    assert "\n" not in str(caught.value)
    tree = dual_arm_tree()
    with pytest.raises(InvalidInputError, match="expected 14 LinkInertia"):
        tree_mjcf(tree, tree_link_inertias(tree)[:3])
    with pytest.raises(InvalidInputError, match="tool_site"):
        MujocoPlant(tree, tool_site="hand")
    with pytest.raises(InvalidInputError, match="frame_pose"):
        MujocoPlant(tree).tool_pose(np.zeros(14))
    inertial = random_tree(np.random.default_rng(11), False)
    masses = inertial.body_masses.copy()
    masses[inertial.joint_index("j2")] = 0.0
    with pytest.raises(InvalidInputError, match="joint 'j2' moves a body without"):
        MujocoPlant(replace(inertial, body_masses=masses))


def test_the_simulated_hardwares_plant_of_a_tree_follows_its_parameters() -> None:
    tree = dual_arm_tree()
    parameters = {"physics": "servo", "bandwidth": 30.0, **physics_parameters()}
    assert tree_physics_plant(parameters, tree) is None
    with pytest.raises(InvalidInputError, match="parameter torque_limit: has no effect"):
        tree_physics_plant({**parameters, "torque_limit": 10.0}, tree)
    with pytest.raises(InvalidInputError, match="parameter physics"):
        tree_physics_plant({**parameters, "physics": "bullet"}, tree)
    plant = tree_physics_plant(
        {**parameters, "physics": "mujoco", "torque_limit": 10.0, "bandwidth": 20.0}, tree
    )
    assert plant is not None
    assert plant.servo == CascadedServo(bandwidth=20.0, torque_limit=10.0)
    assert [plant.model.joint(i).name for i in plant._joint_ids] == list(tree.joint_names)
