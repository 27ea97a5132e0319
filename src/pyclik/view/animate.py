"""Animations of runs without a browser: ``pyclik animate RUN.csv --out run.mp4|gif``.

The elements of the browser view (:mod:`pyclik.view.scene`) in matplotlib 3-D: the links
of an arm or a kinematic tree, its joints coloured by their limit state, and per target
frame (an arm's tool, a tree's frame tasks) the desired path (whole, faint), the actual
path so far and the desired and actual frames. One panel per group of runs, side by side
(``pyclik reproduce`` puts Set 2's soft and hard-limit runs next to each other). A model
read from a URDF with visual meshes is drawn with them, as in the view: each mesh
simplified once to :data:`MESH_FACES` triangles (:func:`simplify_mesh`), all of a model's
in one polygon collection, posed each frame by pyclik's forward kinematics and shaded
flat from one light; its joints then show only near or at a limit. A standing tree
(:class:`~pyclik.view.scene.Ground`) also has its floor's grid, its support polygon and the
polygon shrunk by the margin, its centre of mass with a line down to its ground projection
(coloured by :func:`~pyclik.view.scene.balance_states`), and its contact frames as small
axes. A tree with collision shapes or a scene of obstacles has them drawn semi-transparent,
each shape's triangles posed each frame (:class:`_Shapes`).

Fast because nothing is redrawn that does not move: the axes, panes and the desired path
are drawn once and kept as a bitmap; each frame restores it and draws only the moving
artists (their data changed with ``set_data_3d``), then hands the pixels to the encoder:
pillow for a GIF, an ``ffmpeg`` executable for an MP4 (the system's, or the
``imageio-ffmpeg`` package's).
"""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any, cast, overload

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from pyclik.errors import PyclikError
from pyclik.typing import FloatArray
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
    Drawing,
    Ground,
    Track,
    TreeTrack,
    bounds,
    frame_rate_stride,
    ground_points,
    load_meshes,
    model_shape_meshes,
    posed_vertices,
    shape_poses,
)

FORMATS = (".gif", ".mp4", ".png")
"""File types :func:`animate` writes: a PNG is one still frame."""

DEFAULT_FPS = 20.0
"""Frames per second of an animation [1/s]: a 10 s run is 200 frames."""

FFMPEG_HINT = "apt-get install ffmpeg, or pip install imageio-ffmpeg; or write a .gif"

_AXES = ("tab:red", "tab:green", "tab:blue")
_JOINT_SIZE = 30.0
"""Marker area of a free joint [pt²]."""

MESH_FACES = 300
"""Triangles a link's mesh is simplified to (the Panda's have 7,000 to 22,000): its shape
still reads, and a frame of the Panda costs about twice as much as one of its links
(``scripts/measure_animate.py``; 600 cost 40 % more again)."""

MESH_COLOUR = (0.8, 0.8, 0.8, 1.0)
"""RGBA of a mesh whose file and URDF give no colour."""

_UNCHANGED = 63
"""A GIF's colours (63, from the first, middle and last frames), and the index past them that
marks a pixel left as the frame before drew it."""

AMBIENT = 0.35
"""Brightness of a face turned away from the light; one facing it has 1."""

FLOOR_COLOUR = (0.75, 0.75, 0.75)
"""The floor's grid lines (light grey)."""

FLOOR_CELLS = 10
"""Cells of the floor's grid along each side of the panel's box."""


def _rgb(colour: Sequence[int] | np.ndarray) -> tuple[float, ...]:
    return tuple(float(c) / 255.0 for c in colour)


def ffmpeg_executable() -> str | None:
    """The ``ffmpeg`` on the PATH, else imageio-ffmpeg's, else None."""
    found = shutil.which("ffmpeg")
    if found:
        return found
    try:
        import imageio_ffmpeg  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return None
    executable: str = imageio_ffmpeg.get_ffmpeg_exe()
    return executable


