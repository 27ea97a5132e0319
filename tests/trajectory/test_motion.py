import re
from pathlib import Path

import numpy as np
import pytest

from pyclik import humanoid_arm
from pyclik.errors import ConfigError, UnreachableError
from pyclik.geometry.rotations import geodesic_angle
from pyclik.paper import R_INITIAL, ellipse_trajectory, motion_path_defaults
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import Pose, forward_kinematics
from pyclik.trajectory.motion import (
    MotionTrajectory,
    check_reachable,
    load_motion,
    rotation_from_rpy,
)
from pyclik.trajectory.paths import PolylinePath

PAPER = motion_path_defaults()
EXAMPLES = Path(__file__).parents[2] / "examples" / "motions"


def q0_pose(side: str) -> Pose:
    return forward_kinematics(humanoid_arm("left" if side == "left" else "right"), np.zeros(7))


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "motion.yaml"
    path.write_text(text)
    return path


def test_paper_example_is_the_papers_ellipse() -> None:
    motion = load_motion(EXAMPLES / "paper_ellipse.yaml")
    assert list(motion.arms) == ["right"]
    trajectory = motion.arms["right"].build()
    paper = ellipse_trajectory()
    assert trajectory.duration == paper.duration == 10.0
    for t in np.linspace(-1.0, 11.0, 49):
        mine, theirs = trajectory.sample(float(t)), paper.sample(float(t))
        assert mine.time == t
        np.testing.assert_allclose(mine.position, theirs.position, atol=1e-15)
        np.testing.assert_allclose(mine.rotation, theirs.rotation, atol=1e-15)
        np.testing.assert_allclose(mine.twist, theirs.twist, atol=1e-15)


def test_dual_arm_example_is_continuous() -> None:
    motion = load_motion(EXAMPLES / "dual_arm.yaml")
    assert set(motion.arms) == {"right", "left"}
    # The right arm's circle ends where it started, 4 cm forward; the left arm goes home.
    ends = {"right": [0.346, -0.325, -0.244], "left": [0.386, 0.325, -0.244]}
    for side, arm in motion.arms.items():
        assert arm.start is None
        home = q0_pose(side)
        trajectory = arm.build(home)
        assert trajectory.duration == 8.0
        times = np.arange(0.0, 8.0 + 1e-9, 1e-3)
        positions = np.array([trajectory.sample(float(t)).position for t in times])
        assert np.max(np.linalg.norm(np.diff(positions, axis=0), axis=1)) < 1e-4
        np.testing.assert_allclose(positions[0], home.position, atol=1e-12)
        np.testing.assert_allclose(positions[-1], ends[side], atol=1e-12)
        # Quintic timing: at rest at every join.
        for t in (0.0, 3.0, 8.0):
            np.testing.assert_allclose(trajectory.sample(t).twist, 0.0, atol=1e-12)
        np.testing.assert_allclose(trajectory.sample(3.0).position[0], 0.346, atol=1e-12)


def test_start_current_needs_a_measured_pose() -> None:
    arm = load_motion(EXAMPLES / "dual_arm.yaml").arms["right"]
    with pytest.raises(ConfigError, match="current"):
        arm.build()


def test_line_segments_join_and_rotate_along_the_geodesic(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "right:\n"
        "  start: {position: [0.3, -0.3, -0.2], rpy: [0, pi/2, 0]}\n"
        "  segments:\n"
        "    - {path: line, goal: {position: [0.3, -0.2, -0.2], rpy: [0, pi/2, 0.2]}, "
        "duration: 2}\n"
        "    - {path: line, goal: {position: [0.3, -0.2, -0.1]}, duration: 1, timing: quintic}\n",
    )
    trajectory = load_motion(path).arms["right"].build()
    assert trajectory.duration == 3.0
    np.testing.assert_allclose(trajectory.sample(1.0).position, [0.3, -0.25, -0.2], atol=1e-15)
    np.testing.assert_allclose(trajectory.sample(2.0).position, [0.3, -0.2, -0.2], atol=1e-15)
    np.testing.assert_allclose(trajectory.sample(1.0).twist[:3], [0.0, 0.05, 0.0], atol=1e-15)
    # The second segment keeps the first one's goal rotation: rpy yaw 0.2 about z.
    expected = rotation_from_rpy(0.0, np.pi / 2, 0.2)
    assert geodesic_angle(trajectory.sample(2.5).rotation, expected) < 1e-12
    assert geodesic_angle(trajectory.sample(1.0).rotation, rotation_from_rpy(0, np.pi / 2, 0.1)) < (
        1e-12
    )


