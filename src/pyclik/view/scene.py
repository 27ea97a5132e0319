"""What the browser view and the animations draw of a run: the robot, its joints, the paths.

Both front ends (:mod:`pyclik.view.browser`, :mod:`pyclik.view.animate`) draw the same
elements from the same numbers, computed here: the robot as links between points (a
:class:`Drawing`: an arm's polyline through its base, its joint origins and its tool; a
kinematic tree's root, every joint origin linked to its parent's and every frame off its
joint linked to it), each joint coloured by how close it is to a position limit, and per
frame that follows a target (:class:`FramePath`: an arm's tool, a tree's frame tasks) its
desired and actual frames and paths. A chain or tree read from a URDF also carries its
links' meshes (:attr:`SerialChain.visuals`, :attr:`TreeModel.visuals`), loaded by
:func:`load_meshes` and posed by :meth:`Drawing.visual_poses` from pyclik's own kinematics.
A tree that stands (:class:`Ground`: its stack holds contacts or a support polygon) also
has its floor, its support polygon and the polygon shrunk by the limit's margin, and its
centre of mass with its ground projection, coloured by where it projects
(:func:`balance_states`); its contact frames (:attr:`FrameGoal.contact`) are small axes.
A tree whose simulation file has a ``collision:`` section also has its links' collision
shapes (:attr:`TreeModel.collision`), and one with a ``scene:`` its obstacles
(:attr:`TreeModel.scene`, moving ones where they are at each sample's time), both drawn
semi-transparent as meshes fixed in their own frames (:func:`shape_meshes`) posed at each
sample (:func:`shape_poses`, :meth:`TreeTrack.robot_shapes`, :meth:`TreeTrack.obstacle_shapes`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from pyclik.errors import ConfigError
from pyclik.geometry.rotations import so3_exp_many
from pyclik.robot.chain import LinkVisual, SerialChain
from pyclik.robot.collision import CollisionModel, WorldShapes
from pyclik.robot.kinematics import forward_kinematics_kernel
from pyclik.robot.tree import KinematicTree
from pyclik.sim.simulation import SimulationResult
from pyclik.trajectory.obstacles import Scene
from pyclik.typing import FloatArray, IntArray

if TYPE_CHECKING:
    import trimesh

NEAR_LIMIT_FRACTION = 0.1
"""A joint within this fraction of its range from a position limit is drawn as near it."""

AT_LIMIT_TOLERANCE = 1e-6
"""A joint within this distance of a limit, or past it, is drawn as at the limit [rad]."""

FREE, NEAR, AT = 0, 1, 2
"""Limit states of a joint: inside its range, near a limit, at or past a limit."""

LIMIT_COLOURS = np.array([[120, 125, 135], [250, 150, 0], [220, 20, 20]], dtype=np.uint8)
"""RGB colour of a joint in each limit state (grey, orange, red)."""

LIMIT_SIZES = np.array([1.0, 1.5, 1.9])
"""Size of a joint in each limit state, relative to a free one: joints that share an origin
(a spherical shoulder) still show the one at a limit."""

MESH_JOINT_SIZES = np.array([0.0, 2.0, 2.4])
"""Joint sizes of an arm drawn with meshes, per limit state: a free joint is not drawn (the
mesh shows it), one near or at a limit sticks out of the mesh."""

LINK_COLOUR = (40, 80, 150)
DESIRED_PATH_COLOUR = (60, 170, 90)
ACTUAL_PATH_COLOUR = (230, 120, 30)
SUPPORT_COLOUR = (40, 110, 220)
"""The support polygon's edges (blue)."""
SHRUNK_COLOUR = (180, 60, 200)
"""The edges of the polygon shrunk by the limit's margin, the centre of mass's bound (purple)."""

CONTACT_FRAME_FRACTION = 0.5
"""A contact frame's axes, as a fraction of a target frame's: it marks, it does not move."""

INSIDE, MARGIN, OUTSIDE = 0, 1, 2
"""Where the centre of mass projects: inside the shrunk polygon, in the margin between it
and the support polygon, outside the support polygon."""

BALANCE_COLOURS = np.array([[0, 150, 170], [250, 150, 0], [220, 20, 20]], dtype=np.uint8)
"""RGB colour of the centre of mass's marker in each :data:`INSIDE` ... state (teal,
orange, red)."""

ROBOT_SHAPE_COLOUR = (70, 150, 230)
"""The robot's collision shapes (light blue)."""
OBSTACLE_COLOUR = (210, 90, 50)
"""The scene's obstacles (brick red)."""
SHAPE_OPACITY = 0.35
"""Opacity of the collision shapes and obstacles: the links and meshes show through them."""

SHAPE_SEGMENTS = 12
"""Points around a drawn capsule or sphere; a quarter of them from its equator to a pole."""


