"""Tests of pyclik.geometry.distance and its kernels: coal as the oracle, FD on Talos, errors."""

from __future__ import annotations

import math
from collections.abc import Callable
from fractions import Fraction
from typing import Any

import coal
import numpy as np
import pytest

from helpers import TALOS_URDF, random_rigid, random_tree
from pyclik.errors import InvalidInputError, NotARotationError
from pyclik.geometry import distance_kernels as kernels
from pyclik.geometry.distance import (
    ShapeDistance,
    capsule_box_distance,
    capsule_capsule_distance,
    capsule_sphere_distance,
    distance_jacobian_row,
    sphere_box_distance,
    sphere_sphere_distance,
)
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray

POSES = 400
"""Seeded random poses per pair type and family."""

DISTANCE_TOLERANCE = 1e-8
"""How far from coal's distance [m] ours may be (coal's GJK and EPA set to 1e-12)."""

COAL_NEAR_PARALLEL = 1e-6
"""How far from coal's distance [m] ours may be for near-parallel capsules, where coal errs."""

EXACT_TOLERANCE = 1e-14
"""How far from the exact rational distance of two segments [m] ours may be."""

WITNESS_TOLERANCE = 1e-6
"""How far from coal's witness points [m] and normal ours may be where they are unique."""

FD_STEP = 1e-6
FD_TOLERANCE = 1e-6

Shape = tuple[Any, Any]
"""A coal geometry and its placement."""


# -- coal ------------------------------------------------------------------------------


def placement(rotation: FloatArray, centre: FloatArray) -> Any:
    return coal.Transform3s(np.asarray(rotation, dtype=float), np.asarray(centre, dtype=float))


def frame_along(direction: FloatArray) -> FloatArray:
    """A rotation whose z axis is ``direction`` (a coal capsule lies along its frame's z)."""
    z = direction / np.linalg.norm(direction)
    helper = np.eye(3)[int(np.argmin(np.abs(z)))]
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def coal_capsule(start: FloatArray, end: FloatArray, radius: float) -> Shape:
    """coal's capsule of the segment: ``Capsule(radius, length)``, its axis the frame's z."""
    length = float(np.linalg.norm(end - start))
    if length == 0.0:
        return coal.Sphere(radius), placement(np.eye(3), start)
    return coal.Capsule(radius, length), placement(frame_along(end - start), (start + end) / 2)


def coal_sphere(centre: FloatArray, radius: float) -> Shape:
    return coal.Sphere(radius), placement(np.eye(3), centre)


def coal_box(centre: FloatArray, rotation: FloatArray, half_extents: FloatArray) -> Shape:
    """coal's box takes full sizes."""
    return coal.Box(*(2.0 * half_extents)), placement(rotation, centre)


def coal_distance(first: Shape, second: Shape) -> ShapeDistance:
    """coal's signed distance (EPA in penetration), witness points and normal from 1 to 2."""
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    request.gjk_tolerance = 1e-12
    request.epa_tolerance = 1e-12
    found = coal.DistanceResult()
    coal.distance(first[0], first[1], second[0], second[1], request, found)
    return ShapeDistance(
        float(found.min_distance),
        np.array(found.getNearestPoint1()),
        np.array(found.getNearestPoint2()),
        np.array(found.normal),
    )


# -- the random poses ------------------------------------------------------------------


def random_rotation(rng: np.random.Generator) -> FloatArray:
    rotation: FloatArray = random_rigid(rng)[:3, :3]
    return rotation


def tilted(direction: FloatArray, angle: float, rng: np.random.Generator) -> FloatArray:
    """``direction`` turned by ``angle`` [rad] about a random perpendicular axis."""
    axis = np.cross(direction, rng.normal(size=3))
    axis /= np.linalg.norm(axis)
    turned: FloatArray = np.cos(angle) * direction + np.sin(angle) * np.cross(axis, direction)
    return turned


