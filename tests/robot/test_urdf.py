"""Tests of pyclik.robot.urdf: real arms against Pinocchio, prismatic joints, bad files."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from helpers import ROBOTS_FOLDER, VALIDATE_URDF
from pyclik.errors import ConfigError, UrdfError
from pyclik.files import MAX_FILE_BYTES
from pyclik.geometry.rotations import so3_log
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics, jacobian
from pyclik.robot.urdf import chain_from_urdf_string
from pyclik.typing import FloatArray

VALIDATE = VALIDATE_URDF
SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "validate_urdf.py"


@pytest.mark.parametrize("robot", VALIDATE.ROBOTS, ids=lambda robot: robot.label)
def test_fk_jacobian_and_limits_equal_pinocchio_on_real_arms(robot: object) -> None:
    result = VALIDATE.compare(robot, 1000, seed=0)
    assert result.configurations == 1000
    assert result.fk_error <= 1e-12
    assert result.jacobian_error <= 1e-12
    assert result.limits_equal


def test_validation_script_prints_a_row_per_robot() -> None:
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--configs", "20"],
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    for robot in VALIDATE.ROBOTS:
        assert robot.label in result.stdout
    assert "all agree" in result.stdout


MIXED = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="world"/>
  <link name="plate"/>
  <link name="carriage"/>
  <link name="upper"/>
  <link name="lower"/>
  <link name="slider"/>
  <link name="wrist"/>
  <link name="flange"/>
  <link name="camera"/>
  <joint name="mount" type="fixed">
    <parent link="world"/><child link="plate"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.1 0.2 -0.3"/>
  </joint>
  <joint name="rail" type="prismatic">
    <parent link="plate"/><child link="carriage"/>
    <origin xyz="0 0 0.05" rpy="0 0 0.4"/>
    <axis xyz="1 1 0"/>
    <limit lower="-0.4" upper="0.6" velocity="0.5" effort="100"/>
  </joint>
  <joint name="shoulder" type="revolute">
    <parent link="carriage"/><child link="upper"/>
    <origin xyz="0 0.1 0.2" rpy="1.2 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="1.5" effort="10"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="lower"/>
    <origin xyz="0.3 0 0" rpy="0 -0.7 0.2"/>
    <axis xyz="0 1 0"/>
    <limit velocity="2.5" effort="10"/>
  </joint>
  <joint name="telescope" type="prismatic">
    <parent link="lower"/><child link="slider"/>
    <origin xyz="0.25 0.02 0" rpy="0 0 0"/>
    <axis xyz="0.2 0 -1"/>
    <limit lower="0" upper="0.15" velocity="0.2" effort="50"/>
  </joint>
  <joint name="wrist_roll" type="revolute">
    <parent link="slider"/><child link="wrist"/>
    <origin xyz="0 0 0.1" rpy="0.3 0.3 0.3"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" velocity="3" effort="5"/>
  </joint>
  <joint name="flange_mount" type="fixed">
    <parent link="wrist"/><child link="flange"/>
    <origin xyz="0.05 0 0.02" rpy="0 1.5707963267948966 0"/>
  </joint>
  <joint name="camera_mount" type="fixed">
    <parent link="wrist"/><child link="camera"/>
    <origin xyz="0 0.1 0"/>
  </joint>
</robot>
"""
"""Fixed joints before, between and after prismatic, revolute and continuous joints."""

MIXED_CHAIN = SerialChain.from_urdf_string(MIXED, base="world", tip="flange")


def mixed_configurations(count: int, seed: int) -> FloatArray:
    return MIXED_CHAIN.random_configurations(count, np.random.default_rng(seed))


def test_joints_kinds_and_limits_are_the_urdfs() -> None:
    chain = MIXED_CHAIN
    assert chain.name == "flange"
    assert chain.joint_names == ("rail", "shoulder", "elbow", "telescope", "wrist_roll")
    assert chain.joint_kinds == ("prismatic", "revolute", "revolute", "prismatic", "revolute")
    np.testing.assert_array_equal(chain.lower, [-0.4, -2.0, -math.inf, 0.0, -3.0])
    np.testing.assert_array_equal(chain.upper, [0.6, 2.0, math.inf, 0.15, 3.0])
    np.testing.assert_array_equal(chain.velocity_limits, [0.5, 1.5, 2.5, 0.2, 3.0])
    np.testing.assert_allclose(np.linalg.norm(chain.axes, axis=1), 1.0, rtol=1e-15)


