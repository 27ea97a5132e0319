"""CollisionLimit: the links' collision shapes kept apart by a safety distance.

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

A pair farther than the influence distance ``d_i`` cannot reach the margin within a few
periods: its row is inactive, zero with the bound :data:`INACTIVE_BOUND`, which never binds
(SNS's worst row is the largest ``(G v − h) / ‖G_i‖``, the QP's slack ``h − G v`` stays
positive) and stays finite for every kernel that computes with it. The rows hold to first
order over a period; the rows' state function is ``d − d_s`` (:meth:`CollisionLimit.end_slack`),
which the stack holds at the period's end as well (:mod:`pyclik.stack.hold`).

The compiled ``fill_rows`` places the shapes at the pass's joint poses
(:func:`~pyclik.robot.collision_kernels.place_shapes`; each shape packed in its frame's
body, as the pass at the period's end moves the joints, not every frame), measures each pair
(:func:`~pyclik.robot.collision_kernels.pair_distance`) and writes its row from the two
witness points' point Jacobians, ``r = nᵀ (J_{p_b} − J_{p_a})``, in the kinematics' scratch
Jacobian. The placed shapes and a pair's result are the kernel's scratch: they sit at the
end of the limit's own floats (:meth:`CollisionLimit.kernel_floats`), which the step
overwrites and nothing else reads, so the hot path allocates nothing.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pyclik._jit import inline_jit
from pyclik._validation import as_non_negative, as_positive
from pyclik.control.qp import INFINITY
from pyclik.errors import InvalidInputError
from pyclik.geometry import distance_kernels
from pyclik.geometry.distance import distance_jacobian_row
from pyclik.limits.base import Inequalities, Limit, register_limit
from pyclik.robot import collision_kernels, tree_kernels
from pyclik.robot.collision import (
    BOX,
    SHAPE_KINDS,
    Box,
    Capsule,
    CollisionModel,
    Sphere,
    shape_distance,
)
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray, IntArray

INACTIVE_BOUND = INFINITY
"""``h`` of a pair farther than the influence distance (its row of G is zero) [m/s]: large
enough never to bind, finite for the kernels, and where daqp reads a bound as absent."""

_SETTINGS = 3
"""The floats before the shapes: the margin, the influence distance, ξ."""

_COUNTS = 4
"""The integers before the bodies: the capsules, spheres, boxes and shape pairs."""

_SHAPE_CLASSES = (Capsule, Sphere, Box)
"""The shape classes, indexed by kind."""


class CollisionLimit(Limit):
    """Keep every checked pair of a collision model's shapes ``margin`` apart (module docstring).

    Args:
        model: The shapes per link and the pairs of links to check; one row per pair of
            their shapes (:attr:`~pyclik.robot.collision.CollisionModel.shape_pairs`).
        margin: The safety distance ``d_s`` [m], >= 0: how close two shapes may come.
        influence: The influence distance ``d_i`` [m], > ``margin``: a pair farther apart
            gives an inactive row.
        gain: The velocity damper's ξ [1/s], > 0: how fast a pair's gap above the margin
            may shrink relative to itself; None (default): one period's rows, ξ = 1/dt.
        name: The limit's name in messages.

    Raises:
        InvalidInputError: A negative margin, an influence distance not beyond the margin,
            a gain that is not a finite positive rate, a model without a pair to check,
            or a pair of two boxes (no kernel measures it), named by its links.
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
        frames_of = (model.capsule_frames, model.sphere_frames, model.box_frames)
        pairs = model.shape_pairs
        if pairs.shape[0] == 0:
            raise InvalidInputError(f"{name}: the collision model checks no pair of links")
        self.frames: IntArray = np.array(
            [[frames_of[a][i], frames_of[b][j]] for a, i, b, j in pairs], dtype=np.int64
        )
        """Each row's two frames (the first shape's, the second's), (m, 2)."""
        self.frames.setflags(write=False)
        names = model.tree.frame_names
        self.links: tuple[tuple[str, str], ...] = tuple(
            (names[a], names[b]) for a, b in self.frames
        )
        """Each row's two links."""
        for (kind_a, _, kind_b, _), (first, second) in zip(pairs, self.links, strict=True):
            if kind_a == BOX and kind_b == BOX:
                raise InvalidInputError(
                    f"{name}: links {first!r} and {second!r}: no distance kernel for a "
                    f"{SHAPE_KINDS[kind_a]} and a {SHAPE_KINDS[kind_b]} (give one of them a "
                    "capsule or a sphere, or exclude the pair)"
                )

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
        """One row per checked pair of shapes (:attr:`Limit.rows`)."""
        return int(self.frames.shape[0])

    def rate(self, dt: float) -> float:
        """How fast a pair's gap above the margin may shrink relative to itself [1/s]."""
        return 1.0 / dt if self.gain is None else min(self.gain, 1.0 / dt)

    def distances(self, configuration: Configuration) -> FloatArray:
        """Each row's signed distance at ``configuration`` [m], (m,)."""
        return np.array([found.distance for found in self._measured(configuration)])

    def _measured(self, configuration: Configuration) -> list[Any]:
        """Each row's :class:`~pyclik.geometry.distance.ShapeDistance`, the first shape's first."""
        model = self.model
        placed = [
            shape.placed(configuration.frame_pose(link))
            for link in model.links
            for shape in model.shapes[link]
        ]
        # Per kind in the model's packing order: links in frame order, shapes as listed.
        flat = [[shape for shape in placed if isinstance(shape, cls)] for cls in _SHAPE_CLASSES]
        return [
            shape_distance(flat[kind_a][index_a], flat[kind_b][index_b])
            for kind_a, index_a, kind_b, index_b in model.shape_pairs
        ]

    def check_start(self, configuration: Configuration) -> None:
        """Raise if a checked pair starts closer than the margin.

        Raises:
            InvalidInputError: It does; the message names the closest such pair's links and
                its distance.
        """
        distances = self.distances(configuration)
        closest = int(np.argmin(distances))
        if distances[closest] < self.margin:
            first, second = self.links[closest]
            raise InvalidInputError(
                f"{self.name}: links {first!r} and {second!r} start {distances[closest]:.4g} m "
                f"apart, closer than the margin {self.margin:.4g} m"
            )

    def end_slack(self, configuration: Configuration) -> FloatArray:
        """Each row's gap above the margin, ``d − d_s`` [m], (m,) (:meth:`Limit.end_slack`)."""
        slack: FloatArray = self.distances(configuration) - self.margin
        return slack

    def inequalities(self, configuration: Configuration, dt: float) -> Inequalities:
        """One row per pair: the damper within the influence distance, else inactive."""
        tree = configuration.tree
        names = tree.frame_names
        matrix = np.zeros((self.rows, tree.n_v))
        bound = np.full(self.rows, INACTIVE_BOUND)
        rate = self.rate(dt)
        for i, found in enumerate(self._measured(configuration)):
            if found.distance >= self.influence:
                continue
            frame_a, frame_b = (names[f] for f in self.frames[i])
            matrix[i] = -distance_jacobian_row(
                found,
                configuration.frame_pose(frame_a),
                configuration.frame_jacobian(frame_a),
                configuration.frame_pose(frame_b),
                configuration.frame_jacobian(frame_b),
            )
            bound[i] = rate * (found.distance - self.margin)
        return matrix, bound

    def kernel_ints(self, tree: KinematicTree) -> tuple[int, ...]:
        """The shape counts, each shape's body, the shape pairs (:meth:`Limit.kernel_ints`).

        A shape's body is the joint its frame moves with, the root body's the joint count
        (its index among the pass's joint poses).
        """
        model = self.model
        bodies = [
            np.where(tree.frame_joints[frames] < 0, tree.joint_count, tree.frame_joints[frames])
            for frames in (model.capsule_frames, model.sphere_frames, model.box_frames)
        ]
        return (
            *(len(kind) for kind in bodies),
            self.rows,
            *(int(body) for kind in bodies for body in kind),
            *model.shape_pairs.ravel().tolist(),
        )

    def kernel_floats(self) -> FloatArray:
        """The settings, the shapes in their bodies' frames, then the kernel's scratch (zeros).

        The margin, the influence distance and ξ (infinite without a gain: the kernel takes
        ``min(ξ, 1/dt)`` as :meth:`rate`); each capsule's ends and radius, each sphere's
        centre and radius, each box's pose and half extents, placed in the frame of its
        body (:meth:`kernel_ints`); then room for the shapes in the world and one pair's
        result, which the kernels overwrite (module docstring).
        """
        model = self.model
        placements = model.tree.frame_placements

        def in_bodies(frames: IntArray, local: FloatArray) -> FloatArray:
            """Points of shapes on ``frames``, (k, …, 3), in their bodies' frames, (k, p, 3)."""
            flat = local.reshape(len(frames), local.size // max(3 * len(frames), 1), 3)
            moved: FloatArray = np.einsum("fij,fpj->fpi", placements[frames, :3, :3], flat)
            return moved + placements[frames, None, :3, 3]

        box_poses = placements[model.box_frames] @ model.box_poses
        gain = np.inf if self.gain is None else self.gain
        capsules, spheres, boxes = (
            len(model.capsule_frames),
            len(model.sphere_frames),
            len(model.box_frames),
        )
        scratch = 6 * capsules + 3 * spheres + 12 * boxes + distance_kernels.RESULT_SIZE
        return np.concatenate(
            [
                [self.margin, self.influence, gain],
                in_bodies(model.capsule_frames, model.capsule_ends).ravel(),
                model.capsule_radii,
                in_bodies(model.sphere_frames, model.sphere_centres).ravel(),
                model.sphere_radii,
                box_poses.ravel(),
                model.box_half_extents.ravel(),
                np.zeros(scratch),
            ]
        )


@inline_jit
def _unpack(ints: IntArray, floats: FloatArray) -> Any:
    """The packed shapes' views: the bodies, the shapes in their bodies and in the world."""
    capsules, spheres, boxes, pairs = ints[0], ints[1], ints[2], ints[3]
    at = _COUNTS
    capsule_bodies = ints[at : at + capsules]
    at += capsules
    sphere_bodies = ints[at : at + spheres]
    at += spheres
    box_bodies = ints[at : at + boxes]
    at += boxes
    shape_pairs = ints[at : at + 4 * pairs].reshape((pairs, 4))
    at = _SETTINGS
    capsule_ends = floats[at : at + 6 * capsules].reshape((capsules, 2, 3))
    at += 6 * capsules
    capsule_radii = floats[at : at + capsules]
    at += capsules
    sphere_centres = floats[at : at + 3 * spheres].reshape((spheres, 3))
    at += 3 * spheres
    sphere_radii = floats[at : at + spheres]
    at += spheres
    box_poses = floats[at : at + 16 * boxes].reshape((boxes, 4, 4))
    at += 16 * boxes
    box_half_extents = floats[at : at + 3 * boxes].reshape((boxes, 3))
    at += 3 * boxes
    world_ends = floats[at : at + 6 * capsules].reshape((capsules, 2, 3))
    at += 6 * capsules
    world_centres = floats[at : at + 3 * spheres].reshape((spheres, 3))
    at += 3 * spheres
    world_box_centres = floats[at : at + 3 * boxes].reshape((boxes, 3))
    at += 3 * boxes
    world_box_rotations = floats[at : at + 9 * boxes].reshape((boxes, 3, 3))
    at += 9 * boxes
    result = floats[at : at + distance_kernels.RESULT_SIZE]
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
    return shape_pairs, bodies, local, world, result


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
def _place(joint_poses: FloatArray, bodies: Any, local: Any, world: Any) -> None:
    """Every shape in the world at the pass's joint poses."""
    collision_kernels.place_shapes(
        joint_poses,
        bodies[0],
        local[0],
        bodies[1],
        local[1],
        bodies[2],
        local[2],
        world[0],
        world[2],
        world[4],
        world[5],
    )


@inline_jit
def _joint_of(pair: int, second: int, shape_pairs: IntArray, bodies: Any, joints: int) -> int:
    """The joint moving pair ``pair``'s first (``second`` 0) or second (1) shape; −1: the root."""
    kind = shape_pairs[pair, 2 * second]
    index = shape_pairs[pair, 2 * second + 1]
    body = bodies[0][index] if kind == 0 else (bodies[1][index] if kind == 1 else bodies[2][index])
    return -1 if body == joints else int(body)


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

    Each active row is ``−nᵀ (J_{p_b} − J_{p_a})``, the witness points' point Jacobians in
    the kinematics' scratch Jacobian (its first three rows).
    """
    _, floating, parents, axes, _, _, _, joint_poses, _, scratch, _ = kinematics
    shape_pairs, bodies, local, world, result = _unpack(ints, floats)
    _place(joint_poses, bodies, local, world)
    joints = parents.shape[0]
    margin, influence = floats[0], floats[1]
    rate = min(floats[2], 1.0 / dt)
    linear = scratch[:3]
    witness_a, witness_b = distance_kernels.WITNESS_A, distance_kernels.WITNESS_B
    normal = distance_kernels.NORMAL
    for i in range(matrix.shape[0]):
        _measure(i, shape_pairs, world, result)
        distance = result[distance_kernels.DISTANCE]
        if distance >= influence:
            for c in range(matrix.shape[1]):
                matrix[i, c] = 0.0
            bound[i] = INACTIVE_BOUND
            continue
        linear[:] = 0.0
        for second, witness, weight in ((1, witness_b, 1.0), (0, witness_a, -1.0)):
            tree_kernels.add_point_jacobian(
                result[witness],
                result[witness + 1],
                result[witness + 2],
                _joint_of(i, second, shape_pairs, bodies, joints),
                weight,
                floating,
                parents,
                axes,
                joint_poses,
                linear,
            )
        nx, ny, nz = result[normal], result[normal + 1], result[normal + 2]
        for c in range(matrix.shape[1]):
            matrix[i, c] = -(nx * linear[0, c] + ny * linear[1, c] + nz * linear[2, c])
        bound[i] = rate * (distance - margin)


@inline_jit
def end_slack(kinematics: Any, ints: IntArray, floats: FloatArray, slack: FloatArray) -> None:
    """Each pair's gap above the margin at the pass, as :meth:`CollisionLimit.end_slack`."""
    shape_pairs, bodies, local, world, result = _unpack(ints, floats)
    _place(kinematics[7], bodies, local, world)
    for i in range(slack.shape[0]):
        _measure(i, shape_pairs, world, result)
        slack[i] = result[distance_kernels.DISTANCE] - floats[0]


register_limit(CollisionLimit.kind, __name__)