def simplify_mesh(
    vertices: FloatArray, faces: np.ndarray, target: int = MESH_FACES
) -> tuple[FloatArray, np.ndarray, np.ndarray]:
    """A mesh of at most ``target`` triangles of about the shape of ``vertices``, ``faces``.

    Vertex clustering: the vertices in each cell of a cubic grid merge into their mean;
    triangles that collapse, or repeat another, go. The grid is the finest (found by
    bisection over the cells along the mesh's longest side) that leaves at most ``target``
    triangles. Quadric decimation keeps the shape better, but trimesh's needs the
    fast-simplification package; this needs numpy only, and about 20 ms for a mesh of
    20,000 triangles.

    Args:
        vertices: (V, 3) [m].
        faces: (F, 3) vertex indices, counter-clockwise seen from outside.
        target: Most triangles wanted.

    Returns:
        The new vertices [m], (V', 3); the new faces, (F', 3), each wound to face as the
        old face it keeps; and for each old vertex its new one, (V,).
    """
    if len(faces) <= target:
        return vertices, faces, np.arange(len(vertices))
    low = vertices.min(axis=0)
    extent = max(float(np.max(vertices.max(axis=0) - low)), 1e-12)

    def cluster(cells: int) -> tuple[np.ndarray, np.ndarray]:
        """Each vertex's cell, and the old faces that keep a new one (one per new face)."""
        index = np.minimum((vertices - low) * (cells / extent), cells - 1).astype(np.int64)
        keys = (index[:, 0] * (cells + 1) + index[:, 1]) * (cells + 1) + index[:, 2]
        _, labels = np.unique(keys, return_inverse=True)
        new = labels[faces]
        whole = np.flatnonzero(
            (new[:, 0] != new[:, 1]) & (new[:, 1] != new[:, 2]) & (new[:, 0] != new[:, 2])
        )
        ordered = np.sort(new[whole], axis=1)
        n = int(labels.max()) + 1
        _, first = np.unique((ordered[:, 0] * n + ordered[:, 1]) * n + ordered[:, 2], True)
        return labels, whole[np.sort(first)]

    coarse, fine = 1, 512
    labels, kept = cluster(coarse)
    while fine - coarse > 1:
        middle = (coarse + fine) // 2
        trial = cluster(middle)
        if len(trial[1]) <= target:
            coarse, (labels, kept) = middle, trial
        else:
            fine = middle
    merged = _cluster_means(labels, vertices, int(labels.max()) + 1)
    triangles = labels[faces[kept]]
    # Moving the corners to the cells' means can turn a triangle over: turn it back to
    # face the way the old one did, so that faces turned away from the camera can be left
    # out (the animation does) without leaving holes.
    flipped = np.sum(_normals(merged[triangles]) * _normals(vertices[faces[kept]]), axis=1) < 0
    triangles[flipped] = triangles[flipped][:, ::-1]
    return merged, triangles, labels


def _cluster_means(labels: np.ndarray, values: FloatArray, count: int) -> FloatArray:
    """The mean of the rows of ``values`` (V, k) in each of ``count`` clusters, (count, k).

    ``labels`` (V,) gives each row's cluster; every cluster has at least one row.
    """
    sums = np.column_stack(
        [np.bincount(labels, values[:, c], count) for c in range(values.shape[1])]
    )
    means: FloatArray = sums / np.bincount(labels, minlength=count)[:, None]
    return means


def _normals(corners: FloatArray) -> FloatArray:
    """Unit normals of triangles (F, 3, 3), by the right hand along their corners, (F, 3)."""
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1), 1e-15)[:, None]
    return normal


