"""Tests of pyclik.robot.collision and pyclik.robot.meshes: shapes, URDF, meshes, pairs, files."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import coal
import numpy as np
import pytest
import yourdfpy

from helpers import PANDA_URDF, TALOS_URDF
from pyclik.config import build_tree_simulation
from pyclik.errors import ConfigError, InvalidInputError, NotARotationError, UrdfError
from pyclik.geometry.rotations import rpy_matrix
from pyclik.paper.humanoid import humanoid_shapes, humanoid_tree
from pyclik.robot.collision import (
    BOX,
    CAPSULE,
    SPHERE,
    Box,
    Capsule,
    CollisionModel,
    Shape,
    Sphere,
    drop_overlapping,
    urdf_shapes,
)
from pyclik.robot.meshes import bounding_capsule, mesh_capsule, read_vertices
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray

# -- coal as the distance oracle ------------------------------------------------------------


def _coal_object(shape: Shape) -> tuple[object, object]:
    """``shape`` (in the world) as coal's geometry and its placement."""
    if isinstance(shape, Sphere):
        return coal.Sphere(shape.radius), coal.Transform3s(np.eye(3), shape.center)
    if isinstance(shape, Box):
        return coal.Box(2.0 * shape.half_extents), coal.Transform3s(shape.rotation, shape.center)
    axis = shape.end - shape.start
    length = float(np.linalg.norm(axis))
    if length < 1e-12:
        return coal.Sphere(shape.radius), coal.Transform3s(np.eye(3), shape.start)
    z = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    rotation = np.column_stack([x, np.cross(z, x), z])
    centre = (shape.start + shape.end) / 2.0
    return coal.Capsule(shape.radius, length), coal.Transform3s(rotation, centre)


def _coal_distance(first: Shape, second: Shape) -> float:
    a, placement_a = _coal_object(first)
    b, placement_b = _coal_object(second)
    result = coal.DistanceResult()
    coal.distance(a, placement_a, b, placement_b, coal.DistanceRequest(), result)
    return float(result.min_distance)


def _link_distance(model: CollisionModel, first: str, second: str, q: FloatArray) -> float:
    """The least coal distance between two links' shapes at ``q`` [m]."""
    return min(
        _coal_distance(a, b)
        for a in model.link_shapes_at(q, first)
        for b in model.link_shapes_at(q, second)
    )


def _inside(capsule: Capsule, points: FloatArray, tolerance: float = 1e-9) -> bool:
    """Whether every point lies within the capsule."""
    axis = capsule.end - capsule.start
    span = float(axis @ axis)
    t = np.zeros(len(points)) if span == 0.0 else (points - capsule.start) @ axis / span
    nearest = capsule.start + np.clip(t, 0.0, 1.0)[:, None] * axis
    return bool(np.all(np.linalg.norm(points - nearest, axis=1) <= capsule.radius + tolerance))


# -- shapes -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "error", "words"),
    [
        (
            lambda: Capsule(np.array([0, 0, 0], float), np.array([0, 0, 1], float), -0.01),
            InvalidInputError,
            "Capsule.radius",
        ),
        (
            lambda: Capsule(np.array([0, 0, np.nan], float), np.array([0, 0, 1], float), 0.1),
            InvalidInputError,
            "Capsule.start",
        ),
        (lambda: Sphere(np.array([0, 0, 0], float), -1.0), InvalidInputError, "Sphere.radius"),
        (
            lambda: Box(np.array([0, 0, 0], float), np.eye(3), np.array([0.1, 0.0, 0.1], float)),
            InvalidInputError,
            "half_extents",
        ),
        (
            lambda: Box(
                np.array([0, 0, 0], float), 2 * np.eye(3), np.array([0.1, 0.1, 0.1], float)
            ),
            NotARotationError,
            "rotation",
        ),
        (
            lambda: Box(np.array([0, 0, 0], float), -np.eye(3), np.array([0.1, 0.1, 0.1], float)),
            NotARotationError,
            "rotation",
        ),
    ],
)
def test_bad_shapes_are_one_line_errors(
    make: Callable[[], Shape], error: type[Exception], words: str
) -> None:
    with pytest.raises(error, match=words) as raised:
        make()
    assert "\n" not in str(raised.value)


