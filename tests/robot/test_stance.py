"""The standing start: an SRDF's reference configuration, placed on the ground."""

from pathlib import Path

import numpy as np
import pytest

from helpers import TALOS_URDF
from pyclik.errors import InvalidInputError, UrdfError
from pyclik.robot.stance import place_on_ground, reference_configuration
from pyclik.robot.tree import KinematicTree

TALOS_SRDF = TALOS_URDF.parents[1] / "srdf/talos.srdf"
SOLES = ("left_sole_link", "right_sole_link")


@pytest.fixture(scope="module")
def talos() -> KinematicTree:
    return KinematicTree.from_urdf(TALOS_URDF, floating_base=True)


def test_half_sitting_sets_the_srdf_joints_and_the_base(talos: KinematicTree) -> None:
    q = reference_configuration(talos, TALOS_SRDF)
    assert q[:7] == pytest.approx([0, 0, 1.01927, 0, 0, 0, 1])
    knee = 7 + talos.joint_index("leg_left_4_joint")
    assert q[knee] == 0.859395
    assert q[7 + talos.joint_index("arm_right_4_joint")] == -0.525366
    # The grippers are not in the state: they keep their neutral value.
    assert q[7 + talos.joint_index("gripper_left_joint")] == 0.0


def test_half_sitting_on_the_ground_stands_both_soles_at_zero(talos: KinematicTree) -> None:
    q = place_on_ground(talos, reference_configuration(talos, TALOS_SRDF), SOLES)
    standing = reference_configuration(talos, TALOS_SRDF)
    # Only the base's height moved.
    assert np.flatnonzero(q != standing).tolist() == [2]
    for sole in SOLES:
        pose = talos.frame_pose(q, sole)
        assert pose[2, 3] == pytest.approx(0.0, abs=1e-12)
        # Half-sitting leaves the ankles' roll at -0.001708 rad: each sole is that far
        # from flat, about the x axis.
        assert np.arccos(pose[2, 2]) == pytest.approx(0.001708, abs=1e-6)


def test_place_on_ground_puts_the_lowest_sole_at_the_height(talos: KinematicTree) -> None:
    q = reference_configuration(talos, TALOS_SRDF)
    q[7 + talos.joint_index("leg_right_4_joint")] += 0.4  # the right foot lifts
    placed = place_on_ground(talos, q, SOLES, height=0.25)
    heights = [talos.frame_pose(placed, sole)[2, 3] for sole in SOLES]
    assert min(heights) == pytest.approx(0.25, abs=1e-12)
    assert heights[1] > heights[0] + 0.01


def test_a_levelled_start_lays_both_soles_flat_where_they_stood(talos: KinematicTree) -> None:
    standing = reference_configuration(talos, TALOS_SRDF)
    q = place_on_ground(talos, standing, SOLES, level=True)
    tilted = place_on_ground(talos, standing, SOLES)
    np.testing.assert_allclose(q[:7], tilted[:7], rtol=0.0, atol=1e-12)
    for sole in SOLES:
        pose, before = talos.frame_pose(q, sole), talos.frame_pose(tilted, sole)
        np.testing.assert_allclose(pose[:3, 2], [0.0, 0.0, 1.0], rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(pose[:3, 3], before[:3, 3], rtol=0.0, atol=1e-12)
        # The yaw stays: the sole's x axis points where it did on the ground.
        np.testing.assert_allclose(pose[:2, 0], before[:2, 0], rtol=0.0, atol=1e-8)
    # Only the legs moved, each joint by about the tilt, 1.708 mrad.
    moved = [talos.joint_names[j] for j in np.flatnonzero(np.abs(q[7:] - standing[7:]) > 1e-9)]
    assert moved
    assert all(name.startswith("leg_") for name in moved)
    assert np.max(np.abs(q[7:] - standing[7:])) < 2e-3


def test_a_frame_the_joints_cannot_turn_is_refused_level(talos: KinematicTree) -> None:
    q = reference_configuration(talos, TALOS_SRDF)
    q[3:7] = [np.sin(0.05), 0.0, 0.0, np.cos(0.05)]  # the base rolled by 0.1 rad
    with pytest.raises(InvalidInputError, match=r"cannot lay the soles \['base_link'\] flat"):
        place_on_ground(talos, q, ["base_link"], level=True)


def test_a_fixed_base_cannot_be_placed_on_the_ground() -> None:
    fixed = KinematicTree.from_urdf(TALOS_URDF)
    with pytest.raises(InvalidInputError, match="fixed base"):
        place_on_ground(fixed, fixed.neutral(), SOLES)


def test_a_fixed_tree_takes_the_joints_and_ignores_the_base_pose() -> None:
    fixed = KinematicTree.from_urdf(TALOS_URDF)
    q = reference_configuration(fixed, TALOS_SRDF)
    assert q.shape == (fixed.joint_count,)
    assert q[fixed.joint_index("leg_left_4_joint")] == 0.859395


def srdf(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "robot.srdf"
    path.write_text(f'<robot name="r">\n{body}\n</robot>\n')
    return path


@pytest.mark.parametrize(
    ("body", "error", "words"),
    [
        ('<group_state name="other" group="all"/>', InvalidInputError, "states: other"),
        (
            '<group_state name="half_sitting" group="all">\n<joint name="wing" value="1"/>'
            "\n</group_state>",
            InvalidInputError,
            "robot.srdf:3: joint 'wing'",
        ),
        (
            '<group_state name="half_sitting" group="all">\n'
            '<joint name="leg_left_1_joint" value="a"/></group_state>',
            UrdfError,
            "robot.srdf:3: joint 'leg_left_1_joint'",
        ),
        ("<group_state", UrdfError, "malformed XML"),
    ],
)
def test_a_bad_srdf_is_a_one_line_error_naming_the_file(
    talos: KinematicTree, tmp_path: Path, body: str, error: type[Exception], words: str
) -> None:
    with pytest.raises(error) as caught:
        reference_configuration(talos, srdf(tmp_path, body))
    message = str(caught.value)
    assert "robot.srdf" in message
    assert words in message
    assert "\n" not in message


def test_a_missing_srdf_is_a_urdf_error(talos: KinematicTree, tmp_path: Path) -> None:
    with pytest.raises(UrdfError, match=r"missing\.srdf: cannot read"):
        reference_configuration(talos, tmp_path / "missing.srdf")