def skeleton(chain: SerialChain, q: FloatArray) -> FloatArray:
    """Points the arm is drawn through at ``q`` [rad]: base, each joint origin, tool [m].

    The first link runs from the base frame's origin to the first joint (the fixed
    placement of joint 1; the torso-to-shoulder offset of the paper's humanoid). No checks:
    ``q`` is a row of a run or a live sample of the chain's own joints.

    Returns:
        (n + 2, 3).
    """
    frames, tool = forward_kinematics_kernel(chain.placements, chain.kernel_axes, chain.tool, q)
    points = np.empty((chain.dof + 2, 3))
    points[0] = 0.0
    points[1:-1] = frames[:, :3, 3]
    points[-1] = tool[:3, 3]
    return points


def visual_poses(model: SerialChain | TreeModel, q: FloatArray) -> FloatArray:
    """World pose of each of the model's visuals at ``q`` [rad or m], (V, 4, 4).

    See :meth:`Drawing.visual_poses`.
    """
    return Drawing(model).visual_poses(q)


@dataclass(frozen=True)
class FrameGoal:
    """A frame task of a tree as the view draws it: a frame and the frame its target is in.

    Attributes:
        task: The task's name (its columns in the run's CSV start with it).
        frame: The frame that follows the target (a relative task's frame B).
        relative_to: The frame the target is given in (a relative task's frame A), or None
            for a target in the world.
        contact: Whether the frame is held in contact (a stack's constraint): drawn as
            small axes where it is, without its target's frame or paths, which it does
            not leave.
    """

    task: str
    frame: str
    relative_to: str | None = None
    contact: bool = False


@dataclass(frozen=True, eq=False)
class Ground:
    """What a standing tree is drawn on: the floor and its support polygon.

    Attributes:
        height: The floor's height [m] (the lowest contact's).
        polygon: The support polygon's corners, counter-clockwise, (k, 2) [m]; (0, 2)
            for none (then no centre of mass is drawn).
        normals: Each edge's inward unit normal, (k, 2).
        offsets: Each edge's ``d_i``, ``n_iᵀ p ≥ d_i`` inside, (k,) [m].
        margin: How far inside the edges the centre of mass must stay [m].
    """

    height: float
    polygon: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    normals: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    offsets: FloatArray = field(default_factory=lambda: np.zeros(0))
    margin: float = 0.0

    @cached_property
    def shrunk(self) -> FloatArray:
        """The corners of the polygon shrunk by :attr:`margin`, counter-clockwise, (m, 2) [m]."""
        return shrunk_polygon(self.polygon, self.normals, self.offsets + self.margin)


def shrunk_polygon(vertices: FloatArray, normals: FloatArray, offsets: FloatArray) -> FloatArray:
    """The corners of the convex polygon ``vertices`` inside every ``n_iᵀ p ≥ offsets_i``.

    The polygon clipped by each half-plane in turn (Sutherland and Hodgman 1974): the
    shrunk polygon's corners where short edges vanish too, which moving each corner along
    its bisector would not give.

    Args:
        vertices: The polygon's corners, counter-clockwise, (k, 2) [m].
        normals: The half-planes' unit normals, pointing inside, (h, 2).
        offsets: Their offsets, (h,) [m].

    Returns:
        (m, 2) [m], counter-clockwise; (0, 2) if nothing is left.
    """
    corners = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
    for normal, offset in zip(normals, offsets, strict=True):
        side = corners @ normal - offset
        kept: list[FloatArray] = []
        for i in range(len(corners)):
            j = (i + 1) % len(corners)
            if side[i] >= 0.0:
                kept.append(corners[i])
            if side[i] * side[j] < 0.0:
                kept.append(corners[i] + side[i] / (side[i] - side[j]) * (corners[j] - corners[i]))
        corners = np.array(kept).reshape(-1, 2)
    return corners


def balance_states(ground: Ground, com: FloatArray) -> np.ndarray:
    """:data:`INSIDE`, :data:`MARGIN` or :data:`OUTSIDE` of each centre of mass, (K, 3) [m].

    Where its ground projection is against ``ground``'s polygon; NaN rows (no centre of
    mass drawn) are :data:`INSIDE`.

    Returns:
        (K,) int8.
    """
    if not len(ground.polygon):
        return np.full(com.shape[0], INSIDE, dtype=np.int8)
    clearance = np.min(com[:, :2] @ ground.normals.T - ground.offsets, axis=1, initial=np.inf)
    clearance = np.where(np.isfinite(clearance), clearance, np.inf)
    states = np.where(clearance < ground.margin, MARGIN, INSIDE)
    return np.where(clearance < 0.0, OUTSIDE, states).astype(np.int8)


