"""The 3-D view in the browser: ``pyclik view``, ``simulate --view``, ``ros controller --view``.

A :class:`BrowserView` serves a three.js page with `viser <https://viser.studio>`_ (the
``view`` extra) on a local port and draws, per arm or kinematic tree: the links as
cylinders and the joints as spheres along the joint frames of its model
(:class:`pyclik.view.scene.Drawing`), each joint coloured by how close it is to a position
limit (grey, orange near, red at it), and per target frame (an arm's tool, a tree's frame
tasks) its desired and actual frames and paths so far. A model read from a URDF with
visual meshes is drawn with them instead of cylinders, each posed from pyclik's forward
kinematics; its joints then show only near or at a limit. A tree's collision shapes and
its scene's obstacles are semi-transparent meshes, posed at each sample. A time
slider and a play checkbox replay a finished run; while a control loop runs, the view
follows it live until the slider is moved.

viser rather than meshcat or rerun: its client is one self-contained page inside the
wheel (no CDN, no internet needed, unlike meshcat's), it runs in the same Python process
with no separate viewer binary (rerun has one), and it has GUI inputs (the time slider)
and loads URDF meshes through yourdfpy.

Drawing never runs in the control loop's thread: :meth:`BrowserView.publish` only stores
the latest sample (a reference assignment); a daemon thread takes it at
:data:`DEFAULT_FPS`, computes the models' joint frames, keeps the history for the slider
and sends the scene updates. A sample is an arm's :data:`Sample` or a tree's
:data:`TreeSample`.
"""

from __future__ import annotations

import contextlib
import io
import signal
import threading
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from pyclik.errors import InvalidInputError, PyclikError
from pyclik.robot.chain import SerialChain
from pyclik.sim.simulation import SimulationResult
from pyclik.typing import FloatArray
from pyclik.view import DEFAULT_PORT
from pyclik.view.address import check_address
from pyclik.view.scene import (
    ACTUAL_PATH_COLOUR,
    BALANCE_COLOURS,
    CONTACT_FRAME_FRACTION,
    DESIRED_PATH_COLOUR,
    LIMIT_COLOURS,
    LIMIT_SIZES,
    LINK_COLOUR,
    MESH_JOINT_SIZES,
    OBSTACLE_COLOUR,
    ROBOT_SHAPE_COLOUR,
    SHAPE_OPACITY,
    SHRUNK_COLOUR,
    SUPPORT_COLOUR,
    ArmTrack,
    Drawing,
    FramePath,
    Ground,
    Track,
    TreeModel,
    TreeTrack,
    bounds,
    desired_from_columns,
    ground_points,
    load_meshes,
    model_shape_meshes,
    shape_poses,
)

if TYPE_CHECKING:
    from pyclik.sim.stack_run import StackSeries

START_TIMEOUT = 60.0
"""Seconds a :class:`LiveView` waits for its process to serve (it imports viser and numba's
kernels first) [s]."""

DEFAULT_FPS = 40.0
"""Scene updates per second the drawing thread aims at [1/s]. Above the 30 a page should
show: its frames and the updates are not in step, and a frame that comes after two
updates shows only the later one (docs/benchmarks.md, "The browser view")."""

SLIDER_UPDATES = 5.0
"""Times per second the time slider follows a live run or a replay [1/s]. Each move of it
makes the page lay out and draw its control panel again; at every frame, in software WebGL,
that took a tenth of the page's frames (docs/benchmarks.md, "The browser view")."""

MAX_PATH_SEGMENTS = 2000
"""The drawn paths keep at most this many segments (every k-th sample of a long run)."""

PATH_CHUNK = 250
"""Samples per chunk of a drawn path (see :class:`_Path`): a long run's path is a few
chunks, each one draw call."""

MAX_TRAIL_STEPS = 8
"""A drawn path puts at most this many points on the segment between two samples."""

LINK_RADIUS_FRACTION = 0.03
"""Link radius as a fraction of the arm's reach; joints are 1.6 times as wide."""

INSTALL_HINT = "pip install 'pyclik[view]'"

Sample = tuple[FloatArray, FloatArray | None, FloatArray | None]
"""One arm's live sample: ``(q [rad], p_d [m] or None, R_d or None)``."""

TreeSample = tuple[FloatArray, Mapping[str, FloatArray | None]]
"""One tree's live sample: ``(q, desired)``, ``q`` its configuration (n_q,) [rad or m] and
``desired`` the desired pose (4, 4) [m] of each frame task by name (its
:attr:`~pyclik.view.scene.FrameGoal.task`), or None for none: a frame task's in the world,
a relative task's frame B's in frame A (the task's target). A task left out has none."""

Model = SerialChain | TreeModel
"""What a view draws: an arm or a tree."""


def check_render_scale(scale: float | None) -> float | None:
    """``scale`` if it is None or a number in (0, 4] (a :class:`BrowserView`'s).

    Raises:
        InvalidInputError: Naming the value.
    """
    if scale is not None and not (isinstance(scale, int | float) and 0.0 < scale <= 4.0):
        raise InvalidInputError(f"view: render_scale: expected a number in (0, 4], got {scale!r}")
    return scale


def import_viser() -> Any:
    """The viser module, or a :class:`~pyclik.errors.PyclikError` saying how to install it."""
    try:
        import viser
    except ImportError as exc:
        raise PyclikError(
            f"the 3-D view needs viser, which is not installed: {INSTALL_HINT}"
        ) from exc
    return viser