def test_prismatic_and_continuous_chain_equals_pinocchio() -> None:
    model = pin.buildModelFromXML(MIXED)
    data = model.createData()
    frame = model.getFrameId("flange")
    joints = [model.joints[model.getJointId(name)] for name in MIXED_CHAIN.joint_names]
    for q in mixed_configurations(200, seed=1):
        q_pin = VALIDATE.pinocchio_configuration(model, joints, q)
        pin.computeJointJacobians(model, data, q_pin)
        pin.updateFramePlacements(model, data)
        pose = forward_kinematics(MIXED_CHAIN, q)
        np.testing.assert_allclose(pose.matrix, data.oMf[frame].homogeneous, rtol=0, atol=1e-12)
        expected = pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(jacobian(MIXED_CHAIN, q), expected, rtol=0, atol=1e-12)


def test_jacobian_matches_finite_differences_of_fk() -> None:
    # The manipulability gradient with prismatic joints: tests/robot/test_kinematics.py.
    h = 1e-6
    for q in mixed_configurations(10, seed=2):
        numeric = np.empty((6, MIXED_CHAIN.dof))
        for k in range(MIXED_CHAIN.dof):
            dq = np.zeros(MIXED_CHAIN.dof)
            dq[k] = h
            plus = forward_kinematics(MIXED_CHAIN, q + dq)
            minus = forward_kinematics(MIXED_CHAIN, q - dq)
            numeric[:3, k] = (plus.position - minus.position) / (2 * h)
            numeric[3:, k] = so3_log(plus.rotation @ minus.rotation.T) / (2 * h)
        np.testing.assert_allclose(jacobian(MIXED_CHAIN, q), numeric, atol=1e-8)


def test_tool_offset_follows_the_tip() -> None:
    tool = np.eye(4)
    tool[:3, 3] = (0.0, 0.0, 0.1)
    with_tool = SerialChain.from_urdf_string(MIXED, base="world", tip="flange", tool=tool)
    q = mixed_configurations(1, seed=3)[0]
    tip = forward_kinematics(MIXED_CHAIN, q).matrix
    np.testing.assert_allclose(forward_kinematics(with_tool, q).matrix, tip @ tool, atol=1e-15)


def test_a_chain_may_start_below_the_root() -> None:
    upper = SerialChain.from_urdf_string(MIXED, base="upper", tip="camera")
    assert upper.joint_names == ("elbow", "telescope", "wrist_roll")
    q = mixed_configurations(1, seed=4)[0]
    full = SerialChain.from_urdf_string(MIXED, base="world", tip="camera")
    frames = forward_kinematics(
        SerialChain.from_urdf_string(MIXED, base="world", tip="upper"), q[:2]
    ).matrix
    np.testing.assert_allclose(
        frames @ forward_kinematics(upper, q[2:]).matrix,
        forward_kinematics(full, q).matrix,
        atol=1e-14,
    )


def test_reach_bounds_the_tool_distance_with_prismatic_travel() -> None:
    chain = MIXED_CHAIN
    distances = [
        np.linalg.norm(forward_kinematics(chain, q).position - chain.first_joint_position)
        for q in mixed_configurations(500, seed=5)
    ]
    assert max(distances) <= chain.reach
    offsets = sum(np.linalg.norm(p[:3, 3]) for p in chain.placements[1:])
    assert chain.reach == pytest.approx(offsets + np.linalg.norm(chain.tool[:3, 3]) + 0.6 + 0.15)


def test_from_urdf_reads_a_file(tmp_path: Path) -> None:
    path = tmp_path / "mixed.urdf"
    path.write_text(MIXED)
    chain = SerialChain.from_urdf(path, base="world", tip="flange", name="arm")
    assert chain.name == "arm"
    np.testing.assert_array_equal(chain.placements, MIXED_CHAIN.placements)


def joint(name: str, kind: str, parent: str, child: str, extra: str = "") -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<axis xyz="0 0 1"/>{extra}</joint>'
    )


