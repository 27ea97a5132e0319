"""Kinematic trees in the view and the animations: the dual-arm box and Talos's upper body.

The runs are real ``pyclik simulate`` runs of tree files (the shipped dual-arm box, a Talos
file written here); what is drawn is checked against the tree's own kinematics and the
run's CSV columns.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mpl_toolkits.mplot3d import proj3d
from PIL import Image, ImageSequence

from helpers import TALOS_URDF
from pyclik.cli import main
from pyclik.config import load_tree_simulation
from pyclik.geometry.rotations import so3_exp_many
from pyclik.sim.runlog import _read_table
from pyclik.tasks.frame import FrameTask
from pyclik.tasks.relative_frame import RelativeFrameTask
from pyclik.typing import FloatArray
from pyclik.view.animate import render_frames
from pyclik.view.scene import (
    AT,
    DESIRED_PATH_COLOUR,
    FREE,
    LINK_COLOUR,
    FrameGoal,
    TreeTrack,
    limit_states,
    load_meshes,
    load_tracks,
)
from pyclik.view.tree_run import model_from_file

BOX = Path(__file__).parents[2] / "src/pyclik/data/dual_arm_box.yaml"


@pytest.fixture(scope="module")
def box_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("box") / "run"
    assert main(["simulate", "--config", str(BOX), "--out", str(out), "--time", "4"]) == 0
    return out


@pytest.fixture(scope="module")
def box_track(box_run: Path) -> TreeTrack:
    (track,) = load_tracks([box_run])
    assert isinstance(track, TreeTrack)
    return track


def columns(run: Path) -> dict[str, FloatArray]:
    header, table = _read_table(run / "timeseries.csv")
    return {name: table[:, i] for i, name in enumerate(header)}


def pose_columns(table: dict[str, FloatArray], task: str, which: str) -> FloatArray:
    """``{task} {which}_…`` as (K, 4, 4)."""
    position = np.column_stack([table[f"{task} {which}_{a}_m"] for a in "xyz"])
    rotvec = np.column_stack([table[f"{task} {which}_rotvec_{a}_rad"] for a in "xyz"])
    poses = np.tile(np.eye(4), (len(position), 1, 1))
    poses[:, :3, :3] = so3_exp_many(rotvec)
    poses[:, :3, 3] = position
    return poses


def test_the_run_records_each_frame_tasks_desired_and_actual_pose(box_run: Path) -> None:
    setup = load_tree_simulation(BOX)
    tree = setup.stack.tree
    box, grip = setup.stack.tasks
    assert isinstance(box, FrameTask)
    assert box.trajectory is not None
    assert isinstance(grip, RelativeFrameTask)
    table = columns(box_run)
    q = np.column_stack([table[f"{joint}_rad"] for joint in tree.joint_names])
    t = table["time_s"]
    trajectory = box.trajectory.sample_many(t)
    desired = pose_columns(table, "box", "desired")
    np.testing.assert_allclose(desired[:, :3, 3], trajectory.positions, atol=1e-12)
    np.testing.assert_allclose(desired[:, :3, :3], trajectory.rotations, atol=1e-9)
    for k in (0, len(t) // 2, len(t) - 1):
        np.testing.assert_allclose(
            pose_columns(table, "box", "actual")[k], tree.frame_pose(q[k], "box"), atol=1e-9
        )
        np.testing.assert_allclose(
            pose_columns(table, "grip", "actual")[k],
            tree.relative_pose(q[k], "box", "left_tool"),
            atol=1e-9,
        )
    # The relative task's desired pose is its target, the left hand's pose in the box's.
    recorded = pose_columns(table, "grip", "desired")
    np.testing.assert_allclose(recorded, np.broadcast_to(grip.target, recorded.shape), atol=1e-9)


def test_a_tree_scene_links_every_joint_to_its_parent_and_the_arms_to_the_torso(
    box_track: TreeTrack,
) -> None:
    tree = box_track.model.tree
    drawing = box_track.drawing
    # Point 0 is the torso, point j + 1 joint j: each joint linked to its parent, both
    # shoulders (joint1, joint8) to the torso.
    assert drawing.segments.tolist() == [[p + 1, j + 1] for j, p in enumerate(tree.joint_parents)]
    assert [pair for pair in drawing.segments.tolist() if pair[0] == 0] == [[0, 1], [0, 8]]
    k = len(box_track.time) // 2
    joint_poses, frame_poses = tree.forward_kinematics(box_track.joint_positions[k])
    points = box_track.points[k]
    np.testing.assert_allclose(points[drawing.joint_points], joint_poses[:-1, :3, 3])
    np.testing.assert_allclose(points[1 + tree.joint_count :], frame_poses[:, :3, 3])
    assert box_track.model.goals == (
        FrameGoal("box", "box"),
        FrameGoal("grip", "left_tool", relative_to="box"),
    )


def test_a_tree_scenes_joints_are_coloured_by_their_limits(box_track: TreeTrack) -> None:
    tree = box_track.model.tree
    expected = limit_states(tree.lower, tree.upper, box_track.joint_positions)
    np.testing.assert_array_equal(box_track.states, expected)
    # joint1 is held in [0, 0.05] rad: the box's ellipse takes it to its limit; the left
    # arm's joints stay free.
    assert np.any(box_track.states[:, 0] == AT)
    assert np.all(box_track.states[:, 7:] == FREE)


def test_a_tree_scenes_paths_are_the_runs(box_run: Path, box_track: TreeTrack) -> None:
    table = columns(box_run)
    box, grip = box_track.paths
    assert (box.name, grip.name) == ("box", "grip")
    box_desired = pose_columns(table, "box", "desired")
    box_actual = pose_columns(table, "box", "actual")
    np.testing.assert_allclose(box.desired_positions, box_desired[:, :3, 3])
    np.testing.assert_allclose(box.desired_rotations, box_desired[:, :3, :3], atol=1e-9)
    np.testing.assert_allclose(box.actual_positions, box_actual[:, :3, 3], atol=1e-9)
    np.testing.assert_allclose(box.actual_rotations, box_actual[:, :3, :3], atol=1e-9)
    # The grip's frames are drawn in the world: the left hand, and its desired pose in the
    # box's frame carried by the box.
    desired_world = box_actual @ pose_columns(table, "grip", "desired")
    actual_world = box_actual @ pose_columns(table, "grip", "actual")
    np.testing.assert_allclose(grip.desired_positions, desired_world[:, :3, 3], atol=1e-9)
    np.testing.assert_allclose(grip.desired_rotations, desired_world[:, :3, :3], atol=1e-9)
    np.testing.assert_allclose(grip.actual_positions, actual_world[:, :3, 3], atol=1e-9)


def project(frames: object, points: FloatArray, height: int) -> FloatArray:
    """Pixel (column, row) of world points in the first panel of ``frames``, (N, 2)."""
    axes = frames._panels[0].axes  # type: ignore[attr-defined]
    x, y, _ = proj3d.proj_transform(points[:, 0], points[:, 1], points[:, 2], axes.get_proj())
    display = axes.transData.transform(np.column_stack([x, y]))
    result: FloatArray = np.column_stack([display[:, 0], height - display[:, 1]])
    return result


def near(image: np.ndarray, colour: tuple[int, int, int], tolerance: int = 40) -> np.ndarray:
    mask: np.ndarray = np.all(np.abs(image.astype(int) - colour) < tolerance, axis=2)
    return mask


def test_an_animation_still_draws_both_arms_where_the_tree_puts_them(
    box_track: TreeTrack,
) -> None:
    frames, _ = render_frames([("box", [box_track])], width=640, height=480, at=2.0)
    still = frames[0]
    k = box_track.index(2.0)
    links = near(still, LINK_COLOUR)
    points = box_track.points[k]
    segments = box_track.drawing.segments
    middles = (points[segments[:, 0]] + points[segments[:, 1]]) / 2.0
    lengths = np.linalg.norm(points[segments[:, 1]] - points[segments[:, 0]], axis=1)
    # The middle of every link of both arms and of the torso's: link-coloured pixels there.
    for u, v in np.round(project(frames, middles[lengths > 0.05], 480)).astype(int):
        assert links[v - 3 : v + 4, u - 3 : u + 4].any(), (u, v)
    # Both arms, the torso between them: links over a good span of the picture.
    columns_drawn = np.flatnonzero(links.any(axis=0))
    assert columns_drawn.max() - columns_drawn.min() > 150
    # The box's path ahead, desired, dashed in green, where the run's columns put it.
    green = near(still, DESIRED_PATH_COLOUR, 70)
    ahead = box_track.paths[0].desired_positions[k + 10 :: 10]
    hits = [
        green[v - 3 : v + 4, u - 3 : u + 4].any()
        for u, v in np.round(project(frames, ahead, 480)).astype(int)
    ]
    assert np.mean(hits) > 0.4, hits


def test_animate_writes_a_still_and_a_gif_of_a_tree_run(
    box_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    still = tmp_path / "box.png"
    assert main(["animate", str(box_run), "--out", str(still), "--time", "2"]) == 0
    with Image.open(still) as image:
        pixels = np.asarray(image.convert("RGB"))
    assert near(pixels, LINK_COLOUR).sum() > 500
    gif = tmp_path / "box.gif"
    assert main(["animate", str(box_run), "--out", str(gif), "--fps", "5"]) == 0
    with Image.open(gif) as image:
        shown = [np.asarray(f.convert("RGB")).astype(int) for f in ImageSequence.Iterator(image)]
    assert len(shown) == 21  # 4 s at 5 frames a second, both ends
    assert near(shown[0].astype(np.uint8), LINK_COLOUR).sum() > 500
    # The arms move between the first and the last frame.
    assert np.mean(np.any(np.abs(shown[0] - shown[-1]) > 30, axis=2)) > 0.002
    assert "Wrote" in capsys.readouterr().out


def test_a_tree_run_with_another_trees_joints_is_one_line_naming_them(
    box_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    wrong = tmp_path / "wrong"
    wrong.mkdir()
    text = (box_run / "timeseries.csv").read_text()
    header, _, rows = text.partition("\n")
    (wrong / "timeseries.csv").write_text(header.replace("joint14_", "wrist_") + "\n" + rows)
    (wrong / "metrics.json").write_text((box_run / "metrics.json").read_text())
    assert main(["animate", str(wrong), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "not in the model: wrist; missing from the run: joint14" in err
    assert "Traceback" not in err
    # Without its metrics.json, the run names what is missing.
    (wrong / "metrics.json").unlink()
    assert main(["view", str(wrong), "--port", "0", "--screenshot", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "no metrics.json beside it" in err
    assert "--config" in err


@pytest.fixture(scope="module")
def talos_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("talos")
    path = folder / "talos.yaml"
    settings = {
        "robot": {"urdf": str(TALOS_URDF), "root": "torso_2_link"},
        "tasks": [
            [
                {
                    "type": "frame",
                    "name": "left hand",
                    "frame": "gripper_left_base_link",
                    "trajectory": {"duration": 1, "semi_axes": [0.05, 0.03]},
                }
            ]
        ],
        "simulation": {"rate_hz": 50, "label": "talos"},
    }
    path.write_text(yaml.safe_dump(settings))
    return path


def test_a_urdf_tree_is_drawn_with_its_meshes(talos_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "--config", str(talos_file), "--out", str(out), "--keep-going"]) in (
        0,
        1,
    )
    (track,) = load_tracks([out])
    assert isinstance(track, TreeTrack)
    model = track.model
    tree = model.tree
    # Every visual of the upper body's links, on its link's frame.
    assert {tree.frame_names[v.frame] for v in model.visuals} >= {
        "torso_2_link",
        "arm_left_4_link",
        "arm_right_4_link",
        "head_2_link",
    }
    q = track.joint_positions[-1]
    frames = tree.forward_kinematics(q)[1]
    poses = track.drawing.visual_poses(q)
    for visual, pose in zip(model.visuals, poses, strict=True):
        np.testing.assert_allclose(pose, frames[visual.frame] @ visual.origin)
    meshes = load_meshes(model)
    assert meshes is not None
    assert len(meshes) == len(model.visuals)
    frames_drawn, _ = render_frames([("talos", [track])], width=480, height=360, at=0.5)
    still = frames_drawn[0].astype(int)
    # Meshes, not links: none of the link colour, many shades of Talos's greys.
    assert near(still.astype(np.uint8), LINK_COLOUR).sum() < 50
    grey = (np.ptp(still, axis=2) < 12) & (still.mean(axis=2) < 200)
    assert grey.sum() > 3000
    assert len(np.unique(still[grey].mean(axis=1).round())) > 30


def test_config_names_the_tree_and_another_trees_file_is_refused(
    box_run: Path, talos_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(["animate", str(box_run), "--out", str(tmp_path / "a.png"), "--config", str(BOX)]) == 0
    )
    capsys.readouterr()
    assert (
        main(
            ["animate", str(box_run), "--out", str(tmp_path / "b.png"), "--config", str(talos_file)]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"of {talos_file}" in err
    assert "not in the model: joint1, joint2" in err
    assert model_from_file(BOX).goals[0] == FrameGoal("box", "box")


def test_a_live_tree_is_recorded_as_published() -> None:
    from pyclik.view.browser import BrowserView

    model = model_from_file(BOX)
    tree = model.tree
    shown = BrowserView({"box": model}, port=0)
    target = tree.frame_pose(tree.neutral(), "box")
    try:
        for k in range(5):
            q = np.full(tree.n_q, 0.01 * k)
            shown.publish(0.1 * k, {"box": (q, {"box": target, "grip": None})})
            deadline = time.monotonic() + 30.0
            while shown._recordings["box"].count <= k and time.monotonic() < deadline:
                time.sleep(0.01)
        track = shown._recordings["box"].track()
    finally:
        shown.close()
    assert isinstance(track, TreeTrack)
    box, grip = track.paths
    np.testing.assert_allclose(box.desired_positions[-1], target[:3, 3])
    assert np.all(np.isnan(grip.desired_positions))
    q = track.joint_positions[-1]
    np.testing.assert_allclose(box.actual_positions[-1], tree.frame_pose(q, "box")[:3, 3])
    np.testing.assert_allclose(grip.actual_positions[-1], tree.frame_pose(q, "left_tool")[:3, 3])


def test_a_tree_without_frame_tasks_has_a_track_of_its_joints_alone() -> None:
    from pyclik.limits import JointBox
    from pyclik.paper.humanoid import humanoid_tree
    from pyclik.sim.stack_run import simulate_stack
    from pyclik.stack import Stack
    from pyclik.tasks import PostureTask
    from pyclik.view.tree_run import stack_run_track, tree_model

    tree = humanoid_tree()
    stack = Stack(tree, [[PostureTask(tree, np.full(tree.joint_count, 0.1))]], limits=[JointBox()])
    run = simulate_stack(stack, duration=0.1)
    track = stack_run_track(tree_model(stack, None), run)
    assert track.paths == ()
    np.testing.assert_array_equal(track.time, run.series.time)
    np.testing.assert_array_equal(track.joint_positions, run.series.positions)