@dataclass(frozen=True, eq=False)
class TreeModel:
    """A kinematic tree as the view draws it: the tree, its frame tasks, its meshes.

    Plain data (it goes to the view's process whole).

    Attributes:
        tree: The tree.
        goals: Its frame tasks, whose desired and actual frames and paths are drawn.
        visuals: The URDF's meshes, each on the tree frame of its link (``frame`` indexes
            :attr:`KinematicTree.frame_names`; -1: the world).
        ground: What it stands on, or None: a tree drawn in the air.
        collision: Its links' collision shapes, drawn; None for none.
        scene: The obstacles around it, drawn; None for none.
    """

    tree: KinematicTree
    goals: tuple[FrameGoal, ...] = ()
    visuals: tuple[LinkVisual, ...] = ()
    ground: Ground | None = None
    collision: CollisionModel | None = None
    scene: Scene | None = None

    @property
    def name(self) -> str:
        """The tree's name."""
        return self.tree.name


class DrawnSample(NamedTuple):
    """What :meth:`Drawing.sample` gives of one sample."""

    points: FloatArray
    """The :meth:`Drawing.points` [m], (P, 3)."""
    states: np.ndarray
    """The joints' :func:`limit_states`, (n,)."""
    desired: FloatArray
    """Each target frame's desired world pose, (G, 4, 4); NaN where none."""
    actual: FloatArray
    """Each target frame's world pose, (G, 4, 4)."""
    com: FloatArray
    """The centre of mass [m], (3,); NaN where none is drawn (no support polygon)."""


class Drawing:
    """How a model is drawn: points, links between them, joints, target frames, meshes.

    An arm (:class:`SerialChain`): the points of :func:`skeleton`, each linked to the next;
    its one target frame is its tool, its target in the world. A tree (:class:`TreeModel`):
    its root body's origin, every joint's origin, then every frame's origin; each joint is
    linked to its parent joint (or the root), each frame that sits off its joint's origin to
    that joint (a tool, a box, a URDF link after a fixed joint); the target frames are its
    frame tasks' (:class:`FrameGoal`). A tree on a :class:`Ground` with a support polygon
    also has its centre of mass.

    Args:
        model: The arm or the tree.
    """

    def __init__(self, model: SerialChain | TreeModel) -> None:
        self.model = model
        self.name = model.name
        self.visuals = model.visuals
        if isinstance(model, SerialChain):
            n = model.dof
            self.segments: IntArray = np.column_stack([np.arange(n + 1), np.arange(1, n + 2)])
            self.lower, self.upper = model.lower, model.upper
            self.joint_offset = 0
            self.goal_names: tuple[str, ...] = ("tool",)
            self.goal_contacts: tuple[bool, ...] = (False,)
            self._goal_frames: list[tuple[int, int]] = []
            self.has_com = False
        else:
            tree = model.tree
            n = tree.joint_count
            links = [(int(parent) + 1, j + 1) for j, parent in enumerate(tree.joint_parents)]
            offsets = np.linalg.norm(tree.frame_placements[:, :3, 3], axis=1)
            links += [
                (int(joint) + 1, 1 + n + f)
                for f, joint in enumerate(tree.frame_joints)
                if offsets[f] > 1e-9
            ]
            self.segments = np.array(links, dtype=np.int64).reshape(-1, 2)
            self.lower, self.upper = tree.lower, tree.upper
            self.joint_offset = tree.n_q - n
            self.goal_names = tuple(goal.task for goal in model.goals)
            self.goal_contacts = tuple(goal.contact for goal in model.goals)
            self._goal_frames = [
                (
                    tree.frame_index(goal.frame),
                    -1 if goal.relative_to is None else tree.frame_index(goal.relative_to),
                )
                for goal in model.goals
            ]
            ground = model.ground
            self.has_com = ground is not None and len(ground.polygon) > 0
            """Whether the centre of mass is drawn: with the polygon it must stay in."""
        self.joint_points: IntArray = np.arange(1, n + 1)

    @cached_property
    def reach(self) -> float:
        """A length for the sizes of what is drawn [m]: an arm's reach, a tree's span at 0."""
        model = self.model
        if isinstance(model, SerialChain):
            return float(model.reach)
        points = self.points(model.tree.neutral())
        return float(np.max(np.linalg.norm(points - points[0], axis=1), initial=0.0))

    def frames(self, q: FloatArray) -> FloatArray:
        """World poses of the frames the visuals are on at ``q``, (F, 4, 4).

        An arm's joint frames (:func:`~pyclik.robot.kinematics.forward_kinematics_kernel`,
        its base frame the world), or a tree's frames.
        """
        model = self.model
        if isinstance(model, SerialChain):
            frames, _ = forward_kinematics_kernel(
                model.placements, model.kernel_axes, model.tool, q
            )
            return frames
        poses: FloatArray = model.tree.forward_kinematics(q)[1]
        return poses

    def points(self, q: FloatArray) -> FloatArray:
        """The points the model is drawn through at ``q`` [m], (P, 3)."""
        model = self.model
        if isinstance(model, SerialChain):
            return skeleton(model, q)
        return _tree_points(*model.tree.forward_kinematics(q))

    def sample(self, q: FloatArray, desired: FloatArray) -> DrawnSample:
        """What is drawn at ``q``, given each target frame's desired pose, (G, 4, 4).

        ``desired`` is in the world, or in the frame a :class:`FrameGoal`'s target is given
        in; NaN where there is none (it stays NaN).
        """
        model = self.model
        states = limit_states(self.lower, self.upper, q[self.joint_offset :])
        com = np.full(3, np.nan)
        if isinstance(model, SerialChain):
            _, tool = forward_kinematics_kernel(model.placements, model.kernel_axes, model.tool, q)
            return DrawnSample(skeleton(model, q), states, desired, tool[None], com)
        tree = model.tree
        joint_poses, frame_poses = tree.forward_kinematics(q)
        points = _tree_points(joint_poses, frame_poses)
        world = np.array(desired, dtype=np.float64).reshape(-1, 4, 4)
        actual = np.empty_like(world)
        for g, (frame, anchor) in enumerate(self._goal_frames):
            actual[g] = frame_poses[frame]
            if anchor >= 0:
                world[g] = frame_poses[anchor] @ world[g]
        if self.has_com:
            com = tree.center_of_mass(q)
        return DrawnSample(points, states, world, actual, com)

    def visual_poses(self, q: FloatArray) -> FloatArray:
        """World pose of each visual at ``q``, (V, 4, 4).

        A visual on frame ``j`` (of :meth:`frames`) sits at ``frames[j] @ origin``, one on
        ``j = -1`` (an arm's base frame, a tree's world) at ``origin``: the view's world
        frame is an arm's base frame, as in :func:`skeleton`.
        """
        frames = self.frames(q)
        poses = np.array([v.origin for v in self.visuals]).reshape(-1, 4, 4)
        for index, visual in enumerate(self.visuals):
            if visual.frame >= 0:
                poses[index] = frames[visual.frame] @ visual.origin
        return poses


