"""Waypoint paths with times: from Python, simulation files, motion files and the CLI."""

import json
from pathlib import Path

import numpy as np
import pytest

from pyclik.cli import main
from pyclik.config import build_simulation
from pyclik.errors import ConfigError, InvalidInputError
from pyclik.paper import P_INITIAL, R_INITIAL
from pyclik.trajectory.motion import load_motion
from pyclik.trajectory.paths import PolylinePath
from pyclik.trajectory.waypoints import read_points_csv, waypoint_trajectory

START = np.array([0.4, -0.3, -0.2])
POINTS = np.array([[0.4, -0.3, -0.1], [0.4, -0.2, -0.1], [0.4, -0.2, -0.1]])
TIMES = np.array([2.0, 3.0, 4.5])


def test_the_tool_is_at_each_point_at_its_time() -> None:
    trajectory = waypoint_trajectory(START, POINTS, R_INITIAL, times=TIMES)
    assert trajectory.duration == 4.5
    for t, point in zip([0.0, *TIMES], [START, *POINTS], strict=True):
        np.testing.assert_allclose(trajectory.sample(t).position, point, atol=1e-15)
    # Constant speed on each piece: 0.1 m in 2 s up, 0.1 m in 1 s along y, then a wait.
    np.testing.assert_allclose(trajectory.sample(1.0).twist[:3], [0.0, 0.0, 0.05], atol=1e-15)
    np.testing.assert_allclose(trajectory.sample(2.5).twist[:3], [0.0, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(trajectory.sample(4.0).twist, np.zeros(6), atol=1e-15)
    many = trajectory.sample_many(np.array([1.0, 2.5, 4.0]))
    np.testing.assert_allclose(many.positions[1], [0.4, -0.25, -0.1], atol=1e-15)


def test_without_times_the_speed_follows_the_arc_length() -> None:
    trajectory = waypoint_trajectory(START, POINTS[:2], R_INITIAL, duration=4.0)
    np.testing.assert_allclose(trajectory.sample(2.0).position, POINTS[0], atol=1e-15)
    assert np.linalg.norm(trajectory.sample(1.0).twist[:3]) == pytest.approx(0.05)


@pytest.mark.parametrize(
    ("times", "duration", "timing", "message"),
    [
        ([2.0, 2.0, 3.0], None, "linear", r"times\[1\] \[s\]: expected a time after the time "),
        ([0.0, 1.0, 2.0], None, "linear", r"times\[0\] \[s\]: expected a time after the start"),
        ([1.0, 2.0], None, "linear", r"times \[s\]: expected .*shape \(3,\)"),
        (None, None, "linear", "expected times or a duration"),
        ([1.0, 2.0, 3.0], 3.0, "linear", "got both"),
        ([1.0, 2.0, 3.0], None, "quintic", "the times give the timing"),
    ],
)
def test_bad_times_are_refused(
    times: list[float] | None, duration: float | None, timing: str, message: str
) -> None:
    with pytest.raises(InvalidInputError, match=message):
        waypoint_trajectory(START, POINTS, R_INITIAL, times=times, duration=duration, timing=timing)


def test_breaks_must_run_from_0_to_1() -> None:
    with pytest.raises(InvalidInputError, match="breaks: expected one per point"):
        PolylinePath(np.vstack([START, POINTS[:2]]), np.array([0.0, 0.7, 0.5]))


def test_a_simulation_file_takes_waypoints_with_times() -> None:
    setup = build_simulation(
        {"trajectory": {"path": "waypoints", "points": POINTS.tolist(), "times": TIMES.tolist()}}
    )
    trajectory = setup.trajectory
    assert trajectory.duration == 4.5
    # The start defaults to the humanoid's P_i, as the line's does.
    np.testing.assert_allclose(trajectory.sample(0.0).position, P_INITIAL, atol=1e-15)
    np.testing.assert_allclose(trajectory.sample(3.0).position, POINTS[1], atol=1e-15)


@pytest.mark.parametrize(
    ("trajectory", "message"),
    [
        ({"times": [1, 2]}, r"cfg: trajectory.points: expected a non-empty list"),
        ({"points": [[0.4, -0.3]]}, r"cfg: trajectory.points\[0\]: expected a list of 3"),
        ({"points": POINTS.tolist(), "times": [1, 3, 2]}, r"cfg: trajectory.times\[2\]"),
        ({"points": POINTS.tolist(), "times": [1, 2]}, r"cfg: trajectory.times: expected a list"),
        (
            {"points": POINTS.tolist(), "times": [1, 2, 3], "duration": 3},
            r"cfg: trajectory.duration: has no effect with times",
        ),
        (
            {"points": POINTS.tolist(), "times": [1, 2, 3], "timing": "quintic"},
            r"cfg: trajectory.timing: has no effect with times",
        ),
        ({"points": [P_INITIAL.tolist()]}, r"cfg: trajectory.points: points: expected at least"),
    ],
)
def test_simulation_file_errors_name_the_key(trajectory: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        build_simulation({"trajectory": {"path": "waypoints", **trajectory}}, "cfg")


def test_a_motion_file_takes_times(tmp_path: Path) -> None:
    motion = tmp_path / "m.yaml"
    start = "{position: [0.4, -0.3, -0.2], rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}"
    motion.write_text(
        f"right:\n  start: {start}\n  segments:\n    - path: waypoints\n"
        f"      points: {POINTS.tolist()}\n      times: {TIMES.tolist()}\n"
    )
    trajectory = load_motion(motion).arms["right"].build()
    assert trajectory.duration == 4.5
    np.testing.assert_allclose(trajectory.sample(2.0).position, POINTS[0], atol=1e-15)
    motion.write_text(
        f"right:\n  start: {start}\n  segments:\n    - path: waypoints\n"
        f"      points: {POINTS.tolist()}\n      times: [1, 2, 2]\n"
    )
    expected = r"line 6: right.segments\[0\].times\[2\]: expected a time after"
    with pytest.raises(ConfigError, match=expected):
        load_motion(motion)


def write_points(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "points.csv"
    path.write_text(text)
    return path


def test_a_points_file_gives_points_and_times(tmp_path: Path) -> None:
    path = write_points(
        tmp_path, "# when and where\nt,x,y,z\n2, 0.4,-0.3,-0.1\n\n3,0.4,-0.2,-0.1\n"
    )
    points, times = read_points_csv(path)
    np.testing.assert_array_equal(points, POINTS[:2])
    assert times is not None
    np.testing.assert_array_equal(times, [2.0, 3.0])
    points, times = read_points_csv(write_points(tmp_path, "x,y,z\n0.4,-0.3,-0.1\n"))
    assert times is None
    np.testing.assert_array_equal(points, POINTS[:1])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "expected a header line"),
        ("a,b,c\n1,2,3\n", "line 1: expected the header x,y,z or t,x,y,z, got 'a,b,c'"),
        ("x,y,z\n", "line 1: expected a point after the header"),
        ("x,y,z\n1,2,3\n1,2\n", "line 3: expected 3 values"),
        ("t,x,y,z\n1,2,3,nan\n", "line 2: z: expected a finite number, got 'nan'"),
        ("t,x,y,z\n1,2,3,oops\n", "line 2: z: expected a finite number, got 'oops'"),
        ("t,x,y,z\n1,2,3,4\n# wait\n1,2,3,5\n", "line 4: t: expected a time after the time"),
    ],
)
def test_points_file_errors_name_the_line(tmp_path: Path, text: str, message: str) -> None:
    path = write_points(tmp_path, text)
    with pytest.raises(ConfigError, match=f"^{path}: {message}"):
        read_points_csv(path)


def test_simulate_runs_a_points_file(tmp_path: Path) -> None:
    points = write_points(tmp_path, "t,x,y,z\n1.5,0.386,-0.325,-0.2\n3,0.386,-0.28,-0.2\n")
    out = tmp_path / "run"
    argv = ["simulate", "--path", "waypoints", "--points", str(points), "--out", str(out)]
    assert main(argv) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["configuration"]["resolved"]["trajectory_duration_s"] == 3.0
    assert metrics["position_error_max"] < 1e-3


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--points", "POINTS"], "--points: has no effect without --path waypoints"),
        (["--path", "waypoints"], "trajectory.points: expected a non-empty list"),
        (["--path", "waypoints", "--points", "MISSING"], "MISSING: cannot read the file"),
        (
            ["--path", "waypoints", "--points", "POINTS", "--duration", "2"],
            "trajectory.duration: has no effect with times",
        ),
    ],
)
def test_simulate_waypoint_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    points = write_points(tmp_path, "t,x,y,z\n1,0.386,-0.325,-0.2\n")
    argv = [
        str(points) if a == "POINTS" else str(tmp_path / a) if a == "MISSING" else a for a in argv
    ]
    assert main(["simulate", "--out", str(tmp_path / "out"), *argv]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1
    assert message in error
