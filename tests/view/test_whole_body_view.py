"""A standing humanoid in the view and the animations: base, floor, support polygon, CoM.

The run is a real whole-body run (numpy engine): Talos on its floating base, both soles
held as contacts, the centre of mass kept in their support polygon, the right hand reaching
out; its CSV is read back as ``pyclik view`` and ``pyclik animate`` read it. What is drawn
is checked against the tree's kinematics, the stack's polygon and the run's columns.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from helpers import TALOS_URDF, limited_humanoid_tree
from pyclik.limits import JointBox, SupportPolygon
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.sim.runlog import _read_table
from pyclik.sim.stack_run import StackLayout, joint_columns, simulate_stack_to_csv
from pyclik.stack import Stack
from pyclik.tasks import ContactTask, FrameTask, PostureTask
from pyclik.typing import FloatArray
from pyclik.view.scene import (
    BALANCE_COLOURS,
    INSIDE,
    MARGIN,
    OUTSIDE,
    SHRUNK_COLOUR,
    SUPPORT_COLOUR,
    TreeTrack,
)
from pyclik.view.tree_run import read_tree_run, tree_model

SOLES = ("left_sole_link", "right_sole_link")
SOLE_SIZE = (0.2, 0.1)
MARGIN_M = 0.02


def standing(talos: KinematicTree) -> FloatArray:
    """Talos with slightly bent knees, its base at the world's origin."""
    q = talos.neutral()
    for side in ("left", "right"):
        for joint, angle in ((2, -0.4), (3, 0.8), (4, -0.4)):
            q[7 + talos.joint_index(f"leg_{side}_{joint + 1}_joint")] = angle
    return q


@pytest.fixture(scope="module")
def whole_body(tmp_path_factory: pytest.TempPathFactory) -> tuple[Stack, Path]:
    """The stack and the CSV of its 0.2 s run."""
    talos = KinematicTree.from_urdf(TALOS_URDF, floating_base=True)
    q = standing(talos)
    at = Configuration(talos, q)
    feet = [ContactTask.at(at, sole) for sole in SOLES]
    polygon = SupportPolygon.of_feet(at, dict.fromkeys(SOLES, SOLE_SIZE), margin=MARGIN_M)
    goal = at.frame_pose("gripper_right_base_link").copy()
    goal[:3, 3] += [0.35, -0.1, -0.25]
    hand = FrameTask("gripper_right_base_link", goal, gain=5.0)
    posture = PostureTask(talos, q[7:], gain=1.0, weight=1e-2)
    stack = Stack(talos, [[hand], [posture]], constraints=feet, limits=[JointBox(), polygon])
    path = tmp_path_factory.mktemp("whole_body") / "timeseries.csv"
    simulate_stack_to_csv(stack, path, q, engine="numpy", duration=0.2, label="talos")
    return stack, path


@pytest.fixture(scope="module")
def track(whole_body: tuple[Stack, Path]) -> TreeTrack:
    stack, path = whole_body
    return read_tree_run(path, tree_model(stack, TALOS_URDF), "the whole-body stack")


def columns(path: Path) -> dict[str, FloatArray]:
    header, table = _read_table(path)
    return {name: table[:, i] for i, name in enumerate(header)}


def polygon_of(stack: Stack) -> SupportPolygon:
    (polygon,) = [limit for limit in stack.limits if isinstance(limit, SupportPolygon)]
    return polygon


def test_a_tree_with_mass_records_its_centre_of_mass_and_one_without_does_not(
    whole_body: tuple[Stack, Path],
) -> None:
    stack, path = whole_body
    header, table = _read_table(path)
    assert header[-3:] == ["com_x_m", "com_y_m", "com_z_m"]
    tree = stack.tree
    positions = table[:, [header.index(name) for name in joint_columns(tree)[0]]]
    expected = np.array([tree.center_of_mass(q) for q in positions])
    np.testing.assert_allclose(table[:, -3:], expected, atol=1e-12)
    # The arms of the paper's humanoid have no inertias: its runs keep their columns.
    dual = limited_humanoid_tree()
    bare = Stack(dual, [[PostureTask(dual, np.zeros(dual.joint_count))]], limits=[JointBox()])
    assert not [name for name in StackLayout.of(bare, "sns").csv_header() if "com" in name]