def test_rpy_is_urdf_fixed_axis_xyz() -> None:
    np.testing.assert_allclose(rotation_from_rpy(0.0, np.pi / 2, 0.0), R_INITIAL, atol=1e-15)
    roll, pitch, yaw = 0.3, -0.4, 1.1
    rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    ry = np.array(
        [[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0], [-np.sin(pitch), 0, np.cos(pitch)]]
    )
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    np.testing.assert_allclose(rotation_from_rpy(roll, pitch, yaw), rz @ ry @ rx, atol=1e-15)


def test_circle_goes_through_its_start(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "left:\n  start: current\n  segments:\n    - {path: circle, radius: 0.02, duration: 4}\n",
    )
    home = q0_pose("left")
    trajectory = load_motion(path, defaults=PAPER).arms["left"].build(home)
    # The paper's left arm has the first axis -y (mirrored): the centre lies 2 cm towards +y.
    centre = home.position + np.array([0.0, 0.02, 0.0])
    for t in np.linspace(0.0, 4.0, 17):
        distance = np.linalg.norm(trajectory.sample(float(t)).position - centre)
        assert distance == pytest.approx(0.02, abs=1e-15)


def test_polyline_is_parameterised_by_arc_length() -> None:
    path = PolylinePath(np.array([[0.0, 0, 0], [0.3, 0, 0], [0.3, 0.1, 0]]))
    assert path.length == pytest.approx(0.4)
    np.testing.assert_allclose(path.position(0.5), [0.2, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(path.position(0.875), [0.3, 0.05, 0.0], atol=1e-15)
    np.testing.assert_allclose(path.tangent(0.1), [0.4, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(path.tangent(0.9), [0.0, 0.4, 0.0], atol=1e-15)
    np.testing.assert_allclose(path.position(1.0), [0.3, 0.1, 0.0], atol=1e-15)
    s, h = 0.3, 1e-7
    np.testing.assert_allclose(
        (path.position(s + h) - path.position(s - h)) / (2 * h), path.tangent(s), atol=1e-7
    )


def test_waypoints_end_at_the_last_point_by_default(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "right:\n  start: current\n  segments:\n"
        "    - path: waypoints\n      points: [[0.38, -0.3, -0.24], [0.37, -0.3, -0.2]]\n"
        "      duration: 2\n",
    )
    trajectory = load_motion(path).arms["right"].build(q0_pose("right"))
    np.testing.assert_allclose(trajectory.sample(2.0).position, [0.37, -0.3, -0.2], atol=1e-15)


def test_sample_outside_is_held_and_joins_belong_to_the_later_segment() -> None:
    paper, second = ellipse_trajectory(duration=2.0), ellipse_trajectory(duration=3.0)
    trajectory = MotionTrajectory((paper, second))
    assert trajectory.duration == 5.0
    np.testing.assert_allclose(trajectory.sample(2.0).twist, second.sample(0.0).twist)
    np.testing.assert_allclose(trajectory.sample(1.999).twist, paper.sample(1.999).twist)
    np.testing.assert_allclose(trajectory.sample(99.0).position, paper.sample(0.0).position)
    assert trajectory.sample(-1.0).time == -1.0


def test_unreachable_motion_is_refused(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "right:\n  start: current\n  segments:\n"
        "    - {path: line, goal: {position: [1.5, -0.3, -0.2]}, duration: 2}\n",
    )
    trajectory = load_motion(path).arms["right"].build(q0_pose("right"))
    with pytest.raises(UnreachableError, match=r"beyond its reach"):
        check_reachable(humanoid_arm("right"), trajectory, 100.0)
    check_reachable(humanoid_arm("right"), MotionTrajectory((ellipse_trajectory(),)), 100.0)


@pytest.mark.parametrize(
    "segment",
    [
        "{path: line, goal: {position: [1.0, -0.3, -0.2]}, timing: quintic, duration: 4}",
        "{path: waypoints, points: [[0.4, -0.3, -0.2], [1.0, -0.3, -0.2]], duration: 4}",
        "{path: circle, radius: 0.4, first_axis: [-1, 0, 0], duration: 4}",
    ],
)
def test_reach_check_names_the_first_time_out_of_reach_like_the_cycles(
    tmp_path: Path, segment: str
) -> None:
    first_line = "{path: line, goal: {position: [0.386, -0.3, -0.244]}, duration: 1}"
    text = f"right:\n  start: current\n  segments:\n    - {first_line}\n    - {segment}\n"
    trajectory = load_motion(write(tmp_path, text)).arms["right"].build(q0_pose("right"))
    arm = humanoid_arm("right")
    # What the control cycles would meet: every sample at 100 Hz, one at a time.
    times = np.arange(0, 501) / 100.0
    distances = [
        np.linalg.norm(trajectory.sample(float(t)).position - arm.first_joint_position)
        for t in times
    ]
    first = float(times[np.argmax(np.array(distances) > arm.reach + 1e-9)])
    found = re.search(r"at t = ([\d.]+) s", _refusal(arm, trajectory))
    assert found is not None
    assert float(found.group(1)) == pytest.approx(first, abs=0.02)


def _refusal(arm: SerialChain, trajectory: MotionTrajectory) -> str:
    with pytest.raises(UnreachableError, match=r"beyond its reach of 0\.\d{4} m") as refused:
        check_reachable(arm, trajectory, 100.0)
    return str(refused.value)


BAD_FILES = [
    (
        "right:\n  start: current\n  segments:\n    - path: spline\n      duration: 2\n",
        r"motion.yaml: line 4: right.segments\[0\].path: expected one of line, ellipse, circle, "
        r"waypoints; got 'spline'",
    ),
    (
        "right:\n  start: current\n  segments:\n    - path: line\n"
        "      goal: {position: [0.3, 0, 0]}\n      duration: 2\n      duraton: 3\n",
        r"line 4: right.segments\[0\]: unknown key\(s\) duraton; expected some of duration",
    ),
    (
        "right:\n  start: current\n  segments:\n    - path: line\n      duration: 2\n"
        "      duration: 3\n",
        r"line 6, column 7: malformed YAML \(duplicate key 'duration'\)",
    ),
    (
        "right:\n  start: {position: [0.386, -0.3, -0.244], rpy: [0, 1.57, 0]}\n  segments:\n"
        "    - {path: ellipse, duration: 2}\n",
        r"line 4: right.segments\[0\].center: expected the ellipse to start at the segment's "
        r"start \[0.386, -0.3, -0.244\] m .* 0.0250 m away",
    ),
    ("left:\n  start: here\n  segments: []\n", r"line 2: left.start: expected 'current' or"),
    (
        "left:\n  start: current\n  segments: []\n",
        r"line 3: left.segments: expected a non-empty list, got \[\]",
    ),
    (
        "right:\n  start: current\n  segments:\n    - path: line\n"
        "      goal: {position: [0.3, 0]}\n      duration: 1\n",
        r"line 5: right.segments\[0\].goal.position: expected a list of 3 numbers, got \[0.3, 0\]",
    ),
    (
        "right:\n  start: current\n  segments:\n    - {path: line, duration: 1}\n",
        r"right.segments\[0\].goal.position: expected a list of 3 numbers, got None",
    ),
    (
        "right:\n  start: current\n  segments:\n    - path: line\n"
        "      goal: {position: [0.3, 0, 0]}\n      duration: -1\n",
        r"line 6: right.segments\[0\].duration: duration \[s\]: expected a positive number",
    ),
    (
        "right:\n  start: current\n  segments:\n    - path: line\n"
        "      goal: {position: [0.3, 0, 0], rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}\n"
        "      duration: 1\n",
        r"line 5: right.segments\[0\].goal.rotation: rotation: expected a rotation matrix",
    ),
    (
        "right:\n  start: current\n  segments:\n    - path: ellipse\n"
        "      goal: {position: [0.3, 0, 0]}\n      duration: 1\n",
        r"goal.position: expected no position: an ellipse ends where it starts",
    ),
    (
        "right:\n  start: {position: [0.3, 0, 0]}\n  segments:\n"
        "    - {path: line, goal: {position: [0.3, 0, 0]}, duration: 1}\n",
        r"line 2: right.start: expected a rotation \(3×3 matrix\) or rpy \[rad\]",
    ),
    (
        "right:\n  start: {position: [0.3, 0, 0], rpy: [0, 0, 0], rotation: [[1, 0, 0]]}\n"
        "  segments:\n    - {path: line, goal: {position: [0.3, 0, 0]}, duration: 1}\n",
        r"right.start: expected either rotation or rpy, got both",
    ),
    (
        "right:\n  start: {position: [0.38, -0.3, -0.24], rpy: [0, pi/2, 0]}\n  segments:\n"
        "    - path: waypoints\n      points: [[0.38, -0.3, -0.24]]\n      duration: 1\n",
        r"line 5: right.segments\[0\].points: points: expected at least two points, no two "
        r"consecutive ones equal",
    ),
    ("up: 1\n", r"line 1: \(top level\): unknown key\(s\) up; expected some of description, left"),
    ("description: nothing\n", r"expected at least one arm \(right, left\), got none"),
    ("right: [1, 2]\n", r"line 1: right: expected a mapping, got list"),
    ("right:\n  start: current\n  segments: [\n", r"motion.yaml: line 4, column 1: malformed YAML"),
]


@pytest.mark.parametrize(("text", "message"), BAD_FILES)
def test_malformed_files_name_file_line_key_and_expectation(
    tmp_path: Path, text: str, message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        load_motion(write(tmp_path, text), arms=("right", "left"), defaults=PAPER)


def test_arms_are_the_files_keys_unless_named(tmp_path: Path) -> None:
    text = (
        "gripper_arm:\n  start: current\n  segments:\n"
        "    - {path: circle, radius: 0.02, duration: 4}\n"
    )
    motion = load_motion(write(tmp_path, text))
    assert list(motion.arms) == ["gripper_arm"]
    start = q0_pose("right")
    trajectory = motion.arms["gripper_arm"].build(start)
    # Without the paper's defaults a circle lies in the y-z plane, first axis +y.
    centre = start.position - np.array([0.0, 0.02, 0.0])
    assert np.linalg.norm(trajectory.sample(1.0).position - centre) == pytest.approx(0.02)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) gripper_arm; expected some of"):
        load_motion(write(tmp_path, text), arms=("right", "left"))


def test_ellipse_without_defaults_needs_its_centre_and_semi_axes(tmp_path: Path) -> None:
    text = "right:\n  start: current\n  segments:\n    - {path: ellipse, duration: 2}\n"
    arm = load_motion(write(tmp_path, text)).arms["right"]
    with pytest.raises(
        ConfigError,
        match=r"line 4: right.segments\[0\]: expected semi_axes and center \[m\]: this arm has no "
        "default ellipse",
    ):
        arm.build(q0_pose("right"))


def test_closed_path_join_is_checked_at_start_for_current(tmp_path: Path) -> None:
    path = write(
        tmp_path, "right:\n  start: current\n  segments:\n    - {path: ellipse, duration: 2}\n"
    )
    arm = load_motion(path, defaults=PAPER).arms["right"]
    arm.build(q0_pose("right"))  # the paper's ellipse starts at the q = 0 pose
    moved = Pose(q0_pose("right").position + np.array([0.0, 0.0, 0.01]), R_INITIAL)
    with pytest.raises(ConfigError, match=r"line 4: right.segments\[0\].center: .* 0.0100 m away"):
        arm.build(moved)


def test_a_closed_path_within_the_join_tolerance_starts_at_the_start_exactly(
    tmp_path: Path,
) -> None:
    # A start measured a fraction of a millimetre off the file's (a robot held inside a limit
    # margin): the ellipse is moved onto it, so that the first target is where the tool is.
    path = write(
        tmp_path, "right:\n  start: current\n  segments:\n    - {path: ellipse, duration: 2}\n"
    )
    arm = load_motion(path, defaults=PAPER).arms["right"]
    offset = np.array([0.0, 3e-5, -2e-4])
    moved = Pose(q0_pose("right").position + offset, R_INITIAL)
    trajectory = arm.build(moved)
    np.testing.assert_allclose(trajectory.sample(0.0).position, moved.position, atol=1e-15)
    paper = arm.build(q0_pose("right"))
    np.testing.assert_allclose(
        trajectory.sample(0.7).position, paper.sample(0.7).position + offset, atol=1e-15
    )


def test_missing_file() -> None:
    with pytest.raises(ConfigError, match="cannot read the file"):
        load_motion(Path("/nonexistent/motion.yaml"))