def _tree_points(joint_poses: FloatArray, frame_poses: FloatArray) -> FloatArray:
    """A tree's points: its root body's origin, each joint's, each frame's [m], (P, 3)."""
    return np.concatenate([joint_poses[-1:, :3, 3], joint_poses[:-1, :3, 3], frame_poses[:, :3, 3]])


def load_meshes(
    model: SerialChain | TreeModel,
) -> list[tuple[LinkVisual, trimesh.Trimesh]] | None:
    """The model's visual meshes, scaled as the URDF says; None if it has none to draw.

    A mesh file that is missing or that trimesh cannot read gives a warning naming it and
    None: the model is then drawn as links, not as a part of its meshes. So does a missing
    trimesh (the ``view`` extra's; ``pyclik animate`` runs without it).
    """
    if not model.visuals:
        return None
    what = "arm" if isinstance(model, SerialChain) else "tree"
    try:
        import trimesh
    except ImportError:
        warnings.warn(
            f"view: {model.name}: cannot draw its meshes without trimesh "
            f"(pip install 'pyclik[view]'); drawing the {what} as links",
            stacklevel=2,
        )
        return None
    loaded = []
    for visual in model.visuals:
        problem = "" if visual.found else "no such file"
        mesh = None
        if visual.found:
            try:
                mesh = trimesh.load(visual.mesh, force="mesh")
            # trimesh's loaders raise whatever their parsers do (pycollada's, numpy's, ...).
            except Exception as exc:
                problem = f"{type(exc).__name__}: {exc}"
        if mesh is None or not isinstance(mesh, trimesh.Trimesh) or not len(mesh.faces):
            warnings.warn(
                f"view: {model.name}: cannot draw the mesh {visual.mesh} of link "
                f"{visual.link!r} ({problem or 'no triangles in it'}); drawing the {what} as links",
                stacklevel=2,
            )
            return None
        mesh.apply_transform(np.diag([*visual.scale, 1.0]))
        loaded.append((visual, mesh))
    return loaded


def limit_states(lower: FloatArray, upper: FloatArray, q: FloatArray) -> np.ndarray:
    """:data:`FREE`, :data:`NEAR` or :data:`AT` for each joint of ``q`` [rad], shape of ``q``.

    Near means within :data:`NEAR_LIMIT_FRACTION` of the joint's range from a limit; an
    unbounded side is never near. At means within :data:`AT_LIMIT_TOLERANCE` or past.
    """
    margin = np.where(np.isfinite(upper - lower), NEAR_LIMIT_FRACTION * (upper - lower), 0.0)
    distance = np.minimum(q - lower, upper - q)
    states = np.where(distance <= margin, NEAR, FREE)
    return np.where(distance <= AT_LIMIT_TOLERANCE, AT, states).astype(np.int8)


@dataclass(frozen=True, eq=False)
class FramePath:
    """One target frame's poses over a run: an arm's tool, a tree's frame task.

    Attributes:
        name: ``tool``, or the frame task's name.
        desired_positions: Its desired position in the world [m], (K, 3); NaN where none.
        desired_rotations: Its desired rotation, (K, 3, 3); NaN where none.
        actual_positions: Its position [m], (K, 3).
        actual_rotations: Its rotation, (K, 3, 3).
    """

    name: str
    desired_positions: FloatArray
    desired_rotations: FloatArray
    actual_positions: FloatArray
    actual_rotations: FloatArray