def segment_pairs(rng: np.random.Generator, family: str) -> tuple[FloatArray, ...]:
    """Two segments ``(a0, a1, b0, b1)`` of one family (see :data:`FAMILIES`)."""
    a0, a1 = rng.normal(size=(2, 3)) * 0.3
    if family == "random":
        b0, b1 = rng.normal(size=(2, 3)) * 0.3
    elif family == "near parallel":
        direction = tilted(a1 - a0, 10.0 ** rng.uniform(-9, -3), rng)
        b0 = a0 + rng.normal(size=3) * 0.2
        b1 = b0 + direction * rng.uniform(0.2, 1.5)
    else:  # "endpoints": the second segment beyond an end of the first, pointing away
        side = a1 if rng.random() < 0.5 else a0
        outward = (side - (a0 + a1) / 2) / np.linalg.norm(a1 - a0) * 2
        b0 = side + outward * rng.uniform(0.05, 0.5) + rng.normal(size=3) * 0.05
        b1 = b0 + tilted(outward, rng.uniform(0, 1.2), rng) * rng.uniform(0.1, 0.5)
    return a0, a1, b0, b1


FAMILIES = ("random", "near parallel", "endpoints")
"""Random segments; near-parallel ones (1e-9 to 1e-3 rad apart); closest at an endpoint."""


def radii(rng: np.random.Generator, count: int, penetrating: bool) -> FloatArray:
    """Small radii apart, large ones to make most pairs overlap."""
    sizes: FloatArray = (
        rng.uniform(0.2, 0.4, count) if penetrating else rng.uniform(0.0, 0.1, count)
    )
    return sizes


def random_box(rng: np.random.Generator) -> tuple[FloatArray, FloatArray, FloatArray]:
    return rng.normal(size=3) * 0.2, random_rotation(rng), rng.uniform(0.02, 0.3, 3)


# -- checks ----------------------------------------------------------------------------


def check_consistent(found: ShapeDistance) -> None:
    """A unit normal, and the witness points ``distance`` apart along it."""
    assert np.linalg.norm(found.normal) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(
        found.witness_b - found.witness_a, found.distance * found.normal, atol=1e-12
    )


def check_against_coal(
    found: ShapeDistance,
    oracle: ShapeDistance,
    unique: bool,
    tolerance: float = DISTANCE_TOLERANCE,
) -> None:
    """Our distance is coal's; so are the witness points and normal where they are unique."""
    check_consistent(found)
    assert found.distance == pytest.approx(oracle.distance, abs=tolerance)
    if unique:
        np.testing.assert_allclose(found.normal, oracle.normal, atol=WITNESS_TOLERANCE)
        np.testing.assert_allclose(found.witness_a, oracle.witness_a, atol=WITNESS_TOLERANCE)
        np.testing.assert_allclose(found.witness_b, oracle.witness_b, atol=WITNESS_TOLERANCE)


def exact_axis_distance(a0: FloatArray, a1: FloatArray, b0: FloatArray, b1: FloatArray) -> float:
    """The distance between two segments in exact rational arithmetic, then rounded.

    The minimum of the convex ``|a0 + s u − b0 − t v|²`` over [0, 1]² is either the lines'
    interior stationary point or on an edge of the square, where it is an endpoint's
    clamped projection: every candidate computed exactly, the least kept.
    """
    p, q, r, w = ([Fraction(float(x)) for x in point] for point in (a0, a1, b0, b1))
    u = [q[i] - p[i] for i in range(3)]
    v = [w[i] - r[i] for i in range(3)]
    o = [p[i] - r[i] for i in range(3)]

    def dot(x: list[Fraction], y: list[Fraction]) -> Fraction:
        return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]

    def gap(s: Fraction, t: Fraction) -> Fraction:
        g = [o[i] + s * u[i] - t * v[i] for i in range(3)]
        return dot(g, g)

    def clamp(x: Fraction) -> Fraction:
        return min(max(x, Fraction(0)), Fraction(1))

    a, e, b, c, f = dot(u, u), dot(v, v), dot(u, v), dot(u, o), dot(v, o)
    candidates = [gap(Fraction(s), clamp((b * s + f) / e)) for s in (0, 1)]
    candidates += [gap(clamp((b * t - c) / a), Fraction(t)) for t in (0, 1)]
    if a * e - b * b > 0:
        s, t = (b * f - c * e) / (a * e - b * b), (a * f - b * c) / (a * e - b * b)
        if 0 <= s <= 1 and 0 <= t <= 1:
            candidates.append(gap(s, t))
    return math.sqrt(min(candidates))