def _z_to(directions: FloatArray) -> FloatArray:
    """Unit quaternions ``(w, x, y, z)`` turning +z onto each unit direction, (N, 4).

    The half-way quaternion ``(1 + z·d, z × d)``, normalised; for ``d = −z``, a half turn
    about x.
    """
    d = directions
    q = np.zeros((len(d), 4))
    q[:, 0], q[:, 1], q[:, 2] = 1.0 + d[:, 2], -d[:, 1], d[:, 0]
    norm = np.linalg.norm(q, axis=1)
    flipped = norm < 1e-9
    q[flipped] = (0.0, 1.0, 0.0, 0.0)
    norm[flipped] = 1.0
    q /= norm[:, None]
    return q


def _wxyz(rotation: FloatArray) -> FloatArray:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix (viser's convention)."""
    from viser import transforms

    wxyz: FloatArray = np.asarray(transforms.SO3.from_matrix(rotation).wxyz, dtype=np.float64)
    return wxyz


def _trail(points: FloatArray, spacing: float) -> FloatArray:
    """Points along the polyline through ``points`` [m], at most ``spacing`` [m] apart.

    Each segment is cut into equal steps, at most :data:`MAX_TRAIL_STEPS` of them (a
    faster segment shows gaps rather than costing unbounded points). Segments with a
    non-finite end (no desired pose) are left out.
    """
    finite = np.all(np.isfinite(points), axis=1)
    if len(points) < 2:
        return points[finite]
    steps = points[1:] - points[:-1]
    kept = finite[1:] & finite[:-1]
    lengths = np.where(kept, np.linalg.norm(np.where(kept[:, None], steps, 0.0), axis=1), 0.0)
    counts = np.where(kept, np.clip(np.ceil(lengths / spacing), 1, MAX_TRAIL_STEPS), 0)
    counts = counts.astype(np.int64)
    segment = np.repeat(np.arange(len(steps)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    fraction = (np.arange(len(segment)) - first) / np.repeat(counts, counts)
    trail = points[segment] + fraction[:, None] * steps[segment]
    return np.concatenate([trail, points[-1:]]) if finite[-1] else trail


class _Path:
    """A path drawn as a trail of points, in chunks: only the last, growing chunk is resent.

    A chunk holds :data:`PATH_CHUNK` samples and, once full, is sent once and kept; the
    growing chunk's points are updated in place, so a frame sends at most one chunk and
    adds no scene node, however long the path. Samples are thinned to keep the path under
    :data:`MAX_PATH_SEGMENTS`, with a stride that only doubles (then every chunk is drawn
    anew, once per doubling). Points, closer than their size, rather than lines: viser's
    lines are three.js's wide lines, a quad per segment, which in software WebGL cost
    about 7 ms per chunk and frame against 1 ms for points (docs/benchmarks.md, "The browser view").
    """

    def __init__(self, server: Any, name: str, colour: tuple[int, int, int], size: float) -> None:
        self._server, self._name, self._colour, self._size = server, name, colour, size
        self._stride = 1
        self._chunks: dict[int, tuple[Any, int]] = {}
        """Per chunk index, its node and the end (exclusive) of the samples it shows."""

    def draw(self, positions: FloatArray, k: int) -> None:
        """Show the path through ``positions[: k + 1]`` [m]."""
        stride = self._stride
        while len(positions) > stride * MAX_PATH_SEGMENTS:
            stride *= 2
        if stride != self._stride:
            self._stride = stride
            self._remove(0)
        span = PATH_CHUNK * stride
        last = k // span
        self._remove(last + 1)
        for index in range(last + 1):
            start = index * span
            end = min(start + span, k) + 1
            shown = self._chunks.get(index)
            if shown is not None and shown[1] == end:
                continue
            samples = positions[start:end:stride]
            if (end - 1 - start) % stride:
                samples = np.concatenate([samples, positions[end - 1 : end]])
            trail = _trail(samples, 0.5 * self._size).astype(np.float32)
            visible = len(trail) > 0
            points = trail if visible else np.zeros((1, 3), np.float32)
            if shown is None:
                handle = self._server.scene.add_point_cloud(
                    f"{self._name}/{index}",
                    points,
                    self._colour,
                    point_size=self._size,
                    point_shape="circle",
                    precision="float32",
                    point_shading="flat",
                    visible=visible,
                )
            else:
                handle = shown[0]
                handle.points = points
                if handle.visible != visible:
                    handle.visible = visible
            self._chunks[index] = (handle, end)

    def _remove(self, first: int) -> None:
        for index in [i for i in self._chunks if i >= first]:
            self._chunks.pop(index)[0].remove()


class _Recording:
    """A live model's samples, appended by the drawing thread, as a growing track."""

    def __init__(self, name: str, model: Model) -> None:
        self.name = name
        self.model = model
        self.drawing = Drawing(model)
        self.count = 0
        goals = len(self.drawing.goal_names)
        size = 1024
        # Counted at the neutral configuration: all zeros is none for a floating base (its
        # quaternion would have no norm).
        start = np.zeros(model.dof) if isinstance(model, SerialChain) else model.tree.neutral()
        q = start.shape[0]
        points = self.drawing.points(start).shape[0]
        self._arrays: dict[str, np.ndarray] = {
            "time": np.empty(size),
            "joint_positions": np.empty((size, q)),
            "points": np.empty((size, points, 3)),
            "states": np.empty((size, len(self.drawing.joint_points)), dtype=np.int8),
            "desired": np.empty((size, goals, 4, 4)),
            "actual": np.empty((size, goals, 4, 4)),
            "com": np.empty((size, 3)),
        }

    def append(self, t: float, sample: Sample | TreeSample) -> None:
        q, desired = _desired_poses(self.model, sample)
        if self.count == self._arrays["time"].shape[0]:
            self._arrays = {
                key: np.concatenate([array, np.empty_like(array)])
                for key, array in self._arrays.items()
            }
        k, a = self.count, self._arrays
        drawn = self.drawing.sample(q, desired)
        a["time"][k] = t
        a["joint_positions"][k] = q
        a["points"][k] = drawn.points
        a["states"][k] = drawn.states
        a["desired"][k] = drawn.desired
        a["actual"][k] = drawn.actual
        a["com"][k] = drawn.com
        self.count += 1

    def track(self) -> Track:
        """The samples so far (views, not copies)."""
        a = {key: array[: self.count] for key, array in self._arrays.items()}
        desired, actual = a["desired"], a["actual"]
        if isinstance(self.model, SerialChain):
            return ArmTrack(
                self.name,
                self.model,
                a["time"],
                a["joint_positions"],
                a["points"],
                a["states"],
                desired[:, 0, :3, 3],
                desired[:, 0, :3, :3],
                actual[:, 0, :3, 3],
                actual[:, 0, :3, :3],
            )
        paths = tuple(
            FramePath(
                name,
                desired[:, g, :3, 3],
                desired[:, g, :3, :3],
                actual[:, g, :3, 3],
                actual[:, g, :3, :3],
            )
            for g, name in enumerate(self.drawing.goal_names)
        )
        return TreeTrack(
            self.name,
            self.model,
            a["time"],
            a["joint_positions"],
            a["points"],
            a["states"],
            paths,
            a["com"],
        )


def _desired_poses(model: Model, sample: Sample | TreeSample) -> tuple[FloatArray, FloatArray]:
    """A live sample's ``q`` and its target frames' desired poses, (G, 4, 4), NaN for none."""
    if isinstance(model, SerialChain):
        q, position, rotation = cast(Sample, sample)
        desired = np.full((1, 4, 4), np.nan)
        if position is not None and rotation is not None:
            desired[0, :3, :3], desired[0, :3, 3] = rotation, position
            desired[0, 3] = (0.0, 0.0, 0.0, 1.0)
        return q, desired
    q, wanted = cast(TreeSample, sample)
    desired = np.full((len(model.goals), 4, 4), np.nan)
    for g, goal in enumerate(model.goals):
        pose = wanted.get(goal.task)
        if pose is not None:
            desired[g] = pose
    return q, desired


class _MeshNodes:
    """An arm's URDF meshes: a node per chain frame they move with, each mesh fixed below it.

    viser composes a node's pose with its parent's, so a frame sends one pose per moving
    chain frame, however many meshes hang on it.
    """

    def __init__(self, server: Any, prefix: str, meshes: Sequence[tuple[Any, Any]]) -> None:
        self.frames: dict[int, Any] = {}
        for index, (visual, mesh) in enumerate(meshes):
            parent = self.frames.get(visual.frame)
            if parent is None:
                parent = server.scene.add_frame(f"{prefix}/meshes/{visual.frame + 1}", False)
                self.frames[visual.frame] = parent
            name = f"{parent.name}/{index}"
            pose = {"position": visual.origin[:3, 3], "wxyz": _wxyz(visual.origin[:3, :3])}
            if visual.colour is None:
                server.scene.add_mesh_trimesh(name, mesh, **pose)
            else:
                red, green, blue, alpha = visual.colour
                server.scene.add_mesh_simple(
                    name,
                    mesh.vertices,
                    mesh.faces,
                    color=(red, green, blue),
                    opacity=alpha if alpha < 1.0 else None,
                    **pose,
                )

    def draw(self, drawing: Drawing, q: FloatArray) -> None:
        """Pose every mesh for joint positions ``q`` [rad or m]."""
        frames = drawing.frames(q)
        for frame, handle in self.frames.items():
            if frame >= 0:
                handle.position = frames[frame][:3, 3]
                handle.wxyz = _wxyz(frames[frame][:3, :3])


class _ModelNodes:
    """The scene nodes of one arm or tree, updated in place each frame."""

    def __init__(self, server: Any, name: str, model: Model) -> None:
        import trimesh

        prefix = f"/arms/{name}"
        drawing = Drawing(model)
        meshes = load_meshes(model)
        self.meshes = None if meshes is None else _MeshNodes(server, prefix, meshes)
        self.joint_sizes = LIMIT_SIZES if meshes is None else MESH_JOINT_SIZES
        radius = LINK_RADIUS_FRACTION * max(drawing.reach, 0.1)
        self.radius = radius
        cylinder = trimesh.creation.cylinder(radius=1.0, height=1.0, sections=10)
        sphere = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        links, joints = len(drawing.segments), len(drawing.joint_points)
        self.links = server.scene.add_batched_meshes_simple(
            f"{prefix}/links",
            cylinder.vertices,
            cylinder.faces,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (links, 1)),
            batched_positions=np.zeros((links, 3)),
            batched_scales=np.zeros((links, 3)),
            batched_colors=LINK_COLOUR,
            lod="off",
            visible=meshes is None,
        )
        self.joints = server.scene.add_batched_meshes_simple(
            f"{prefix}/joints",
            sphere.vertices,
            sphere.faces,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (joints, 1)),
            batched_positions=np.zeros((joints, 3)),
            batched_scales=np.zeros(joints),
            batched_colors=np.repeat(LIMIT_COLOURS[:1], joints, axis=0),
            lod="off",
        )
        length = 4.0 * radius
        self.desired: list[Any] = []
        """Per target frame, its desired frame's node; None for a contact's."""
        self.actual: list[Any] = []
        """Per target frame, its actual frame's node."""
        self.paths: list[tuple[_Path, _Path] | None] = []
        """Per target frame, its desired and actual paths; None for a contact's."""
        for goal, contact in zip(drawing.goal_names, drawing.goal_contacts, strict=True):
            if contact:
                # Small axes where it is: a contact has no path and does not leave its target.
                self.actual.append(
                    server.scene.add_frame(
                        f"{prefix}/{goal}/actual",
                        axes_length=CONTACT_FRAME_FRACTION * length,
                        axes_radius=0.12 * CONTACT_FRAME_FRACTION * length,
                        origin_color=ACTUAL_PATH_COLOUR,
                        visible=False,
                    )
                )
                self.desired.append(None)
                self.paths.append(None)
                continue
            self.desired.append(
                server.scene.add_frame(
                    f"{prefix}/{goal}/desired",
                    axes_length=1.4 * length,
                    axes_radius=0.08 * length,
                    origin_color=DESIRED_PATH_COLOUR,
                    visible=False,
                )
            )
            self.actual.append(
                server.scene.add_frame(
                    f"{prefix}/{goal}/actual",
                    axes_length=length,
                    axes_radius=0.12 * length,
                    origin_color=ACTUAL_PATH_COLOUR,
                    visible=False,
                )
            )
            self.paths.append(
                (
                    _Path(
                        server, f"{prefix}/{goal}/desired_path", DESIRED_PATH_COLOUR, 0.4 * radius
                    ),
                    _Path(server, f"{prefix}/{goal}/actual_path", ACTUAL_PATH_COLOUR, 0.4 * radius),
                )
            )
        ground = model.ground if isinstance(model, TreeModel) else None
        self.ground = None if ground is None else _GroundNodes(server, prefix, ground, radius)
        self.shapes = _ShapeNodes(server, prefix, model) if isinstance(model, TreeModel) else None
        self._states = b""
        self._drawn = -1

    def redraw(self) -> None:
        """Draw the next sample even if its index is the one drawn last (a new track)."""
        self._drawn = -1

    def draw(self, track: Track, k: int) -> bool:
        """Show sample ``k`` of ``track``; return whether anything changed."""
        if k == self._drawn:
            return False
        self._drawn = k
        drawing = track.drawing
        points = track.points[k]
        starts, ends = points[drawing.segments[:, 0]], points[drawing.segments[:, 1]]
        offsets = ends - starts
        lengths = np.linalg.norm(offsets, axis=1)
        directions = offsets / np.where(lengths > 0.0, lengths, 1.0)[:, None]
        directions[lengths == 0.0] = (0.0, 0.0, 1.0)
        scales = np.column_stack([np.full_like(lengths, self.radius)] * 2 + [lengths])
        self.links.batched_positions = (starts + ends) / 2.0
        self.links.batched_wxyzs = _z_to(directions)
        self.links.batched_scales = scales
        self.joints.batched_positions = points[drawing.joint_points]
        if self.meshes is not None:
            self.meshes.draw(drawing, track.joint_positions[k])
        states = track.states[k]
        if states.tobytes() != self._states:
            self._states = states.tobytes()
            self.joints.batched_scales = 1.6 * self.radius * self.joint_sizes[states]
            self.joints.batched_colors = LIMIT_COLOURS[states]
        for path, desired, actual, lines in zip(
            track.paths, self.desired, self.actual, self.paths, strict=True
        ):
            if not actual.visible:
                actual.visible = True
            actual.position = path.actual_positions[k]
            actual.wxyz = _wxyz(path.actual_rotations[k])
            if desired is None or lines is None:
                continue
            position = path.desired_positions[k]
            visible = bool(np.all(np.isfinite(position)))
            if desired.visible != visible:
                desired.visible = visible
            if visible:
                desired.position = position
                desired.wxyz = _wxyz(path.desired_rotations[k])
            lines[0].draw(path.desired_positions, k)
            lines[1].draw(path.actual_positions, k)
        if self.ground is not None:
            self.ground.draw(cast(TreeTrack, track), k)
        if self.shapes is not None:
            self.shapes.draw(cast(TreeTrack, track), k)
        return True


class _ShapeNodes:
    """A tree's collision shapes and its scene's obstacles: a mesh each, moved each sample."""

    def __init__(self, server: Any, prefix: str, model: TreeModel) -> None:
        robot, obstacles = model_shape_meshes(model)
        self.robot, self.obstacles = (
            [
                server.scene.add_mesh_simple(
                    f"{prefix}/{kind}/{index}",
                    mesh.vertices,
                    mesh.faces,
                    color=colour,
                    opacity=SHAPE_OPACITY,
                    side="double",
                    cast_shadow=False,
                    receive_shadow=False,
                    visible=False,
                )
                for index, mesh in enumerate(meshes)
            ]
            for kind, meshes, colour in (
                ("collision", robot, ROBOT_SHAPE_COLOUR),
                ("obstacles", obstacles, OBSTACLE_COLOUR),
            )
        )

    def draw(self, track: TreeTrack, k: int) -> None:
        """Pose every shape at sample ``k`` of ``track``."""
        for handles, world in (
            (self.robot, track.robot_shapes(k)),
            (self.obstacles, track.obstacle_shapes(k)),
        ):
            if world is None:
                continue
            for handle, pose in zip(handles, shape_poses(world), strict=True):
                handle.position = pose[:3, 3]
                handle.wxyz = _wxyz(pose[:3, :3])
                if not handle.visible:
                    handle.visible = True


class _GroundNodes:
    """A standing tree's support polygons, and its centre of mass over its projection.

    The polygons are fixed in the world (sent once); the centre of mass and the marker
    of its ground projection are one batch of two spheres, coloured by where it projects
    (:func:`~pyclik.view.scene.balance_states`), with a line between them.
    """

    def __init__(self, server: Any, prefix: str, ground: Ground, radius: float) -> None:
        import trimesh

        self.height = ground.height
        self.polygons: list[Any] = []
        """The support polygon's edges, then the shrunk polygon's (if any is left)."""
        for name, corners, colour in (
            ("polygon", ground.polygon, SUPPORT_COLOUR),
            ("shrunk", ground.shrunk, SHRUNK_COLOUR),
        ):
            if len(corners):
                ring = ground_points(corners, ground.height)
                handle = server.scene.add_line_segments(
                    f"{prefix}/ground/{name}",
                    np.stack([ring, np.roll(ring, -1, axis=0)], axis=1),
                    colour,
                    thickness=0.4 * radius,
                )
                self.polygons.append(handle)
        self.com: Any = None
        """The centre of mass and its ground projection, two spheres; None without a polygon."""
        self.drop: Any = None
        """The line between them."""
        self._state = -1
        if not len(ground.polygon):
            return
        sphere = trimesh.creation.icosphere(subdivisions=1, radius=1.0)
        self.com = server.scene.add_batched_meshes_simple(
            f"{prefix}/ground/com",
            sphere.vertices,
            sphere.faces,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (2, 1)),
            batched_positions=np.zeros((2, 3)),
            batched_scales=np.full(2, 1.2 * radius),
            batched_colors=np.repeat(BALANCE_COLOURS[:1], 2, axis=0),
            lod="off",
        )
        self.drop = server.scene.add_line_segments(
            f"{prefix}/ground/com_drop", np.zeros((1, 2, 3)), (90, 90, 90), thickness=0.15 * radius
        )

    def draw(self, track: TreeTrack, k: int) -> None:
        """Put the centre of mass and its projection at sample ``k``."""
        if self.com is None:
            return
        com = track.com[k]
        ends = np.array([com, [com[0], com[1], self.height]])
        self.com.batched_positions = ends
        self.drop.points = ends[None].astype(np.float32)
        state = int(track.com_states[k])
        if state != self._state:
            self._state = state
            self.com.batched_colors = np.repeat(BALANCE_COLOURS[state : state + 1], 2, axis=0)