class _MeshArm:
    """A model's URDF meshes, simplified, as one collection of triangles posed each frame.

    One collection, not one per link: matplotlib orders the triangles of a collection by
    depth, so the links hide each other where they overlap.
    """

    def __init__(self, axes: Any, drawing: Drawing, meshes: Sequence[tuple[Any, Any]]) -> None:
        self.drawing = drawing
        vertices, faces, normals, colours, owners = [], [], [], [], []
        offset = 0
        for index, (visual, mesh) in enumerate(meshes):
            points, triangles, labels = simplify_mesh(
                np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)
            )
            if visual.colour is not None:
                rgba = np.tile(visual.colour, (len(points), 1))
            elif mesh.visual.kind is not None:
                # The file's own colours (vertex or face colours, or the texture's at the
                # vertices), averaged into the merged vertices.
                old = np.broadcast_to(  # one colour for the whole mesh, or one per vertex
                    np.asarray(mesh.visual.to_color().vertex_colors, dtype=np.float64) / 255.0,
                    (len(labels), 4),
                )
                rgba = _cluster_means(labels, old, len(points))
            else:
                rgba = np.tile(MESH_COLOUR, (len(points), 1))
            vertices.append(points)
            faces.append(triangles + offset)
            normals.append(_normals(points[triangles]))
            colours.append(rgba[triangles].mean(axis=1))
            owners.append(np.full(len(points), index))
            offset += len(points)
        self.vertices = np.concatenate(vertices)
        self.faces = np.concatenate(faces)
        self.normals = np.concatenate(normals)
        self.colours = np.concatenate(colours)
        self.vertex_owner = np.concatenate(owners)
        self.face_owner = self.vertex_owner[self.faces[:, 0]]
        # The camera's direction in the data frame; the panel's box is a cube of equal
        # ranges, and mplot3d's camera far (nearly orthographic), so it is the same for
        # every face.
        elevation, azimuth = np.radians(axes.elev), np.radians(axes.azim)
        self.eye = np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        # The light sits above the camera, so that the tops of the links are the brightest.
        light = self.eye + np.array([0.0, 0.0, 1.0])
        self.light = light / np.linalg.norm(light)
        self.collection = Poly3DCollection(
            np.zeros((0, 3, 3)), linewidths=0.0, antialiased=False, animated=True
        )
        axes.add_collection3d(self.collection, autolim=False)

    def update(self, q: FloatArray) -> Any:
        """Pose the meshes at joint positions ``q`` [rad]; return the collection to draw.

        Only the triangles facing the camera are drawn (about half of a closed mesh's),
        each shaded by how squarely it faces the light.
        """
        poses = self.drawing.visual_poses(q)
        rotations, shifts = poses[:, :3, :3], poses[:, :3, 3]
        owner = self.vertex_owner
        world = np.einsum("vij,vj->vi", rotations[owner], self.vertices) + shifts[owner]
        normals = np.einsum("fij,fj->fi", rotations[self.face_owner], self.normals)
        front = normals @ self.eye > 0.0
        brightness = AMBIENT + (1.0 - AMBIENT) * np.clip(normals[front] @ self.light, 0.0, None)
        shaded = self.colours[front]
        shaded[:, :3] *= brightness[:, None]
        self.collection.set_verts(world[self.faces[front]])
        self.collection.set_facecolor(shaded)
        return self.collection


class _Shapes:
    """A tree's collision shapes and its scene's obstacles: one collection of triangles.

    The meshes are built once (their sizes do not change), then posed at each sample.
    """

    def __init__(self, axes: Any, track: TreeTrack) -> None:
        self.track = track
        self.robot, self.obstacles = model_shape_meshes(track.model)
        faces = [len(mesh.faces) for mesh in (*self.robot, *self.obstacles)]
        colours = [ROBOT_SHAPE_COLOUR] * len(self.robot) + [OBSTACLE_COLOUR] * len(self.obstacles)
        rgba = [(*_rgb(colour), SHAPE_OPACITY) for colour in colours]
        self.collection = Poly3DCollection(
            np.zeros((0, 3, 3)),
            facecolors=np.repeat(np.array(rgba).reshape(-1, 4), faces, axis=0),
            linewidths=0.0,
            animated=True,
        )
        axes.add_collection3d(self.collection, autolim=False)

    def update(self, k: int) -> Any:
        """Pose every shape at sample ``k``; return the collection to draw."""
        triangles = []
        for meshes, world in (
            (self.robot, self.track.robot_shapes(k)),
            (self.obstacles, self.track.obstacle_shapes(k)),
        ):
            if world is None:
                continue
            for mesh, corners in zip(
                meshes, posed_vertices(meshes, shape_poses(world)), strict=True
            ):
                triangles.append(corners[mesh.faces])
        self.collection.set_verts(np.concatenate(triangles) if triangles else np.zeros((0, 3, 3)))
        return self.collection