def distance_to_segment(point: FloatArray, start: FloatArray, end: FloatArray) -> float:
    direction = end - start
    t = np.clip(np.dot(point - start, direction) / np.dot(direction, direction), 0.0, 1.0)
    return float(np.linalg.norm(point - start - t * direction))


def on_box_surface(
    point: FloatArray, centre: FloatArray, rotation: FloatArray, half_extents: FloatArray
) -> bool:
    local = np.abs(rotation.T @ (point - centre))
    inside = np.all(local <= half_extents + 1e-9)
    return bool(inside and np.any(np.abs(local - half_extents) <= 1e-9))


# -- against coal ----------------------------------------------------------------------


@pytest.mark.parametrize("penetrating", [False, True], ids=["apart", "penetrating"])
@pytest.mark.parametrize("family", FAMILIES)
def test_capsule_capsule_is_coals(family: str, penetrating: bool) -> None:
    rng = np.random.default_rng([1, FAMILIES.index(family), penetrating])
    overlapping = 0
    for _ in range(POSES):
        a0, a1, b0, b1 = segment_pairs(rng, family)
        ra, rb = radii(rng, 2, penetrating)
        found = capsule_capsule_distance(a0, a1, ra, b0, b1, rb)
        oracle = coal_distance(coal_capsule(a0, a1, ra), coal_capsule(b0, b1, rb))
        # Near parallel, coal's capsule pair errs by up to 6e-7 m (ours is the exact answer
        # to 1e-15 there) and the closest points slide along the overlap.
        near_parallel = family == "near parallel"
        check_against_coal(
            found,
            oracle,
            unique=not near_parallel,
            tolerance=COAL_NEAR_PARALLEL if near_parallel else DISTANCE_TOLERANCE,
        )
        exact = exact_axis_distance(a0, a1, b0, b1) - ra - rb
        assert found.distance == pytest.approx(exact, abs=EXACT_TOLERANCE)
        assert distance_to_segment(found.witness_a, a0, a1) == pytest.approx(ra, abs=1e-12)
        assert distance_to_segment(found.witness_b, b0, b1) == pytest.approx(rb, abs=1e-12)
        overlapping += found.distance < 0.0
    assert overlapping > POSES // 2 if penetrating else overlapping < POSES // 2


@pytest.mark.parametrize("penetrating", [False, True], ids=["apart", "penetrating"])
@pytest.mark.parametrize("family", FAMILIES)
def test_capsule_box_is_coals(family: str, penetrating: bool) -> None:
    rng = np.random.default_rng([2, FAMILIES.index(family), penetrating])
    overlapping = 0
    for _ in range(POSES):
        start, end, centre, _ = segment_pairs(rng, family)
        if family == "near parallel":
            # The segment nearly parallel to a face of the box, just above or inside it.
            _, rotation, half = random_box(rng)
            face = rng.integers(3)
            local = rng.uniform(-1, 1, 3) * half
            local[face] = half[face] + rng.uniform(-0.1, 0.1 if penetrating else 0.3)
            start = centre + rotation @ local
            along = tilted(rotation[:, (face + 1) % 3], 10.0 ** rng.uniform(-9, -3), rng)
            end = start + along * rng.uniform(0.1, 0.6)
        else:
            centre, rotation, half = random_box(rng)
        (radius,) = radii(rng, 1, penetrating)
        found = capsule_box_distance(start, end, radius, centre, rotation, half)
        oracle = coal_distance(coal_capsule(start, end, radius), coal_box(centre, rotation, half))
        check_against_coal(found, oracle, unique=family != "near parallel")
        assert distance_to_segment(found.witness_a, start, end) == pytest.approx(radius, abs=1e-9)
        assert on_box_surface(found.witness_b, centre, rotation, half)
        overlapping += found.distance < 0.0
    assert overlapping > POSES // 3 if penetrating else overlapping < POSES // 2