class BrowserView:
    """A viser server drawing arms and trees: a replay of finished runs, or a control loop live.

    Args:
        models: The arms (:class:`SerialChain`) and trees (:class:`TreeModel`) to draw, by
            name (a run's label or a controller's arm).
        host: Address to serve on; the default serves this computer only.
        port: TCP port; 0 picks a free one (see :attr:`port`).
        fps: Scene updates per second [1/s].
        title: Shown above the controls.
        render_scale: Pixels the page draws the scene with, per pixel of the page (viser's
            ``fixedDpr``, in the :attr:`url`); None lets the page choose (viser lowers it
            to 0.75 while it draws slowly). Below 1 for a browser without a GPU.

    Raises:
        PyclikError: viser is not installed, or the port cannot be opened.
        InvalidInputError: ``render_scale`` is not a number in (0, 4], or ``host:port``
            cannot be served on (:func:`~pyclik.view.address.check_address`).
    """

    def __init__(
        self,
        models: Mapping[str, Model],
        *,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        fps: float = DEFAULT_FPS,
        title: str = "pyclik",
        render_scale: float | None = None,
    ) -> None:
        self.render_scale = check_render_scale(render_scale)
        check_address(host, port)
        viser = import_viser()
        if port == 0:
            port = _free_port(host)
        try:
            # viser draws its URL in a banner on stdout, which pyclik says itself; on a closed
            # pipe (pyclik view RUN | head) rich, which draws it, would end the process with
            # status 1 and no word, where pyclik's own print ends it with 141.
            with contextlib.redirect_stdout(io.StringIO()):
                self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        except OSError as exc:
            raise PyclikError(f"view: cannot serve on {host}:{port} ({exc})") from exc
        self.host, self.port = host, int(self.server.get_port())
        self.server.scene.set_up_direction("+z")
        # Shadow maps and the environment map's lighting are computed for every pixel of
        # every frame; in software WebGL (SwiftShader, no GPU) they cost a third and half of
        # the frames drawn (docs/benchmarks.md, "The browser view"). A hemisphere light, a
        # constant per pixel, lights the arms' undersides instead.
        self.server.scene.configure_default_lights(True, cast_shadow=False)
        self.server.scene.configure_environment_map(None)
        self.server.scene.add_light_hemisphere(
            "/light", sky_color=(255, 255, 255), ground_color=(160, 160, 170), intensity=1.5
        )
        self.models = dict(models)
        self._nodes = {name: _ModelNodes(self.server, name, m) for name, m in models.items()}
        self._recordings = {name: _Recording(name, m) for name, m in models.items()}
        self._tracks: dict[str, Track] = {}
        self.floor: Any = None
        """The floor's grid, once runs are shown: under them, or at a standing tree's ground."""
        self._latest: tuple[float, Mapping[str, Sample | TreeSample]] | None = None
        self._taken: tuple[float, Mapping[str, Sample | TreeSample]] | None = None
        self._taking = threading.Lock()
        """Held while a live sample is taken into the tracks, so :meth:`show` cannot interleave."""
        self._period = 1.0 / fps
        gui = self.server.gui
        self.time_slider = gui.add_slider("time [s]", 0.0, 1.0, 0.01, 0.0)
        self.follow = gui.add_checkbox("follow live", True)
        self.playing = gui.add_checkbox("play", False)
        self.time_slider.on_update(self._slider_moved)
        self._time = 0.0
        """The time drawn [s]: the live run's latest, the replay's, or the slider's."""
        self._end = 0.0
        """The time the slider should reach: the end of the runs shown [s]."""
        self._slider_synced = 0.0
        self.frames = 0
        """Scene updates sent so far (one per changed time, all arms at once)."""
        self._first_frame: float | None = None
        self._last_frame = 0.0
        self._draw_seconds: list[float] = []
        self._stop = threading.Event()
        self.failure: Exception | None = None
        """What ended the drawing thread, if it failed (see :meth:`serve`)."""
        self._thread = threading.Thread(target=self._draw_loop, name="pyclik-view", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The page's address (with the :attr:`render_scale`, if one was given)."""
        query = "" if self.render_scale is None else f"?fixedDpr={self.render_scale:g}"
        return f"http://{self.host}:{self.port}/{query}"

    def show(self, tracks: Sequence[Track]) -> None:
        """Replay finished runs: the slider spans their time, play runs it at real speed.

        Samples of a live run published before are dropped: the finished run replaces them.
        """
        with self._taking:
            self._tracks = {track.name: track for track in tracks}
            self._taken = self._latest
        for nodes in self._nodes.values():
            nodes.redraw()
        self.follow.value = False
        end = max(float(track.time[-1]) for track in tracks)
        step = min(float(np.min(np.diff(t.time))) if len(t.time) > 1 else 0.01 for t in tracks)
        self.time_slider.step = step
        self._end = max(end, step)
        self.time_slider.max = self._end
        self.time_slider.value = self._time = 0.0
        self._look_at(tracks)
        self._draw(0.0)

    def publish(self, t: float, samples: Mapping[str, Sample | TreeSample]) -> None:
        """Hand the latest sample of a live run to the drawing thread; returns at once.

        Called from the control loop: it stores a reference and nothing else.

        Args:
            t: Time of the sample [s].
            samples: Per model, by name: an arm's joint positions and its desired tool
                pose or None (:data:`Sample`); a tree's configuration and its frame tasks'
                desired poses (:data:`TreeSample`).
        """
        self._latest = (t, samples)

    def summary(self) -> str:
        """Scene updates sent, their mean rate and the median time to draw one."""
        if self._first_frame is None or self.frames < 2:
            return f"view: {self.frames} scene updates"
        span = self._last_frame - self._first_frame
        draw = float(np.median(self._draw_seconds)) * 1e3
        return (
            f"view: {self.frames} scene updates in {span:.1f} s, {(self.frames - 1) / span:.1f} "
            f"per second; median {draw:.2f} ms to draw one"
        )

    def serve(self) -> None:
        """Serve until Ctrl-C or until the drawing thread ends.

        Raises:
            PyclikError: The drawing thread failed; the message gives its error.
        """
        while self._thread.is_alive():
            self._thread.join(timeout=1.0)
        self.check()

    def check(self) -> None:
        """Raise :class:`~pyclik.errors.PyclikError` if the drawing thread failed."""
        if self.failure is not None:
            raise PyclikError(f"view: drawing failed ({self.failure!r})")

    def close(self) -> None:
        """Stop the drawing thread and the server."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.server.stop()

    def _slider_moved(self, event: Any) -> None:
        if event.client is not None:
            self.follow.value = False
            self._time = float(self.time_slider.value)

    def _look_at(self, tracks: Sequence[Track]) -> None:
        centre, half = bounds(tracks)
        # The floor's grid is shaded per pixel each frame: in software WebGL one as wide as
        # the page's view costs a quarter of the frame, so it spans the arms' reach only. A
        # standing tree's floor is its ground's; the others' is below everything drawn.
        size = 2.4 * half
        heights = [
            track.model.ground.height
            for track in tracks
            if isinstance(track, TreeTrack) and track.model.ground is not None
        ]
        floor = (centre[0], centre[1], min(heights, default=centre[2] - half))
        self.floor = self.server.scene.add_grid(
            "/grid", width=size, height=size, cell_size=size / 12, position=floor
        )
        camera = self.server.initial_camera
        camera.look_at = tuple(centre)
        camera.position = tuple(centre + half * np.array([2.2, -1.4, 1.1]))

    def _draw_loop(self) -> None:
        try:
            self._draw_frames()
        # Kept for serve() and check(): a thread's exception would only be printed.
        except Exception as exc:
            self.failure = exc

    def _draw_frames(self) -> None:
        next_frame = time.perf_counter()
        last = next_frame
        while not self._stop.is_set():
            now = time.perf_counter()
            latest = self._take_latest()
            moving = self.follow.value or self.playing.value
            if latest is not None:
                self._end = max(latest, self.time_slider.step)
                if self.follow.value:
                    self._time = latest
            elif self.playing.value and self._tracks:
                t = self._time + (now - last)
                self._time = t if t <= self._end else 0.0
            elif not moving:
                self._time = float(self.time_slider.value)
            last = now
            if self._tracks:
                self._draw(self._time)
                if now - self._slider_synced >= 1.0 / SLIDER_UPDATES:
                    self._slider_synced = now
                    self._sync_slider(moving)
            next_frame += self._period
            self._stop.wait(max(0.0, next_frame - time.perf_counter()))
            next_frame = max(next_frame, time.perf_counter() - self._period)

    def _sync_slider(self, moving: bool) -> None:
        """Bring the slider to the runs' end and, while it follows or plays, the time drawn."""
        if self.time_slider.max != self._end:
            self.time_slider.max = self._end
        if moving and self.time_slider.value != self._time:
            self.time_slider.value = self._time

    def _take_latest(self) -> float | None:
        """Record the newest live sample, if there is one not taken yet; return its time [s]."""
        with self._taking:
            latest = self._latest
            if latest is None or latest is self._taken:
                return None
            self._taken = latest
            t, samples = latest
            for name, sample in samples.items():
                self._recordings[name].append(t, sample)
            live = [r.track() for r in self._recordings.values() if r.count]
            if not self._tracks:
                self._look_at(live)
            self._tracks = {track.name: track for track in live}
        return t

    def _draw(self, t: float) -> None:
        started = time.perf_counter()
        changed = False
        with self.server.atomic():
            for name, track in self._tracks.items():
                changed = self._nodes[name].draw(track, track.index(t)) or changed
        if changed:
            self.frames += 1
            now = time.perf_counter()
            self._first_frame = now if self._first_frame is None else self._first_frame
            self._last_frame = now
            self._draw_seconds = [*self._draw_seconds[-9999:], now - started]


def _free_port(host: str) -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((host, 0))
        port: int = probe.getsockname()[1]
        return port


class LiveView:
    """A :class:`BrowserView` in a process of its own, fed through shared memory.

    The control loop's process keeps only a small shared array: :meth:`publish` writes
    the latest sample into it (a few µs, never blocking, no lock the view could hold),
    guarded by a sequence number that is odd while a write is under way (a seqlock). The
    view's process reads it at its frame rate and draws. So the view's Python work (the
    joint frames, the messages, the websocket) never competes with the loop for the
    interpreter lock, which a thread of the same process would.

    Args:
        models: The arms and trees, by name, in the order of the samples.
        host: Address to serve on.
        port: TCP port; 0 picks a free one.
        fps: Scene updates per second [1/s].
        title: Shown above the controls.
        render_scale: Pixels per page pixel the page draws with (:class:`BrowserView`).

    Raises:
        PyclikError: viser is missing, or the view did not start (its error is given).
        InvalidInputError: ``render_scale`` is not a number in (0, 4].
    """

    def __init__(
        self,
        models: Mapping[str, Model],
        *,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        fps: float = DEFAULT_FPS,
        title: str = "pyclik",
        render_scale: float | None = None,
    ) -> None:
        import multiprocessing
        from multiprocessing import shared_memory

        check_render_scale(render_scale)
        check_address(host, port)
        import_viser()
        self.models = dict(models)
        self._layout = _layout(self.models)
        size = self._layout[-1]
        self._memory = shared_memory.SharedMemory(create=True, size=8 * size)
        self._buffer: FloatArray = np.ndarray((size,), dtype=np.float64, buffer=self._memory.buf)
        self._buffer[:] = 0.0
        # Spawned, not forked: the loop's process runs middleware threads a fork would copy
        # in whatever state they are.
        context = multiprocessing.get_context("spawn")
        self._replies, sender = context.Pipe(duplex=False)
        receiver, self._commands = context.Pipe(duplex=False)
        self._process = context.Process(
            target=_serve_live,
            args=(
                self.models,
                (host, port, fps, title, render_scale),
                self._memory.name,
                receiver,
                sender,
            ),
            name="pyclik-view",
            daemon=True,
        )
        # Ctrl-C at a terminal reaches the whole process group: the view's process would
        # print its own KeyboardInterrupt traceback beside pyclik's one-line exit. It starts
        # with SIGINT blocked (the mask passes through fork and exec, and Python does not
        # unblock it) and ends when this process closes it; a Ctrl-C here meanwhile waits,
        # blocked, until the start returns.
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            self._process.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        # Only the view's process holds these ends now: once it ends, a read of the replies
        # finds the pipe's end.
        sender.close()
        receiver.close()
        self.failure: str | None = None
        """Why the view's process ended before :meth:`close` stopped it (set by close)."""
        reply = self._reply(START_TIMEOUT) or "error: did not start serving"
        if reply.startswith("error: "):
            self.close()
            raise PyclikError(f"view: {reply.removeprefix('error: ')}")
        self.url = reply

    @property
    def alive(self) -> bool:
        """Whether the view's process still serves."""
        return self._process.is_alive()

    def _reply(self, timeout: float) -> str | None:
        """The view's process's next reply; None if none came within ``timeout`` [s]."""
        if not self._replies.poll(timeout):
            return None
        try:
            reply: str = self._replies.recv()
        except EOFError:
            self._process.join(timeout=1.0)
            return f"error: its process ended (exit code {self._process.exitcode})"
        return reply

    def publish(self, t: float, samples: Mapping[str, Sample | TreeSample]) -> None:
        """Write the latest sample for the view's process; returns at once.

        Args:
            t: Time of the sample [s].
            samples: Per model, by name, in the order of :attr:`models`: an arm's
                :data:`Sample`, a tree's :data:`TreeSample`.
        """
        buffer = self._buffer
        buffer[0] += 1.0  # odd: a write is under way
        buffer[1] = t
        offsets = self._layout
        for index, (name, sample) in enumerate(samples.items()):
            model = self.models[name]
            start = offsets[index]
            q, desired = _desired_poses(model, sample)
            n = q.shape[0]
            buffer[start : start + n] = q
            for g, pose in enumerate(desired):
                at = start + n + 13 * g
                known = bool(np.isfinite(pose[0, 0]))
                buffer[at] = 1.0 if known else 0.0
                if known:
                    buffer[at + 1 : at + 4] = pose[:3, 3]
                    buffer[at + 4 : at + 13] = pose[:3, :3].reshape(9)
        buffer[0] += 1.0

    def show(self, tracks: Sequence[Track]) -> None:
        """Replace the live samples by finished runs, for the slider (:meth:`BrowserView.show`).

        The tracks are sent to the view's process whole (a pipe); it shows them at its next
        frame.
        """
        # A process that ended reads nothing: alive and close() say so.
        with contextlib.suppress(BrokenPipeError):
            self._commands.send(list(tracks))

    def close(self) -> str:
        """Stop the view's process; return its :meth:`BrowserView.summary`.

        The process stops at the end of its commands' pipe: no lock shared with it, which
        a process killed while holding it (a ``multiprocessing.Event``'s) would leave held.
        """
        self._commands.close()
        reply = self._reply(10.0) or "view: no summary"
        if reply.startswith("error: "):
            self.failure = f"view: {reply.removeprefix('error: ')}"
        summary = self.failure or reply
        self._process.join(timeout=10.0)
        if self._process.is_alive():
            self._process.terminate()
        self._memory.close()
        self._memory.unlink()
        return summary


class LiveRun:
    """Streams a simulated run into a :class:`LiveView` as it is computed.

    ``pyclik simulate --view`` hands it each computed chunk of the run: an arm's
    (:func:`pyclik.sim.stream.simulate_to_csv`'s ``on_chunk``) or a tree's
    (:func:`pyclik.sim.stack_run.simulate_stack_to_csv`'s, whose frame tasks' desired
    poses come from its pose columns); it publishes every sample, either at real time
    (waiting until the wall clock, counted from the first sample, reaches the sample's
    time) or as soon as it is computed.

    Args:
        view: The view to publish to.
        name: The run's arm or tree in the view.
        real_time: Pace the samples at real time; else publish them as they come.
    """

    def __init__(self, view: LiveView, name: str, *, real_time: bool = True) -> None:
        self.view, self.name, self.real_time = view, name, real_time
        self._start: float | None = None

    @staticmethod
    def chunk_steps(rate_hz: float) -> int:
        """Steps of a chunk computed between two publications: one frame's worth."""
        return max(1, round(rate_hz / DEFAULT_FPS))

    def __call__(self, part: SimulationResult | StackSeries) -> None:
        """Publish the samples of ``part``, a chunk of the run."""
        samples = _samples(self.view.models[self.name], part)
        for t, sample in zip(part.time, samples, strict=True):
            if self.real_time:
                now = time.perf_counter()
                if self._start is None:
                    self._start = now - float(t)
                wait = self._start + float(t) - now
                if wait > 0.0:
                    time.sleep(wait)
            self.view.publish(float(t), {self.name: sample})


def _samples(model: Model, part: SimulationResult | StackSeries) -> list[Sample | TreeSample]:
    """The live samples of a chunk of an arm's or a tree's run."""
    if isinstance(part, SimulationResult):
        return [
            (q, position, rotation)
            for q, position, rotation in zip(
                part.joint_positions, part.desired_positions, part.desired_rotations, strict=True
            )
        ]
    goals = cast(TreeModel, model).goals
    desired = desired_from_columns(part.poses, len(goals))
    return [
        (q, {goal.task: desired[k, g] for g, goal in enumerate(goals)})
        for k, q in enumerate(part.positions)
    ]


def _layout(models: Mapping[str, Model]) -> list[int]:
    """Offsets of each model's sample in the shared array, then its size.

    ``[sequence, t]``, then per model ``q (n_q)`` and per target frame (an arm's tool, a
    tree's frame tasks) ``has_desired, p_d (3), R_d (9)``.
    """
    offsets = [2]
    for model in models.values():
        drawing = Drawing(model)
        size = model.dof if isinstance(model, SerialChain) else model.tree.n_q
        offsets.append(offsets[-1] + size + 13 * len(drawing.goal_names))
    return offsets


def _read_sample(values: FloatArray, model: Model) -> Sample | TreeSample:
    """The sample of ``model`` that :meth:`LiveView.publish` wrote into ``values``."""
    n = model.tree.n_q if isinstance(model, TreeModel) else model.dof
    q = values[:n]
    poses: list[FloatArray | None] = []
    goals = (len(values) - n) // 13
    for g in range(goals):
        at = n + 13 * g
        if values[at]:
            pose = np.eye(4)
            pose[:3, 3] = values[at + 1 : at + 4]
            pose[:3, :3] = values[at + 4 : at + 13].reshape(3, 3)
            poses.append(pose)
        else:
            poses.append(None)
    if isinstance(model, TreeModel):
        return q, {goal.task: wanted for goal, wanted in zip(model.goals, poses, strict=True)}
    (tool,) = poses
    return (q, None, None) if tool is None else (q, tool[:3, 3], tool[:3, :3])


def _serve_live(
    models: dict[str, Model],
    serve: tuple[str, int, float, str, float | None],
    memory_name: str,
    commands: Any,
    replies: Any,
) -> None:
    """The view's process: serve, copy each new sample out of shared memory, draw it.

    ``serve`` is ``(host, port, fps, title, render_scale)``; ``commands`` brings finished
    runs to show, and its end (the parent closed it) stops the process.
    """
    from multiprocessing import shared_memory

    host, port, fps, title, render_scale = serve
    try:
        view = BrowserView(
            models, host=host, port=port, fps=fps, title=title, render_scale=render_scale
        )
    # Whatever stops the view from starting is the parent's one line, not this process's
    # traceback: viser and its sockets raise what they raise.
    except Exception as exc:
        replies.send(f"error: {exc}" if isinstance(exc, PyclikError) else f"error: {exc!r}")
        return
    memory = shared_memory.SharedMemory(name=memory_name)
    offsets = _layout(models)
    shared: FloatArray = np.ndarray((offsets[-1],), dtype=np.float64, buffer=memory.buf)
    replies.send(view.url)
    seen = 0.0
    period = 1.0 / fps
    try:
        while True:
            view.check()
            if commands.poll(period / 2.0):
                try:
                    view.show(commands.recv())
                except EOFError:
                    break
            copy = shared.copy()
            if copy[0] == seen or copy[0] % 2.0 or shared[0] != copy[0]:
                continue  # nothing new, or a write was under way: the next read will do
            seen = copy[0]
            samples = {
                name: _read_sample(copy[offsets[index] : offsets[index + 1]], model)
                for index, (name, model) in enumerate(models.items())
            }
            view.publish(float(copy[1]), samples)
    except PyclikError as exc:
        replies.send(f"error: {exc}")
    finally:
        view.close()
        if view.failure is None:
            replies.send(view.summary())
        del shared
        memory.close()
