"""CollisionLimit: the links' collision shapes kept apart, and away from obstacles.

Each checked pair of shapes of a :class:`~pyclik.robot.collision.CollisionModel` gives one
row, the velocity damper of Faverjon & Tournassoud (ICRA 1987), as Kanoun et al.'s
task-priority planners and mink's ``CollisionAvoidanceLimit`` take it: with ``d`` the
pair's signed distance [m] and ``ḋ = r v`` its rate (the envelope theorem's row of
:func:`~pyclik.geometry.distance_kernels.distance_jacobian_row`),

    ḋ ≥ −ξ (d − d_s)   ⇔   −r v ≤ ξ (d − d_s),

``d_s`` the safety distance (``margin``) and ξ the damper's gain [1/s]: the gap above the
margin shrinks at most at the rate ξ times itself, so that two links slow down as they
near each other and reach the margin only asymptotically. ξ = 1/dt (no gain) lets a step
close the whole gap in one period; a larger ξ would ask to pass it, so the rows take
``min(ξ, 1/dt)``, as :mod:`~pyclik.limits.support_polygon` does.

A scene's obstacles (:class:`~pyclik.trajectory.obstacles.Scene`) add one row per robot
shape and obstacle. An obstacle moves on its own: with ``n`` the unit normal from the
robot's witness point ``a`` to the obstacle's ``b``, ``ḋ = r v + nᵀ v_b``, ``v_b = v_o +
ω_o × (b − o)`` the obstacle's velocity at ``b`` (its frame's origin ``o`` moving at
``v_o``, turning at ``ω_o``), so the damper's row is

    −r v ≤ ξ (d − d_s) + nᵀ v_b:

an obstacle coming closer (``nᵀ v_b < 0``) asks the robot to move away at that speed, as
Kanoun, Lamiraux and Wieber's moving-obstacle constraint does (IEEE T-RO 27(4), 2011,
eq. 21, the damper with the obstacle's own rate). The obstacles are pairs of the same
limit rather than a limit of their own: the same damper, the same distance kernels over
one packing of the robot's and the obstacles' shapes, and one ``fill_rows``.

A pair farther than the influence distance ``d_i`` cannot reach the margin within a few
periods: its row is inactive, zero with the bound :data:`INACTIVE_BOUND`, which never binds
(SNS's worst row is the largest ``(G v − h) / ‖G_i‖``, the QP's slack ``h − G v`` stays
positive) and stays finite for every kernel that computes with it. The rows hold to first
order over a period; the rows' state function is ``d − d_s`` (:meth:`CollisionLimit.end_slack`),
which the stack holds at the period's end as well (:mod:`pyclik.stack.hold`), with the
obstacles where they are then, at ``t + dt`` (:meth:`CollisionLimit.update`).

The compiled ``fill_rows`` places the shapes at the pass's joint poses
(:func:`~pyclik.robot.collision_kernels.place_shapes`; each shape packed in its frame's
body, as the pass at the period's end moves the joints, not every frame), copies the
obstacles after them, measures each pair
(:func:`~pyclik.robot.collision_kernels.pair_distance`) and writes its row from the two
witness points' point Jacobians, ``r = nᵀ (J_{p_b} − J_{p_a})`` (an obstacle's is zero), in
the kinematics' scratch Jacobian. The placed shapes and a pair's result are the kernel's
scratch: they sit at the end of the limit's own floats (:meth:`CollisionLimit.kernel_floats`),
which the step overwrites and nothing else reads, so the hot path allocates nothing.

A step measures every pair several times: for the rows at q, for the hold's slacks at q,
at each round's end ``q ⊕ v dt`` and for the rows there. The kernels keep each pair of
robot shapes' last result and the q it was measured at (in the same scratch), which makes
most of these measures unnecessary, with the same numbers: where no joint that moves either
shape changed since, the kept result is the one the kernel would compute, bit for bit; and
where the joints moved the shapes by less than the kept distance's excess over ``d_i``
(each shape's motion bounded by its lever arms, :func:`shape_levers`), the pair is beyond
``d_i`` still, its row the inactive one and its slack positive (:func:`_pair_at_new_q`). A
pair with an obstacle is measured every time: its obstacle moves with time. A pass at the
same q as the last pass (the rows at q after the last step's hold ended there, the slacks
at q after the rows, the rows at the moved q after the slacks there) takes each robot
pair's answer from that pass whole, without placing the shapes or checking any joint
(:func:`_pair`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from pyclik._jit import inline_jit, no_allocation_jit, packed_view
from pyclik._validation import as_non_negative, as_positive
from pyclik.control.qp import INFINITY
from pyclik.errors import InvalidInputError
from pyclik.geometry import distance_kernels
from pyclik.geometry.distance import distance_jacobian_row
from pyclik.limits.base import Inequalities, Limit, register_limit
from pyclik.robot import collision_kernels, tree_kernels
from pyclik.robot.chain import PRISMATIC
from pyclik.robot.collision import BOX, SHAPE_KINDS, CollisionModel, WorldShapes
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.trajectory.obstacles import Scene
from pyclik.typing import FloatArray, IntArray

INACTIVE_BOUND = INFINITY
"""``h`` of a pair farther than the influence distance (its row of G is zero) [m/s]: large
enough never to bind, finite for the kernels, and where daqp reads a bound as absent."""

_SETTINGS = 3
"""The floats before the shapes: the margin, the influence distance, ξ."""

_COUNTS = 9
"""The integers before the bodies: the robot's capsules, spheres, boxes, the rows, the
obstacles' capsules, spheres and boxes, the tree's joints and the size of its q."""

FAR_SLACK = 1e-9
"""How far [m] a pair's lower bound of its distance must clear the influence distance for
the kernels to take it as beyond it unmeasured: far above the rounding of the bound and of
the exact kernels, so that the distance they would compute is beyond it as well."""


class CollisionLimit(Limit):
    """Keep every checked pair of shapes ``margin`` apart, and the robot off obstacles.

    The rows: first the model's pairs (:attr:`~pyclik.robot.collision.CollisionModel.shape_pairs`,
    named by :attr:`links`), then with a scene one per shape of :attr:`obstacle_links` and
    obstacle (:attr:`obstacle_pairs`), as the module docstring says.

    Args:
        model: The shapes per link and the pairs of links to check; one row per pair of
            their shapes (:attr:`~pyclik.robot.collision.CollisionModel.shape_pairs`).
        margin: The safety distance ``d_s`` [m], >= 0: how close two shapes may come.
        influence: The influence distance ``d_i`` [m], > ``margin``: a pair farther apart
            gives an inactive row.
        gain: The velocity damper's ξ [1/s], > 0: how fast a pair's gap above the margin
            may shrink relative to itself; None (default): one period's rows, ξ = 1/dt.
        name: The limit's name in messages.
        scene: Obstacles to keep the robot's shapes away from; their poses at the step's
            time come through :meth:`update` (time 0 until then). None: none.
        obstacle_links: The links whose shapes avoid the obstacles; None (default): every
            link with shapes, less a box of the robot against a box obstacle (no kernel
            measures two boxes).

    Raises:
        InvalidInputError: A negative margin, an influence distance not beyond the margin,
            a gain that is not a finite positive rate, nothing to check (no pair, no
            obstacle), a pair of two boxes (no kernel measures it) named by its links or
            its link and obstacle, or ``obstacle_links`` naming a link without shapes or
            given without a scene.
    """

    kind = "collision"

    def __init__(
        self,
        model: CollisionModel,
        *,
        margin: float = 0.01,
        influence: float = 0.05,
        gain: float | None = None,
        name: str = "collision",
        scene: Scene | None = None,
        obstacle_links: Iterable[str] | None = None,
    ) -> None:
        super().__init__(name)
        self.model = model
        self.margin = as_non_negative(f"{name}: margin [m]", margin)
        self.influence = as_positive(f"{name}: influence [m]", influence)
        if not self.influence > self.margin:
            raise InvalidInputError(
                f"{name}: influence [m]: expected a distance beyond the margin "
                f"({self.margin:.4g} m), got {self.influence:.4g}"
            )
        self.gain = None if gain is None else as_positive(f"{name}: gain [1/s]", gain)
        """The velocity damper's ξ [1/s]; None: one period's rows."""
        if scene is not None and not isinstance(scene, Scene):
            raise InvalidInputError(f"{name}: scene: expected a Scene, got {type(scene).__name__}")
        self.scene = scene
        """The obstacles, or None."""
        names = model.tree.frame_names
        frames_of = (model.capsule_frames, model.sphere_frames, model.box_frames)
        self.links: tuple[tuple[str, str], ...] = tuple(
            (names[frames_of[a][i]], names[frames_of[b][j]]) for a, i, b, j in model.shape_pairs
        )
        """The two links of each of the model's pairs' rows (the first rows)."""
        self.obstacle_links = self._avoiding(scene, obstacle_links)
        """The links whose shapes avoid the obstacles (none without a scene)."""
        rows, self.obstacle_pairs = self._obstacle_rows(scene, every=obstacle_links is None)
        """The link and the obstacle of each obstacle row (the rows after :attr:`links`')."""
        if not self.links and not self.obstacle_pairs:
            raise InvalidInputError(
                f"{name}: the collision model checks no pair of links and no obstacle"
            )
        self.shape_pairs: IntArray = np.vstack([model.shape_pairs, rows]).astype(np.int64)
        """Each row's shapes ``(kind_a, index_a, kind_b, index_b)``, (m, 4): indices into
        the robot's shapes of each kind followed by the obstacles'
        (:meth:`~pyclik.robot.collision.WorldShapes.joined`)."""
        self.shape_pairs.setflags(write=False)
        for row, (kind_a, _, kind_b, _) in enumerate(self.shape_pairs):
            if kind_a == BOX and kind_b == BOX:
                raise InvalidInputError(
                    f"{name}: {self._row_names(row)}: no distance kernel for a "
                    f"{SHAPE_KINDS[kind_a]} and a {SHAPE_KINDS[kind_b]} (give one of them a "
                    "capsule or a sphere, or exclude the pair)"
                )
        self._floats, self._views = self._pack()
        self._time, self._period = math.nan, math.nan
        self.update(0.0, 0.0)

    def _avoiding(self, scene: Scene | None, listed: Iterable[str] | None) -> tuple[str, ...]:
        """The links of ``obstacle_links`` in frame order, checked; every link by default."""
        model = self.model
        if listed is None:
            return model.links if scene is not None else ()
        if scene is None:
            raise InvalidInputError(f"{self.name}: obstacle_links given without a scene")
        if isinstance(listed, str):
            raise InvalidInputError(
                f"{self.name}: obstacle_links: expected a list of link names, got {listed!r}"
            )
        chosen = list(listed)
        for link in chosen:
            if link not in model.shapes:
                raise InvalidInputError(
                    f"{self.name}: obstacle_links: {link!r} is not a link with collision "
                    f"shapes (links with shapes: {', '.join(model.links) or 'none'})"
                )
        return tuple(link for link in model.links if link in chosen)

    def _obstacle_rows(
        self, scene: Scene | None, *, every: bool
    ) -> tuple[IntArray, tuple[tuple[str, str], ...]]:
        """The obstacle rows' shape pairs, (k, 4), and each row's link and obstacle.

        With ``every`` link (no list given), a box of the robot and a box obstacle, which no
        kernel measures, are skipped; a listed link's box is refused with them.
        """
        if scene is None:
            return np.zeros((0, 4), dtype=np.int64), ()
        model = self.model
        counts = (len(model.capsule_frames), len(model.sphere_frames), len(model.box_frames))
        packed = [
            (kind, counts[kind] + index, obstacle)
            for kind, indices in enumerate(
                (scene.capsule_obstacles, scene.sphere_obstacles, scene.box_obstacles)
            )
            for index, obstacle in enumerate(indices)
        ]
        rows, named = [], []
        for link in self.obstacle_links:
            for robot in model.packed_shapes[link]:
                for kind, index, obstacle in packed:
                    if every and kind == BOX and robot[0] == BOX:
                        continue
                    # The robot's shape first unless its kind is the higher (kinds ascend).
                    first, second = sorted([robot, (kind, index)], key=lambda shape: shape[0])
                    rows.append((*first, *second))
                    named.append((link, scene.obstacles[obstacle].name))
        return np.array(rows, dtype=np.int64).reshape(-1, 4), tuple(named)

    def check(self, tree: KinematicTree) -> None:
        """Raise if ``tree`` is not the model's (:meth:`Limit.check`).

        Raises:
            InvalidInputError: Other frames or velocities; the message names the limit.
        """
        own = self.model.tree
        if tree.frame_names != own.frame_names or tree.n_v != own.n_v:
            raise InvalidInputError(
                f"{self.name}: the collision model is of {own.name} ({own.n_v} velocities, "
                f"{len(own.frame_names)} frames), not of {tree.name} ({tree.n_v}, "
                f"{len(tree.frame_names)})"
            )

    @property
    def rows(self) -> int:
        """One row per checked pair of shapes and per shape and obstacle (:attr:`Limit.rows`)."""
        return int(self.shape_pairs.shape[0])

    def rate(self, dt: float) -> float:
        """How fast a pair's gap above the margin may shrink relative to itself [1/s]."""
        return 1.0 / dt if self.gain is None else min(self.gain, 1.0 / dt)

    @property
    def moves_with_time(self) -> bool:
        """Whether an obstacle moves: :meth:`update` then changes the kernel floats."""
        return self.scene is not None and any(o.path.moves for o in self.scene.obstacles)

    def update(self, time: float, dt: float) -> None:
        """Place the obstacles at ``time`` [s] for the rows, and at ``time + dt`` for the end.

        The rows take the obstacles' poses and twists at the step's time; the slack at
        the period's end (:meth:`end_slack`) their poses at its end, as they move during
        the period. Written into the limit's floats in place (:meth:`kernel_floats`).

        Args:
            time: The step's time [s].
            dt: Control period [s], >= 0.

        Raises:
            InvalidInputError: A time that is not finite, or a negative period.
        """
        period = as_non_negative(f"{self.name}: dt [s]", dt)
        scene = self.scene
        if scene is None or (time, period) == (self._time, self._period):
            return
        now, motion, end = self._views
        scene.place(time, now)
        scene.place(time + period, end)
        twists = scene.twists(time)
        for row, obstacle in enumerate(
            scene.capsule_obstacles + scene.sphere_obstacles + scene.box_obstacles
        ):
            motion[row, :3] = scene.obstacles[obstacle].path.pose(time)[:3, 3]
            motion[row, 3:] = twists[obstacle]
        self._time, self._period = time, period

    def distances(self, configuration: Configuration) -> FloatArray:
        """Each row's signed distance at ``configuration`` [m], (m,).

        The obstacles where the last :meth:`update` put them for its step's time.
        """
        return np.array([found.distance for found in self._measured(configuration)])

    def _measured(self, configuration: Configuration, *, at_end: bool = False) -> list[Any]:
        """Each row's :class:`~pyclik.geometry.distance.ShapeDistance`, the first shape's first."""
        now, _, end = self._views
        return self.model.pair_distances(configuration, end if at_end else now, self.shape_pairs)

    def _row_names(self, row: int) -> str:
        """Row ``row``'s two links, or its link and obstacle, for a message."""
        if row < len(self.links):
            first, second = self.links[row]
            return f"links {first!r} and {second!r}"
        link, obstacle = self.obstacle_pairs[row - len(self.links)]
        return f"link {link!r} and obstacle {obstacle!r}"

    def check_start(self, configuration: Configuration) -> None:
        """Raise if a checked pair, or a link and an obstacle, start closer than the margin.

        Raises:
            InvalidInputError: They do; the message names the closest such pair's links
                (or link and obstacle) and its distance.
        """
        distances = self.distances(configuration)
        closest = int(np.argmin(distances))
        if distances[closest] < self.margin:
            raise InvalidInputError(
                f"{self.name}: {self._row_names(closest)} start {distances[closest]:.4g} m "
                f"apart, closer than the margin {self.margin:.4g} m"
            )

    def end_slack(self, configuration: Configuration) -> FloatArray:
        """Each row's gap above the margin, ``d − d_s`` [m], (m,) (:meth:`Limit.end_slack`).

        The obstacles where they are at the period's end (:meth:`update`'s ``time + dt``).
        """
        found = self._measured(configuration, at_end=True)
        slack: FloatArray = np.array([pair.distance for pair in found]) - self.margin
        return slack

    def inequalities(self, configuration: Configuration, dt: float) -> Inequalities:
        """One row per pair: the damper within the influence distance, else inactive."""
        tree = configuration.tree
        names = tree.frame_names
        model = self.model
        frames_of = (model.capsule_frames, model.sphere_frames, model.box_frames)
        _, motion, _ = self._views
        matrix = np.zeros((self.rows, tree.n_v))
        bound = np.full(self.rows, INACTIVE_BOUND)
        rate = self.rate(dt)
        still, fixed = np.eye(4), np.zeros((6, tree.n_v))
        for i, found in enumerate(self._measured(configuration)):
            if found.distance >= self.influence:
                continue
            poses, jacobians, obstacle_rate = [], [], 0.0
            for kind, index, witness, weight in (
                (*self.shape_pairs[i, :2], found.witness_a, -1.0),
                (*self.shape_pairs[i, 2:], found.witness_b, 1.0),
            ):
                if index < len(frames_of[kind]):
                    frame = names[frames_of[kind][index]]
                    poses.append(configuration.frame_pose(frame))
                    jacobians.append(configuration.frame_jacobian(frame))
                    continue
                origin, velocity, spin = np.split(motion[self._motion_row(kind, index)], 3)
                point_velocity = velocity + np.cross(spin, witness - origin)
                obstacle_rate += weight * float(found.normal @ point_velocity)
                poses.append(still)
                jacobians.append(fixed)
            matrix[i] = -distance_jacobian_row(
                found, poses[0], jacobians[0], poses[1], jacobians[1]
            )
            bound[i] = rate * (found.distance - self.margin) + obstacle_rate
        return matrix, bound

    def _motion_row(self, kind: int, index: int) -> int:
        """The motion row of the obstacle shape at ``index`` of its kind's joined arrays."""
        model = self.model
        scene = self.scene
        assert scene is not None  # only obstacle shapes have indices past the robot's
        robot = (len(model.capsule_frames), len(model.sphere_frames), len(model.box_frames))
        before = (
            0,
            len(scene.capsule_obstacles),
            len(scene.capsule_obstacles) + len(scene.sphere_obstacles),
        )
        return before[kind] + index - robot[kind]

    def kernel_ints(self, tree: KinematicTree) -> tuple[int, ...]:
        """The shape counts, each robot shape's body, the shape pairs (:meth:`Limit.kernel_ints`).

        The robot's capsules, spheres and boxes, the rows, the obstacles' capsules, spheres
        and boxes; a shape's body is the joint its frame moves with, the root body's the
        joint count (its index among the pass's joint poses).
        """
        model = self.model
        bodies = [
            np.where(tree.frame_joints[frames] < 0, tree.joint_count, tree.frame_joints[frames])
            for frames in (model.capsule_frames, model.sphere_frames, model.box_frames)
        ]
        now, _, _ = self._views
        return (
            *(len(kind) for kind in bodies),
            self.rows,
            now.capsule_ends.shape[0],
            now.sphere_centres.shape[0],
            now.box_centres.shape[0],
            tree.joint_count,
            tree.n_q,
            *(int(body) for kind in bodies for body in kind),
            *self.shape_pairs.ravel().tolist(),
        )

    def kernel_floats(self) -> FloatArray:
        """The settings, the shapes, the obstacles, then the kernel's scratch (read-only view).

        The margin, the influence distance and ξ (infinite without a gain: the kernel takes
        ``min(ξ, 1/dt)`` as :meth:`rate`); each robot capsule's ends, each sphere's centre,
        each box's pose, placed in the frame of its body (:meth:`kernel_ints`); the radii
        of the robot's capsules then the obstacles', the spheres' radii and the boxes' half
        extents alike; the obstacles in the world at the step's time (capsule ends, sphere
        centres, box centres and axes), each obstacle shape's frame origin [m], velocity
        [m/s] and angular velocity [rad/s] then, and the obstacles at the period's end
        (:meth:`update` writes both); each robot shape's lever arm about each joint
        (:func:`shape_levers`); then room for every shape in the world, one pair's result,
        each pair's last measured result, the q it was measured at and whether it was, each
        pair's answer at the last pass (beyond the influence distance unmeasured, and its
        distance or lower bound), that pass's q and whether there was one, which the kernels
        overwrite (module docstring).
        """
        view = self._floats.view()
        view.setflags(write=False)
        return view

    def _pack(self) -> tuple[FloatArray, tuple[WorldShapes, FloatArray, WorldShapes]]:
        """The kernel floats, and their views of the obstacles now, their motion, at the end."""
        model = self.model
        placements = model.tree.frame_placements

        obstacles = (Scene([]) if self.scene is None else self.scene).world_shapes(0.0)
        joined = model.world_buffers().joined(obstacles)
        gain = np.inf if self.gain is None else self.gain
        capsule_ends = _in_bodies(placements, model.capsule_frames, model.capsule_ends)
        sphere_centres = _in_bodies(placements, model.sphere_frames, model.sphere_centres)
        box_poses = placements[model.box_frames] @ model.box_poses
        parts: list[FloatArray] = [
            np.array([self.margin, self.influence, gain]),
            capsule_ends,
            sphere_centres,
            box_poses,
            joined.capsule_radii,
            joined.sphere_radii,
            joined.box_half_extents,
        ]
        sizes = [part.size for part in parts]
        placed = (
            obstacles.capsule_ends,
            obstacles.sphere_centres,
            obstacles.box_centres,
            obstacles.box_rotations,
        )
        count = obstacles.capsule_radii.size + obstacles.sphere_radii.size
        count += obstacles.box_centres.shape[0]
        room = [*placed, np.zeros((count, 9)), *placed]
        room += [joined.capsule_ends, joined.sphere_centres, joined.box_centres]
        room += [joined.box_rotations, np.zeros(distance_kernels.RESULT_SIZE)]
        # After the obstacles' room so that the views below keep their places.
        room += [
            shape_levers(model),
            np.zeros((self.rows, distance_kernels.RESULT_SIZE)),
            np.zeros((self.rows, model.tree.n_q)),
            np.zeros(self.rows),
            np.zeros((self.rows, 2)),
            np.zeros(model.tree.n_q + 1),
        ]
        floats = np.concatenate([part.ravel() for part in parts + room])
        ends = np.cumsum(sizes + [part.size for part in room])
        views = [
            floats[end - part.size : end].reshape(part.shape)
            for part, end in zip(parts + room, ends, strict=True)
        ]
        robot = (len(model.capsule_frames), len(model.sphere_frames), len(model.box_frames))
        radii = (views[4][robot[0] :], views[5][robot[1] :], views[6][robot[2] :])

        def obstacles_in(first: int) -> WorldShapes:
            ends, centres, box_centres, rotations = views[first : first + 4]
            return WorldShapes(ends, radii[0], centres, radii[1], box_centres, rotations, radii[2])

        first = len(parts)
        return floats, (obstacles_in(first), views[first + 4], obstacles_in(first + 5))


def _in_bodies(placements: FloatArray, frames: IntArray, local: FloatArray) -> FloatArray:
    """Points of shapes on ``frames``, (k, …, 3), in their bodies' frames, (k, p, 3) [m]."""
    flat = local.reshape(len(frames), local.size // max(3 * len(frames), 1), 3)
    moved: FloatArray = np.einsum("fij,fpj->fpi", placements[frames, :3, :3], flat)
    return moved + placements[frames, None, :3, 3]


def shape_levers(model: CollisionModel) -> FloatArray:
    """Each robot shape's lever arm [m] about each joint, (shapes, joints).

    The shapes in the packing's order (capsules, spheres, boxes). A lever arm is how far
    any point of the shape can be from the joint's origin at any q: the shape's reach from
    its body's origin plus the lengths of the joint placements between that joint and the
    body; 0 for a joint that does not move it. A revolute joint turned by Δθ moves such a
    point by at most its lever arm times |Δθ|, so that a move of the joints by Δq moves no
    point of the shape by more than ``Σ_j lever_j |Δq_j|`` (Schwarzer, Saha and Latombe,
    IEEE T-RO 21(3), 2005, §III, the bound that certifies a motion free of collision). A
    prismatic joint's slide, or a floating base, moves the shape by more than such a sum:
    its levers are +inf (the kernels measure the shape once it moves).
    """
    tree = model.tree
    placements = tree.frame_placements

    def reach(frames: IntArray, local: FloatArray) -> FloatArray:
        """The largest distance [m] of shapes' points on ``frames`` from their bodies' origins."""
        lengths = np.linalg.norm(_in_bodies(placements, frames, local), axis=2)
        farthest: FloatArray = lengths.max(axis=1, initial=0.0)
        return farthest

    boxes = model.box_frames
    reaches = np.concatenate(
        [
            reach(model.capsule_frames, model.capsule_ends) + model.capsule_radii,
            reach(model.sphere_frames, model.sphere_centres) + model.sphere_radii,
            reach(boxes, model.box_poses[:, :3, 3])
            + np.linalg.norm(model.box_half_extents, axis=1),
        ]
    )
    frames = np.concatenate([model.capsule_frames, model.sphere_frames, boxes])
    levers = np.zeros((frames.shape[0], tree.joint_count))
    for shape, (frame, shape_reach) in enumerate(zip(frames, reaches, strict=True)):
        joint = int(tree.frame_joints[frame])
        chain = []
        while joint >= 0:
            chain.append(joint)
            joint = int(tree.joint_parents[joint])
        if chain:
            levers[shape, chain[0]] = lever = float(shape_reach)
        for child, joint in itertools.pairwise(chain):
            lever += float(np.linalg.norm(tree.joint_placements[child][:3, 3]))
            levers[shape, joint] = lever
        if tree.floating_base or any(tree.joint_kinds[j] == PRISMATIC for j in chain):
            levers[shape, chain] = np.inf
    return levers


@inline_jit
def _unpack(ints: IntArray, floats: FloatArray) -> Any:
    """The packed shapes' views (:meth:`CollisionLimit.kernel_floats`' layout).

    The pairs; the robot's and the obstacles' counts per kind; the robot's bodies and its
    shapes in them; the obstacles now, their motion, and at the period's end; every shape
    in the world (the robot's then the obstacles', with the radii and half extents); one
    pair's result; and the robot shapes' levers, the pairs' last measures
    (:func:`_pair_at_new_q`) and the last pass's answers (:func:`_pair`).
    """
    capsules, spheres, boxes, pairs = ints[0], ints[1], ints[2], ints[3]
    obstacle_capsules, obstacle_spheres, obstacle_boxes = ints[4], ints[5], ints[6]
    joints, positions = ints[7], ints[8]
    all_capsules = capsules + obstacle_capsules
    all_spheres = spheres + obstacle_spheres
    all_boxes = boxes + obstacle_boxes
    at = _COUNTS
    capsule_bodies = ints[at : at + capsules]
    at += capsules
    sphere_bodies = ints[at : at + spheres]
    at += spheres
    box_bodies = ints[at : at + boxes]
    at += boxes
    shape_pairs = packed_view(ints, at, (pairs, 4))
    at = _SETTINGS
    capsule_ends = packed_view(floats, at, (capsules, 2, 3))
    at += 6 * capsules
    sphere_centres = packed_view(floats, at, (spheres, 3))
    at += 3 * spheres
    box_poses = packed_view(floats, at, (boxes, 4, 4))
    at += 16 * boxes
    capsule_radii = floats[at : at + all_capsules]
    at += all_capsules
    sphere_radii = floats[at : at + all_spheres]
    at += all_spheres
    box_half_extents = packed_view(floats, at, (all_boxes, 3))
    at += 3 * all_boxes
    moving = 6 * obstacle_capsules + 3 * obstacle_spheres + 12 * obstacle_boxes
    now = _placed_at(floats, at, obstacle_capsules, obstacle_spheres, obstacle_boxes)
    at += moving
    count = obstacle_capsules + obstacle_spheres + obstacle_boxes
    motion = packed_view(floats, at, (count, 9))
    at += 9 * count
    end = _placed_at(floats, at, obstacle_capsules, obstacle_spheres, obstacle_boxes)
    at += moving
    world_ends, world_centres, world_box_centres, world_box_rotations = _placed_at(
        floats, at, all_capsules, all_spheres, all_boxes
    )
    at += 6 * all_capsules + 3 * all_spheres + 12 * all_boxes
    size = distance_kernels.RESULT_SIZE
    result = floats[at : at + size]
    at += size
    shapes = capsules + spheres + boxes
    levers = packed_view(floats, at, (shapes, joints))
    at += shapes * joints
    measured = packed_view(floats, at, (pairs, size))
    at += pairs * size
    measured_at = packed_view(floats, at, (pairs, positions))
    at += pairs * positions
    known = floats[at : at + pairs]
    at += pairs
    answers = packed_view(floats, at, (pairs, 2))
    at += 2 * pairs
    answered_at = floats[at : at + positions]
    answered = floats[at + positions : at + positions + 1]
    counts = (capsules, spheres, boxes, obstacle_capsules, obstacle_spheres)
    bodies = (capsule_bodies, sphere_bodies, box_bodies)
    local = (capsule_ends, sphere_centres, box_poses)
    world = (
        world_ends,
        capsule_radii,
        world_centres,
        sphere_radii,
        world_box_centres,
        world_box_rotations,
        box_half_extents,
    )
    memory = (levers, measured, measured_at, known, answers, answered_at, answered)
    return shape_pairs, counts, bodies, local, (now, motion, end), world, result, memory


@inline_jit
def _placed_at(floats: FloatArray, at: int, capsules: int, spheres: int, boxes: int) -> Any:
    """Placed shapes' capsule ends, sphere centres, box centres and axes packed from ``at``.

    The layout of the obstacles at a time and of the robot's and obstacles' shapes in the
    world, which the kernels place there.
    """
    ends = packed_view(floats, at, (capsules, 2, 3))
    at += 6 * capsules
    centres = packed_view(floats, at, (spheres, 3))
    at += 3 * spheres
    box_centres = packed_view(floats, at, (boxes, 3))
    at += 3 * boxes
    rotations = packed_view(floats, at, (boxes, 3, 3))
    return ends, centres, box_centres, rotations


@inline_jit
def _measure(pair: int, shape_pairs: IntArray, world: Any, result: FloatArray) -> None:
    """Pair ``pair``'s signed distance, of the placed shapes, into ``result``."""
    ends, radii, centres, sphere_radii, box_centres, box_rotations, half_extents = world
    collision_kernels.pair_distance(
        shape_pairs[pair, 0],
        shape_pairs[pair, 1],
        shape_pairs[pair, 2],
        shape_pairs[pair, 3],
        ends,
        radii,
        centres,
        sphere_radii,
        box_centres,
        box_rotations,
        half_extents,
        result,
    )


@inline_jit
def _shape_motion(
    kind: int,
    index: int,
    counts: Any,
    bodies: Any,
    levers: FloatArray,
    position: FloatArray,
    before: FloatArray,
    floating: bool,
    parents: IntArray,
) -> tuple[float, bool]:
    """How far [m] a robot shape can have moved from q = ``before`` to ``position``; whether it did.

    ``Σ_j lever_j |Δq_j|`` over the joints that move it (:func:`shape_levers`),
    +inf where a floating base moved; moved: a joint that moves it (or the base) changed.
    """
    offset = 0
    motion = 0.0
    moved = False
    if floating:
        offset = tree_kernels.BASE_CONFIGURATION
        for c in range(offset):
            if position[c] != before[c]:
                motion = math.inf
                moved = True
    shape = index + (0 if kind == 0 else (counts[0] if kind == 1 else counts[0] + counts[1]))
    j = _joint_of(kind, index, bodies, parents.shape[0])
    while j >= 0:
        change = position[offset + j] - before[offset + j]
        if change != 0.0:
            motion += levers[shape, j] * abs(change)
            moved = True
        j = parents[j]
    return motion, moved


@inline_jit
def _pair(
    pair: int,
    same: bool,
    shape_pairs: IntArray,
    counts: Any,
    bodies: Any,
    world: Any,
    result: FloatArray,
    memory: Any,
    position: FloatArray,
    floating: bool,
    parents: IntArray,
    influence: float,
) -> tuple[bool, float]:
    """Pair ``pair``'s result into ``result``, unless it is surely beyond ``influence`` [m].

    ``same``: the pass is at the last pass's q (:func:`_same_pass`). A pair of two robot
    shapes then answers as it did there, which is what :func:`_pair_at_new_q` would answer
    again, to the bit: its memory is what that pass left, and the answer a function of it
    and of q. This pays where a step's passes repeat a q (the rows at q, and the hold's
    slacks at q and its rows at the moved q, each right after a pass there). Otherwise as
    :func:`_pair_at_new_q`, whose answer each robot pair keeps.

    Returns:
        As :func:`_pair_at_new_q`.
    """
    answers = memory[4]
    kind_a, kind_b = shape_pairs[pair, 0], shape_pairs[pair, 2]
    robot = shape_pairs[pair, 1] < counts[kind_a] and shape_pairs[pair, 3] < counts[kind_b]
    if robot and same:
        far = answers[pair, 0] == 1.0
        if not far:
            last = memory[1][pair]
            for k in range(result.shape[0]):
                result[k] = last[k]
        return far, answers[pair, 1]
    far, distance = _pair_at_new_q(
        pair,
        robot,
        shape_pairs,
        counts,
        bodies,
        world,
        result,
        memory,
        position,
        floating,
        parents,
        influence,
    )
    if robot:
        answers[pair, 0] = 1.0 if far else 0.0
        answers[pair, 1] = distance
    return far, distance


@inline_jit
def _pair_at_new_q(
    pair: int,
    robot: bool,
    shape_pairs: IntArray,
    counts: Any,
    bodies: Any,
    world: Any,
    result: FloatArray,
    memory: Any,
    position: FloatArray,
    floating: bool,
    parents: IntArray,
    influence: float,
) -> tuple[bool, float]:
    """Pair ``pair``'s result into ``result``, unless it is surely beyond ``influence`` [m].

    ``robot``: both shapes are the robot's. A pair of two robot shapes keeps its last
    measure and the q it was taken at: where neither shape's joints changed since, that
    result is the one measuring would give, to the bit; where they moved less than the last
    distance's excess over ``influence`` (by :data:`FAR_SLACK`), the pair is beyond it
    still: the distance is 1-Lipschitz in each shape's largest point displacement
    (:func:`_shape_motion`), so that it is at least the last distance less both shapes'
    motions. An obstacle's pair is measured every time.

    Returns:
        Whether the pair is beyond ``influence`` unmeasured, and its distance [m] there a
        lower bound of it, else the distance in ``result``.
    """
    levers, measured, measured_at, known = memory[:4]
    kind_a, index_a = shape_pairs[pair, 0], shape_pairs[pair, 1]
    kind_b, index_b = shape_pairs[pair, 2], shape_pairs[pair, 3]
    if robot and known[pair] == 1.0:
        before = measured_at[pair]
        motion_a, moved_a = _shape_motion(
            kind_a, index_a, counts, bodies, levers, position, before, floating, parents
        )
        motion_b, moved_b = _shape_motion(
            kind_b, index_b, counts, bodies, levers, position, before, floating, parents
        )
        last = measured[pair]
        if not (moved_a or moved_b):
            for k in range(result.shape[0]):
                result[k] = last[k]
            return False, result[distance_kernels.DISTANCE]
        floor = last[distance_kernels.DISTANCE] - motion_a - motion_b
        if floor >= influence + FAR_SLACK:
            return True, floor
    _measure(pair, shape_pairs, world, result)
    if robot:
        for k in range(result.shape[0]):
            measured[pair, k] = result[k]
        for c in range(position.shape[0]):
            measured_at[pair, c] = position[c]
        known[pair] = 1.0
    return False, result[distance_kernels.DISTANCE]


@inline_jit
def _same_pass(position: FloatArray, memory: Any) -> bool:
    """Whether a pass at ``position`` repeats the last pass's q; ``position`` kept as that q."""
    answered_at, answered = memory[5], memory[6]
    same: bool = answered[0] == 1.0
    for c in range(position.shape[0]):
        if answered_at[c] != position[c]:
            same = False
            answered_at[c] = position[c]
    answered[0] = 1.0
    return same


@inline_jit
def _place(
    joint_poses: FloatArray, counts: Any, bodies: Any, local: Any, obstacles: Any, world: Any
) -> None:
    """Every shape in the world: the robot's at the pass's joint poses, then ``obstacles``."""
    capsules, spheres, boxes = counts[0], counts[1], counts[2]
    collision_kernels.place_shapes(
        joint_poses,
        bodies[0],
        local[0],
        bodies[1],
        local[1],
        bodies[2],
        local[2],
        world[0][:capsules],
        world[2][:spheres],
        world[4][:boxes],
        world[5][:boxes],
    )
    _copy(obstacles[0], world[0][capsules:])
    _copy(obstacles[1], world[2][spheres:])
    _copy(obstacles[2], world[4][boxes:])
    _copy(obstacles[3], world[5][boxes:])


@inline_jit
def _copy(source: FloatArray, target: FloatArray) -> None:
    """``target[...] = source``, entry by entry.

    numba's slice assignment copies a source that may overlap the target first, which its
    runtime must allocate, and the loops that place the shapes run without it
    (:func:`_rows`).
    """
    for k in range(source.size):
        target.flat[k] = source.flat[k]


@inline_jit
def _has_obstacles(ints: IntArray) -> bool:
    """Whether the limit has obstacles, whose pairs every pass measures (:func:`_pair`)."""
    return bool(ints[4] + ints[5] + ints[6] > 0)


@inline_jit
def _joint_of(kind: int, index: int, bodies: Any, joints: int) -> int:
    """The joint moving the robot's shape ``index`` of ``kind``; −1: the root."""
    body = bodies[0][index] if kind == 0 else (bodies[1][index] if kind == 1 else bodies[2][index])
    return -1 if body == joints else int(body)


@inline_jit
def _motion_row(kind: int, index: int, counts: Any) -> int:
    """The motion row of the obstacle shape at ``index`` of its kind's joined arrays."""
    if kind == 0:
        return int(index - counts[0])
    if kind == 1:
        return int(counts[3] + index - counts[1])
    return int(counts[3] + counts[4] + index - counts[2])


@inline_jit
def fill_rows(
    kinematics: Any,
    ints: IntArray,
    floats: FloatArray,
    dt: float,
    matrix: FloatArray,
    bound: FloatArray,
) -> None:
    """The pairs' rows of ``G`` and ``h`` (:mod:`pyclik.limits.base`), as :meth:`inequalities`.

    Each active row is ``−nᵀ (J_{p_b} − J_{p_a})``, the robot's witness points' point
    Jacobians in the kinematics' scratch Jacobian (its first three rows); an obstacle's
    witness adds its point velocity's ``± nᵀ v_b`` to the bound instead (module docstring).
    """
    position, floating, parents, axes, _, _, _, joint_poses, _, scratch, _ = kinematics
    _rows(
        ints,
        floats,
        (position, floating, parents, axes, joint_poses),
        dt,
        scratch[:3],
        matrix,
        bound,
    )


@no_allocation_jit
def _rows(
    ints: IntArray,
    floats: FloatArray,
    kinematics: Any,
    dt: float,
    linear: FloatArray,
    matrix: FloatArray,
    bound: FloatArray,
) -> None:
    """:func:`fill_rows`' work: the shapes placed, then the loop over the pairs.

    ``kinematics``: the pass's q, whether the base floats, the joints' parents and axes
    and their poses; ``linear``: the (3, n_v) scratch of the witness points' Jacobians.
    Compiled without numba's reference counts, as one call per pass, the views of the
    packed floats made here too: inlined, every view costs an atomic increment and
    decrement (several per pair in the loop, some 40 in the unpacking), which took most
    of a pass (measured with ``perf``).
    """
    shape_pairs, counts, bodies, local, obstacles, world, result, memory = _unpack(ints, floats)
    position, floating, parents, axes, joint_poses = kinematics
    same = _same_pass(position, memory)
    if not same or _has_obstacles(ints):
        _place(joint_poses, counts, bodies, local, obstacles[0], world)
    motion = obstacles[1]
    margin, influence, rate = floats[0], floats[1], min(floats[2], 1.0 / dt)
    joints = parents.shape[0]
    witness_a, witness_b = distance_kernels.WITNESS_A, distance_kernels.WITNESS_B
    normal = distance_kernels.NORMAL
    for i in range(matrix.shape[0]):
        far, distance = _pair(
            i,
            same,
            shape_pairs,
            counts,
            bodies,
            world,
            result,
            memory,
            position,
            floating,
            parents,
            influence,
        )
        if far or distance >= influence:
            for c in range(matrix.shape[1]):
                matrix[i, c] = 0.0
            bound[i] = INACTIVE_BOUND
            continue
        for r in range(3):
            for c in range(linear.shape[1]):
                linear[r, c] = 0.0
        nx, ny, nz = result[normal], result[normal + 1], result[normal + 2]
        obstacle_rate = 0.0
        for second, witness, weight in ((1, witness_b, 1.0), (0, witness_a, -1.0)):
            kind, index = shape_pairs[i, 2 * second], shape_pairs[i, 2 * second + 1]
            px, py, pz = result[witness], result[witness + 1], result[witness + 2]
            if index < counts[kind]:
                tree_kernels.add_point_jacobian(
                    px,
                    py,
                    pz,
                    _joint_of(kind, index, bodies, joints),
                    weight,
                    floating,
                    parents,
                    axes,
                    joint_poses,
                    linear,
                )
                continue
            # v_b = v_o + ω_o × (b − o), the obstacle's velocity at its witness point.
            m = motion[_motion_row(kind, index, counts)]
            rx, ry, rz = px - m[0], py - m[1], pz - m[2]
            ux = m[3] + m[7] * rz - m[8] * ry
            uy = m[4] + m[8] * rx - m[6] * rz
            uz = m[5] + m[6] * ry - m[7] * rx
            obstacle_rate += weight * (nx * ux + ny * uy + nz * uz)
        for c in range(matrix.shape[1]):
            matrix[i, c] = -(nx * linear[0, c] + ny * linear[1, c] + nz * linear[2, c])
        bound[i] = rate * (distance - margin) + obstacle_rate


@inline_jit
def end_slack(kinematics: Any, ints: IntArray, floats: FloatArray, slack: FloatArray) -> None:
    """Each pair's gap above the margin at the pass, the obstacles at the period's end.

    A pair surely beyond the influence distance (:func:`_pair`) gets its distance's lower
    bound's gap instead of its own: positive, as its own is, and its row at the pass is zero
    either way, so that the hold (:mod:`pyclik.stack.hold`) neither corrects it nor keeps a
    correction off it, as with its own.
    """
    _slacks(ints, floats, (kinematics[0], kinematics[1], kinematics[2], kinematics[7]), slack)


@no_allocation_jit
def _slacks(ints: IntArray, floats: FloatArray, kinematics: Any, slack: FloatArray) -> None:
    """:func:`end_slack`'s work, as one call without reference counts (:func:`_rows`).

    ``kinematics``: the pass's q, whether the base floats, the joints' parents and their
    poses.
    """
    shape_pairs, counts, bodies, local, obstacles, world, result, memory = _unpack(ints, floats)
    position, floating, parents, joint_poses = kinematics
    same = _same_pass(position, memory)
    if not same or _has_obstacles(ints):
        _place(joint_poses, counts, bodies, local, obstacles[2], world)
    margin, influence = floats[0], floats[1]
    for i in range(slack.shape[0]):
        _, distance = _pair(
            i,
            same,
            shape_pairs,
            counts,
            bodies,
            world,
            result,
            memory,
            position,
            floating,
            parents,
            influence,
        )
        slack[i] = distance - margin


register_limit(CollisionLimit.kind, __name__)