@pytest.mark.parametrize("penetrating", [False, True], ids=["apart", "penetrating"])
def test_the_pairs_with_spheres_are_coals(penetrating: bool) -> None:
    rng = np.random.default_rng([3, penetrating])
    for _ in range(POSES):
        start, end, centre, other = rng.normal(size=(4, 3)) * 0.3
        r1, r2 = radii(rng, 2, penetrating)
        box_centre, rotation, half = random_box(rng)
        sphere = coal_sphere(centre, r2)
        pairs = [
            (capsule_sphere_distance(start, end, r1, centre, r2), coal_capsule(start, end, r1)),
            (sphere_sphere_distance(other, r1, centre, r2), coal_sphere(other, r1)),
        ]
        for found, first in pairs:
            check_against_coal(found, coal_distance(first, sphere), unique=True)
        found = sphere_box_distance(centre, r2, box_centre, rotation, half)
        check_against_coal(
            found, coal_distance(sphere, coal_box(box_centre, rotation, half)), unique=True
        )
        assert on_box_surface(found.witness_b, box_centre, rotation, half)


# -- the degenerate cases, as the kernels' docstring chooses them ----------------------


def test_crossing_axes_take_the_cross_product_normal_and_the_sum_of_radii() -> None:
    found = capsule_capsule_distance([-1, 0, 0], [1, 0, 0], 0.1, [0, -1, 0], [0, 2, 0], 0.2)
    assert found.distance == pytest.approx(-0.3, abs=1e-15)
    np.testing.assert_array_equal(found.normal, [0.0, 0.0, 1.0])
    oracle = coal_distance(
        coal_capsule(np.array([-1.0, 0, 0]), np.array([1.0, 0, 0]), 0.1),
        coal_capsule(np.array([0.0, -1, 0]), np.array([0.0, 2, 0]), 0.2),
    )
    assert oracle.distance == pytest.approx(found.distance, abs=1e-9)


def test_parallel_segments_meet_at_the_first_start_or_its_projection() -> None:
    found = capsule_capsule_distance([0, 0, 0], [2, 0, 0], 0.1, [1, 0.5, 0], [3, 0.5, 0], 0.1)
    assert found.distance == pytest.approx(0.3, abs=1e-15)
    np.testing.assert_allclose(found.witness_a, [1.0, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(found.normal, [0.0, 1.0, 0.0], atol=1e-15)


def test_a_point_on_an_axis_takes_a_normal_perpendicular_to_it() -> None:
    found = capsule_sphere_distance([0, 0, 0], [0, 0, 2], 0.1, [0, 0, 1], 0.3)
    assert found.distance == pytest.approx(-0.4, abs=1e-15)
    assert abs(found.normal[2]) == 0.0
    check_consistent(found)


def test_coincident_spheres_take_the_x_axis() -> None:
    found = sphere_sphere_distance([1, 2, 3], 0.5, [1, 2, 3], 0.25)
    assert found.distance == -0.75
    np.testing.assert_array_equal(found.normal, [1.0, 0.0, 0.0])


def test_a_zero_length_capsule_is_a_sphere() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        point, other, end = rng.normal(size=(3, 3))
        as_capsule = capsule_capsule_distance(point, point, 0.2, other, end, 0.1)
        as_sphere = capsule_sphere_distance(other, end, 0.1, point, 0.2)
        assert as_capsule.distance == pytest.approx(as_sphere.distance, abs=1e-15)
        np.testing.assert_allclose(as_capsule.normal, -as_sphere.normal, atol=1e-12)


def test_a_segment_through_a_box_is_as_deep_as_its_shallowest_way_out() -> None:
    # Along x through a 2 × 0.4 × 1 box, 0.05 off its centre in y: out through +y is 0.15.
    found = capsule_box_distance(
        [-2, 0.05, 0], [2, 0.05, 0], 0.1, [0, 0, 0], np.eye(3), [1, 0.2, 0.5]
    )
    assert found.distance == pytest.approx(-0.25, abs=1e-15)
    np.testing.assert_allclose(found.normal, [0.0, -1.0, 0.0])
    assert found.witness_b[1] == pytest.approx(0.2)


# -- the Jacobian row ------------------------------------------------------------------


def attached(tree: KinematicTree, q: FloatArray, frame: str, points: FloatArray) -> FloatArray:
    """``points`` fixed in ``frame`` (local coordinates, (k, 3)) in the world at ``q``."""
    pose = tree.frame_pose(q, frame)
    world: FloatArray = points @ pose[:3, :3].T + pose[:3, 3]
    return world


Pair = Callable[[KinematicTree, FloatArray], ShapeDistance]


def check_rate(tree: KinematicTree, pair: Pair, frames: tuple[str, str], seed: int) -> None:
    """``r · v`` equals the central difference of the distance along ``v``, at random q and v."""
    rng = np.random.default_rng(seed)
    for q in tree.random_configurations(20, rng):
        v = rng.normal(size=tree.n_v)
        found = pair(tree, q)
        row = distance_jacobian_row(
            found,
            tree.frame_pose(q, frames[0]),
            tree.frame_jacobian(q, frames[0]),
            tree.frame_pose(q, frames[1]),
            tree.frame_jacobian(q, frames[1]),
        )
        ahead = pair(tree, tree.integrate(q, FD_STEP * v)).distance
        behind = pair(tree, tree.integrate(q, -FD_STEP * v)).distance
        rate = (ahead - behind) / (2 * FD_STEP)
        assert row @ v == pytest.approx(rate, rel=FD_TOLERANCE, abs=FD_TOLERANCE)


@pytest.fixture(scope="module")
def talos() -> KinematicTree:
    return KinematicTree.from_urdf(TALOS_URDF, floating_base=True)


FOREARM = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.25]])
"""A capsule's axis along a forearm link, in its frame [m]."""
OFFSET = np.array([[0.02, -0.03, 0.01], [0.05, 0.02, -0.2]])