class _Panel:
    """The moving artists of one panel: per run its links or meshes, joints, paths, frames."""

    def __init__(
        self,
        axes: Any,
        tracks: Sequence[Track],
        title: str,
        meshes: dict[int, Sequence[tuple[Any, Any]] | None],
    ) -> None:
        self.axes = axes
        self.tracks = tracks
        centre, half = bounds(tracks)
        for setter, c in zip((axes.set_xlim, axes.set_ylim, axes.set_zlim), centre, strict=True):
            setter(c - half, c + half)
        axes.set_box_aspect((1.0, 1.0, 1.0))
        axes.set_title(title, fontsize=9)
        axes.set_xlabel("x [m]", fontsize=7)
        axes.set_ylabel("y [m]", fontsize=7)
        axes.set_zlabel("z [m]", fontsize=7)
        axes.tick_params(labelsize=6)
        axes.view_init(elev=20.0, azim=-60.0)
        self.length = 0.15 * half
        self.artists: list[tuple[Any, Any, list[tuple[Any | None, list[Any]]]]] = []
        """Per run: its links, its joints, and per target frame its path (None for a
        contact's) and frame lines."""
        self.meshes: list[_MeshArm | None] = []
        self.balance: list[list[Any]] = []
        """Per run: its ground's moving artists (:func:`_draw_ground`), none without one."""
        self.shapes: list[_Shapes | None] = []
        """Per run: its collision shapes and obstacles, None without either."""
        for track in tracks:
            ground = track.model.ground if isinstance(track, TreeTrack) else None
            self.balance.append([] if ground is None else _draw_ground(axes, ground, centre, half))
            drawn = isinstance(track, TreeTrack) and (
                track.model.collision is not None or track.model.scene is not None
            )
            self.shapes.append(_Shapes(axes, cast(TreeTrack, track)) if drawn else None)
            loaded = meshes[id(track.model)]
            drawing = track.drawing
            self.meshes.append(None if loaded is None else _MeshArm(axes, drawing, loaded))
            links = axes.plot([], [], [], color=_rgb(LINK_COLOUR), lw=3.0, animated=True)[0]
            joints = axes.scatter([], [], [], s=_JOINT_SIZE, depthshade=False, animated=True)
            targets = []
            for path, contact in zip(track.paths, drawing.goal_contacts, strict=True):
                # A contact: only its frame where it is, small; it has no path to follow.
                actual = None
                if not contact:
                    d = path.desired_positions
                    axes.plot(
                        d[:, 0], d[:, 1], d[:, 2], color=_rgb(DESIRED_PATH_COLOUR), lw=0.8, ls="--"
                    )
                    actual = axes.plot(
                        [], [], [], color=_rgb(ACTUAL_PATH_COLOUR), lw=1.2, animated=True
                    )[0]
                frames = [
                    axes.plot([], [], [], color=colour, lw=lw, animated=True)[0]
                    for lw in ((2.0,) if contact else (1.0, 2.0))
                    for colour in _AXES
                ]
                targets.append((actual, frames))
            self.artists.append((links, joints, targets))

    def update(self, t: float) -> list[Any]:
        """Move every artist to time ``t`` [s]; return them, to be drawn."""
        moved = []
        for track, mesh, balance, (links, joints, targets) in zip(
            self.tracks, self.meshes, self.balance, self.artists, strict=True
        ):
            k = track.index(t)
            drawing = track.drawing
            points = track.points[k]
            if mesh is None:
                # One line through every link, NaN between them: matplotlib breaks it there.
                ends = points[drawing.segments]
                gaps = np.full((len(ends), 1, 3), np.nan)
                polyline = np.concatenate([ends, gaps], axis=1).reshape(-1, 3)
                links.set_data_3d(polyline[:, 0], polyline[:, 1], polyline[:, 2])
                moved.append(links)
                sizes = LIMIT_SIZES
            else:
                moved.append(mesh.update(track.joint_positions[k]))
                sizes = MESH_JOINT_SIZES
            joint_points = points[drawing.joint_points]
            joints._offsets3d = (joint_points[:, 0], joint_points[:, 1], joint_points[:, 2])
            joints.set_color(LIMIT_COLOURS[track.states[k]] / 255.0)
            joints.set_sizes(_JOINT_SIZE * sizes[track.states[k]] ** 2)
            moved.append(joints)
            for path, (actual, frames) in zip(track.paths, targets, strict=True):
                here = (path.actual_positions[k], path.actual_rotations[k])
                length = self.length
                if actual is None:
                    poses: tuple[tuple[FloatArray, FloatArray], ...] = (here,)
                    length *= CONTACT_FRAME_FRACTION
                else:
                    so_far = path.actual_positions[: k + 1]
                    actual.set_data_3d(so_far[:, 0], so_far[:, 1], so_far[:, 2])
                    poses = ((path.desired_positions[k], path.desired_rotations[k]), here)
                    moved.append(actual)
                for index, line in enumerate(frames):
                    origin, rotation = poses[index // 3]
                    tip = origin + length * rotation[:, index % 3]
                    # Arrays, not lists: mplot3d masks a frame with NaN (no desired pose) as arrays.
                    line.set_data_3d(*np.column_stack([origin, tip]))
                moved += frames
            if balance:
                moved += _move_balance(balance, cast(TreeTrack, track), k)
        for track, shapes in zip(self.tracks, self.shapes, strict=True):
            if shapes is not None:
                # Last: transparent, they let the robot drawn before show through.
                moved.append(shapes.update(track.index(t)))
        return moved


def _draw_ground(axes: Any, ground: Ground, centre: FloatArray, half: float) -> list[Any]:
    """Draw the floor once; return the polygons' and the centre of mass's artists.

    The floor is a grid over the panel's box at the ground's height, drawn into the kept
    background. The support polygon (solid) and the shrunk one (dashed) are drawn each
    frame after the robot: under the soles they bound, they would be hidden by them.
    """
    height = ground.height
    for offset in np.linspace(-half, half, FLOOR_CELLS + 1):
        for xs, ys in (
            ([centre[0] + offset] * 2, [centre[1] - half, centre[1] + half]),
            ([centre[0] - half, centre[0] + half], [centre[1] + offset] * 2),
        ):
            axes.plot(xs, ys, [height, height], color=FLOOR_COLOUR, lw=0.5)
    artists = []
    for corners, colour, style in (
        (ground.polygon, SUPPORT_COLOUR, "-"),
        (ground.shrunk, SHRUNK_COLOUR, "--"),
    ):
        if len(corners):
            ring = ground_points(np.vstack([corners, corners[:1]]), height)
            artists.append(
                axes.plot(
                    ring[:, 0],
                    ring[:, 1],
                    ring[:, 2],
                    color=_rgb(colour),
                    lw=1.5,
                    ls=style,
                    animated=True,
                )[0]
            )
    if len(ground.polygon):
        artists.append(
            axes.plot([], [], [], color=(0.3, 0.3, 0.3), lw=0.8, ls=":", animated=True)[0]
        )
        artists.append(axes.scatter([], [], [], s=_JOINT_SIZE, depthshade=False, animated=True))
    return artists


def _move_balance(artists: list[Any], track: TreeTrack, k: int) -> list[Any]:
    """Put the centre of mass and its ground projection at sample ``k``; return the artists.

    The last two of ``artists`` (:func:`_draw_ground`'s, if the tree has a polygon) are the
    line from the centre of mass down to the floor and the markers at both its ends.
    """
    if track.drawing.has_com:
        drop, marker = artists[-2:]
        com = track.com[k]
        ends = np.array([com, [com[0], com[1], cast(Ground, track.model.ground).height]])
        drop.set_data_3d(ends[:, 0], ends[:, 1], ends[:, 2])
        marker._offsets3d = (ends[:, 0], ends[:, 1], ends[:, 2])
        marker.set_color(BALANCE_COLOURS[track.com_states[k]] / 255.0)
    return artists


class Frames(Sequence[np.ndarray]):
    """The frames of an animation, each drawn when it is asked for: RGB (height, width, 3).

    Only the frame asked for is held, so an animation of a long run costs one frame of
    memory, not all of them (a 2,634-frame GIF held them all: 4.2 GB); the encoders of
    :func:`write_animation` take them one by one. See :func:`render_frames`.

    Attributes:
        times: The time of each frame [s].
    """

    def __init__(
        self,
        panels: Sequence[tuple[str, Sequence[Track]]],
        times: FloatArray,
        width: int,
        height: int,
    ) -> None:
        self.times = times
        dpi = 100
        # A figure of its own canvas, not pyplot's: files only, no display, nothing to close.
        self._figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        canvas: Any = FigureCanvasAgg(self._figure)  # matplotlib's Agg backend is untyped
        self._canvas = canvas
        cells = [
            self._figure.add_subplot(1, len(panels), i + 1, projection="3d")
            for i in range(len(panels))
        ]
        # Loaded once per model: side by side panels of one arm share its meshes.
        meshes: dict[int, Sequence[tuple[Any, Any]] | None] = {}
        for _, tracks in panels:
            for track in tracks:
                if id(track.model) not in meshes:
                    meshes[id(track.model)] = load_meshes(track.model)
        self._panels = [
            _Panel(axes, tracks, title, meshes)
            for axes, (title, tracks) in zip(cells, panels, strict=True)
        ]
        self._clock = self._figure.text(0.01, 0.01, "", fontsize=8, animated=True)
        canvas.draw()
        self._background = canvas.copy_from_bbox(self._figure.bbox)

    def __len__(self) -> int:
        return len(self.times)

    @overload
    def __getitem__(self, index: int) -> np.ndarray: ...

    @overload
    def __getitem__(self, index: slice) -> list[np.ndarray]: ...

    def __getitem__(self, index: int | slice) -> np.ndarray | list[np.ndarray]:
        """Frame ``index`` drawn anew (a slice: those frames, in a list)."""
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        t = float(self.times[index])
        canvas = self._canvas
        canvas.restore_region(self._background)
        for panel in self._panels:
            for artist in panel.update(t):
                # Axes3D.draw projects its collections before drawing them; alone, the
                # joints' scatter must be projected here.
                if hasattr(artist, "do_3d_projection"):
                    artist.do_3d_projection()
                panel.axes.draw_artist(artist)
        self._clock.set_text(f"t = {t:5.2f} s")
        self._figure.draw_artist(self._clock)
        frame: np.ndarray = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
        return frame


def render_frames(
    panels: Sequence[tuple[str, Sequence[Track]]],
    fps: float = DEFAULT_FPS,
    width: int = 640,
    height: int = 480,
    at: float | None = None,
) -> tuple[Frames, float]:
    """The frames of an animation, drawn as they are taken (:class:`Frames`), and their rate.

    Args:
        panels: Per panel, its title and the runs drawn in it.
        fps: Frames per second wanted; the frames are every k-th sample of the runs,
            so the rate returned is the runs' sample rate over k [1/s].
        width: Image width [px].
        height: Image height [px].
        at: Only the frame at this time [s] (a still, for a PNG).

    Raises:
        PyclikError: No panel, or a panel without an arm.
    """
    if not panels or any(not tracks for _, tracks in panels):
        raise PyclikError("animate: expected at least one panel, each with at least one run")
    first = panels[0][1][0]
    stride = frame_rate_stride(first.time, fps)
    times = first.time[::stride]
    end = max(float(t.time[-1]) for _, tracks in panels for t in tracks)
    if times[-1] < end:
        times = np.append(times, end)
    if at is not None:
        times = np.array([at])
    period = float(first.time[1] - first.time[0]) * stride if first.time.shape[0] > 1 else 1.0
    return Frames(panels, times, width, height), 1.0 / period


def write_animation(frames: Sequence[np.ndarray], fps: float, out: Path) -> None:
    """Encode ``frames`` at ``fps`` [1/s] into ``out``: .gif (pillow), .mp4 (ffmpeg), .png.

    A PNG holds the first frame only (see ``at`` of :func:`render_frames`). The frames are
    taken one at a time and encoded as they come (:class:`Frames` draws each then).

    Raises:
        PyclikError: The suffix is neither, or an MP4 is asked for with no ffmpeg, or
            ffmpeg failed.
    """
    suffix = out.suffix.lower()
    if suffix == ".png":
        from PIL import Image

        Image.fromarray(frames[0]).save(out, format="PNG")
        return
    if suffix == ".gif":
        _write_gif(frames, fps, out)
        return
    if suffix != ".mp4":
        raise PyclikError(
            f"--out {out}: expected a file ending in {', '.join(FORMATS)}, got {out.suffix!r}"
        )
    ffmpeg = ffmpeg_executable()
    if ffmpeg is None:
        raise PyclikError(f"--out {out}: an MP4 needs ffmpeg, which was not found: {FFMPEG_HINT}")
    height, width = frames[0].shape[:2]
    command = [
        ffmpeg, "-y", "-loglevel", "error",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", f"{fps:g}",
        "-i", "-",
        "-c:v", "libx264", "-preset", "veryfast", "-pix_fmt", "yuv420p", str(out),
    ]  # fmt: skip
    # ffmpeg's complaints go to a file: a pipe it filled while pyclik writes frames to
    # its input would stop both.
    with tempfile.TemporaryFile() as errors:
        encoder = subprocess.Popen(command, stdin=subprocess.PIPE, stderr=errors)
        stdin = cast(IO[bytes], encoder.stdin)  # a pipe: stdin=PIPE
        try:
            for frame in frames:
                stdin.write(frame.tobytes())
        except BrokenPipeError:
            pass  # ffmpeg stopped reading: its status and complaint say why
        finally:
            # Closed whatever happened (an error drawing a frame, Ctrl-C): ffmpeg ends at
            # the end of its input, so the wait returns.
            with contextlib.suppress(BrokenPipeError):
                stdin.close()
            status = encoder.wait()
        if status != 0:
            errors.seek(0)
            complaint = errors.read().decode(errors="replace").strip()
            raise PyclikError(f"--out {out}: ffmpeg failed: {complaint or 'no message'}")


def _write_gif(frames: Sequence[np.ndarray], fps: float, out: Path) -> None:
    """Write ``frames`` into a GIF at ``fps`` [1/s] as they come.

    Each frame but the first is cropped to what changed. Pillow's own writer would hold
    every frame until the end.
    """
    from PIL import GifImagePlugin, Image

    # One palette for all frames, from the first, middle and last (the paths and the
    # joints' limit colours appear only later): a palette per frame costs more than
    # drawing the frame.
    sample = np.concatenate([frames[0], frames[len(frames) // 2], frames[-1]])
    palette = Image.fromarray(sample).quantize(colors=_UNCHANGED, method=Image.Quantize.FASTOCTREE)
    duration = round(1000.0 / fps)
    previous: np.ndarray | None = None
    with out.open("wb") as handle:
        for frame in frames:
            image = Image.fromarray(frame).quantize(palette=palette, dither=Image.Dither.NONE)
            indices = np.asarray(image)
            if previous is None:
                header, _ = GifImagePlugin.getheader(image, info={"loop": 0, "duration": duration})
                handle.write(b"".join(header))
                part, offset, extra = image, (0, 0), {}
            else:
                unchanged = indices == previous
                rows = np.flatnonzero(~np.all(unchanged, axis=1))
                columns = np.flatnonzero(~np.all(unchanged, axis=0))
                # An unchanged frame still takes its time: one pixel, left as it was.
                top, left = (int(rows[0]), int(columns[0])) if rows.size else (0, 0)
                bottom, right = (int(rows[-1]) + 1, int(columns[-1]) + 1) if rows.size else (1, 1)
                part = image.crop((left, top, right, bottom))
                # Pixels as they were are transparent: long runs of one index, which the
                # GIF's LZW packs into little.
                kept = unchanged[top:bottom, left:right].astype(np.uint8) * 255
                part.paste(_UNCHANGED, mask=Image.fromarray(kept))
                offset, extra = (left, top), {"transparency": _UNCHANGED}
            handle.write(b"".join(GifImagePlugin.getdata(part, offset, duration=duration, **extra)))
            previous = indices
        handle.write(b";")  # the GIF's trailer


def animate(
    panels: Sequence[tuple[str, Sequence[Track]]],
    out: Path,
    fps: float = DEFAULT_FPS,
    width: int = 640,
    height: int = 480,
    at: float | None = None,
) -> int:
    """Render ``panels`` (see :func:`render_frames`) into ``out``; return the frame count.

    A PNG ``out`` is the still at ``at`` [s], default the middle of the runs.
    """
    if out.suffix.lower() == ".png" and at is None:
        at = max(float(t.time[-1]) for _, tracks in panels for t in tracks) / 2.0
    frames, rate = render_frames(panels, fps, width, height, at)
    write_animation(frames, rate, out)
    return len(frames)