def test_placed_shapes_move_rigidly() -> None:
    rng = np.random.default_rng(3)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rpy_matrix(*rng.normal(size=3)), rng.normal(size=3)
    box = Box(
        np.array([0.1, 0.2, 0.3], float),
        rpy_matrix(0.3, -0.2, 0.1),
        np.array([0.1, 0.2, 0.3], float),
    ).placed(pose)
    np.testing.assert_allclose(
        box.pose,
        pose
        @ Box(
            np.array([0.1, 0.2, 0.3], float),
            rpy_matrix(0.3, -0.2, 0.1),
            np.array([0.1, 0.2, 0.3], float),
        ).pose,
    )
    capsule = Capsule(np.array([0, 0, 0], float), np.array([0, 0, 1], float), 0.1).placed(pose)
    np.testing.assert_allclose(capsule.start, pose[:3, 3])
    np.testing.assert_allclose(capsule.end, pose[:3, 3] + pose[:3, 2])


# -- URDF primitives ------------------------------------------------------------------------

PRIMITIVES_URDF = """<robot name="primitives">
  <link name="base">
    <collision><origin xyz="0 0 0.1"/><geometry><box size="0.4 0.2 0.1"/></geometry></collision>
  </link>
  <link name="arm">
    <collision>
      <origin xyz="0 0 0.25" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </collision>
  </link>
  <link name="tip">
    <collision><origin xyz="0.02 0 0"/><geometry><sphere radius="0.03"/></geometry></collision>
    <collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision>
  </link>
  <link name="bare"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="arm"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="arm"/><child link="tip"/><origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <joint name="fixed_tag" type="fixed"><parent link="tip"/><child link="bare"/></joint>
</robot>"""


def _primitives(tmp_path: Path) -> tuple[KinematicTree, CollisionModel]:
    urdf = tmp_path / "primitives.urdf"
    urdf.write_text(PRIMITIVES_URDF)
    tree = KinematicTree.from_urdf(urdf)
    return tree, CollisionModel(tree, urdf_shapes(tree, urdf, cache=tmp_path / "cache"))


def test_urdf_primitives_become_shapes_in_their_link_frames(tmp_path: Path) -> None:
    _, model = _primitives(tmp_path)
    assert model.links == ("base", "arm", "tip")
    (box,) = model.shapes["base"]
    assert isinstance(box, Box)
    np.testing.assert_allclose(box.center, [0, 0, 0.1])
    np.testing.assert_allclose(box.half_extents, [0.2, 0.1, 0.05])
    (capsule,) = model.shapes["arm"]
    assert isinstance(capsule, Capsule)
    assert capsule.radius == pytest.approx(0.05)
    # The cylinder lies along the link's x axis (rpy pitch π/2), centred at z = 0.25.
    ends = sorted([capsule.start.tolist(), capsule.end.tolist()])
    np.testing.assert_allclose(ends, [[-0.25, 0, 0.25], [0.25, 0, 0.25]], atol=1e-12)
    sphere, small_box = model.shapes["tip"]
    assert isinstance(sphere, Sphere)
    assert isinstance(small_box, Box)
    np.testing.assert_allclose(sphere.center, [0.02, 0, 0])


def test_cylinder_capsule_holds_the_cylinder(tmp_path: Path) -> None:
    _, model = _primitives(tmp_path)
    (capsule,) = model.shapes["arm"]
    assert isinstance(capsule, Capsule)
    angles = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    rim = np.stack([np.zeros_like(angles), 0.05 * np.cos(angles), 0.05 * np.sin(angles)], 1)
    corners = np.concatenate([rim + np.array([x, 0.0, 0.25]) for x in (-0.25, 0.25)])
    assert _inside(capsule, corners)


