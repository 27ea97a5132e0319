"""Tests of pyclik.trajectory.obstacles and scene files: paths of poses, packed world arrays."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from pyclik.config import build_tree_simulation, load_scene
from pyclik.errors import ConfigError, InvalidInputError
from pyclik.files import MAX_FILE_BYTES
from pyclik.geometry.rotations import rpy_matrix, so3_log
from pyclik.robot.collision import Box, Capsule, Sphere
from pyclik.trajectory.obstacles import Obstacle, PosePath, Scene
from pyclik.typing import FloatArray

TIMES = np.array([0.5, 2.0, 3.0])
POSITIONS = np.array([[0.0, 0.0, 0.0], [0.3, -0.6, 0.9], [0.3, -0.6, 1.2]])
ROTATIONS = np.array([rpy_matrix(0, 0, 0), rpy_matrix(0.4, -0.2, 1.1), rpy_matrix(0, 0.5, 0)])


def _path() -> PosePath:
    return PosePath(TIMES, POSITIONS, ROTATIONS)


# -- paths of poses ---------------------------------------------------------------------


def test_a_path_is_at_each_waypoint_at_its_time() -> None:
    path = _path()
    for time, position, rotation in zip(TIMES, POSITIONS, ROTATIONS, strict=True):
        pose = path.pose(float(time))
        np.testing.assert_allclose(pose[:3, 3], position, atol=1e-12)
        np.testing.assert_allclose(pose[:3, :3], rotation, atol=1e-12)


def test_a_path_moves_on_the_line_and_the_geodesic_between_waypoints() -> None:
    pose = _path().pose(1.25)  # halfway between the first two waypoints
    np.testing.assert_allclose(pose[:3, 3], (POSITIONS[0] + POSITIONS[1]) / 2, atol=1e-12)
    half_turn = so3_log(ROTATIONS[0].T @ pose[:3, :3])
    np.testing.assert_allclose(2 * half_turn, so3_log(ROTATIONS[0].T @ ROTATIONS[1]), atol=1e-12)


def test_a_path_holds_still_before_its_first_and_after_its_last_waypoint() -> None:
    path = _path()
    np.testing.assert_allclose(path.pose(0.0)[:3, 3], POSITIONS[0])
    np.testing.assert_allclose(path.pose(10.0)[:3, 3], POSITIONS[-1])
    np.testing.assert_allclose(path.pose(10.0)[:3, :3], ROTATIONS[-1], atol=1e-12)
    assert not np.any(path.twist(0.2))
    assert not np.any(path.twist(3.0))


@pytest.mark.parametrize("t", [0.9, 1.7, 2.4, 2.9])
def test_the_twist_is_the_poses_finite_difference(t: float) -> None:
    path, h = _path(), 1e-6
    before, after = path.pose(t - h), path.pose(t + h)
    linear = (after[:3, 3] - before[:3, 3]) / (2 * h)
    # Ṙ Rᵀ = [ω]×: ω in world axes.
    angular = so3_log(after[:3, :3] @ before[:3, :3].T) / (2 * h)
    np.testing.assert_allclose(path.twist(t), np.concatenate([linear, angular]), atol=1e-6)


def test_a_fixed_path_is_still() -> None:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rpy_matrix(0.1, 0.2, 0.3), [1.0, 2.0, 3.0]
    path = PosePath.fixed(pose)
    assert not path.moves
    np.testing.assert_allclose(path.pose(7.0), pose, atol=1e-12)
    assert not np.any(path.twist(7.0))


@pytest.mark.parametrize(
    ("times", "words"),
    [
        ([0.5, 0.5, 3.0], r"times\[1\] \[s\]: expected a time after the one before it"),
        ([-1.0, 2.0, 3.0], r"times\[0\] \[s\]: expected a time >= 0"),
        ([0.5, 2.0], r"positions \[m\]"),
    ],
)
def test_bad_paths_are_refused(times: list[float], words: str) -> None:
    with pytest.raises(InvalidInputError, match=words):
        PosePath(np.array(times), POSITIONS, ROTATIONS)


# -- a scene packed by type -------------------------------------------------------------


def _v(*values: float) -> FloatArray:
    return np.array(values, dtype=np.float64)


def _scene() -> Scene:
    still = np.eye(4)
    still[:3, 3] = [0.5, 0.0, 0.7]
    return Scene(
        [
            Obstacle("bar", Capsule(_v(0, 0, -0.1), _v(0, 0, 0.1), 0.02), _path()),
            Obstacle(
                "table", Box(_v(0, 0, 0.01), rpy_matrix(0, 0, 0.3), _v(0.4, 0.6, 0.02)), _path()
            ),
            Obstacle("ball", Sphere(_v(0.1, 0, 0), 0.05), _path()),
            Obstacle("post", Capsule(_v(0, 0, 0), _v(0, 0, 1), 0.03), PosePath.fixed(still)),
        ]
    )


@pytest.mark.parametrize("t", [0.0, 1.25, 2.6, 4.0])
def test_the_packed_world_arrays_are_the_shapes_placed_one_by_one(t: float) -> None:
    scene = _scene()
    world = scene.world_shapes(t)
    placed = {o.name: o.shape.placed(o.path.pose(t)) for o in scene.obstacles}
    assert scene.capsule_obstacles == (0, 3)
    assert scene.sphere_obstacles == (2,)
    assert scene.box_obstacles == (1,)
    for index, name in enumerate(("bar", "post")):
        capsule = placed[name]
        assert isinstance(capsule, Capsule)
        np.testing.assert_allclose(world.capsule_ends[index], [capsule.start, capsule.end])
        assert world.capsule_radii[index] == capsule.radius
    ball, table = placed["ball"], placed["table"]
    assert isinstance(ball, Sphere)
    assert isinstance(table, Box)
    np.testing.assert_allclose(world.sphere_centres[0], ball.center)
    np.testing.assert_allclose(world.sphere_radii, [0.05])
    np.testing.assert_allclose(world.box_centres[0], table.center)
    np.testing.assert_allclose(world.box_rotations[0], table.rotation, atol=1e-12)
    np.testing.assert_allclose(world.box_half_extents[0], [0.4, 0.6, 0.02])
    np.testing.assert_allclose(scene.twists(t)[0], _path().twist(t))
    assert not np.any(scene.twists(t)[3])


def test_a_scene_refuses_a_name_given_twice() -> None:
    obstacle = Obstacle("ball", Sphere(np.zeros(3), 0.05), PosePath.fixed(np.eye(4)))
    with pytest.raises(InvalidInputError, match="'ball' given twice"):
        Scene([obstacle, obstacle])


# -- scene files ------------------------------------------------------------------------

SCENE: dict[str, Any] = {
    "obstacles": [
        {
            "name": "table",
            "shape": {"type": "box", "half_extents": [0.4, 0.6, 0.02]},
            "pose": {"position": [0.5, 0, 0.7], "rpy": [0, 0, "pi/2"]},
        },
        {
            "name": "ball",
            "shape": {"type": "sphere", "radius": 0.05},
            "path": [
                {"time": 0, "position": [0.4, -0.3, 1.0]},
                {"time": 4, "position": [0.4, 0.3, 1.0], "rpy": [0, 0, "pi/2"]},
            ],
        },
    ]
}


def _write(tmp_path: Path, data: object, name: str = "scene.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_a_scene_file_reads_static_and_moving_obstacles(tmp_path: Path) -> None:
    scene = load_scene(_write(tmp_path, SCENE))
    table, ball = scene.obstacles
    assert (table.name, ball.name) == ("table", "ball")
    assert not table.path.moves
    assert ball.path.moves
    np.testing.assert_allclose(
        table.path.pose(3.0)[:3, :3], rpy_matrix(0, 0, np.pi / 2), atol=1e-15
    )
    np.testing.assert_allclose(ball.path.pose(2.0)[:3, 3], [0.4, 0.0, 1.0])
    np.testing.assert_allclose(ball.path.twist(2.0), [0, 0.15, 0, 0, 0, np.pi / 8])
    assert isinstance(ball.shape, Sphere)
    assert ball.shape.radius == 0.05


def _obstacle(**change: Any) -> dict[str, Any]:
    entry = {**SCENE["obstacles"][1], **change}
    return {"obstacles": [entry]}


@pytest.mark.parametrize(
    ("data", "words"),
    [
        ({"obstacles": []}, r"line 1: obstacles: expected a non-empty list of obstacles"),
        ({"obstacles": [3]}, r"obstacles\[0\]: expected a mapping, got int"),
        ({**SCENE, "lights": 1}, r"\(top level\): unknown key\(s\) lights"),
        (_obstacle(colour="red"), r"obstacles\[0\]: unknown key\(s\) colour"),
        (_obstacle(name=""), r"obstacles\[0\].name: expected a non-empty name"),
        (_obstacle(shape="ball"), r"obstacles\[0\].shape: expected a shape's mapping"),
        (
            _obstacle(shape={"type": "sphere", "radius": -0.05}),
            r"line 5: obstacles\[0\].shape.radius: Sphere.radius \[m\]: expected a number >= 0",
        ),
        (_obstacle(shape={"type": "cone"}), r"obstacles\[0\].shape.type: expected one of"),
        (
            _obstacle(pose={"position": [0, 0, 0]}),
            r"obstacles\[0\]: expected either pose \(static\) or path \(moving\), got both",
        ),
        (
            _obstacle(
                path=[{"time": 1, "position": [0, 0, 0]}, {"time": 1, "position": [0, 0, 1]}]
            ),
            r"obstacles\[0\].path\[1\].time: expected a time after the waypoint before \(1 s\)",
        ),
        (_obstacle(path=[{"time": -1, "position": [0, 0, 0]}]), r"path\[0\].time: .*>= 0"),
        (_obstacle(path=[{"position": [0, 0, 0]}]), r"path\[0\].time: .*the key is missing"),
        (
            _obstacle(path=[{"time": 0, "position": [0, 0]}]),
            r"path\[0\].position: expected a list of 3",
        ),
        (
            _obstacle(path=[{"time": 0, "position": [0, 0, 0], "speed": 1}]),
            r"path\[0\]: unknown key",
        ),
        (
            _obstacle(path=[{"time": 0, "position": [0, 0, 0], "rpy": [0, 0, 0], "rotation": 1}]),
            r"path\[0\]: expected either rotation or rpy, got both",
        ),
        (
            {"obstacles": [SCENE["obstacles"][1], copy.deepcopy(SCENE["obstacles"][1])]},
            r"obstacles\[1\].name: obstacle 'ball' is named twice",
        ),
    ],
)
def test_bad_scene_files_are_one_line_errors(tmp_path: Path, data: object, words: str) -> None:
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError, match=words) as raised:
        load_scene(path)
    assert "\n" not in str(raised.value)
    assert str(raised.value).startswith(f"{path}: ")


def test_a_scene_file_without_obstacles_names_the_key(tmp_path: Path) -> None:
    del_pose = {"obstacles": [{"name": "ball", "shape": {"type": "sphere", "radius": 1}}]}
    with pytest.raises(ConfigError, match=r"got neither"):
        load_scene(_write(tmp_path, del_pose))


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("obstacles: [", r"line 2, column 1: malformed YAML"),
        (
            "obstacles: " + "x" * MAX_FILE_BYTES,
            r"more than the 1,048,576 bytes a pyclik file may have",
        ),
    ],
)
def test_a_malformed_or_oversized_scene_file_is_one_line(
    tmp_path: Path, text: str, words: str
) -> None:
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=words) as raised:
        load_scene(path)
    assert "\n" not in str(raised.value)
    assert str(raised.value).startswith(f"{path}: ")


# -- in a tree's simulation file --------------------------------------------------------


def _simulation(scene: object) -> dict[str, object]:
    return {
        "robot": {"builtin": "humanoid_tree"},
        "tasks": [[{"type": "posture", "gains": 0.1, "target": "current"}]],
        "simulation": {"time": 1.0},
        "scene": scene,
    }


def test_a_simulation_file_names_its_scene_file_relative_to_itself(tmp_path: Path) -> None:
    (tmp_path / "scenes").mkdir()
    _write(tmp_path / "scenes", SCENE, "room.yaml")
    setup = build_tree_simulation(_simulation("scenes/room.yaml"), str(tmp_path / "run.yaml"))
    assert setup.scene is not None
    assert [o.name for o in setup.scene.obstacles] == ["table", "ball"]


def test_a_simulation_file_holds_its_scene_inline() -> None:
    setup = build_tree_simulation(_simulation(SCENE), "run.yaml")
    assert setup.scene is not None
    assert len(setup.scene.obstacles) == 2
    data = _simulation(SCENE)
    del data["scene"]
    assert build_tree_simulation(data, "run.yaml").scene is None


@pytest.mark.parametrize(
    ("scene", "words"),
    [
        ("missing.yaml", r"missing.yaml: cannot read the file"),
        (5, r"run.yaml: scene: expected a mapping, got int"),
        (
            _obstacle(shape={"type": "sphere", "radius": -1}),
            r"run.yaml: scene.obstacles\[0\].shape.radius",
        ),
    ],
)
def test_a_bad_scene_of_a_simulation_file_is_one_line(
    tmp_path: Path, scene: object, words: str
) -> None:
    with pytest.raises(ConfigError, match=words) as raised:
        build_tree_simulation(_simulation(scene), str(tmp_path / "run.yaml"))
    assert "\n" not in str(raised.value)