@dataclass(frozen=True, eq=False)
class ArmTrack:
    """One arm's run, ready to draw sample by sample.

    Attributes:
        name: The arm's name in the view (the run's label).
        chain: The arm's model (its limits colour the joints).
        time: Sample times [s], (K,).
        joint_positions: θ of every sample [rad], (K, n).
        points: :func:`skeleton` of every sample [m], (K, n + 2, 3).
        states: :func:`limit_states` of every sample, (K, n).
        desired_positions: p_d [m], (K, 3).
        desired_rotations: R_d, (K, 3, 3).
        actual_positions: p [m], (K, 3).
        actual_rotations: R, (K, 3, 3).
    """

    name: str
    chain: SerialChain
    time: FloatArray
    joint_positions: FloatArray
    points: FloatArray
    states: np.ndarray
    desired_positions: FloatArray
    desired_rotations: FloatArray
    actual_positions: FloatArray
    actual_rotations: FloatArray

    @classmethod
    def from_run(cls, chain: SerialChain, run: SimulationResult) -> ArmTrack:
        """The track of ``run``, an arm of ``chain`` (its joints must be the run's).

        Raises:
            ConfigError: The run's joints are not the chain's.
        """
        if run.joint_names != chain.joint_names:
            raise ConfigError(
                f"{run.label}: expected the joints of {chain.name} "
                f"({', '.join(chain.joint_names)}), got {', '.join(run.joint_names) or 'none'}"
            )
        q = run.joint_positions
        return cls(
            name=run.label,
            chain=chain,
            time=run.time,
            joint_positions=q,
            points=np.array([skeleton(chain, row) for row in q]).reshape(len(q), -1, 3),
            states=limit_states(chain.lower, chain.upper, q),
            desired_positions=run.desired_positions,
            desired_rotations=run.desired_rotations,
            actual_positions=run.actual_positions,
            actual_rotations=run.actual_rotations,
        )

    def index(self, t: float) -> int:
        """The last sample at or before ``t`` [s] (the first before the run starts)."""
        return sample_index(self.time, t)

    @property
    def model(self) -> SerialChain:
        """The arm's model (:attr:`chain`)."""
        return self.chain

    @cached_property
    def drawing(self) -> Drawing:
        """How the arm is drawn."""
        return Drawing(self.chain)

    @cached_property
    def paths(self) -> tuple[FramePath, ...]:
        """The tool's poses, its one target frame."""
        return (
            FramePath(
                "tool",
                self.desired_positions,
                self.desired_rotations,
                self.actual_positions,
                self.actual_rotations,
            ),
        )


@dataclass(frozen=True, eq=False)
class TreeTrack:
    """One kinematic tree's run, ready to draw sample by sample (as :class:`ArmTrack`).

    Attributes:
        name: The tree's name in the view (the run's label).
        model: The tree and its frame tasks.
        time: Sample times [s], (K,).
        joint_positions: q of every sample, a floating base's pose first, (K, n_q).
        points: :meth:`Drawing.points` of every sample [m], (K, P, 3).
        states: :func:`limit_states` of every sample, (K, n).
        paths: Per frame task (:attr:`TreeModel.goals`), its desired and actual poses.
        com: The centre of mass of every sample [m], (K, 3); NaN where none is drawn.
    """

    name: str
    model: TreeModel
    time: FloatArray
    joint_positions: FloatArray
    points: FloatArray
    states: np.ndarray
    paths: tuple[FramePath, ...]
    com: FloatArray

    @classmethod
    def from_samples(
        cls, name: str, model: TreeModel, time: FloatArray, q: FloatArray, desired: FloatArray
    ) -> TreeTrack:
        """The track of samples at ``time`` [s], (K,), of ``q``, (K, n_q).

        Args:
            name: The track's name.
            model: The tree.
            time: Sample times [s], increasing.
            q: The tree's configuration at each sample.
            desired: Each sample's desired pose of each frame task, (K, G, 4, 4), as
                :meth:`Drawing.sample` takes them; NaN where none.
        """
        drawing = Drawing(model)
        goals = len(model.goals)
        samples = [drawing.sample(row, wanted) for row, wanted in zip(q, desired, strict=True)]
        count = len(samples)
        desired_world = np.array([s.desired for s in samples]).reshape(count, goals, 4, 4)
        actual_world = np.array([s.actual for s in samples]).reshape(count, goals, 4, 4)

        paths = tuple(
            FramePath(
                goal.task,
                desired_world[:, g, :3, 3],
                desired_world[:, g, :3, :3],
                actual_world[:, g, :3, 3],
                actual_world[:, g, :3, :3],
            )
            for g, goal in enumerate(model.goals)
        )
        return cls(
            name=name,
            model=model,
            time=time,
            joint_positions=q,
            points=np.array([s.points for s in samples]).reshape(count, -1, 3),
            states=np.array([s.states for s in samples], dtype=np.int8).reshape(count, -1),
            paths=paths,
            com=np.array([s.com for s in samples]).reshape(count, 3),
        )

    @cached_property
    def com_states(self) -> np.ndarray:
        """Where the centre of mass projects at each sample (:func:`balance_states`), (K,)."""
        ground = self.model.ground
        if ground is None:
            return np.full(self.time.shape[0], INSIDE, dtype=np.int8)
        return balance_states(ground, self.com)

    def index(self, t: float) -> int:
        """The last sample at or before ``t`` [s] (the first before the run starts)."""
        return sample_index(self.time, t)

    @cached_property
    def drawing(self) -> Drawing:
        """How the tree is drawn."""
        return Drawing(self.model)

    def robot_shapes(self, k: int) -> WorldShapes | None:
        """The links' collision shapes in the world at sample ``k``; None without a model."""
        collision = self.model.collision
        if collision is None:
            return None
        world = collision.world_buffers()
        collision.place(self.drawing.frames(self.joint_positions[k]), world)
        return world

    def obstacle_shapes(self, k: int) -> WorldShapes | None:
        """The obstacles in the world at sample ``k``'s time; None without a scene."""
        scene = self.model.scene
        return None if scene is None else scene.world_shapes(float(self.time[k]))