def test_world_arrays_follow_the_frames(tmp_path: Path) -> None:
    tree, model = _primitives(tmp_path)
    q = np.array([0.4, -0.7])
    world = model.world_shapes(q)
    assert world.capsule_ends.shape == (1, 2, 3)
    assert world.sphere_centres.shape == (1, 3)
    assert world.box_centres.shape == (2, 3)
    arm = tree.frame_pose(q, "arm")
    (capsule,) = model.shapes["arm"]
    assert isinstance(capsule, Capsule)
    np.testing.assert_allclose(world.capsule_ends[0, 0], capsule.placed(arm).start)
    tip = tree.frame_pose(q, "tip")
    np.testing.assert_allclose(world.sphere_centres[0], tip[:3, :3] @ [0.02, 0, 0] + tip[:3, 3])
    np.testing.assert_allclose(world.box_rotations[1], tip[:3, :3], atol=1e-15)
    np.testing.assert_allclose(world.box_half_extents, [[0.2, 0.1, 0.05], [0.01, 0.01, 0.01]])
    # Every shape as the numpy path moves it (frame_pose, then Shape.placed).
    placed = [shape for link in model.links for shape in model.link_shapes_at(q, link)]
    boxes = [shape for shape in placed if isinstance(shape, Box)]
    np.testing.assert_allclose(world.box_centres, [box.center for box in boxes], atol=1e-15)
    np.testing.assert_allclose(world.box_rotations, [box.rotation for box in boxes], atol=1e-15)
    spheres = [shape for shape in placed if isinstance(shape, Sphere)]
    np.testing.assert_allclose(world.sphere_centres, [sphere.center for sphere in spheres])
    capsules = [shape for shape in placed if isinstance(shape, Capsule)]
    np.testing.assert_allclose(world.capsule_ends, [[c.start, c.end] for c in capsules])


def test_shape_pairs_index_the_packed_arrays(tmp_path: Path) -> None:
    _, model = _primitives(tmp_path)
    # base-arm and arm-tip are parent and child: only base-tip is checked.
    assert model.pairs == (("base", "tip"),)
    np.testing.assert_array_equal(model.shape_pairs, [[SPHERE, 0, BOX, 0], [BOX, 0, BOX, 1]])
    assert CAPSULE == 0


def test_a_fixed_link_shares_its_body(tmp_path: Path) -> None:
    urdf = tmp_path / "fixed.urdf"
    urdf.write_text(PRIMITIVES_URDF)
    tree = KinematicTree.from_urdf(urdf)
    shapes = {**urdf_shapes(tree, urdf), "bare": (Sphere(np.array([0, 0, 0.1], float), 0.01),)}
    model = CollisionModel(tree, shapes)
    assert ("tip", "bare") not in model.pairs
    assert ("base", "bare") in model.pairs


# -- meshes -------------------------------------------------------------------------------


def _cylinder_triangles(radius: float, length: float, rng: np.random.Generator) -> FloatArray:
    """Triangles (t, 3, 3) of a cylinder's side along a tilted axis, off the origin [m]."""
    angles = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    heights = np.linspace(-length / 2, length / 2, 9)
    ring = np.stack([radius * np.cos(angles), radius * np.sin(angles)], 1)
    points = np.array([[x, y, z] for z in heights for x, y in ring])
    rotation = rpy_matrix(*rng.normal(size=3))
    points = points @ rotation.T + np.array([0.3, -0.1, 0.2])
    triangles: FloatArray = points[: (len(points) // 3) * 3].reshape(-1, 3, 3)
    return triangles


def _write_binary_stl(path: Path, triangles: FloatArray, header: bytes = b"binary") -> None:
    record = np.zeros(
        len(triangles), [("normal", "<f4", (3,)), ("vertices", "<f4", (3, 3)), ("a", "<u2")]
    )
    record["vertices"] = triangles
    path.write_bytes(
        header.ljust(80, b" ") + np.array([len(triangles)], "<u4").tobytes() + record.tobytes()
    )


def _write_ascii_stl(path: Path, triangles: FloatArray) -> None:
    facets = "".join(
        "facet normal 0 0 0\n outer loop\n"
        + "".join(f"  vertex {x:.9e} {y:.9e} {z:.9e}\n" for x, y, z in triangle)
        + " endloop\nendfacet\n"
        for triangle in triangles
    )
    path.write_text(f"solid cylinder\n{facets}endsolid cylinder\n")


@pytest.mark.parametrize("kind", ["binary", "ascii", "binary_solid_header"])
def test_stl_fit_holds_every_vertex_and_is_tight(tmp_path: Path, kind: str) -> None:
    rng = np.random.default_rng(7)
    triangles = _cylinder_triangles(0.04, 0.3, rng)
    path = tmp_path / "cylinder.STL"
    if kind == "ascii":
        _write_ascii_stl(path, triangles)
    else:
        _write_binary_stl(path, triangles, b"solid made" if kind.endswith("header") else b"x")
    vertices = read_vertices(path)
    np.testing.assert_allclose(vertices, triangles.reshape(-1, 3), atol=1e-6)
    start, end, radius = mesh_capsule(path, np.ones(3), tmp_path / "cache")
    assert _inside(Capsule(start, end, radius), vertices)
    assert radius == pytest.approx(0.04, rel=0.03)
    # The mesh is the side alone: its rims, at the full radius, bound the segment's ends.
    assert np.linalg.norm(end - start) == pytest.approx(0.3, rel=0.03)


def test_obj_vertices_and_scale(tmp_path: Path) -> None:
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3.0]])
    path = tmp_path / "tetra.obj"
    path.write_text(
        "# a tetrahedron\n"
        + "".join(f"v {x} {y} {z}\n" for x, y, z in points)
        + "vn 0 0 1\nf 1 2 3\nf 1 2 4\n"
    )
    np.testing.assert_allclose(read_vertices(path), points)
    scale = np.array([0.5, 0.5, 2.0])
    start, end, radius = mesh_capsule(path, scale, tmp_path / "cache")
    assert _inside(Capsule(start, end, radius), points * scale)


