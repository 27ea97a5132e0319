"""Signed distances between capsules, spheres and boxes, and the rate of one along ``v``.

The checked front of :mod:`pyclik.geometry.distance_kernels`, for users and tests: each
function takes numpy arrays in world coordinates [m], refuses what is not a shape (a wrong
shape, a non-finite entry, a negative radius or half extent, a matrix that is no rotation)
with :class:`~pyclik.errors.InvalidInputError` naming the argument, and returns a
:class:`ShapeDistance`. A capsule is a segment (``start``, ``end``) grown by a radius; a box
is a centre, a rotation whose columns are its axes, and half extents along them. Compiled
callers use the kernels directly.

Example:
    >>> import numpy as np
    >>> from pyclik.geometry.distance import capsule_sphere_distance
    >>> found = capsule_sphere_distance([0, 0, 0], [1, 0, 0], 0.1, [0.5, 0.5, 0], 0.2)
    >>> round(found.distance, 12), found.normal.tolist()
    (0.2, [0.0, 1.0, 0.0])
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pyclik._validation import as_array, as_non_negative, as_rotation, as_scalar, as_vector
from pyclik.errors import InvalidInputError
from pyclik.geometry import distance_kernels as kernels
from pyclik.typing import FloatArray


@dataclass(frozen=True)
class ShapeDistance:
    """The signed distance between two shapes and where it is measured.

    Attributes:
        distance: The signed distance [m]; negative, the penetration depth (the shortest
            translation that separates the shapes).
        witness_a: The point on the first shape's surface, (3,) [m].
        witness_b: The point on the second shape's surface, (3,) [m];
            ``witness_b − witness_a = distance · normal``.
        normal: The unit normal from the first shape to the second, (3,): moving the second
            shape along it increases the distance, in penetration too.
    """

    distance: float
    witness_a: FloatArray
    witness_b: FloatArray
    normal: FloatArray

    @classmethod
    def from_result(cls, result: FloatArray) -> ShapeDistance:
        """The distance a pair kernel wrote into ``result``, (``RESULT_SIZE``,)."""
        a, b, n = kernels.WITNESS_A, kernels.WITNESS_B, kernels.NORMAL
        return cls(
            float(result[kernels.DISTANCE]),
            result[a : a + 3].copy(),
            result[b : b + 3].copy(),
            result[n : n + 3].copy(),
        )

    def result(self) -> FloatArray:
        """This distance as the kernels hold it, (``RESULT_SIZE``,), each field checked.

        Raises:
            InvalidInputError: A field of the wrong shape or not finite.
        """
        return np.concatenate(
            [
                [as_scalar("distance [m]", self.distance)],
                _point("witness_a", self.witness_a),
                _point("witness_b", self.witness_b),
                as_vector("normal", self.normal, 3),
            ]
        )


def _point(name: str, value: Any) -> FloatArray:
    return as_vector(f"{name} [m]", value, 3)


def _box(
    centre: Any, rotation: Any, half_extents: Any
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The box's centre, rotation (projected onto SO(3)) and half extents, checked."""
    sizes = as_vector("half_extents [m]", half_extents, 3)
    if np.any(sizes < 0.0):
        raise InvalidInputError(f"half_extents [m]: expected values >= 0, got {sizes.tolist()}")
    return _point("box_centre", centre), as_rotation("rotation", rotation), sizes


def capsule_capsule_distance(
    start_a: Any, end_a: Any, radius_a: Any, start_b: Any, end_b: Any, radius_b: Any
) -> ShapeDistance:
    """The signed distance between two capsules.

    See :func:`pyclik.geometry.distance_kernels.capsule_capsule`.

    Args:
        start_a: The first capsule's segment start, (3,) [m].
        end_a: Its end, (3,) [m]; equal to ``start_a``, the capsule is a sphere.
        radius_a: Its radius [m], >= 0.
        start_b: The second capsule's segment start, (3,) [m].
        end_b: Its end, (3,) [m].
        radius_b: Its radius [m], >= 0.

    Raises:
        InvalidInputError: An argument of the wrong shape, not finite, or a negative radius.
    """
    result = np.empty(kernels.RESULT_SIZE)
    kernels.capsule_capsule(
        _point("start_a", start_a),
        _point("end_a", end_a),
        as_non_negative("radius_a [m]", radius_a),
        _point("start_b", start_b),
        _point("end_b", end_b),
        as_non_negative("radius_b [m]", radius_b),
        result,
    )
    return ShapeDistance.from_result(result)


def capsule_sphere_distance(
    start: Any, end: Any, radius: Any, centre: Any, sphere_radius: Any
) -> ShapeDistance:
    """The signed distance from a capsule to a sphere.

    See :func:`pyclik.geometry.distance_kernels.capsule_sphere`.

    Args:
        start: The capsule's segment start, (3,) [m].
        end: Its end, (3,) [m].
        radius: Its radius [m], >= 0.
        centre: The sphere's centre, (3,) [m].
        sphere_radius: Its radius [m], >= 0.

    Raises:
        InvalidInputError: An argument of the wrong shape, not finite, or a negative radius.
    """
    result = np.empty(kernels.RESULT_SIZE)
    kernels.capsule_sphere(
        _point("start", start),
        _point("end", end),
        as_non_negative("radius [m]", radius),
        _point("centre", centre),
        as_non_negative("sphere_radius [m]", sphere_radius),
        result,
    )
    return ShapeDistance.from_result(result)