def robot(*joints: str, links: str = "a b c", body: str = "") -> str:
    declared = "".join(f'<link name="{link}"/>' for link in links.split())
    return f'<robot name="bad">{declared}{body}{"".join(joints)}</robot>'


LIMIT = '<limit lower="-1" upper="1" velocity="1"/>'


def axis(xyz: str) -> str:
    return joint("j1", "revolute", "a", "b", LIMIT).replace('"0 0 1"', f'"{xyz}"')


def visual(mesh: str, material: str = "") -> str:
    origin = '<origin xyz="0.1 0 0.2" rpy="0 0.5 0"/>'
    return f"<visual>{origin}<geometry>{mesh}</geometry>{material}</visual>"


def link_m(inside: str) -> str:
    return f'<link name="m">{inside}</link>'


LINK_TO_M = joint("j1", "revolute", "a", "m", LIMIT)
MESH = '<mesh filename="m.stl"/>'


@pytest.mark.parametrize(
    ("text", "base", "tip", "message"),
    [
        (
            robot(
                joint("j1", "revolute", "a", "b", LIMIT),
                joint("j2", "revolute", "b", "c", LIMIT + '<mimic joint="j1"/>'),
            ),
            "a",
            "c",
            r"joint 'j2': mimics joint 'j1'",
        ),
        (robot(joint("free", "floating", "a", "b")), "a", "b", r"joint 'free'.* floating joint"),
        (robot(joint("flat", "planar", "a", "b")), "a", "b", r"joint 'flat'.* planar joint"),
        (robot(joint("j1", "revolute", "a", "b", LIMIT)), "a", "hand", r"tip link 'hand' is not"),
        (robot(joint("j1", "revolute", "a", "b", LIMIT)), "arm", "b", r"base link 'arm' is not"),
        (
            robot(
                joint("j1", "revolute", "a", "b", LIMIT), joint("j2", "revolute", "a", "c", LIMIT)
            ),
            "b",
            "c",
            r"tip link 'c' is not below base link 'b'.*root link 'a'",
        ),
        (
            robot(joint("j1", "revolute", "a", "b", LIMIT)),
            "b",
            "a",
            r"tip link 'a' is not below base link 'b'",
        ),
        (robot(joint("j1", "fixed", "a", "b")), "a", "b", r"at least one moving joint.*'a'.*'b'"),
        (
            robot(joint("j1", "fixed", "a", "c"), joint("j2", "fixed", "b", "c")),
            "a",
            "c",
            r"link 'c' is the child of joints 'j1' and 'j2'",
        ),
        (
            robot(joint("j1", "fixed", "b", "c"), joint("j2", "fixed", "c", "b")),
            "a",
            "c",
            r"the joints above link 'c' form a loop",
        ),
        (robot(joint("j1", "revolute", "a", "b")), "a", "b", r"joint 'j1': a revolute joint needs"),
        (
            robot(joint("j1", "prismatic", "a", "b", '<limit lower="1" upper="0" velocity="1"/>')),
            "a",
            "b",
            r"joint 'j1': expected lower <= upper",
        ),
        (
            robot(joint("j1", "revolute", "a", "b", '<limit lower="0" upper="1" velocity="0"/>')),
            "a",
            "b",
            r"joint 'j1': expected a positive velocity",
        ),
        (
            robot(joint("j1", "revolute", "a", "b", LIMIT).replace('"0 0 1"', '"0 0 0"')),
            "a",
            "b",
            r"zero axis",
        ),
        (robot(joint("j1", "screw", "a", "b")), "a", "b", r"joint 'j1': unknown joint type"),
        (
            robot(
                joint("j1", "revolute", "a", "b", LIMIT),
                joint("j2", "revolute", "b", "c", LIMIT),
                links="a c",
            ),
            "a",
            "c",
            r"line 1: joint 'j1': its child link 'b' is not declared \(no <link name='b'>\)",
        ),
        (
            robot(joint("j1", "revolute", "arm", "b", LIMIT)),
            "a",
            "b",
            r"joint 'j1': its parent link 'arm' is not declared",
        ),
        (
            robot(axis("0 1")),
            "a",
            "b",
            r"joint 'j1': <axis> xyz: expected 3 finite numbers, got '0 1'",
        ),
        (robot(axis("x y z")), "a", "b", r"joint 'j1': <axis> xyz: expected 3 finite numbers"),
        (
            robot(joint("j1", "revolute", "a", "b", LIMIT + '<origin rpy="0 0 1 2"/>')),
            "a",
            "b",
            r"joint 'j1': <origin> rpy: expected 3 finite numbers, got '0 0 1 2'",
        ),
        (
            robot(joint("j1", "revolute", "a", "b", LIMIT + '<origin xyz="inf 0 0"/>')),
            "a",
            "b",
            r"joint 'j1': <origin> xyz: expected 3 finite numbers, got 'inf 0 0'",
        ),
        (
            robot(joint("j1", "revolute", "a", "b", '<limit lower="low" upper="1"/>')),
            "a",
            "b",
            r"joint 'j1': <limit> lower: expected a number, got 'low'",
        ),
        (
            robot(joint("j1", "revolute", "a", "b", LIMIT + '<dynamics damping="0,1"/>')),
            "a",
            "b",
            r"joint 'j1': <dynamics> damping: expected a finite number, got '0,1'",
        ),
        (
            robot(LINK_TO_M, body=link_m(visual('<mesh filename="m.stl" scale="1 2"/>'))),
            "a",
            "m",
            r"link 'm': <mesh> scale: expected 1 or 3 finite numbers, got '1 2'",
        ),
        (
            robot(
                LINK_TO_M,
                body=link_m(visual(MESH, '<material name="r"><color rgba="1 0 0"/></material>')),
            ),
            "a",
            "m",
            r"link 'm': <color> rgba: expected 4 finite numbers, got '1 0 0'",
        ),
        (
            robot(
                LINK_TO_M,
                body='<material name="red"><color rgba="1 0 0"/></material><link name="m"/>',
            ),
            "a",
            "m",
            r"material 'red': <color> rgba: expected 4 finite numbers, got '1 0 0'",
        ),
        (
            robot(
                LINK_TO_M,
                body=link_m("<collision><geometry><box size='1 1'/></geometry></collision>"),
            ),
            "a",
            "m",
            r"link 'm': <box> size: expected 3 finite numbers, got '1 1'",
        ),
        (
            robot(LINK_TO_M, body=link_m("<inertial><inertia ixx='heavy'/></inertial>")),
            "a",
            "m",
            r"link 'm': <inertia> ixx: expected a finite number, got 'heavy'",
        ),
        (
            robot(LINK_TO_M, body=link_m(visual("<mesh/>"))),
            "a",
            "m",
            r"link 'm': <mesh>: expected a filename, got none",
        ),
        (
            robot(LINK_TO_M, body=link_m("<visual><geometry><!-- none --></geometry></visual>")),
            "a",
            "m",
            r"link 'm': <geometry>: expected one box, cylinder, sphere or mesh, got none",
        ),
        (
            robot(LINK_TO_M, body=link_m("<visual><origin xyz='0 0 0'/></visual>")),
            "a",
            "m",
            r"link 'm': <visual>: expected a <geometry>, got none",
        ),
        (
            robot(LINK_TO_M, body="<link/>"),
            "a",
            "b",
            r"<link>: expected a name, got none",
        ),
        (
            robot('<joint name="j1" type="fixed"><parent link="a"/></joint>'),
            "a",
            "b",
            r"joint 'j1': expected a <child link=\"…\"/>, got none",
        ),
        (
            robot(LINK_TO_M, body="<link name='m'/><link name='m'/>"),
            "a",
            "m",
            r"link 'm': declared twice",
        ),
        ("<robot name='x'><link name='a'>", "a", "a", r"malformed XML"),
        ("<model name='x'/>", "a", "a", r"expected a <robot> document, got <model>"),
        (
            '<!DOCTYPE robot [<!ENTITY e "x">]><robot name="x"><link name="a"/></robot>',
            "a",
            "a",
            r"without a DOCTYPE",
        ),
    ],
)
def test_bad_documents_raise_a_urdf_error_naming_the_joint_or_link(
    text: str, base: str, tip: str, message: str
) -> None:
    with pytest.raises(UrdfError, match=message) as caught:
        chain_from_urdf_string(text, base=base, tip=tip, source="bad.urdf")
    assert str(caught.value).startswith("bad.urdf: ")