def test_the_row_of_two_forearm_capsules_is_the_rate_of_their_distance(
    talos: KinematicTree,
) -> None:
    def pair(tree: KinematicTree, q: FloatArray) -> ShapeDistance:
        a = attached(tree, q, "arm_left_5_link", FOREARM)
        b = attached(tree, q, "arm_right_5_link", OFFSET)
        return capsule_capsule_distance(a[0], a[1], 0.06, b[0], b[1], 0.05)

    check_rate(talos, pair, ("arm_left_5_link", "arm_right_5_link"), 5)


def test_the_row_of_a_capsule_and_a_box_on_the_torso_is_the_rate_of_their_distance(
    talos: KinematicTree,
) -> None:
    placed = random_rigid(np.random.default_rng(6), 0.1)

    def pair(tree: KinematicTree, q: FloatArray) -> ShapeDistance:
        hand = attached(tree, q, "arm_left_7_link", OFFSET)
        torso = tree.frame_pose(q, "torso_2_link") @ placed
        return capsule_box_distance(
            hand[0], hand[1], 0.04, torso[:3, 3], torso[:3, :3], [0.15, 0.2, 0.25]
        )

    check_rate(talos, pair, ("arm_left_7_link", "torso_2_link"), 7)


def test_the_row_holds_in_penetration_and_on_prismatic_joints() -> None:
    rng = np.random.default_rng(8)
    tree = random_tree(rng, floating_base=True)

    def pair(tree: KinematicTree, q: FloatArray) -> ShapeDistance:
        a = attached(tree, q, "link3", OFFSET * 10)
        b = attached(tree, q, "link7", FOREARM * 10)
        return capsule_sphere_distance(a[0], a[1], 2.0, b[1], 2.0)

    penetrating = [pair(tree, q).distance < 0 for q in tree.random_configurations(20, rng)]
    assert any(penetrating)
    check_rate(tree, pair, ("link3", "link7"), 9)