def test_collada_vertices_are_read(tmp_path: Path) -> None:
    link = PANDA_URDF.parents[1] / "meshes" / "visual" / "link1.dae"
    vertices = read_vertices(link)
    start, end, radius = bounding_capsule(vertices)
    assert len(vertices) > 100
    assert _inside(Capsule(start, end, radius), vertices)
    # Panda's link 1 is about 0.3 m long and 0.1 m thick: a fit in metres, not millimetres.
    assert 0.15 < float(np.ptp(vertices, axis=0).max()) < 0.5


def test_the_cache_is_used_and_a_changed_mesh_refitted(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    path, cache = tmp_path / "part.stl", tmp_path / "cache"
    _write_binary_stl(path, _cylinder_triangles(0.05, 0.2, rng))
    first = mesh_capsule(path, np.ones(3), cache)
    (entry,) = cache.glob("*.json")
    stored = json.loads(entry.read_text())
    assert stored["radius"] == pytest.approx(first[2])
    # A hit returns what the cache holds: prove it by changing the entry.
    entry.write_text(json.dumps({**stored, "radius": 0.5}))
    assert mesh_capsule(path, np.ones(3), cache)[2] == 0.5
    # Another scale and another content are other keys, fitted again.
    assert mesh_capsule(path, np.full(3, 2.0), cache)[2] == pytest.approx(2 * first[2])
    _write_binary_stl(path, _cylinder_triangles(0.08, 0.2, rng))
    assert mesh_capsule(path, np.ones(3), cache)[2] == pytest.approx(0.08, rel=0.03)
    assert len(list(cache.glob("*.json"))) == 3


def test_a_damaged_or_unwritable_cache_only_costs_time(tmp_path: Path) -> None:
    rng = np.random.default_rng(12)
    path = tmp_path / "part.stl"
    _write_binary_stl(path, _cylinder_triangles(0.05, 0.2, rng))
    blocked = tmp_path / "not_a_folder"
    blocked.write_text("a file where the cache folder would be")
    radius = mesh_capsule(path, np.ones(3), blocked / "capsules")[2]
    assert radius == pytest.approx(0.05, rel=0.03)
    cache = tmp_path / "cache"
    mesh_capsule(path, np.ones(3), cache)
    (entry,) = cache.glob("*.json")
    entry.write_text("{not json")
    assert mesh_capsule(path, np.ones(3), cache)[2] == pytest.approx(radius)
    assert json.loads(entry.read_text())["radius"] == pytest.approx(radius)


def test_the_default_cache_is_under_xdg_cache_home(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    path = tmp_path / "part.stl"
    _write_binary_stl(path, _cylinder_triangles(0.05, 0.2, np.random.default_rng(1)))
    mesh_capsule(path, np.ones(3))
    assert len(list((tmp_path / "pyclik" / "capsules").glob("*.json"))) == 1


@pytest.mark.parametrize("urdf", [PANDA_URDF, TALOS_URDF], ids=["panda", "talos"])
def test_robot_collision_meshes_are_fitted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, urdf: Path
) -> None:
    # The tree refuses the Panda's mimic finger joint: read a copy without it, its
    # package:// meshes found through ROS_PACKAGE_PATH.
    text = urdf.read_text()
    if "<mimic" in text:
        start = text.index("<mimic")
        text = text[:start] + text[text.index("/>", start) + 2 :]
    copy = tmp_path / urdf.name
    copy.write_text(text)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(urdf.parents[3]))
    tree = KinematicTree.from_urdf(copy)
    shapes = urdf_shapes(tree, copy, cache=tmp_path / "cache")
    robot = yourdfpy.URDF.load(str(urdf), load_meshes=False, build_scene_graph=False).robot
    meshes = 0
    for link in robot.links:
        for collision, shape in zip(link.collisions, shapes.get(link.name, ()), strict=True):
            mesh = collision.geometry.mesh
            if mesh is None:
                continue
            meshes += 1
            vertices = read_vertices(urdf.parents[2] / mesh.filename.split("/robots/")[-1])
            scale = np.ones(3) if mesh.scale is None else np.broadcast_to(mesh.scale, 3)
            origin = np.eye(4) if collision.origin is None else collision.origin
            points = (vertices * scale) @ origin[:3, :3].T + origin[:3, 3]
            assert isinstance(shape, Capsule), link.name
            assert _inside(shape, points, 1e-7), link.name
            assert 0.0 < shape.radius < 0.5, link.name
    assert meshes >= 8
    model = CollisionModel(tree, shapes)
    assert model.pairs
    assert model.world_shapes(tree.neutral()).capsule_ends.shape[0] >= meshes