def capsule_box_distance(
    start: Any, end: Any, radius: Any, box_centre: Any, rotation: Any, half_extents: Any
) -> ShapeDistance:
    """The signed distance from a capsule to a box.

    See :func:`pyclik.geometry.distance_kernels.capsule_box`.

    Args:
        start: The capsule's segment start, (3,) [m].
        end: Its end, (3,) [m].
        radius: Its radius [m], >= 0.
        box_centre: The box's centre, (3,) [m].
        rotation: The box's axes in the world, (3, 3); a matrix within
            :data:`~pyclik._validation.ROTATION_TOLERANCE` of a rotation is projected onto it.
        half_extents: The box's half sizes along its axes, (3,) [m], >= 0.

    Raises:
        InvalidInputError: An argument of the wrong shape, not finite, a negative radius
            or half extent.
        NotARotationError: ``rotation`` is not a rotation matrix.
    """
    centre, axes, sizes = _box(box_centre, rotation, half_extents)
    result = np.empty(kernels.RESULT_SIZE)
    kernels.capsule_box(
        _point("start", start),
        _point("end", end),
        as_non_negative("radius [m]", radius),
        centre,
        axes,
        sizes,
        result,
    )
    return ShapeDistance.from_result(result)


def sphere_sphere_distance(
    centre_a: Any, radius_a: Any, centre_b: Any, radius_b: Any
) -> ShapeDistance:
    """The signed distance between two spheres.

    See :func:`pyclik.geometry.distance_kernels.sphere_sphere`.

    Args:
        centre_a: The first sphere's centre, (3,) [m].
        radius_a: Its radius [m], >= 0.
        centre_b: The second sphere's centre, (3,) [m].
        radius_b: Its radius [m], >= 0.

    Raises:
        InvalidInputError: An argument of the wrong shape, not finite, or a negative radius.
    """
    result = np.empty(kernels.RESULT_SIZE)
    kernels.sphere_sphere(
        _point("centre_a", centre_a),
        as_non_negative("radius_a [m]", radius_a),
        _point("centre_b", centre_b),
        as_non_negative("radius_b [m]", radius_b),
        result,
    )
    return ShapeDistance.from_result(result)


def sphere_box_distance(
    centre: Any, radius: Any, box_centre: Any, rotation: Any, half_extents: Any
) -> ShapeDistance:
    """The signed distance from a sphere to a box.

    See :func:`pyclik.geometry.distance_kernels.sphere_box`.

    Args:
        centre: The sphere's centre, (3,) [m].
        radius: Its radius [m], >= 0.
        box_centre: The box's centre, (3,) [m].
        rotation: The box's axes in the world, (3, 3), as :func:`capsule_box_distance`'s.
        half_extents: The box's half sizes along its axes, (3,) [m], >= 0.

    Raises:
        InvalidInputError: An argument of the wrong shape, not finite, a negative radius
            or half extent.
        NotARotationError: ``rotation`` is not a rotation matrix.
    """
    box_centre, axes, sizes = _box(box_centre, rotation, half_extents)
    result = np.empty(kernels.RESULT_SIZE)
    kernels.sphere_box(
        _point("centre", centre),
        as_non_negative("radius [m]", radius),
        box_centre,
        axes,
        sizes,
        result,
    )
    return ShapeDistance.from_result(result)


def distance_jacobian_row(
    found: ShapeDistance, pose_a: Any, jacobian_a: Any, pose_b: Any, jacobian_b: Any
) -> FloatArray:
    """The row ``r`` with ``ḋ = r · v`` of a pair's signed distance.

    Derived in :func:`pyclik.geometry.distance_kernels.distance_jacobian_row`. Each shape
    moves with a frame of a tree: its world pose and its Jacobian as
    :meth:`pyclik.robot.tree.KinematicTree.frame_pose` and
    :meth:`~pyclik.robot.tree.KinematicTree.frame_jacobian` give them (``J v = [ṗ; ω]`` in
    the world). A shape fixed in the world takes any pose and a zero Jacobian.

    Args:
        found: The pair's distance, the first shape's on ``pose_a``'s frame.
        pose_a: The world pose of the first shape's frame, (4, 4) [m].
        jacobian_a: Its Jacobian, (6, n_v).
        pose_b: The world pose of the second shape's frame, (4, 4) [m].
        jacobian_b: Its Jacobian, (6, n_v).

    Returns:
        The row, (n_v,) [m per unit of v].

    Raises:
        InvalidInputError: An argument (or a field of ``found``) of the wrong shape or not
            finite, or two Jacobians of different widths.
    """
    first = as_array("jacobian_a", jacobian_a, (6, None))
    second = as_array("jacobian_b", jacobian_b, (6, first.shape[1]))
    row = np.empty(first.shape[1])
    kernels.distance_jacobian_row(
        found.result(),
        as_array("pose_a [m]", pose_a, (4, 4)),
        first,
        as_array("pose_b [m]", pose_b, (4, 4)),
        second,
        row,
    )
    return row
