"""Tests of pyclik.robot.chain and the paper's humanoid: DH conversion, FK at q = 0, checks."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pytest

from helpers import random_rigid
from pyclik.errors import InvalidInputError
from pyclik.paper.humanoid import (
    HumanoidDimensions,
    humanoid_arm,
    humanoid_arm_dh,
    humanoid_upper_body,
)
from pyclik.robot.chain import DHRow, LinkVisual, SerialChain
from pyclik.robot.kinematics import forward_kinematics
from pyclik.typing import FloatArray

PAPER_P_I = np.array([0.386, -0.325, -0.244])
PAPER_R_I = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


# Hand-written homogeneous transforms, independent of pyclik.robot.chain's helpers.
def hrot_x(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], dtype=float)


def hrot_z(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)


def htrans(x: float, y: float, z: float) -> FloatArray:
    return np.array([[1, 0, 0, x], [0, 1, 0, y], [0, 0, 1, z], [0, 0, 0, 1]], dtype=float)


def standard_dh_fk(
    rows: Sequence[DHRow], q: FloatArray, base: FloatArray, tool: FloatArray
) -> FloatArray:
    """FK as the product of A_i = RotZ(θ_i) TransZ(d_i) TransX(a_i) RotX(α_i)."""
    transform = base.copy()
    for row, qi in zip(rows, q, strict=True):
        theta = qi + row.theta_offset
        transform = (
            transform
            @ hrot_z(theta)
            @ htrans(0, 0, row.d)
            @ htrans(row.a, 0, 0)
            @ hrot_x(row.alpha)
        )
    result: FloatArray = transform @ tool
    return result


def modified_dh_fk(
    rows: Sequence[DHRow], q: FloatArray, base: FloatArray, tool: FloatArray
) -> FloatArray:
    """FK as the product of T_i = RotX(α_{i-1}) TransX(a_{i-1}) RotZ(θ_i) TransZ(d_i)."""
    transform = base.copy()
    for row, qi in zip(rows, q, strict=True):
        theta = qi + row.theta_offset
        transform = (
            transform
            @ hrot_x(row.alpha)
            @ htrans(row.a, 0, 0)
            @ hrot_z(theta)
            @ htrans(0, 0, row.d)
        )
    result: FloatArray = transform @ tool
    return result


def random_rows(rng: np.random.Generator, n: int) -> list[DHRow]:
    return [
        DHRow(
            a=float(rng.uniform(-0.5, 0.5)),
            alpha=float(rng.uniform(-math.pi, math.pi)),
            d=float(rng.uniform(-0.5, 0.5)),
            theta_offset=float(rng.uniform(-math.pi, math.pi)),
        )
        for _ in range(n)
    ]


def pose_matrix(chain: SerialChain, q: FloatArray) -> FloatArray:
    return forward_kinematics(chain, q).matrix


# --- the paper's arm ----------------------------------------------------------------------


def test_right_arm_at_zero_is_paper_initial_pose() -> None:
    pose = forward_kinematics(humanoid_arm("right"), np.zeros(7))
    np.testing.assert_allclose(pose.position, PAPER_P_I, atol=1e-12)
    np.testing.assert_allclose(pose.rotation, PAPER_R_I, atol=1e-12)


def test_left_arm_at_zero_is_mirrored_initial_pose() -> None:
    pose = forward_kinematics(humanoid_arm("left"), np.zeros(7))
    np.testing.assert_allclose(pose.position, [0.386, 0.325, -0.244], atol=1e-12)
    np.testing.assert_allclose(pose.rotation, PAPER_R_I, atol=1e-12)


def test_right_arm_position_at_zero_follows_link_lengths() -> None:
    dims = HumanoidDimensions(l1=0.3, l2=0.2, l3=0.25, l4=0.1)
    pose = forward_kinematics(humanoid_arm("right", dims), np.zeros(7))
    np.testing.assert_allclose(pose.position, [0.25 + 0.1, -0.3, -0.2], atol=1e-12)


def test_humanoid_matches_table_one_by_hand() -> None:
    rng = np.random.default_rng(1)
    dims = HumanoidDimensions()
    for side, sign in (("right", 1.0), ("left", -1.0)):
        chain = humanoid_arm(side)  # type: ignore[arg-type]
        h = math.pi / 2
        rows = [
            DHRow(0.0, h, sign * dims.l1, h),
            DHRow(0.0, h, 0.0, -h),
            DHRow(0.0, h, dims.l2, h),
            DHRow(0.0, -h, 0.0, -h),
            DHRow(0.0, -h, dims.l3, 0.0),
            DHRow(0.0, h, 0.0, 0.0),
            DHRow(0.0, -h, dims.l4, 0.0),
        ]
        for _ in range(5):
            q = rng.uniform(-math.pi, math.pi, size=7)
            expected = modified_dh_fk(rows, q, np.eye(4), np.eye(4))
            np.testing.assert_allclose(pose_matrix(chain, q), expected, atol=1e-12)


def test_upper_body_arms_and_joint_names() -> None:
    body = humanoid_upper_body()
    assert body.arm("right").joint_names == tuple(f"joint{i}" for i in range(1, 8))
    assert body.arm("left").joint_names == tuple(f"joint{i}" for i in range(8, 15))
    assert body.right.dof == 7
    np.testing.assert_array_equal(body.right.lower, np.full(7, -np.inf))
    np.testing.assert_array_equal(body.right.upper, np.full(7, np.inf))


# --- DH conventions -----------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize(
    ("convention", "hand_fk"), [("standard", standard_dh_fk), ("modified", modified_dh_fk)]
)
def test_dh_matches_hand_product(
    seed: int, convention: str, hand_fk: Callable[..., FloatArray]
) -> None:
    rng = np.random.default_rng(seed)
    rows = random_rows(rng, 6)
    base, tool = random_rigid(rng), random_rigid(rng)
    plain = SerialChain.from_dh("chain", rows, convention=convention)
    placed = SerialChain.from_dh("chain", rows, base=base, tool=tool, convention=convention)
    for _ in range(5):
        q = rng.uniform(-math.pi, math.pi, size=6)
        np.testing.assert_allclose(
            pose_matrix(plain, q), hand_fk(rows, q, np.eye(4), np.eye(4)), atol=1e-12
        )
        np.testing.assert_allclose(pose_matrix(placed, q), hand_fk(rows, q, base, tool), atol=1e-12)


def modified_to_standard(rows: Sequence[DHRow]) -> tuple[list[DHRow], FloatArray]:
    """Rewrite a modified-DH table as a standard-DH one plus a base transform.

    X_{i-1} Z_i products regroup as X_0 · (Z_1 X_1) (Z_2 X_2) … (Z_n · identity), with
    X = RotX(α) TransX(a) and Z = RotZ(θ) TransZ(d).
    """
    base = hrot_x(rows[0].alpha) @ htrans(rows[0].a, 0, 0)
    standard = [
        DHRow(
            a=rows[i + 1].a if i + 1 < len(rows) else 0.0,
            alpha=rows[i + 1].alpha if i + 1 < len(rows) else 0.0,
            d=rows[i].d,
            theta_offset=rows[i].theta_offset,
        )
        for i in range(len(rows))
    ]
    return standard, base


@pytest.mark.parametrize("side", ["right", "left"])
def test_humanoid_arm_written_in_standard_dh_gives_same_fk(side: str) -> None:
    rows = humanoid_arm_dh(side)  # type: ignore[arg-type]
    standard_rows, base = modified_to_standard(rows)
    modified = SerialChain.from_dh("mdh", rows)
    standard = SerialChain.from_dh("std", standard_rows, base=base, convention="standard")
    rng = np.random.default_rng(20)
    for _ in range(8):
        q = rng.uniform(-math.pi, math.pi, size=7)
        np.testing.assert_allclose(pose_matrix(standard, q), pose_matrix(modified, q), atol=1e-12)


def test_random_chain_written_both_ways_gives_same_fk() -> None:
    rng = np.random.default_rng(21)
    rows = random_rows(rng, 6)
    standard_rows, base = modified_to_standard(rows)
    tool = random_rigid(rng)
    modified = SerialChain.from_dh("mdh", rows, tool=tool)
    standard = SerialChain.from_dh(
        "std", standard_rows, base=base, tool=tool, convention="standard"
    )
    for _ in range(8):
        q = rng.uniform(-math.pi, math.pi, size=6)
        np.testing.assert_allclose(pose_matrix(standard, q), pose_matrix(modified, q), atol=1e-12)


def test_from_placements_with_general_axes_matches_hand_product() -> None:
    rng = np.random.default_rng(22)
    placements = [random_rigid(rng) for _ in range(4)]
    axes = rng.normal(size=(4, 3)) * 3.0  # not unit: the constructor normalises them
    tool = random_rigid(rng)
    chain = SerialChain.from_placements("general", placements, axes, tool)
    np.testing.assert_allclose(np.linalg.norm(chain.axes, axis=1), 1.0, atol=1e-15)
    q = rng.uniform(-math.pi, math.pi, size=4)
    expected = np.eye(4)
    for placement, axis, angle in zip(placements, axes, q, strict=True):
        u = axis / np.linalg.norm(axis)
        k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        rotation = np.eye(4)
        rotation[:3, :3] = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)
        expected = expected @ placement @ rotation
    np.testing.assert_allclose(pose_matrix(chain, q), expected @ tool, atol=1e-12)


# --- input checks -------------------------------------------------------------------------


def test_wrong_q_length_raises_naming_q() -> None:
    chain = humanoid_arm("right")
    with pytest.raises(InvalidInputError, match=r"q \(joint positions.*\(7,\).*\(6,\)"):
        forward_kinematics(chain, np.zeros(6))


def test_nan_in_q_raises_naming_q() -> None:
    chain = humanoid_arm("right")
    q = np.zeros(7)
    q[2] = np.nan
    with pytest.raises(InvalidInputError, match=r"q \(joint positions.*nan"):
        forward_kinematics(chain, q)


def test_non_numeric_q_raises() -> None:
    with pytest.raises(InvalidInputError, match="q"):
        forward_kinematics(humanoid_arm("right"), ["a"] * 7)


def test_lower_above_upper_raises() -> None:
    lower = np.full(7, -1.0)
    upper = np.full(7, 1.0)
    lower[2], upper[2] = 0.5, 0.25
    with pytest.raises(InvalidInputError, match=r"lower <= upper.*joint3.*0\.5.*0\.25"):
        humanoid_arm("right").with_limits(lower=lower, upper=upper)


def test_nan_limit_raises() -> None:
    lower = np.full(7, -1.0)
    lower[0] = np.nan
    with pytest.raises(InvalidInputError, match="lower"):
        humanoid_arm("right").with_limits(lower=lower)


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_non_positive_velocity_limit_raises(bad: float) -> None:
    limits = np.full(7, 2.0)
    limits[4] = bad
    with pytest.raises(InvalidInputError, match="velocity_limits"):
        humanoid_arm("right").with_limits(velocity_limits=limits)


def test_zero_axis_raises() -> None:
    axes = np.tile([0.0, 0.0, 1.0], (3, 1))
    axes[1] = 0.0
    with pytest.raises(InvalidInputError, match=r"axes.*joint 2"):
        SerialChain.from_placements("c", [np.eye(4)] * 3, axes)


@pytest.mark.parametrize(
    "placement",
    [
        np.diag([2.0, 1.0, 1.0, 1.0]),  # scaled
        np.array([[1, 0.1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float),
        np.diag([1.0, 1.0, -1.0, 1.0]),  # reflection
        np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0.1, 0, 0, 1]], dtype=float),
    ],
)
def test_non_rigid_placement_raises(placement: FloatArray) -> None:
    with pytest.raises(InvalidInputError, match=r"placements\[1\].*rigid"):
        SerialChain.from_placements("c", [np.eye(4), placement], np.tile([0, 0, 1.0], (2, 1)))


def test_non_rigid_tool_raises() -> None:
    with pytest.raises(InvalidInputError, match="tool"):
        SerialChain.from_placements(
            "c", [np.eye(4)], [[0, 0, 1.0]], tool=np.diag([1.0, 3.0, 1.0, 1.0])
        )


def test_duplicate_joint_names_raise() -> None:
    with pytest.raises(InvalidInputError, match=r"joint_names.*distinct"):
        SerialChain.from_dh("c", [DHRow(0.0, 0.0, 0.1)] * 3, joint_names=["a", "b", "a"])


def test_wrong_number_of_joint_names_raises() -> None:
    with pytest.raises(InvalidInputError, match="joint_names"):
        SerialChain.from_dh("c", [DHRow(0.0, 0.0, 0.1)] * 3, joint_names=["a", "b"])


def test_default_dh_convention_is_modified() -> None:
    rows = random_rows(np.random.default_rng(23), 5)
    q = np.random.default_rng(24).uniform(-math.pi, math.pi, size=5)
    chain = SerialChain.from_dh("c", rows)
    np.testing.assert_allclose(
        pose_matrix(chain, q), modified_dh_fk(rows, q, np.eye(4), np.eye(4)), atol=1e-12
    )


def test_unknown_dh_convention_raises() -> None:
    with pytest.raises(InvalidInputError, match=r"convention.*modified, standard.*'craig'"):
        SerialChain.from_dh("c", [DHRow(0.0, 0.0, 0.1)], convention="craig")


def test_empty_dh_table_raises() -> None:
    with pytest.raises(InvalidInputError, match="DH"):
        SerialChain.from_dh("c", [], convention="standard")


def test_non_finite_dh_row_raises() -> None:
    with pytest.raises(InvalidInputError, match="row 2"):
        SerialChain.from_dh("c", [DHRow(0.0, 0.0, 0.1), DHRow(math.nan, 0.0, 0.1)])


def test_bad_side_raises() -> None:
    side: Any = "middle"
    with pytest.raises(InvalidInputError, match=r"side.*right, left.*'middle'"):
        humanoid_arm(side)


@pytest.mark.parametrize("field", ["l1", "l2", "l3", "l4"])
@pytest.mark.parametrize("value", [0.0, -0.1, math.nan])
def test_humanoid_dimensions_reject_non_positive_lengths(field: str, value: float) -> None:
    with pytest.raises(InvalidInputError, match=f"HumanoidDimensions.{field}"):
        HumanoidDimensions(**{field: value})


@pytest.mark.parametrize(
    "attribute", ["placements", "axes", "tool", "lower", "upper", "velocity_limits"]
)
def test_chain_arrays_are_read_only(attribute: str) -> None:
    chain = humanoid_arm("right")
    array = getattr(chain, attribute)
    with pytest.raises(ValueError, match="read-only"):
        array[...] = 0.0


def test_chain_does_not_alias_caller_arrays() -> None:
    placements = np.stack([np.eye(4), np.eye(4)])
    lower = np.array([-1.0, -1.0])
    chain = SerialChain.from_placements("c", placements, np.tile([0, 0, 1.0], (2, 1)), lower=lower)
    placements[0, 0, 3] = 5.0
    lower[0] = -7.0
    assert chain.placements[0, 0, 3] == 0.0
    assert chain.lower[0] == -1.0


def test_with_limits_keeps_kinematics_and_replaces_limits() -> None:
    chain = humanoid_arm("right")
    upper = np.full(7, np.inf)
    upper[0] = 0.05
    limited = chain.with_limits(lower=np.zeros(7), upper=upper)
    np.testing.assert_array_equal(limited.lower, np.zeros(7))
    assert limited.upper[0] == 0.05
    q = np.random.default_rng(3).uniform(-1, 1, size=7)
    np.testing.assert_array_equal(pose_matrix(limited, q), pose_matrix(chain, q))


@pytest.mark.parametrize("side", ["right", "left"])
def test_reach_bounds_the_tool_distance_and_is_tight_for_the_humanoid(side: str) -> None:
    arm = humanoid_arm(side)  # type: ignore[arg-type]
    dims = HumanoidDimensions()
    assert arm.reach == pytest.approx(dims.l2 + dims.l3 + dims.l4)
    rng = np.random.default_rng(11)
    distances = [
        np.linalg.norm(forward_kinematics(arm, q).position - arm.first_joint_position)
        for q in rng.uniform(-np.pi, np.pi, (200, 7))
    ]
    assert max(distances) <= arm.reach + 1e-12
    # θ4 = q4 − π/2 = −π: the elbow is straight and the arm fully stretched (+π/2 folds it).
    stretched = np.zeros(7)
    stretched[3] = -np.pi / 2
    reached = np.linalg.norm(forward_kinematics(arm, stretched).position - arm.first_joint_position)
    assert reached == pytest.approx(arm.reach, abs=1e-12)


def test_random_configurations_fill_the_limits_and_turn_unlimited_joints_fully() -> None:
    chain = SerialChain.from_placements(
        "mixed",
        np.tile(np.eye(4), (3, 1, 1)),
        np.eye(3),
        lower=[-0.5, -np.inf, 0.1],
        upper=[0.25, np.inf, 0.3],
        joint_kinds=["revolute", "revolute", "prismatic"],
    )
    samples = chain.random_configurations(4000, np.random.default_rng(0))
    assert samples.shape == (4000, 3)
    np.testing.assert_allclose(samples.min(axis=0), [-0.5, -np.pi, 0.1], atol=2e-3)
    np.testing.assert_allclose(samples.max(axis=0), [0.25, np.pi, 0.3], atol=2e-3)
    again = chain.random_configurations(4000, np.random.default_rng(0))
    np.testing.assert_array_equal(samples, again)
    sliding = chain.with_limits(upper=[0.25, np.inf, np.inf])
    with pytest.raises(InvalidInputError, match=r"prismatic joint joint3"):
        sliding.random_configurations(1, np.random.default_rng(0))


def test_joint_kinds_are_checked_and_kept() -> None:
    with pytest.raises(InvalidInputError, match=r"mixed.joint_kinds: expected 2 of revolute"):
        SerialChain.from_placements(
            "mixed", np.tile(np.eye(4), (2, 1, 1)), np.eye(3)[:2], joint_kinds=["revolute", "screw"]
        )
    chain = SerialChain.from_placements(
        "mixed", np.tile(np.eye(4), (2, 1, 1)), np.eye(3)[:2], joint_kinds=["prismatic", "revolute"]
    )
    assert chain.with_limits(lower=[-1.0, -1.0]).joint_kinds == ("prismatic", "revolute")
    np.testing.assert_array_equal(chain.kernel_axes[:, 3], [1.0, 0.0])
    assert not chain.kernel_axes.flags.writeable


def test_a_visual_must_sit_on_a_frame_of_the_chain() -> None:
    def on(frame: int) -> LinkVisual:
        return LinkVisual(link="hand", frame=frame, origin=np.eye(4), mesh="hand.stl", found=False)

    placements, axes = [np.eye(4), np.eye(4)], [[0.0, 0.0, 1.0]] * 2
    chain = SerialChain.from_placements("arm", placements, axes, visuals=[on(-1), on(1)])
    assert [v.frame for v in chain.visuals] == [-1, 1]
    with pytest.raises(
        InvalidInputError, match=r"mesh of link 'hand'.*-1 \(the base\) to 1, got 2"
    ):
        SerialChain.from_placements("arm", placements, axes, visuals=[on(2)])