# -- bad meshes -----------------------------------------------------------------------------


def _one_mesh_urdf(tmp_path: Path, filename: str) -> tuple[KinematicTree, Path]:
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(
        f"""<robot name="r"><link name="base"/>
        <link name="hand"><collision><geometry><mesh filename="{filename}"/></geometry>
        </collision></link>
        <joint name="j" type="revolute"><parent link="base"/><child link="hand"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""
    )
    return KinematicTree.from_urdf(urdf), urdf


@pytest.mark.parametrize(
    ("name", "content", "words"),
    [
        ("missing.stl", None, "collision mesh 'missing.stl' not found"),
        ("garbage.stl", b"\x01\x02not an stl at all", "expected a binary STL"),
        ("empty.stl", b"solid nothing\nendsolid nothing\n", "no vertices"),
        ("bad.obj", b"v 1 2 x\n", "line 1: malformed vertex"),
        ("short.obj", b"v 1 2\n", "line 1: expected 3 vertex"),
        ("bad.dae", b"<COLLADA><oops", "malformed Collada"),
        ("shape.ply", b"ply\n", "expected a mesh of format"),
    ],
)
def test_bad_meshes_are_one_line_errors_naming_link_and_file(
    tmp_path: Path, name: str, content: bytes | None, words: str
) -> None:
    if content is not None:
        (tmp_path / name).write_bytes(content)
    tree, urdf = _one_mesh_urdf(tmp_path, name)
    with pytest.raises(UrdfError, match=words) as raised:
        urdf_shapes(tree, urdf, cache=tmp_path / "cache")
    message = str(raised.value)
    assert "\n" not in message
    assert "link 'hand'" in message
    assert name in message


@pytest.mark.parametrize(
    ("geometry", "words"),
    [
        ('<sphere radius="-0.1"/>', "Sphere.radius"),
        ('<cylinder radius="-0.05" length="0.2"/>', "Capsule.radius"),
        ('<box size="0.1 0 0.1"/>', "Box.half_extents"),
    ],
)
def test_bad_urdf_primitives_are_one_line_errors_naming_the_link(
    tmp_path: Path, geometry: str, words: str
) -> None:
    urdf = tmp_path / "robot.urdf"
    urdf.write_text(
        f"""<robot name="r"><link name="base"/>
        <link name="hand"><collision><geometry>{geometry}</geometry></collision></link>
        <joint name="j" type="revolute"><parent link="base"/><child link="hand"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""
    )
    tree = KinematicTree.from_urdf(urdf)
    with pytest.raises(UrdfError, match=words) as raised:
        urdf_shapes(tree, urdf)
    assert "\n" not in str(raised.value)
    assert str(raised.value).startswith(f"{urdf}: link 'hand': <collision>: ")