Track = ArmTrack | TreeTrack
"""A run the view and the animations draw: an arm's or a tree's."""


class ShapeMesh(NamedTuple):
    """A collision shape's surface as triangles, in a frame of its own (:func:`shape_poses`)."""

    vertices: FloatArray
    """The corners [m], (V, 3)."""
    faces: IntArray
    """Each triangle's three corners, indices into :attr:`vertices`, (F, 3)."""


def capsule_mesh(length: float, radius: float, segments: int = SHAPE_SEGMENTS) -> ShapeMesh:
    """A capsule's surface: its segment of ``length`` [m] along z, centred, ``radius`` [m].

    Rings of a sphere from pole to pole, the upper hemisphere's lifted by half the length
    and the lower's lowered: the two rings of the equator bound the cylinder between. A
    sphere is a capsule of length 0.
    """
    quarter = max(segments // 4, 1)
    polar = np.concatenate(
        [np.linspace(0.0, np.pi / 2, quarter + 1), np.linspace(np.pi / 2, np.pi, quarter + 1)]
    )
    lift = np.where(np.arange(len(polar)) <= quarter, length / 2.0, -length / 2.0)
    around = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    across = radius * np.sin(polar)
    heights = np.repeat((radius * np.cos(polar) + lift)[:, None], segments, axis=1)
    vertices = np.stack(
        [np.outer(across, np.cos(around)), np.outer(across, np.sin(around)), heights], axis=-1
    ).reshape(-1, 3)
    ring = (np.arange(len(polar) - 1) * segments)[:, None]
    here = (ring + np.arange(segments)).ravel()
    after = (ring + (np.arange(segments) + 1) % segments).ravel()
    faces = np.concatenate(
        [
            np.column_stack([here, here + segments, after]),
            np.column_stack([after, here + segments, after + segments]),
        ]
    )
    return ShapeMesh(vertices, faces.astype(np.int64))


_BOX_FACES = np.array(
    [
        [0, 1, 2], [1, 3, 2], [4, 6, 5], [5, 6, 7],
        [0, 4, 1], [1, 4, 5], [2, 3, 6], [3, 7, 6],
        [0, 2, 4], [2, 6, 4], [1, 5, 3], [3, 5, 7],
    ],
    dtype=np.int64,
)  # fmt: skip
"""The twelve triangles of a box's corners ordered as the bits of (x, y, z), each outward."""


def box_mesh(half_extents: FloatArray) -> ShapeMesh:
    """A box's surface: centred, its axes along x, y, z, ``half_extents`` [m], (3,)."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return ShapeMesh(signs * np.asarray(half_extents, float), _BOX_FACES)


def shape_meshes(world: WorldShapes) -> list[ShapeMesh]:
    """The surface of each of ``world``'s shapes in its own frame: capsules, spheres, boxes.

    Sizes do not change as shapes move, so the meshes of one sample's shapes serve every
    sample, each placed by its :func:`shape_poses` pose.
    """
    lengths = np.linalg.norm(world.capsule_ends[:, 1] - world.capsule_ends[:, 0], axis=1)
    return (
        [
            capsule_mesh(float(n), float(r))
            for n, r in zip(lengths, world.capsule_radii, strict=True)
        ]
        + [capsule_mesh(0.0, float(r)) for r in world.sphere_radii]
        + [box_mesh(half) for half in world.box_half_extents]
    )


def shape_poses(world: WorldShapes) -> FloatArray:
    """The world pose of each :func:`shape_meshes` mesh, (N, 4, 4) [m].

    A capsule's frame is at its segment's middle, z along the segment (any axes about it:
    a capsule is round); a sphere's at its centre; a box's its centre and axes.
    """
    ends = world.capsule_ends
    count = len(ends) + len(world.sphere_centres) + len(world.box_centres)
    poses = np.tile(np.eye(4), (count, 1, 1))
    c, s = len(ends), len(world.sphere_centres)
    poses[:c, :3, 3] = (ends[:, 0] + ends[:, 1]) / 2.0
    poses[:c, :3, :3] = _z_along(ends[:, 1] - ends[:, 0])
    poses[c : c + s, :3, 3] = world.sphere_centres
    poses[c + s :, :3, 3] = world.box_centres
    poses[c + s :, :3, :3] = world.box_rotations
    return poses


def _z_along(directions: FloatArray) -> FloatArray:
    """Rotations whose z axis is each direction (z itself where it is zero), (N, 3, 3)."""
    lengths = np.linalg.norm(directions, axis=1)
    z = directions / np.where(lengths > 0.0, lengths, 1.0)[:, None]
    z[lengths == 0.0] = (0.0, 0.0, 1.0)
    # x: z crossed with the world axis it is least along, so the cross never vanishes.
    helper = np.eye(3)[np.argmin(np.abs(z), axis=1)]
    x = np.cross(helper, z)
    x /= np.linalg.norm(x, axis=1)[:, None]
    return np.stack([x, np.cross(z, x), z], axis=-1)


def model_shape_meshes(model: TreeModel) -> tuple[list[ShapeMesh], list[ShapeMesh]]:
    """The :func:`shape_meshes` of a tree's collision shapes and of its scene's obstacles.

    Either list is empty without a collision model (or a scene). Their poses at a sample
    are :func:`shape_poses` of :meth:`TreeTrack.robot_shapes` and
    :meth:`TreeTrack.obstacle_shapes`, in the same order.
    """
    collision, scene = model.collision, model.scene
    robot = []
    if collision is not None:
        # In the links' own frames: the sizes are those in the world.
        robot = shape_meshes(
            WorldShapes(
                collision.capsule_ends,
                collision.capsule_radii,
                collision.sphere_centres,
                collision.sphere_radii,
                collision.box_poses[:, :3, 3],
                collision.box_poses[:, :3, :3],
                collision.box_half_extents,
            )
        )
    obstacles = [] if scene is None else shape_meshes(scene.world_shapes(0.0))
    return robot, obstacles


def posed_vertices(meshes: Sequence[ShapeMesh], poses: FloatArray) -> list[FloatArray]:
    """Each mesh's corners in the world at its pose, (V_i, 3) each [m]."""
    return [
        mesh.vertices @ pose[:3, :3].T + pose[:3, 3]
        for mesh, pose in zip(meshes, poses, strict=True)
    ]


def without_collision(tracks: Sequence[Track]) -> list[Track]:
    """``tracks`` with no tree's collision shapes drawn (their obstacles still are)."""
    return [
        replace(track, model=replace(track.model, collision=None))
        if isinstance(track, TreeTrack)
        else track
        for track in tracks
    ]


def pose_matrices(columns: FloatArray) -> FloatArray:
    """Rigid transforms of a run's pose columns, (K, 6): position [m], rotation vector [rad].

    Returns:
        (K, 4, 4).
    """
    poses = np.zeros((columns.shape[0], 4, 4))
    poses[:, :3, :3] = so3_exp_many(columns[:, 3:6])
    poses[:, :3, 3] = columns[:, :3]
    poses[:, 3, 3] = 1.0
    return poses


def desired_from_columns(columns: FloatArray, goals: int) -> FloatArray:
    """Each frame task's desired pose from a tree run's pose columns (K, 12 × goals).

    Returns:
        (K, goals, 4, 4); (K, 0, 4, 4) for a tree without frame tasks.
    """
    count = columns.shape[0]
    desired = columns.reshape(count, goals, 12)[:, :, :6].reshape(-1, 6)
    return pose_matrices(desired).reshape(count, goals, 4, 4)


def ground_points(corners: FloatArray, height: float) -> FloatArray:
    """Corners (k, 2) of a polygon on the floor at ``height`` [m], as points (k, 3) [m]."""
    return np.column_stack([corners, np.full(len(corners), height)])


def sample_index(time: FloatArray, t: float) -> int:
    """The last sample of ``time`` [s] at or before ``t`` [s] (the first before it starts)."""
    return max(int(np.searchsorted(time, t, side="right")) - 1, 0)


def bounds(tracks: Sequence[Track]) -> tuple[FloatArray, float]:
    """Centre [m], (3,), and half-width [m] of a cube holding every point of ``tracks``.

    The points drawn, the desired paths, a standing tree's support polygon on its floor,
    and the waypoints of a scene's obstacles (their frames move between them).
    """
    grounds = [t.model.ground for t in tracks if isinstance(t, TreeTrack)]
    scenes = [t.model.scene for t in tracks if isinstance(t, TreeTrack)]
    every = np.concatenate(
        [t.points.reshape(-1, 3) for t in tracks]
        + [path.desired_positions for t in tracks for path in t.paths]
        + [ground_points(ground.polygon, ground.height) for ground in grounds if ground]
        + [o.path.positions for scene in scenes if scene for o in scene.obstacles]
    )
    # A live arm without a desired pose records NaN for it.
    every = every[np.all(np.isfinite(every), axis=1)]
    low, high = every.min(axis=0), every.max(axis=0)
    return (low + high) / 2.0, max(float(np.max(high - low)) / 2.0, 0.05)


def chain_for(
    joint_names: tuple[str, ...], models: dict[str, SerialChain], source: str
) -> SerialChain:
    """The chain of ``models`` whose joints are ``joint_names`` (the run's, in order).

    Raises:
        ConfigError: No chain has those joints; the message lists the chains.
    """
    for chain in models.values():
        if chain.joint_names == joint_names:
            return chain
    known = "; ".join(f"{name}: {', '.join(c.joint_names)}" for name, c in models.items())
    raise ConfigError(
        f"{source}: expected the joints of a chain of the model ({known}), got "
        f"{', '.join(joint_names) or 'none'}; give the robot's model file with --model"
    )


def frame_rate_stride(time: FloatArray, fps: float) -> int:
    """Samples per drawn frame so that a run of ``time`` [s] plays at about ``fps`` [1/s]."""
    steps = len(time) - 1
    frames = fps * float(time[-1] - time[0])
    # Under a frame in the whole run, one stride spans it: steps / frames would overflow for
    # an fps near zero.
    return max(1, math.floor(steps / frames) if frames > 1.0 else steps)


def run_files(path: Path) -> list[Path]:
    """The run CSVs ``path`` names: the file itself, or a folder's ``*.csv`` (sorted).

    A ``pyclik simulate`` folder holds ``timeseries.csv``; a ROS log folder one CSV per arm.

    Raises:
        ConfigError: The path does not exist or the folder holds no CSV.
    """
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise ConfigError(f"{path}: expected a run CSV or a folder of them; no such file")
    files = sorted(path.glob("*.csv"))
    if not files:
        raise ConfigError(f"{path}: expected a run CSV in the folder, found none")
    return files


def load_tracks(
    paths: Sequence[Path], model: Path | None = None, config: Path | None = None
) -> list[Track]:
    """The tracks of the run CSVs ``paths`` name (files or folders, see :func:`run_files`).

    A tree's run (:func:`~pyclik.view.tree_run.is_tree_run`) is drawn with the tree of
    ``config`` (its simulation file of tasks) if given, else of the ``pyclik simulate`` run
    whose folder holds the CSV (its ``metrics.json``; see :mod:`pyclik.view.tree_run`).
    An arm's run is found by its joint names: in ``model`` (a model file) if given; else
    the arm of the ``pyclik simulate`` run whose folder holds the CSV (its ``metrics.json``
    keeps the settings, limits included); else a chain of the shipped humanoid model
    (:data:`pyclik.config.BUILTIN_MODEL`, whose limits are a choice, not the paper's).

    Raises:
        ConfigError: A path, a file or a model is wrong, no chain has an arm run's joints,
            or a tree run's joints are not its tree's (naming those that differ).
    """
    from pyclik.config import BUILTIN_MODEL, build_simulation, is_tree_simulation, load_model
    from pyclik.sim.runlog import read_run_csv, read_run_settings
    from pyclik.view import tree_run

    # The files given are read first: a wrong one is its own error, whatever the runs.
    models = None if model is None else load_model(model)
    given = None if config is None else tree_run.model_from_file(config)
    tracks: list[Track] = []
    for path in paths:
        for file in run_files(path):
            metrics = file.with_name("metrics.json")
            if tree_run.is_tree_run(file):
                if given is not None:
                    tracks.append(tree_run.read_tree_run(file, given, str(config)))
                    continue
                if not metrics.is_file():
                    raise ConfigError(
                        f"{file}: a tree's run, and no metrics.json beside it to rebuild the "
                        "tree from; give its simulation file with --config"
                    )
                tree = tree_run.model_from_metrics(metrics)
                tracks.append(tree_run.read_tree_run(file, tree, str(metrics)))
                continue
            run = read_run_csv(file)
            settings = read_run_settings(metrics) if model is None and metrics.is_file() else None
            if settings is not None and not is_tree_simulation(settings):
                chain = build_simulation(settings, str(metrics)).controller.chain
                chain = chain_for(run.joint_names, {chain.name: chain}, str(file))
            else:
                if models is None:
                    models = load_model(BUILTIN_MODEL)
                chain = chain_for(run.joint_names, models, str(file))
            tracks.append(ArmTrack.from_run(chain, run))
    return tracks