def test_a_floating_base_replay_moves_every_link_with_the_base(
    whole_body: tuple[Stack, Path], track: TreeTrack
) -> None:
    stack, path = whole_body
    table = columns(path)
    base = np.column_stack([table[f"base_{axis}_m"] for axis in "xyz"])
    # The base moves in this run: the hand's reach shifts the hips.
    assert np.linalg.norm(base[-1] - base[0]) > 0.01
    tree = stack.tree
    drawing = track.drawing
    for k in (0, len(track.time) - 1):
        q = track.joint_positions[k]
        np.testing.assert_allclose(q[:3], base[k])
        # The root's point is the base's measured position; every link's mesh is on its
        # frame of the moved tree.
        np.testing.assert_allclose(track.points[k][0], base[k], atol=1e-12)
        frames = tree.forward_kinematics(q)[1]
        poses = drawing.visual_poses(q)
        for visual, pose in zip(track.model.visuals, poses, strict=True):
            np.testing.assert_allclose(pose, frames[visual.frame] @ visual.origin, atol=1e-12)


def test_the_ground_is_the_stacks_floor_polygon_and_contacts(
    whole_body: tuple[Stack, Path], track: TreeTrack
) -> None:
    stack, _ = whole_body
    polygon = polygon_of(stack)
    ground = track.model.ground
    assert ground is not None
    # The soles are drawn as contacts, the hand as a frame task.
    contacts = [goal.frame for goal in track.model.goals if goal.contact]
    assert contacts == list(SOLES)
    assert [goal.frame for goal in track.model.goals if not goal.contact] == [
        "gripper_right_base_link"
    ]
    # The floor is where the soles are held.
    soles = [
        contact.target[2, 3] for contact in stack.constraints if isinstance(contact, FrameTask)
    ]
    assert len(soles) == len(SOLES)
    assert ground.height == pytest.approx(min(soles))
    np.testing.assert_array_equal(ground.polygon, polygon.vertices)
    assert ground.margin == MARGIN_M
    # The shrunk polygon: each corner on the edge of the polygon shrunk by the margin.
    assert len(ground.shrunk) == len(polygon.vertices)
    for corner in ground.shrunk:
        assert polygon.clearance(corner) == pytest.approx(0.0, abs=1e-12)
    inset = ground.polygon.mean(axis=0) - ground.shrunk.mean(axis=0)
    np.testing.assert_allclose(inset, 0.0, atol=1e-12)
    width = np.ptp(ground.polygon, axis=0) - np.ptp(ground.shrunk, axis=0)
    np.testing.assert_allclose(width, 2 * MARGIN_M, atol=1e-12)


def test_a_stack_without_contacts_or_polygon_has_no_ground() -> None:
    dual = limited_humanoid_tree()
    bare = Stack(dual, [[PostureTask(dual, np.zeros(dual.joint_count))]], limits=[JointBox()])
    assert tree_model(bare).ground is None


def test_the_com_follows_the_run(whole_body: tuple[Stack, Path], track: TreeTrack) -> None:
    stack, path = whole_body
    table = columns(path)
    recorded = np.column_stack([table[f"com_{axis}_m"] for axis in "xyz"])
    np.testing.assert_allclose(track.com, recorded, atol=1e-12)
    # The marker's colour is where the limit's own clearance puts the CoM at each sample.
    polygon = polygon_of(stack)
    clearance = np.array([polygon.clearance(c[:2]) for c in recorded])
    expected = np.where(clearance >= 0.0, INSIDE, np.where(clearance >= -MARGIN_M, MARGIN, OUTSIDE))
    np.testing.assert_array_equal(track.com_states, expected)
    assert np.any(track.com_states == INSIDE)
    assert not np.any(track.com_states == OUTSIDE)


def test_the_com_marker_is_coloured_by_where_it_projects(
    whole_body: tuple[Stack, Path], track: TreeTrack
) -> None:
    stack, _ = whole_body
    polygon = polygon_of(stack)
    q = track.joint_positions[0]
    com = track.com[0]
    # Shift the whole robot along x: its CoM moves with its base.
    edge = float(np.max(polygon.vertices[:, 0]))
    shifts = [0.0, edge - com[0] - MARGIN_M / 2.0, edge - com[0] + 0.05]
    moved = np.repeat(q[None], len(shifts), axis=0)
    moved[:, 0] += shifts
    shifted = TreeTrack.from_samples(
        "shifted", track.model, np.arange(3.0), moved, np.full((3, 3, 4, 4), np.nan)
    )
    np.testing.assert_allclose(shifted.com[:, 0], com[0] + np.array(shifts), atol=1e-12)
    np.testing.assert_array_equal(shifted.com_states, [INSIDE, MARGIN, OUTSIDE])
    assert len({tuple(c) for c in BALANCE_COLOURS}) == 3


def near(image: np.ndarray, colour: tuple[int, int, int], tolerance: int = 40) -> np.ndarray:
    mask: np.ndarray = np.all(np.abs(image.astype(int) - colour) < tolerance, axis=2)
    return mask