def test_collada_without_pycollada_names_the_package(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "part.dae").write_text("<COLLADA/>")
    tree, urdf = _one_mesh_urdf(tmp_path, "part.dae")
    monkeypatch.setitem(__import__("sys").modules, "collada", None)
    with pytest.raises(UrdfError, match="needs pycollada") as raised:
        urdf_shapes(tree, urdf, cache=tmp_path / "cache")
    assert "part.dae" in str(raised.value)
    assert "link 'hand'" in str(raised.value)


# -- pairs --------------------------------------------------------------------------------


def test_humanoid_links_clear_each_other_at_q0() -> None:
    tree = humanoid_tree()
    model = CollisionModel(tree, humanoid_shapes())
    q0 = tree.neutral()
    assert len(model.pairs) == 15
    for first, second in model.pairs:
        assert _link_distance(model, first, second, q0) > 0.05, (first, second)
    # The adjacent ones left out touch at their joints (elbow, wrist, shoulder).
    for first, second in [("joint3", "joint5"), ("joint5", "joint7"), ("joint10", "joint12")]:
        assert _link_distance(model, first, second, q0) < 0.0


def test_humanoid_shapes_fit_the_dimensions() -> None:
    from pyclik.paper.humanoid import HumanoidDimensions

    dims = HumanoidDimensions(l2=0.3, l3=0.25, l4=0.1)
    tree = humanoid_tree(dims)
    model = CollisionModel(tree, humanoid_shapes(dims))
    world = model.world_shapes(tree.neutral())
    lengths = np.linalg.norm(world.capsule_ends[:, 1] - world.capsule_ends[:, 0], axis=1)
    np.testing.assert_allclose(lengths, [0.3, 0.25, 0.1] * 2)
    assert np.all((model.capsule_radii >= 0.04) & (model.capsule_radii <= 0.06))


def test_drop_overlapping_removes_pairs_that_touch_at_q() -> None:
    tree = humanoid_tree()
    model = CollisionModel(
        tree, humanoid_shapes(), pairs=[("joint3", "joint5"), ("joint5", "joint12")]
    )
    kept = drop_overlapping(
        model.pairs, lambda a, b, q: _link_distance(model, a, b, q), tree.neutral()
    )
    assert kept == (("joint5", "joint12"),)
    assert model.with_pairs(kept).pairs == kept


def test_exclude_filters_and_listed_pairs() -> None:
    tree = humanoid_tree()
    shapes = humanoid_shapes()
    everything = CollisionModel(tree, shapes).pairs
    no_torso = CollisionModel(tree, shapes, exclude=["torso"]).pairs
    assert no_torso == tuple(pair for pair in everything if "torso" not in pair)
    crossed = CollisionModel(tree, shapes, exclude=[["joint1?", "joint[357]"]]).pairs
    assert ("joint3", "joint12") not in crossed
    assert ("joint3", "joint7") in crossed
    assert len(crossed) == len(everything) - 9
    listed = CollisionModel(tree, shapes, pairs=[["joint12", "joint5"], ["joint5", "joint12"]])
    assert listed.pairs == (("joint5", "joint12"),)
    deeper = CollisionModel(tree, shapes, adjacent=2).pairs
    assert ("joint3", "joint7") not in deeper
    assert ("torso", "joint5") not in deeper


@pytest.mark.parametrize(
    ("arguments", "words"),
    [
        ({"pairs": [("joint3", "joint99")]}, "unknown link 'joint99' in a pair"),
        ({"pairs": [("joint3", "joint4")]}, "link 'joint4' of a pair carries no collision"),
        ({"pairs": [("joint3", "joint3")]}, "paired with itself"),
        ({"pairs": [("joint3",)]}, "a pair is two link names"),
        ({"exclude": ["elbow*"]}, "exclude pattern 'elbow\\*' matches no link"),
        ({"adjacent": 0}, "adjacent: expected a whole number"),
    ],
)
def test_bad_pairs_are_one_line_errors(arguments: dict[str, object], words: str) -> None:
    with pytest.raises(InvalidInputError, match=words) as raised:
        CollisionModel(humanoid_tree(), humanoid_shapes(), **arguments)  # type: ignore[arg-type]
    assert "\n" not in str(raised.value)


