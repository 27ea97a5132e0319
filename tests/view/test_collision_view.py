"""A tree's collision shapes and its scene's obstacles in the view and the animations.

The run is a real ``pyclik simulate`` run of the dual-arm box with a ``collision:`` section
and a scene file beside it (a table, and a ball that moves); what is drawn is checked
against the collision model and the scene themselves.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from PIL import Image

from pyclik.cli import main
from pyclik.config import load_tree_simulation
from pyclik.robot.collision import WorldShapes
from pyclik.typing import FloatArray
from pyclik.view.browser import BrowserView
from pyclik.view.scene import (
    TreeTrack,
    box_mesh,
    capsule_mesh,
    load_tracks,
    model_shape_meshes,
    posed_vertices,
    shape_poses,
)

BOX = Path(__file__).parents[2] / "src/pyclik/data/dual_arm_box.yaml"

SCENE: dict[str, list[dict[str, Any]]] = {
    "obstacles": [
        {
            "name": "table",
            "shape": {"type": "box", "half_extents": [0.3, 0.4, 0.02]},
            "pose": {"position": [0.45, 0.0, -0.5], "rpy": [0, 0, 0.2]},
        },
        {
            "name": "ball",
            "shape": {"type": "sphere", "radius": 0.05},
            "path": [
                {"time": 0, "position": [0.5, -0.2, 0.1]},
                {"time": 2, "position": [0.5, 0.2, 0.1]},
            ],
        },
    ]
}


@pytest.fixture(scope="module")
def config(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("scene")
    data = yaml.safe_load(BOX.read_text())
    data["collision"] = {"exclude": [["torso", "joint1?"]]}
    data["scene"] = "room.yaml"
    data["simulation"]["rate_hz"] = 50
    (folder / "room.yaml").write_text(yaml.safe_dump(SCENE, sort_keys=False))
    path = folder / "box.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def run(config: Path) -> Path:
    out = config.parent / "run"
    assert main(["simulate", "--config", str(config), "--out", str(out), "--time", "2"]) == 0
    return out


@pytest.fixture(scope="module")
def track(run: Path) -> TreeTrack:
    # Rebuilt from the run's metrics.json: the scene file is found beside the recorded file.
    (drawn,) = load_tracks([run])
    assert isinstance(drawn, TreeTrack)
    return drawn


def test_the_tree_model_has_the_files_collision_shapes_and_obstacles(
    track: TreeTrack, config: Path
) -> None:
    setup = load_tree_simulation(config)
    assert setup.collision is not None
    assert track.model.collision is not None
    assert track.model.collision.links == setup.collision.links
    assert track.model.scene is not None
    assert [o.name for o in track.model.scene.obstacles] == ["table", "ball"]
    robot, obstacles = model_shape_meshes(track.model)
    # The humanoid: a capsule per arm segment (3 per arm) and the torso's box.
    assert len(robot) == 7
    assert len(obstacles) == 2


@pytest.mark.parametrize("k", [0, 40, -1])
def test_the_collision_shapes_are_posed_from_the_runs_joints(track: TreeTrack, k: int) -> None:
    collision = track.model.collision
    assert collision is not None
    drawn = track.robot_shapes(k)
    assert drawn is not None
    expected = collision.world_shapes(track.joint_positions[k])
    np.testing.assert_allclose(drawn.capsule_ends, expected.capsule_ends, atol=1e-12)
    np.testing.assert_allclose(drawn.box_centres, expected.box_centres, atol=1e-12)
    np.testing.assert_allclose(drawn.box_rotations, expected.box_rotations, atol=1e-12)
    # Each capsule's mesh, posed, lies on its surface: radius from its segment.
    robot, _ = model_shape_meshes(track.model)
    corners = posed_vertices(robot, shape_poses(drawn))
    for (start, end), radius, points in zip(
        drawn.capsule_ends, drawn.capsule_radii, corners, strict=False
    ):
        np.testing.assert_allclose(_segment_distance(points, start, end), radius, atol=1e-9)


def _segment_distance(points: FloatArray, start: FloatArray, end: FloatArray) -> FloatArray:
    axis = end - start
    along = np.clip((points - start) @ axis / (axis @ axis), 0.0, 1.0)
    result: FloatArray = np.linalg.norm(points - (start + along[:, None] * axis), axis=1)
    return result


def test_the_obstacles_are_where_the_scene_puts_them_at_each_samples_time(
    track: TreeTrack,
) -> None:
    first, last = track.obstacle_shapes(0), track.obstacle_shapes(len(track.time) - 1)
    assert first is not None
    assert last is not None
    np.testing.assert_allclose(first.sphere_centres, [[0.5, -0.2, 0.1]], atol=1e-12)
    np.testing.assert_allclose(last.sphere_centres, [[0.5, 0.2, 0.1]], atol=1e-12)
    middle = int(np.searchsorted(track.time, 1.0))
    shown = track.obstacle_shapes(middle)
    assert shown is not None
    y = -0.2 + 0.2 * track.time[middle]
    np.testing.assert_allclose(shown.sphere_centres, [[0.5, y, 0.1]], atol=1e-12)
    # The table stands still, its box where the file puts it.
    for world in (first, last):
        np.testing.assert_allclose(world.box_centres, [[0.45, 0.0, -0.5]])
        np.testing.assert_allclose(world.box_half_extents, [[0.3, 0.4, 0.02]])


def test_the_meshes_of_each_kind_hold_their_shapes_size() -> None:
    capsule = capsule_mesh(0.3, 0.05)
    start, end = np.array([0.0, 0.0, -0.15]), np.array([0.0, 0.0, 0.15])
    np.testing.assert_allclose(_segment_distance(capsule.vertices, start, end), 0.05, atol=1e-12)
    assert np.ptp(capsule.vertices[:, 2]) == pytest.approx(0.4)
    assert capsule.faces.max() < len(capsule.vertices)
    box = box_mesh(np.array([0.1, 0.2, 0.3]))
    np.testing.assert_allclose(np.abs(box.vertices), np.tile([0.1, 0.2, 0.3], (8, 1)))
    assert len(box.faces) == 12
    # Every edge of the box's triangles is shared by two of them: a closed surface.
    edges = np.sort(box.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert set(counts.tolist()) == {2}
    for mesh in (capsule, box):
        # Each triangle faces outward (its corners counterclockwise seen from outside).
        corners = mesh.vertices[mesh.faces]
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        spanned = np.linalg.norm(normals, axis=1) > 1e-12  # a pole's ring is one point
        outward = np.einsum("ij,ij->i", normals, corners.mean(axis=1))
        assert np.all(outward[spanned] > 0.0)


def test_a_capsules_pose_puts_its_mesh_between_its_ends() -> None:
    ends = np.array([[[0.1, 0.2, 0.3], [0.4, -0.2, 0.5]]])
    world = WorldShapes(
        ends,
        np.array([0.02]),
        np.zeros((0, 3)),
        np.zeros(0),
        np.zeros((0, 3)),
        np.zeros((0, 3, 3)),
        np.zeros((0, 3)),
    )
    (pose,) = shape_poses(world)
    half = np.linalg.norm(ends[0, 1] - ends[0, 0]) / 2.0
    np.testing.assert_allclose(pose[:3, :3] @ [0, 0, -half] + pose[:3, 3], ends[0, 0], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3] @ [0, 0, half] + pose[:3, 3], ends[0, 1], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)


def test_animate_draws_the_shapes_into_a_still_and_no_collision_leaves_them_out(
    run: Path, tmp_path: Path
) -> None:
    stills = {}
    for flag in ("--collision", "--no-collision"):
        out = tmp_path / f"{flag.strip('-')}.png"
        assert main(["animate", str(run), "--out", str(out), "--time", "1", flag]) == 0
        stills[flag] = np.asarray(Image.open(out).convert("RGB"), dtype=float)
    changed = np.any(np.abs(stills["--collision"] - stills["--no-collision"]) > 30.0, axis=2)
    # The robot's shapes wrap its links: a good part of the picture changes with them.
    assert changed.mean() > 0.01


def test_the_browser_view_poses_a_mesh_per_shape_at_the_sample_shown(track: TreeTrack) -> None:
    shown = BrowserView({track.name: track.model}, port=0)
    try:
        shown.show([track])
        (nodes,) = shown._nodes.values()
        shapes = nodes.shapes
        assert shapes is not None
        assert (len(shapes.robot), len(shapes.obstacles)) == (7, 2)
        k = len(track.time) - 1
        nodes.draw(track, k)
        world = track.obstacle_shapes(k)
        assert world is not None
        # Packed by type: the sphere (the ball) before the box (the table).
        np.testing.assert_allclose(shapes.obstacles[0].position, world.sphere_centres[0])
        assert all(handle.visible for handle in (*shapes.robot, *shapes.obstacles))
    finally:
        shown.close()


def test_a_bad_scene_file_is_one_line_naming_it_and_exit_2(
    run: Path, config: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    room = tmp_path / "room.yaml"
    broken = {"obstacles": [{**SCENE["obstacles"][1], "shape": {"type": "sphere", "radius": -1}}]}
    room.write_text(yaml.safe_dump(broken, sort_keys=False))
    data = yaml.safe_load(config.read_text())
    data["scene"] = str(room)
    bad = tmp_path / "box.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    capsys.readouterr()
    assert main(["animate", str(run), "--out", str(tmp_path / "x.png"), "--config", str(bad)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1
    assert f"{room}: line 5: obstacles[0].shape.radius: Sphere.radius [m]" in error
