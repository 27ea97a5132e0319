"""Tests of pyclik.robot.tree: Talos, G1, Panda, the humanoid against Pinocchio, FD, errors."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from helpers import (
    G1_URDF,
    PANDA_URDF,
    TALOS_URDF,
    random_rigid,
    random_tree,
    talos_without_inertials,
)
from pyclik.errors import ConfigError, InvalidInputError, UrdfError
from pyclik.geometry.rotations import so3_log, so3_log_many
from pyclik.paper.humanoid import (
    HUMANOID_TOOLS,
    SIDES,
    humanoid_arm,
    humanoid_tree,
    humanoid_upper_body,
)
from pyclik.robot import tree_reference as reference
from pyclik.robot.chain import SerialChain
from pyclik.robot.configuration import Configuration
from pyclik.robot.kinematics import forward_kinematics_kernel, jacobian_kernel
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray

CONFIGURATIONS = 1000
FREE_FLYER_CONFIGURATIONS = 25
TOLERANCE = 1e-12
FD_STEP = 1e-6
FD_RELATIVE = 1e-6


@dataclass(frozen=True)
class Robot:
    """A tree, the Pinocchio model of the same robot, and what to compare on it."""

    label: str
    tree: KinematicTree
    model: Any
    jacobian_frames: tuple[str, ...]
    relative_pairs: tuple[tuple[str, str], ...]
    has_mass: bool


def panda_without_mimic() -> str:
    """The Panda's URDF with its finger's <mimic> dropped: both models then hold the finger as
    a joint of its own (Pinocchio's default reading of a mimic joint; the tree refuses it)."""
    text = PANDA_URDF.read_text()
    start = text.index("<mimic")
    return text[:start] + text[text.index("/>", start) + 2 :]


def humanoid_model() -> Any:
    """The paper's humanoid in Pinocchio, joint by joint from the arms' DH placements."""
    body = humanoid_upper_body()
    model = pin.Model()
    model.addFrame(pin.Frame("torso", 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    for chain, tool in ((body.right, HUMANOID_TOOLS["right"]), (body.left, HUMANOID_TOOLS["left"])):
        parent = 0
        for j in range(chain.dof):
            parent = model.addJoint(
                parent,
                pin.JointModelRevoluteUnaligned(chain.axes[j]),
                pin.SE3(chain.placements[j]),
                chain.joint_names[j],
            )
            model.addFrame(
                pin.Frame(chain.joint_names[j], parent, pin.SE3.Identity(), pin.FrameType.OP_FRAME)
            )
        model.addFrame(pin.Frame(tool, parent, pin.SE3(chain.tool), pin.FrameType.OP_FRAME))
    return model


@pytest.fixture(scope="module")
def talos() -> Robot:
    return Robot(
        "Talos",
        KinematicTree.from_urdf(TALOS_URDF, floating_base=True),
        pin.buildModelFromUrdf(str(TALOS_URDF), pin.JointModelFreeFlyer()),
        (
            "base_link",
            "arm_left_7_link",
            "gripper_right_base_link",
            "leg_right_6_link",
            "rgbd_link",
        ),
        (
            ("arm_right_7_link", "arm_left_7_link"),
            ("base_link", "leg_left_6_link"),
            ("torso_2_link", "head_2_link"),
            ("leg_left_6_link", "arm_right_5_link"),
        ),
        True,
    )


@pytest.fixture(scope="module")
def g1() -> Robot:
    return Robot(
        "G1",
        KinematicTree.from_urdf(G1_URDF, floating_base=True),
        pin.buildModelFromUrdf(str(G1_URDF), pin.JointModelFreeFlyer()),
        ("pelvis", "left_rubber_hand", "right_ankle_roll_link", "torso_link", "d435_link"),
        (
            ("right_rubber_hand", "left_rubber_hand"),
            ("pelvis", "right_ankle_roll_link"),
            ("left_ankle_roll_link", "right_rubber_hand"),
        ),
        True,
    )


@pytest.fixture(scope="module")
def panda() -> Robot:
    text = panda_without_mimic()
    return Robot(
        "Panda",
        KinematicTree.from_urdf(text),
        pin.buildModelFromXML(text),
        ("panda_link4", "panda_hand", "panda_leftfinger", "panda_rightfinger"),
        (("panda_leftfinger", "panda_rightfinger"), ("panda_link2", "panda_hand")),
        True,
    )


@pytest.fixture(scope="module")
def humanoid() -> Robot:
    return Robot(
        "humanoid",
        humanoid_tree(),
        humanoid_model(),
        ("right_tool", "left_tool", "joint4", "joint11"),
        (("right_tool", "left_tool"), ("left_tool", "right_tool"), ("joint2", "joint5")),
        False,
    )


ROBOTS = ("talos", "g1", "panda", "humanoid")
FLOATING = ("talos", "g1")
"""The humanoids on Pinocchio's free-flyer: nothing of the floating base is Talos's own."""


def frame_id(model: Any, name: str) -> int:
    """Pinocchio's frame of a URDF link (its BODY frame) or of an added frame."""
    for kind in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
        if model.existFrame(name, kind):
            return int(model.getFrameId(name, kind))
    raise KeyError(name)


def pinocchio_relative_jacobian(model: Any, data: Any, a: int, b: int) -> FloatArray:
    """B relative to A in A, from Pinocchio's body Jacobians by the adjoint of SE(3).

    The body twist of ``T_AB`` is ``V_B − Ad(T_BA) V_A``; its two halves, turned by
    ``R_AB``, are ``ṗ_AB`` and ``ω_AB`` in A.
    """
    local_a = pin.getFrameJacobian(model, data, a, pin.LOCAL)
    local_b = pin.getFrameJacobian(model, data, b, pin.LOCAL)
    relative = data.oMf[a].inverse() * data.oMf[b]
    body = local_b - relative.inverse().toActionMatrix() @ local_a
    turn = np.kron(np.eye(2), relative.rotation)
    result: FloatArray = turn @ body
    return result


@pytest.mark.parametrize("name", ROBOTS)
def test_joint_order_is_pinocchios(name: str, request: pytest.FixtureRequest) -> None:
    robot: Robot = request.getfixturevalue(name)
    first = 2 if robot.tree.floating_base else 1
    names = [robot.model.names[i] for i in range(first, robot.model.njoints)]
    assert list(robot.tree.joint_names) == names
    assert (robot.tree.n_q, robot.tree.n_v) == (robot.model.nq, robot.model.nv)


@pytest.mark.parametrize("name", ROBOTS)
def test_kinematics_equal_pinocchio_at_random_configurations(
    name: str, request: pytest.FixtureRequest
) -> None:
    robot: Robot = request.getfixturevalue(name)
    tree, model = robot.tree, robot.model
    data = model.createData()
    ids = [frame_id(model, frame) for frame in tree.frame_names]
    errors = {"pose": 0.0, "jacobian": 0.0, "relative": 0.0, "relative pose": 0.0, "com": 0.0}
    configurations = tree.random_configurations(CONFIGURATIONS, np.random.default_rng(20))
    for q in configurations:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        _, poses = tree.forward_kinematics(q)
        expected = np.array([data.oMf[i].homogeneous for i in ids])
        errors["pose"] = max(errors["pose"], float(np.abs(poses - expected).max()))
        for frame in robot.jacobian_frames:
            got = tree.frame_jacobian(q, frame)
            want = pin.getFrameJacobian(
                model, data, frame_id(model, frame), pin.LOCAL_WORLD_ALIGNED
            )
            errors["jacobian"] = max(errors["jacobian"], float(np.abs(got - want).max()))
        for a, b in robot.relative_pairs:
            got = tree.relative_jacobian(q, a, b)
            want = pinocchio_relative_jacobian(model, data, frame_id(model, a), frame_id(model, b))
            errors["relative"] = max(errors["relative"], float(np.abs(got - want).max()))
            pose = (
                data.oMf[frame_id(model, a)].inverse() * data.oMf[frame_id(model, b)]
            ).homogeneous
            gap = float(np.abs(tree.relative_pose(q, a, b) - pose).max())
            errors["relative pose"] = max(errors["relative pose"], gap)
        if robot.has_mass:
            com_gap = np.abs(tree.center_of_mass(q) - pin.centerOfMass(model, data, q)).max()
            jacobian_gap = np.abs(tree.com_jacobian(q) - pin.jacobianCenterOfMass(model, data, q))
            errors["com"] = max(errors["com"], float(com_gap), float(jacobian_gap.max()))
    assert max(errors.values()) <= TOLERANCE, errors


def largest_gap(errors: dict[str, float], quantity: str, got: FloatArray, want: Any) -> None:
    """Keep in ``errors`` the largest ``|got - want|`` of ``quantity`` so far."""
    errors[quantity] = max(errors.get(quantity, 0.0), float(np.abs(got - np.asarray(want)).max()))


@pytest.mark.parametrize("name", FLOATING)
def test_every_frame_equals_pinocchios_free_flyer(
    name: str, request: pytest.FixtureRequest
) -> None:
    """Every frame: pose, Jacobian with the base's six columns, relative to a random other."""
    robot: Robot = request.getfixturevalue(name)
    tree, model = robot.tree, robot.model
    data = model.createData()
    ids = [frame_id(model, frame) for frame in tree.frame_names]
    rng = np.random.default_rng(21)
    errors: dict[str, float] = {}
    for q in tree.random_configurations(FREE_FLYER_CONFIGURATIONS, rng):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        poses = tree.forward_kinematics(q)[1]
        for index, frame in enumerate(tree.frame_names):
            here = ids[index]
            largest_gap(errors, "pose", poses[index], data.oMf[here].homogeneous)
            want = pin.getFrameJacobian(model, data, here, pin.LOCAL_WORLD_ALIGNED)
            largest_gap(errors, "jacobian", tree.frame_jacobian(q, frame), want)
            other = int(rng.integers(len(ids)))
            seen_from = tree.frame_names[other]
            largest_gap(
                errors,
                "relative pose",
                tree.relative_pose(q, seen_from, frame),
                (data.oMf[ids[other]].inverse() * data.oMf[here]).homogeneous,
            )
            largest_gap(
                errors,
                "relative jacobian",
                tree.relative_jacobian(q, seen_from, frame),
                pinocchio_relative_jacobian(model, data, ids[other], here),
            )
        largest_gap(errors, "com", tree.center_of_mass(q), pin.centerOfMass(model, data, q))
        com_jacobian = pin.jacobianCenterOfMass(model, data, q)
        largest_gap(errors, "com jacobian", tree.com_jacobian(q), com_jacobian)
    assert max(errors.values()) <= TOLERANCE, errors


@pytest.mark.parametrize("name", ["talos", "g1", "panda"])
def test_inertials_equal_pinocchios_bodies(name: str, request: pytest.FixtureRequest) -> None:
    robot: Robot = request.getfixturevalue(name)
    tree, model = robot.tree, robot.model
    first = 2 if tree.floating_base else 1
    for j in range(tree.joint_count):
        inertia = model.inertias[first + j]
        assert tree.body_masses[j] == pytest.approx(inertia.mass, abs=1e-12)
        np.testing.assert_allclose(tree.body_coms[j], inertia.lever, atol=1e-12)
        np.testing.assert_allclose(tree.body_inertias[j], inertia.inertia, atol=1e-12)
    assert tree.total_mass == pytest.approx(pin.computeTotalMass(model), abs=1e-12)


# Base rotation angles |ω| [rad] of the integrate test: zero, tiny, both sides of the
# series' switch at 1e-4 rad, a half turn, a whole turn and several turns.
BASE_ANGLES = (0.0, 1e-12, 1e-8, 0.99e-4, 1.01e-4, 1e-2, 1.0, np.pi, 2 * np.pi, 20.0)


@pytest.mark.parametrize("name", FLOATING)
def test_integrate_is_pinocchios_on_the_floating_base(
    name: str, request: pytest.FixtureRequest
) -> None:
    robot: Robot = request.getfixturevalue(name)
    tree = robot.tree
    rng = np.random.default_rng(3)
    for q in tree.random_configurations(FREE_FLYER_CONFIGURATIONS, rng):
        for angle, speed in itertools.product(BASE_ANGLES, (1.0, 50.0)):
            v = rng.normal(size=tree.n_v)
            v[:3] *= speed / np.linalg.norm(v[:3])
            v[3:6] *= angle / np.linalg.norm(v[3:6])
            got = tree.integrate(q, v)
            want = pin.integrate(robot.model, q, v)
            np.testing.assert_allclose(got[:3], want[:3], rtol=0.0, atol=TOLERANCE * speed)
            np.testing.assert_allclose(got[7:], want[7:], rtol=0.0, atol=TOLERANCE)
            # A quaternion and its negative are one rotation.
            turn = min(np.abs(got[3:7] - want[3:7]).max(), np.abs(got[3:7] + want[3:7]).max())
            assert turn <= TOLERANCE, (angle, speed, turn)
            assert abs(np.linalg.norm(got[3:7]) - 1.0) <= TOLERANCE


def finite_difference_twist(
    pose_at: Any, tree: KinematicTree, q: FloatArray, v: FloatArray, step: float = 1e-6
) -> FloatArray:
    """``[ṗ; ω]`` of the pose ``pose_at(q)`` moving along ``v``, by central differences."""
    ahead, behind = pose_at(tree.integrate(q, step * v)), pose_at(tree.integrate(q, -step * v))
    linear = (ahead[:3, 3] - behind[:3, 3]) / (2 * step)
    angular = so3_log(ahead[:3, :3] @ behind[:3, :3].T) / (2 * step)
    return np.concatenate([linear, angular])


@pytest.mark.parametrize("name", ROBOTS)
def test_jacobians_equal_finite_differences(name: str, request: pytest.FixtureRequest) -> None:
    robot: Robot = request.getfixturevalue(name)
    tree = robot.tree
    rng = np.random.default_rng(7)
    for q in tree.random_configurations(10, rng):
        v = rng.normal(size=tree.n_v)
        for frame in robot.jacobian_frames:
            twist = finite_difference_twist(lambda x, f=frame: tree.frame_pose(x, f), tree, q, v)
            np.testing.assert_allclose(tree.frame_jacobian(q, frame) @ v, twist, atol=1e-7)
        for a, b in robot.relative_pairs:
            twist = finite_difference_twist(
                lambda x, a=a, b=b: tree.relative_pose(x, a, b), tree, q, v
            )
            np.testing.assert_allclose(tree.relative_jacobian(q, a, b) @ v, twist, atol=1e-7)
        if robot.has_mass:
            step = 1e-6
            rate = (
                tree.center_of_mass(tree.integrate(q, step * v))
                - tree.center_of_mass(tree.integrate(q, -step * v))
            ) / (2 * step)
            np.testing.assert_allclose(tree.com_jacobian(q) @ v, rate, atol=1e-8)


def column_twists(poses_ahead: FloatArray, poses_behind: FloatArray) -> FloatArray:
    """``[ṗ; ω]`` of each pose, (K, 6), from its poses ``FD_STEP`` ahead and behind, (K, 4, 4)."""
    linear = poses_ahead[:, :3, 3] - poses_behind[:, :3, 3]
    angular = so3_log_many(poses_ahead[:, :3, :3] @ poses_behind[:, :3, :3].transpose(0, 2, 1))
    result: FloatArray = np.hstack([linear, angular]) / (2 * FD_STEP)
    return result


def assert_columns_close(label: str, got: FloatArray, want: FloatArray) -> None:
    """``got`` within ``FD_RELATIVE`` of ``want``'s largest entry (at least 1 m or rad)."""
    scale = max(1.0, float(np.abs(want).max()))
    np.testing.assert_allclose(got, want, rtol=0.0, atol=FD_RELATIVE * scale, err_msg=label)


@pytest.mark.parametrize("name", FLOATING)
def test_every_jacobian_column_is_the_rate_along_that_velocity(
    name: str, request: pytest.FixtureRequest
) -> None:
    """Column i of every frame's Jacobian, the base's six too, is d pose(q ⊕ ε e_i)/dε."""
    robot: Robot = request.getfixturevalue(name)
    tree = robot.tree
    frames = tree.frame_names
    pairs = [(tree.frame_index(a), tree.frame_index(b)) for a, b in robot.relative_pairs]
    for q in tree.random_configurations(20, np.random.default_rng(13)):
        twists = np.empty((len(frames), 6, tree.n_v))
        relative = np.empty((len(pairs), 6, tree.n_v))
        com = np.empty((3, tree.n_v))
        for i, direction in enumerate(np.eye(tree.n_v)):
            ahead = tree.integrate(q, FD_STEP * direction)
            behind = tree.integrate(q, -FD_STEP * direction)
            poses_ahead = tree.forward_kinematics(ahead)[1]
            poses_behind = tree.forward_kinematics(behind)[1]
            twists[:, :, i] = column_twists(poses_ahead, poses_behind)
            relative[:, :, i] = column_twists(
                *(
                    np.array([np.linalg.inv(poses[a]) @ poses[b] for a, b in pairs])
                    for poses in (poses_ahead, poses_behind)
                )
            )
            com_rate = tree.center_of_mass(ahead) - tree.center_of_mass(behind)
            com[:, i] = com_rate / (2 * FD_STEP)
        for index, frame in enumerate(frames):
            assert_columns_close(frame, twists[index], tree.frame_jacobian(q, frame))
        for index, (a, b) in enumerate(robot.relative_pairs):
            assert_columns_close(f"{b} in {a}", relative[index], tree.relative_jacobian(q, a, b))
        assert_columns_close("centre of mass", com, tree.com_jacobian(q))


@pytest.mark.parametrize("floating_base", [False, True])
def test_kernels_equal_the_numpy_reference(floating_base: bool) -> None:
    rng = np.random.default_rng(11)
    tree = random_tree(rng, floating_base)
    assert set(tree.joint_kinds) == {"revolute", "continuous", "prismatic"}
    frames = tree.frame_names
    for q in tree.random_configurations(20, rng):
        np.testing.assert_allclose(
            tree.forward_kinematics(q)[1], reference.frame_poses(tree, q), atol=1e-12
        )
        for index, frame in enumerate(frames):
            np.testing.assert_allclose(
                tree.frame_jacobian(q, frame), reference.frame_jacobian(tree, q, index), atol=1e-12
            )
            other = int(rng.integers(0, len(frames)))
            np.testing.assert_allclose(
                tree.relative_jacobian(q, frames[other], frame),
                reference.relative_jacobian(tree, q, other, index),
                atol=1e-12,
            )
        np.testing.assert_allclose(
            tree.center_of_mass(q), reference.center_of_mass(tree, q), atol=1e-12
        )
        np.testing.assert_allclose(
            tree.com_jacobian(q), reference.com_jacobian(tree, q), atol=1e-12
        )


def random_chain(rng: np.random.Generator) -> SerialChain:
    kinds = ["revolute", "prismatic", "revolute", "revolute", "prismatic", "revolute"]
    return SerialChain.from_placements(
        "random",
        [random_rigid(rng, 0.3) for _ in kinds],
        rng.normal(size=(len(kinds), 3)),
        random_rigid(rng, 0.2),
        lower=np.full(len(kinds), -1.0),
        upper=np.full(len(kinds), 1.0),
        joint_kinds=kinds,
    )


@pytest.mark.parametrize("chain", [humanoid_arm("left"), random_chain(np.random.default_rng(5))])
def test_a_tree_of_one_chain_is_that_chain(chain: SerialChain) -> None:
    tree = KinematicTree.from_chains([chain])
    assert tree.joint_names == chain.joint_names
    np.testing.assert_array_equal(tree.lower, chain.lower)
    np.testing.assert_array_equal(tree.velocity_limits, chain.velocity_limits)
    for q in chain.random_configurations(200, np.random.default_rng(1)):
        frames, tool = forward_kinematics_kernel(chain.placements, chain.kernel_axes, chain.tool, q)
        np.testing.assert_allclose(tree.frame_pose(q, chain.name), tool, atol=1e-12)
        for j, joint in enumerate(chain.joint_names):
            np.testing.assert_allclose(tree.frame_pose(q, joint), frames[j], atol=1e-12)
        np.testing.assert_allclose(
            tree.frame_jacobian(q, chain.name),
            jacobian_kernel(frames, chain.kernel_axes, tool),
            atol=1e-12,
        )


def test_the_humanoid_tree_holds_both_arms_on_one_base(humanoid: Robot) -> None:
    tree = humanoid.tree
    body = humanoid_upper_body()
    q = tree.random_configurations(1, np.random.default_rng(2))[0]
    for side, joints in zip(SIDES, (q[:7], q[7:]), strict=True):
        arm = body.arm(side)
        _, tool = forward_kinematics_kernel(arm.placements, arm.kernel_axes, arm.tool, joints)
        np.testing.assert_allclose(tree.frame_pose(q, HUMANOID_TOOLS[side]), tool, atol=1e-12)
    jacobian = tree.frame_jacobian(q, "right_tool")
    assert np.all(jacobian[:, 7:] == 0.0)
    relative = tree.relative_jacobian(q, "right_tool", "left_tool")
    assert np.any(relative[:, :7] != 0.0)
    assert np.any(relative[:, 7:] != 0.0)


def test_a_subtree_is_the_whole_tree_seen_from_its_root(talos: Robot) -> None:
    arm = KinematicTree.from_urdf(TALOS_URDF, root="torso_2_link")
    whole = talos.tree
    assert arm.root == "torso_2_link"
    assert arm.joint_names[0] == "arm_left_1_joint"
    assert "base_link" not in arm.frame_names
    assert "leg_left_1_joint" not in arm.joint_names
    q = whole.random_configurations(1, np.random.default_rng(4))[0]
    subset = [whole.joint_index(joint) for joint in arm.joint_names]
    q_arm = q[whole.n_q - whole.joint_count :][subset]
    for frame in ("arm_left_7_link", "head_2_link", "arm_right_4_link"):
        np.testing.assert_allclose(
            arm.frame_pose(q_arm, frame),
            whole.relative_pose(q, "torso_2_link", frame),
            atol=1e-12,
        )
        columns = [whole.joint_offset + j for j in subset]
        np.testing.assert_allclose(
            arm.frame_jacobian(q_arm, frame),
            whole.relative_jacobian(q, "torso_2_link", frame)[:, columns],
            atol=1e-12,
        )


def test_an_added_frame_is_fixed_in_its_parent(humanoid: Robot) -> None:
    offset = random_rigid(np.random.default_rng(8), 0.1)
    tree = humanoid.tree.with_frame("box", "right_tool", offset)
    q = tree.random_configurations(1, np.random.default_rng(9))[0]
    np.testing.assert_allclose(
        tree.frame_pose(q, "box"), tree.frame_pose(q, "right_tool") @ offset, atol=1e-12
    )
    np.testing.assert_allclose(tree.relative_pose(q, "right_tool", "box"), offset, atol=1e-12)
    assert "box" not in humanoid.tree.frame_names
    v = np.random.default_rng(10).normal(size=tree.n_v)
    twist = finite_difference_twist(lambda x: tree.frame_pose(x, "box"), tree, q, v)
    np.testing.assert_allclose(tree.frame_jacobian(q, "box") @ v, twist, atol=1e-7)


def one_line_error(error: type[Exception], call: Any, *needles: str) -> None:
    with pytest.raises(error) as caught:
        call()
    message = str(caught.value)
    assert "\n" not in message
    for needle in needles:
        assert needle in message


def test_bad_input_gives_one_line_errors(talos: Robot, humanoid: Robot) -> None:
    tree = talos.tree
    q = tree.neutral()
    one_line_error(InvalidInputError, lambda: tree.frame_pose(q, "hand"), "'hand'", "unknown frame")
    one_line_error(InvalidInputError, lambda: tree.frame_jacobian(q[:-1], "base_link"), "n_q = 39")
    bad = q.copy()
    bad[9] = np.nan
    one_line_error(InvalidInputError, lambda: tree.center_of_mass(bad), "finite")
    one_line_error(InvalidInputError, lambda: tree.com_jacobian(q * (1 + 1j)), "complex")
    one_line_error(
        InvalidInputError, lambda: tree.frame_pose([[0.0], [0.0, 1.0]], "base_link"), "q"
    )
    bad = q.copy()
    bad[6] = 2.0
    one_line_error(InvalidInputError, lambda: tree.frame_pose(bad, "base_link"), "quaternion")
    one_line_error(
        InvalidInputError, lambda: tree.relative_jacobian(q, "base_link", "nose"), "'nose'"
    )
    one_line_error(InvalidInputError, lambda: tree.integrate(q, np.zeros(5)), "n_v = 38")
    arms = humanoid.tree
    one_line_error(
        InvalidInputError, lambda: arms.center_of_mass(arms.neutral()), "no centre of mass"
    )
    one_line_error(
        InvalidInputError, lambda: arms.with_frame("torso", "torso", np.eye(4)), "'torso' exists"
    )
    one_line_error(
        InvalidInputError, lambda: arms.with_frame("tool", "torso", np.ones((4, 4))), "rigid"
    )
    one_line_error(
        InvalidInputError,
        lambda: KinematicTree.from_chains([humanoid_arm("right"), humanoid_arm("right")]),
        "'joint1'",
    )


def free_flyer(text: str) -> tuple[KinematicTree, Any, Any, FloatArray]:
    """A URDF document on a floating base in both models, its Pinocchio data, a random q."""
    tree = KinematicTree.from_urdf(text, floating_base=True)
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    q = tree.random_configurations(1, np.random.default_rng(6))[0]
    return tree, model, model.createData(), q


@pytest.mark.parametrize("mass", [None, "0"], ids=["no inertial", "zero masses"])
def test_a_floating_base_without_masses_moves_but_has_no_centre_of_mass(mass: str | None) -> None:
    tree, model, data, q = free_flyer(talos_without_inertials(mass=mass))
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    hand = frame_id(model, "gripper_right_base_link")
    np.testing.assert_allclose(
        tree.frame_pose(q, "gripper_right_base_link"), data.oMf[hand].homogeneous, atol=TOLERANCE
    )
    np.testing.assert_allclose(
        tree.frame_jacobian(q, "gripper_right_base_link"),
        pin.getFrameJacobian(model, data, hand, pin.LOCAL_WORLD_ALIGNED),
        atol=TOLERANCE,
    )
    at = Configuration(tree, q)
    for needs_mass in (
        partial(tree.center_of_mass, q),
        partial(tree.com_jacobian, q),
        at.center_of_mass,
        at.com_jacobian,
    ):
        one_line_error(
            InvalidInputError,
            needs_mass,
            "tree 'talos': a floating base needs the bodies' inertias for the centre of mass",
            "total mass is 0 kg",
        )


def test_a_floating_base_on_a_massless_root_link_has_pinocchios_centre_of_mass() -> None:
    tree, model, data, q = free_flyer(talos_without_inertials("base_link"))
    assert tree.body_masses[-1] == 0.0
    assert tree.total_mass > 0.0
    np.testing.assert_allclose(
        tree.center_of_mass(q), pin.centerOfMass(model, data, q), atol=TOLERANCE
    )
    np.testing.assert_allclose(
        tree.com_jacobian(q), pin.jacobianCenterOfMass(model, data, q), atol=TOLERANCE
    )


def test_bad_urdfs_give_one_line_errors() -> None:
    one_line_error(
        UrdfError,
        lambda: KinematicTree.from_urdf(TALOS_URDF, root="pelvis"),
        "'pelvis'",
        "root link",
    )
    one_line_error(
        UrdfError, lambda: KinematicTree.from_urdf(PANDA_URDF), "'panda_finger_joint2'", "mimic"
    )
    planar = (
        '<robot name="p"><link name="a"/><link name="b"/><joint name="slide" type="planar">'
        '<parent link="a"/><child link="b"/></joint></robot>'
    )
    one_line_error(UrdfError, lambda: KinematicTree.from_urdf(planar), "'slide'", "planar")
    one_line_error(ConfigError, lambda: KinematicTree.from_urdf("/no/such.urdf"), "/no/such.urdf")