def test_an_unknown_shape_link_is_named() -> None:
    with pytest.raises(InvalidInputError, match="unknown frame 'elbow'"):
        CollisionModel(humanoid_tree(), {"elbow": (Sphere(np.array([0, 0, 0], float), 0.1),)})


# -- simulation files -----------------------------------------------------------------------


def _file(collision: object) -> dict[str, object]:
    return {
        "robot": {"builtin": "humanoid_tree"},
        "tasks": [[{"type": "posture", "gains": 0.1, "target": "current"}]],
        "simulation": {"time": 1.0},
        "collision": collision,
    }


def test_a_file_without_collision_has_no_model() -> None:
    data = _file({})
    del data["collision"]
    assert build_tree_simulation(data, "run.yaml").collision is None


def test_the_file_section_replaces_shapes_and_filters_pairs() -> None:
    setup = build_tree_simulation(
        _file(
            {
                "links": {
                    "joint7": [{"type": "sphere", "radius": 0.06}],
                    "joint14": [],
                    "torso": [
                        {
                            "type": "box",
                            "xyz": [0, 0, -0.2],
                            "rpy": [0, 0, "pi/2"],
                            "half_extents": [0.2, 0.1, 0.25],
                        }
                    ],
                },
                "exclude": [["torso", "joint1?"]],
            }
        ),
        "run.yaml",
    )
    model = setup.collision
    assert model is not None
    (hand,) = model.shapes["joint7"]
    assert isinstance(hand, Sphere)
    assert hand.radius == 0.06
    assert "joint14" not in model.links
    np.testing.assert_allclose(model.box_poses[0][:3, :3], rpy_matrix(0, 0, np.pi / 2), atol=1e-15)
    assert ("torso", "joint12") not in model.pairs
    assert ("torso", "joint5") in model.pairs
    listed = build_tree_simulation(_file({"pairs": [["joint5", "joint12"]]}), "run.yaml")
    assert listed.collision is not None
    assert listed.collision.pairs == (("joint5", "joint12"),)


def test_a_urdf_robot_file_reads_its_collisions(tmp_path: Path) -> None:
    (tmp_path / "primitives.urdf").write_text(PRIMITIVES_URDF)
    data = _file({"adjacent": 1})
    data["robot"] = {"urdf": "primitives.urdf"}
    setup = build_tree_simulation(data, str(tmp_path / "run.yaml"))
    assert setup.collision is not None
    assert setup.collision.links == ("base", "arm", "tip")


@pytest.mark.parametrize(
    ("collision", "words"),
    [
        ({"pairs": [["joint3", "hand"]]}, "collision.pairs: .*unknown link 'hand' in a pair"),
        (
            {
                "links": {
                    "joint3": [
                        {"type": "capsule", "start": [0, 0, 0], "end": [0, 0, 1], "radius": -0.05}
                    ]
                }
            },
            r"collision.links.joint3\[0\].radius: Capsule.radius \[m\]: expected a number >= 0",
        ),
        ({"links": {"hand": []}}, "collision.links.hand: .*unknown frame 'hand'"),
        ({"links": {"joint3": [{"type": "cone"}]}}, r"links.joint3\[0\].type: expected one of"),
        ({"links": {"joint3": [{"type": "sphere", "radius": 1, "side": 2}]}}, "unknown key"),
        ({"pairs": [["joint3", "joint5"]], "adjacent": 2}, "has no effect with pairs"),
        ({"exclude": "torso"}, "collision.exclude: expected a list of names"),
        ({"exclude": ["hand*"]}, "collision.exclude: .*'hand\\*' matches no link"),
        ({"colour": "red"}, "collision: unknown key"),
    ],
)
def test_bad_collision_sections_are_one_line_errors(collision: object, words: str) -> None:
    with pytest.raises(ConfigError, match=words) as raised:
        build_tree_simulation(_file(collision), "run.yaml")
    assert "\n" not in str(raised.value)
    assert str(raised.value).startswith("run.yaml: ")
