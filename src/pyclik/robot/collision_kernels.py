"""Compiled placement of a :class:`~pyclik.robot.collision.CollisionModel`'s shapes.

:func:`place_shapes` moves every shape from its frame into the world at the frame poses of
:func:`~pyclik.robot.tree_kernels.forward_pass`, and :func:`pair_distance` measures one pair
of the placed shapes: plain arrays in, arrays the caller owns out, nothing allocated, so a
compiled limit can call them at every step. Both are compiled without numba's reference
counts (:func:`~pyclik._jit.no_allocation_jit`): each view of a shape they make would
otherwise cost an atomic increment and decrement, several per pair. Shapes come packed by
type (see :class:`~pyclik.robot.collision.CollisionModel`): each type's
frame indices, (c,), (s,), (b,) int64, and its geometry in those frames.
"""

from __future__ import annotations

from pyclik._jit import jit, no_allocation_jit
from pyclik.geometry import distance_kernels
from pyclik.typing import FloatArray, IntArray


@no_allocation_jit
def place_shapes(
    frame_poses: FloatArray,
    capsule_frames: IntArray,
    capsule_ends: FloatArray,
    sphere_frames: IntArray,
    sphere_centres: FloatArray,
    box_frames: IntArray,
    box_poses: FloatArray,
    world_capsule_ends: FloatArray,
    world_sphere_centres: FloatArray,
    world_box_centres: FloatArray,
    world_box_rotations: FloatArray,
) -> None:
    """Every shape's geometry in the world frame.

    Args:
        frame_poses: The tree's frame poses in the world, (m, 4, 4) [m].
        capsule_frames: The frame of each capsule, (c,).
        capsule_ends: Each capsule's two segment ends in its frame, (c, 2, 3) [m].
        sphere_frames: The frame of each sphere, (s,).
        sphere_centres: Each sphere's centre in its frame, (s, 3) [m].
        box_frames: The frame of each box, (b,).
        box_poses: Each box's pose in its frame, (b, 4, 4) [m].
        world_capsule_ends: Out: the capsules' ends in the world, (c, 2, 3) [m].
        world_sphere_centres: Out: the spheres' centres in the world, (s, 3) [m].
        world_box_centres: Out: the boxes' centres in the world, (b, 3) [m].
        world_box_rotations: Out: the boxes' axes in the world (columns), (b, 3, 3).
    """
    for i in range(capsule_frames.shape[0]):
        pose = frame_poses[capsule_frames[i]]
        for end in range(2):
            for row in range(3):
                world_capsule_ends[i, end, row] = (
                    pose[row, 0] * capsule_ends[i, end, 0]
                    + pose[row, 1] * capsule_ends[i, end, 1]
                    + pose[row, 2] * capsule_ends[i, end, 2]
                    + pose[row, 3]
                )
    for i in range(sphere_frames.shape[0]):
        pose = frame_poses[sphere_frames[i]]
        for row in range(3):
            world_sphere_centres[i, row] = (
                pose[row, 0] * sphere_centres[i, 0]
                + pose[row, 1] * sphere_centres[i, 1]
                + pose[row, 2] * sphere_centres[i, 2]
                + pose[row, 3]
            )
    for i in range(box_frames.shape[0]):
        pose = frame_poses[box_frames[i]]
        local = box_poses[i]
        for row in range(3):
            for column in range(4):
                value = pose[row, 0] * local[0, column]
                value += pose[row, 1] * local[1, column] + pose[row, 2] * local[2, column]
                if column == 3:
                    world_box_centres[i, row] = value + pose[row, 3]
                else:
                    world_box_rotations[i, row, column] = value


@no_allocation_jit
def pair_distance(
    kind_a: int,
    index_a: int,
    kind_b: int,
    index_b: int,
    capsule_ends: FloatArray,
    capsule_radii: FloatArray,
    sphere_centres: FloatArray,
    sphere_radii: FloatArray,
    box_centres: FloatArray,
    box_rotations: FloatArray,
    box_half_extents: FloatArray,
    result: FloatArray,
) -> None:
    """The signed distance of one shape pair in the world, into ``result``.

    A row of :attr:`~pyclik.robot.collision.CollisionModel.shape_pairs` (kinds ``0``
    capsule, ``1`` sphere, ``2`` box, ``kind_a <= kind_b``) read against the placed shapes
    of :func:`place_shapes`, by the pair's kernel of :mod:`pyclik.geometry.distance_kernels`;
    ``result`` is that kernel's. Two boxes have no kernel: the caller refuses them first.
    """
    if kind_a == 0:
        start, end, radius = (
            capsule_ends[index_a, 0],
            capsule_ends[index_a, 1],
            capsule_radii[index_a],
        )
        if kind_b == 0:
            distance_kernels.capsule_capsule(
                start,
                end,
                radius,
                capsule_ends[index_b, 0],
                capsule_ends[index_b, 1],
                capsule_radii[index_b],
                result,
            )
        elif kind_b == 1:
            distance_kernels.capsule_sphere(
                start, end, radius, sphere_centres[index_b], sphere_radii[index_b], result
            )
        else:
            distance_kernels.capsule_box(
                start,
                end,
                radius,
                box_centres[index_b],
                box_rotations[index_b],
                box_half_extents[index_b],
                result,
            )
    elif kind_b == 1:
        distance_kernels.sphere_sphere(
            sphere_centres[index_a],
            sphere_radii[index_a],
            sphere_centres[index_b],
            sphere_radii[index_b],
            result,
        )
    else:
        distance_kernels.sphere_box(
            sphere_centres[index_a],
            sphere_radii[index_a],
            box_centres[index_b],
            box_rotations[index_b],
            box_half_extents[index_b],
            result,
        )


@jit
def pair_distances(
    shape_pairs: IntArray,
    capsule_ends: FloatArray,
    capsule_radii: FloatArray,
    sphere_centres: FloatArray,
    sphere_radii: FloatArray,
    box_centres: FloatArray,
    box_rotations: FloatArray,
    box_half_extents: FloatArray,
    result: FloatArray,
    distances: FloatArray,
) -> None:
    """Every row of ``shape_pairs``' signed distance [m] into ``distances``, (p,).

    :func:`pair_distance` of each pair of the placed shapes, in one call: what a checker
    measures at every step of a run; ``result`` (``RESULT_SIZE``,) is its scratch.
    """
    for i in range(shape_pairs.shape[0]):
        pair_distance(
            shape_pairs[i, 0],
            shape_pairs[i, 1],
            shape_pairs[i, 2],
            shape_pairs[i, 3],
            capsule_ends,
            capsule_radii,
            sphere_centres,
            sphere_radii,
            box_centres,
            box_rotations,
            box_half_extents,
            result,
        )
        distances[i] = result[distance_kernels.DISTANCE]