def test_mimic_joints_of_a_real_gripper_are_refused() -> None:
    talos = ROBOTS_FOLDER / "talos_data/robots/talos_full_v2.urdf"
    message = r"joint 'gripper_left_inner_double_joint': mimics joint 'gripper_left_joint'"
    with pytest.raises(UrdfError, match=message):
        SerialChain.from_urdf(
            talos, base="gripper_left_base_link", tip="gripper_left_inner_double_link"
        )


def test_unreadable_files_raise_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"cannot read the file"):
        SerialChain.from_urdf(tmp_path / "missing.urdf", base="a", tip="b")
    large = tmp_path / "large.urdf"
    large.write_bytes(b"<robot>" + b" " * MAX_FILE_BYTES + b"</robot>")
    with pytest.raises(ConfigError, match=r"more than the 1,048,576"):
        SerialChain.from_urdf(large, base="a", tip="b")


def test_visual_meshes_are_kept_as_resolved_references(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    package = tmp_path / "arm_description"
    (package / "urdf").mkdir(parents=True)
    (package / "meshes").mkdir()
    for name in ("base.stl", "upper.stl"):
        (package / "meshes" / name).write_text("solid empty\nendsolid empty\n")
    installed = tmp_path / "install" / "share" / "tools_description"
    installed.mkdir(parents=True)
    (installed / "flange.stl").write_text("solid empty\nendsolid empty\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "install"))
    base = visual('<mesh filename="package://arm_description/meshes/base.stl"/>')
    upper = visual(
        '<mesh filename="../meshes/upper.stl" scale="2 2 3"/>', '<material name="steel"/>'
    )
    box = visual('<box size="1 1 1"/>')
    flange = visual('<mesh filename="package://tools_description/flange.stl"/>')
    gone = visual(
        '<mesh filename="package://arm_description/meshes/gone.stl"/>',
        '<material name="red"><color rgba="1 0 0 0.5"/></material>',
    )
    document = f"""<robot name="visual">
      <material name="steel"><color rgba="0.5 0.5 0.6 1"/></material>
      <link name="world">{base}</link>
      <link name="upper">{upper}</link>
      <link name="lower">{box}</link>
      <link name="flange">{flange}{gone}</link>
      {joint("shoulder", "revolute", "world", "upper", LIMIT)}
      {joint("elbow", "revolute", "upper", "lower", LIMIT)}
      <joint name="mount" type="fixed"><parent link="lower"/><child link="flange"/>
        <origin xyz="0 0 0.3"/></joint>
    </robot>"""
    path = package / "urdf" / "arm.urdf"
    path.write_text(document)
    chain = SerialChain.from_urdf(path, base="world", tip="flange")
    # The box of "lower" is not a mesh: it is drawn as the view's own link.
    assert [(v.link, v.frame, v.found) for v in chain.visuals] == [
        ("world", -1, True),
        ("upper", 0, True),
        ("flange", 1, True),
        ("flange", 1, False),
    ]
    assert [Path(v.mesh) for v in chain.visuals[:3]] == [
        (package / "meshes" / "base.stl").resolve(),
        (package / "meshes" / "upper.stl").resolve(),
        (installed / "flange.stl").resolve(),
    ]
    assert chain.visuals[3].mesh == "package://arm_description/meshes/gone.stl"
    assert chain.visuals[1].scale == (2.0, 2.0, 3.0)
    assert chain.visuals[1].colour == (0.5, 0.5, 0.6, 1.0)
    assert chain.visuals[0].colour is None
    assert chain.visuals[3].colour == (1.0, 0.0, 0.0, 0.5)
    # The flange's mesh sits on the elbow's frame, past the fixed mount.
    mount = np.eye(4)
    mount[2, 3] = 0.3
    np.testing.assert_allclose(chain.visuals[2].origin, mount @ chain.visuals[0].origin)
    assert chain.with_limits(velocity_limits=[1.0, 1.0]).visuals == chain.visuals