def test_a_shape_fixed_in_the_world_takes_a_zero_jacobian(talos: KinematicTree) -> None:
    still = np.zeros((6, talos.n_v))

    def pair(tree: KinematicTree, q: FloatArray) -> ShapeDistance:
        hand = attached(tree, q, "arm_right_7_link", FOREARM)
        return capsule_box_distance(hand[0], hand[1], 0.05, [0.6, 0, 0.9], np.eye(3), [0.3] * 3)

    rng = np.random.default_rng(10)
    for q in talos.random_configurations(10, rng):
        v = rng.normal(size=talos.n_v)
        found = pair(talos, q)
        row = distance_jacobian_row(
            found,
            talos.frame_pose(q, "arm_right_7_link"),
            talos.frame_jacobian(q, "arm_right_7_link"),
            np.eye(4),
            still,
        )
        rate = (
            pair(talos, talos.integrate(q, FD_STEP * v)).distance
            - pair(talos, talos.integrate(q, -FD_STEP * v)).distance
        ) / (2 * FD_STEP)
        assert row @ v == pytest.approx(rate, rel=FD_TOLERANCE, abs=FD_TOLERANCE)


def test_the_kernels_write_what_the_wrapper_returns() -> None:
    result = np.full(kernels.RESULT_SIZE, np.nan)
    start, end, centre = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.5, 0.5, 0])
    kernels.capsule_sphere(start, end, 0.1, centre, 0.2, result)
    found = capsule_sphere_distance(start, end, 0.1, centre, 0.2)
    np.testing.assert_array_equal(result, found.result())


# -- bad input -------------------------------------------------------------------------

GOOD_CAPSULE = ([0, 0, 0], [1, 0, 0], 0.1)
GOOD_BOX = ([0, 0, 2], np.eye(3), [0.1, 0.2, 0.3])


@pytest.mark.parametrize(
    ("call", "error", "names"),
    [
        (
            lambda: capsule_capsule_distance([0, 0], [1, 0, 0], 0.1, *GOOD_CAPSULE),
            InvalidInputError,
            "start_a",
        ),
        (
            lambda: capsule_capsule_distance(*GOOD_CAPSULE, [0, np.nan, 0], [1, 0, 0], 0.1),
            InvalidInputError,
            "start_b",
        ),
        (
            lambda: capsule_capsule_distance(*GOOD_CAPSULE, [0, 1, 0], [1, 1, 0], -0.1),
            InvalidInputError,
            "radius_b",
        ),
        (
            lambda: capsule_sphere_distance(*GOOD_CAPSULE, [0, 0, 1], "big"),
            InvalidInputError,
            "sphere_radius",
        ),
        (
            lambda: sphere_sphere_distance([0, 0, 0], np.inf, [0, 0, 1], 0.1),
            InvalidInputError,
            "radius_a",
        ),
        (
            lambda: capsule_box_distance(*GOOD_CAPSULE, [0, 0, 2], 2 * np.eye(3), [0.1] * 3),
            NotARotationError,
            "rotation",
        ),
        (
            lambda: capsule_box_distance(*GOOD_CAPSULE, [0, 0, 2], np.diag([1, 1, -1]), [0.1] * 3),
            NotARotationError,
            "rotation",
        ),
        (
            lambda: sphere_box_distance([0, 0, 0], 0.1, [0, 0, 2], np.eye(3), [0.1, -0.2, 0.3]),
            InvalidInputError,
            "half_extents",
        ),
        (
            lambda: sphere_box_distance([0, 0, 0], 0.1, [0, 0], np.eye(3), [0.1] * 3),
            InvalidInputError,
            "box_centre",
        ),
        (
            lambda: distance_jacobian_row(
                sphere_sphere_distance([0, 0, 0], 0.1, [0, 0, 1], 0.1),
                np.eye(4),
                np.zeros((6, 7)),
                np.eye(4),
                np.zeros((6, 8)),
            ),
            InvalidInputError,
            "jacobian_b",
        ),
        (
            lambda: distance_jacobian_row(
                sphere_sphere_distance([0, 0, 0], 0.1, [0, 0, 1], 0.1),
                np.eye(3),
                np.zeros((6, 7)),
                np.eye(4),
                np.zeros((6, 7)),
            ),
            InvalidInputError,
            "pose_a",
        ),
    ],
)
def test_bad_input_is_refused_in_one_line_naming_the_argument(
    call: Callable[[], object], error: type[Exception], names: str
) -> None:
    with pytest.raises(error) as raised:
        call()
    message = str(raised.value)
    assert message.startswith(names), message
    assert "\n" not in message