def edge_middles(corners: FloatArray, height: float) -> FloatArray:
    """The middle of each edge of a closed polygon (k, 2) at ``height`` [m], (k, 3)."""
    middles = (corners + np.roll(corners, -1, axis=0)) / 2.0
    return np.column_stack([middles, np.full(len(middles), height)])


def test_an_animation_still_draws_the_polygons_and_the_com_marker(track: TreeTrack) -> None:
    from mpl_toolkits.mplot3d import proj3d

    from pyclik.view.animate import render_frames

    width, height = 640, 480
    frames, _ = render_frames([("talos", [track])], width=width, height=height, at=0.2)
    still = frames[0]
    axes = frames._panels[0].axes

    def pixels(points: FloatArray) -> np.ndarray:
        x, y, _ = proj3d.proj_transform(points[:, 0], points[:, 1], points[:, 2], axes.get_proj())
        display = axes.transData.transform(np.column_stack([x, y]))
        return np.round(np.column_stack([display[:, 0], height - display[:, 1]])).astype(int)

    ground = track.model.ground
    assert ground is not None
    for corners, colour in ((ground.polygon, SUPPORT_COLOUR), (ground.shrunk, SHRUNK_COLOUR)):
        drawn = near(still, colour)
        for u, v in pixels(edge_middles(corners, ground.height)):
            assert drawn[v - 3 : v + 4, u - 3 : u + 4].any(), (corners, u, v)
    # The CoM and its projection on the floor, in the colour of where it projects.
    k = track.index(0.2)
    com = track.com[k]
    red, green, blue = (int(c) for c in BALANCE_COLOURS[track.com_states[k]])
    marked = near(still, (red, green, blue))
    for u, v in pixels(np.array([com, [com[0], com[1], ground.height]])):
        assert marked[v - 2 : v + 3, u - 2 : u + 3].all(), (u, v)
    # Without the ground, none of it is drawn.
    bare = TreeTrack.from_samples(
        "bare",
        replace(track.model, ground=None),
        track.time,
        track.joint_positions,
        np.full((len(track.time), 3, 4, 4), np.nan),
    )
    plain = render_frames([("talos", [bare])], width=width, height=height, at=0.2)[0][0]
    assert not near(plain, SHRUNK_COLOUR).any()


def test_the_browser_view_draws_the_polygons_and_the_com_marker(track: TreeTrack) -> None:
    from pyclik.view.browser import BrowserView
    from pyclik.view.screenshot import open_page
    from view.test_browser import HEIGHT, WIDTH, changed_near, image, project

    ground = track.model.ground
    assert ground is not None
    shown = BrowserView({track.name: track.model}, port=0)
    try:
        shown.show([track])
        (nodes,) = shown._nodes.values()
        drawn_ground = nodes.ground
        assert drawn_ground is not None
        # The floor's grid at the soles' height, the two polygons' edges on it.
        assert shown.floor.position[2] == pytest.approx(ground.height)
        for handle, corners in zip(
            drawn_ground.polygons, (ground.polygon, ground.shrunk), strict=True
        ):
            ring = np.column_stack([corners, np.full(len(corners), ground.height)])
            np.testing.assert_allclose(handle.points[:, 0], ring, atol=1e-6)
            np.testing.assert_allclose(handle.points[:, 1], np.roll(ring, -1, axis=0), atol=1e-6)
        # The CoM and its ground projection at the first sample, coloured by where it is.
        com = track.com[0]
        np.testing.assert_allclose(
            drawn_ground.com.batched_positions, [com, [com[0], com[1], ground.height]], atol=1e-6
        )
        np.testing.assert_array_equal(
            drawn_ground.com.batched_colors, BALANCE_COLOURS[[track.com_states[0]] * 2]
        )
        # The soles are small axes, without the desired frames and paths of the hand.
        contacts = [goal.contact for goal in track.model.goals]
        assert [d is None for d in nodes.desired] == contacts
        assert [p is None for p in nodes.paths] == contacts
        with open_page(shown.url, WIDTH, HEIGHT) as opened:
            drawn = image(opened.steady_screenshot())
            for handle in [*drawn_ground.polygons, drawn_ground.com, drawn_ground.drop]:
                handle.visible = False
            bare = image(opened.steady_screenshot())
            (client,) = shown.server.get_clients().values()
    finally:
        shown.close()
    # Where the polygons' edges and the CoM's markers project, the page drew something.
    edges = np.concatenate(
        [edge_middles(c, ground.height) for c in (ground.polygon, ground.shrunk)]
    )
    assert changed_near(bare, drawn, project(client, edges)) >= len(edges) // 2
    markers = project(client, drawn_ground.com.batched_positions)
    assert changed_near(bare, drawn, markers) == 2
