"""Compiled signed distances between capsules, spheres and boxes, and their Jacobian rows.

The geometry that collision avoidance stands on: plain arrays in, arrays out, no checking
and no allocation, so a compiled limit can call them once per pair of shapes per step.
:mod:`pyclik.geometry.distance` checks its input and calls them.

Shapes are given in world coordinates [m]: a capsule is a segment (two endpoints, (3,)
each) and a radius; a sphere a centre and a radius; a box a centre (3,), a rotation matrix
(3, 3) whose columns are the box's axes in the world, and half extents (3,) along them.

Every pair kernel writes a ``result`` (:data:`RESULT_SIZE`,): the signed distance
(``result[DISTANCE]``, negative the penetration depth: the shortest translation that
separates the shapes), the witness point on the first shape's surface (``result[WITNESS_A:
WITNESS_A + 3]``), the one on the second's (``WITNESS_B``) and the unit normal from the
first shape to the second (``NORMAL``), with ``witness_b − witness_a = distance · normal``.
Translating the second shape by ``δ`` along the normal changes the distance by ``δ``, in
penetration too, which is what makes :func:`distance_jacobian_row` one formula.

Where the answer is not unique the kernels choose deterministically:

- Parallel segments touch along an overlap: the closest points are those of Ericson's
  clamped closed form with ``s = 0`` (the first segment's start, or its projection's
  clamp), unless an endpoint of either segment is closer to the other by rounding.
- A zero-length segment (shorter than 1e-15 m) is a point: a capsule of it is a sphere.
- Axes that meet (closest points closer than :data:`COINCIDENT` [m]) leave the normal to
  the geometry: two crossing segments take ``normalize(d_a × d_b)`` (there the penetration
  depth is exactly the sum of the radii, whatever the sign), parallel or point-like ones
  a unit vector perpendicular to the first non-zero direction (:func:`_perpendicular`),
  two coincident points the world's x axis.
- A segment touching a box along a face, or a point equally deep below two faces, takes
  the first candidate in the order x, y, z (each + then −), then the edge axes.
"""

from __future__ import annotations

import math

from pyclik._jit import no_allocation_jit
from pyclik.typing import FloatArray

DISTANCE = 0
"""Index of the signed distance [m] in a result."""
WITNESS_A = 1
"""Index of the first shape's witness point (3 entries) in a result."""
WITNESS_B = 4
"""Index of the second shape's witness point (3 entries) in a result."""
NORMAL = 7
"""Index of the unit normal from the first shape to the second (3 entries) in a result."""
RESULT_SIZE = 10
"""Entries of a result: distance, two witness points, normal."""

COINCIDENT = 1e-12
"""Distance [m] below which two closest points coincide and the normal is chosen instead."""

_POINT_SQUARED = 1e-30
"""Squared length [m²] below which a segment is a point."""

_NEAR_PARALLEL = 1e-6
"""``sin²`` of the angle between two segments below which the closed form is ill-conditioned
(its parameters lose ``eps / sin²`` of their precision) and the endpoint candidates are
compared as well."""

_EDGE_AXIS = 1e-12
"""``sin²`` of the angle between two directions below which their cross product is taken as
zero: no normal of two segments, no axis of a segment and a box edge (which would then be
one of the box's face normals, already tested)."""


@no_allocation_jit
def _clamp(value: float, low: float, high: float) -> float:
    return low if value < low else (high if value > high else value)


@no_allocation_jit
def _point_segment_parameter(
    px: float,
    py: float,
    pz: float,
    ox: float,
    oy: float,
    oz: float,
    dx: float,
    dy: float,
    dz: float,
) -> float:
    """The parameter in [0, 1] of the point of ``o + t d`` closest to ``p``."""
    length_squared = dx * dx + dy * dy + dz * dz
    if length_squared <= _POINT_SQUARED:
        return 0.0
    return _clamp(((px - ox) * dx + (py - oy) * dy + (pz - oz) * dz) / length_squared, 0.0, 1.0)


@no_allocation_jit
def _gap_squared(
    ax: float,
    ay: float,
    az: float,
    ux: float,
    uy: float,
    uz: float,
    s: float,
    bx: float,
    by: float,
    bz: float,
    vx: float,
    vy: float,
    vz: float,
    t: float,
) -> float:
    """``|(a + s u) − (b + t v)|²``."""
    gx = ax + s * ux - bx - t * vx
    gy = ay + s * uy - by - t * vy
    gz = az + s * uz - bz - t * vz
    return gx * gx + gy * gy + gz * gz


@no_allocation_jit
def _segment_parameters(
    ax: float,
    ay: float,
    az: float,
    ux: float,
    uy: float,
    uz: float,
    bx: float,
    by: float,
    bz: float,
    vx: float,
    vy: float,
    vz: float,
) -> tuple[float, float]:
    """The parameters ``(s, t)`` in [0, 1]² of the closest points of ``a + s u`` and ``b + t v``.

    Ericson, *Real-Time Collision Detection* (2005), §5.1.9, ``ClosestPtSegmentSegment``:
    the lines' closest points, clamped to the first segment, the second's recomputed and
    clamped, the first's recomputed once more. Parallel segments take ``s = 0``. Near
    parallel the closed form divides by ``|u|²|v|² sin²``: its distance is then compared
    with the four endpoints' against the other segment, which are well conditioned, and the
    closest pair kept (the distance then errs by ``√(eps · |a − b| · |u|)`` at most instead
    of ``eps / sin``).
    """
    rx, ry, rz = ax - bx, ay - by, az - bz
    a = ux * ux + uy * uy + uz * uz
    e = vx * vx + vy * vy + vz * vz
    f = vx * rx + vy * ry + vz * rz
    if a <= _POINT_SQUARED and e <= _POINT_SQUARED:
        return 0.0, 0.0
    if a <= _POINT_SQUARED:
        return 0.0, _clamp(f / e, 0.0, 1.0)
    c = ux * rx + uy * ry + uz * rz
    if e <= _POINT_SQUARED:
        return _clamp(-c / a, 0.0, 1.0), 0.0
    b = ux * vx + uy * vy + uz * vz
    denominator = a * e - b * b
    s = _clamp((b * f - c * e) / denominator, 0.0, 1.0) if denominator > 0.0 else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t = 0.0
        s = _clamp(-c / a, 0.0, 1.0)
    elif t > 1.0:
        t = 1.0
        s = _clamp((b - c) / a, 0.0, 1.0)
    if denominator > _NEAR_PARALLEL * a * e:
        return s, t
    best = _gap_squared(ax, ay, az, ux, uy, uz, s, bx, by, bz, vx, vy, vz, t)
    # Each endpoint of one segment against the other segment.
    for end in range(4):
        if end < 2:
            s_end = float(end)
            t_end = _point_segment_parameter(
                ax + s_end * ux, ay + s_end * uy, az + s_end * uz, bx, by, bz, vx, vy, vz
            )
        else:
            t_end = float(end - 2)
            s_end = _point_segment_parameter(
                bx + t_end * vx, by + t_end * vy, bz + t_end * vz, ax, ay, az, ux, uy, uz
            )
        gap = _gap_squared(ax, ay, az, ux, uy, uz, s_end, bx, by, bz, vx, vy, vz, t_end)
        if gap < best:
            best, s, t = gap, s_end, t_end
    return s, t


@no_allocation_jit
def _perpendicular(dx: float, dy: float, dz: float) -> tuple[float, float, float]:
    """A unit vector perpendicular to ``d``, the x axis if ``d`` is zero.

    ``normalize(d × e_k)``, ``e_k`` the world axis along which ``|d_k|`` is smallest (the
    first of equals): the best conditioned of the three.
    """
    if dx * dx + dy * dy + dz * dz <= _POINT_SQUARED:
        return 1.0, 0.0, 0.0
    ax, ay, az = abs(dx), abs(dy), abs(dz)
    if ax <= ay and ax <= az:
        px, py, pz = 0.0, dz, -dy
    elif ay <= az:
        px, py, pz = -dz, 0.0, dx
    else:
        px, py, pz = dy, -dx, 0.0
    norm = math.sqrt(px * px + py * py + pz * pz)
    return px / norm, py / norm, pz / norm


@no_allocation_jit
def _axes_normal(
    ux: float, uy: float, uz: float, vx: float, vy: float, vz: float
) -> tuple[float, float, float]:
    """The normal where two segments' closest points coincide (module docstring)."""
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    cross_squared = cx * cx + cy * cy + cz * cz
    u_squared = ux * ux + uy * uy + uz * uz
    v_squared = vx * vx + vy * vy + vz * vz
    if cross_squared > _EDGE_AXIS * u_squared * v_squared and cross_squared > 0.0:
        norm = math.sqrt(cross_squared)
        return cx / norm, cy / norm, cz / norm
    if u_squared > _POINT_SQUARED:
        return _perpendicular(ux, uy, uz)
    return _perpendicular(vx, vy, vz)


@no_allocation_jit
def _write(
    distance: float,
    ax: float,
    ay: float,
    az: float,
    bx: float,
    by: float,
    bz: float,
    nx: float,
    ny: float,
    nz: float,
    result: FloatArray,
) -> None:
    result[DISTANCE] = distance
    result[WITNESS_A], result[WITNESS_A + 1], result[WITNESS_A + 2] = ax, ay, az
    result[WITNESS_B], result[WITNESS_B + 1], result[WITNESS_B + 2] = bx, by, bz
    result[NORMAL], result[NORMAL + 1], result[NORMAL + 2] = nx, ny, nz


@no_allocation_jit
def _rounded_segments(
    a0: FloatArray,
    a1: FloatArray,
    radius_a: float,
    b0: FloatArray,
    b1: FloatArray,
    radius_b: float,
    result: FloatArray,
) -> None:
    """Two segments grown by their radii: the closest axis points, pushed out by each radius."""
    ux, uy, uz = a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2]
    vx, vy, vz = b1[0] - b0[0], b1[1] - b0[1], b1[2] - b0[2]
    s, t = _segment_parameters(a0[0], a0[1], a0[2], ux, uy, uz, b0[0], b0[1], b0[2], vx, vy, vz)
    cax, cay, caz = a0[0] + s * ux, a0[1] + s * uy, a0[2] + s * uz
    cbx, cby, cbz = b0[0] + t * vx, b0[1] + t * vy, b0[2] + t * vz
    gx, gy, gz = cbx - cax, cby - cay, cbz - caz
    gap = math.sqrt(gx * gx + gy * gy + gz * gz)
    if gap > COINCIDENT:
        nx, ny, nz = gx / gap, gy / gap, gz / gap
    else:
        nx, ny, nz = _axes_normal(ux, uy, uz, vx, vy, vz)
    _write(
        gap - radius_a - radius_b,
        cax + radius_a * nx,
        cay + radius_a * ny,
        caz + radius_a * nz,
        cbx - radius_b * nx,
        cby - radius_b * ny,
        cbz - radius_b * nz,
        nx,
        ny,
        nz,
        result,
    )


@no_allocation_jit
def capsule_capsule(
    start_a: FloatArray,
    end_a: FloatArray,
    radius_a: float,
    start_b: FloatArray,
    end_b: FloatArray,
    radius_b: float,
    result: FloatArray,
) -> None:
    """The signed distance between two capsules, into ``result`` (module docstring).

    The distance of the segments' closest points (:func:`_segment_parameters`) less both
    radii. In penetration that is exact too: the Minkowski difference of the capsules is
    that of the segments grown by the sum of the radii, and the depth of a point inside such
    a grown set is the radius less its distance to the core.

    Args:
        start_a: The first capsule's segment start, (3,) [m].
        end_a: Its end, (3,) [m].
        radius_a: Its radius [m].
        start_b: The second capsule's segment start, (3,) [m].
        end_b: Its end, (3,) [m].
        radius_b: Its radius [m].
        result: Output, (:data:`RESULT_SIZE`,).
    """
    _rounded_segments(start_a, end_a, radius_a, start_b, end_b, radius_b, result)


@no_allocation_jit
def capsule_sphere(
    start: FloatArray,
    end: FloatArray,
    radius: float,
    centre: FloatArray,
    sphere_radius: float,
    result: FloatArray,
) -> None:
    """The signed distance from a capsule to a sphere, into ``result`` (module docstring).

    Args:
        start: The capsule's segment start, (3,) [m].
        end: Its end, (3,) [m].
        radius: Its radius [m].
        centre: The sphere's centre, (3,) [m].
        sphere_radius: Its radius [m].
        result: Output, (:data:`RESULT_SIZE`,).
    """
    _rounded_segments(start, end, radius, centre, centre, sphere_radius, result)


@no_allocation_jit
def sphere_sphere(
    centre_a: FloatArray,
    radius_a: float,
    centre_b: FloatArray,
    radius_b: float,
    result: FloatArray,
) -> None:
    """The signed distance between two spheres, into ``result`` (module docstring).

    Args:
        centre_a: The first sphere's centre, (3,) [m].
        radius_a: Its radius [m].
        centre_b: The second sphere's centre, (3,) [m].
        radius_b: Its radius [m].
        result: Output, (:data:`RESULT_SIZE`,).
    """
    _rounded_segments(centre_a, centre_a, radius_a, centre_b, centre_b, radius_b, result)


@no_allocation_jit
def _box_slope(
    s: float,
    px: float,
    py: float,
    pz: float,
    dx: float,
    dy: float,
    dz: float,
    hx: float,
    hy: float,
    hz: float,
) -> float:
    """Half the slope in ``s`` of the squared distance from ``p + s d`` to the box ``|x| ≤ h``.

    In the box's coordinates: ``Σ d_i (x_i − clamp(x_i, −h_i, h_i))``.
    """
    x, y, z = px + s * dx, py + s * dy, pz + s * dz
    return (
        dx * (x - _clamp(x, -hx, hx))
        + dy * (y - _clamp(y, -hy, hy))
        + dz * (z - _clamp(z, -hz, hz))
    )


@no_allocation_jit
def _closest_box_parameter(
    px: float,
    py: float,
    pz: float,
    dx: float,
    dy: float,
    dz: float,
    hx: float,
    hy: float,
    hz: float,
) -> float:
    """The ``s`` in [0, 1] where ``p + s d`` is closest to the box ``|x| ≤ h`` (box coordinates).

    The squared distance to a convex set is convex, and here piecewise quadratic in ``s``:
    its pieces change only where a coordinate crosses a face's plane, ``x_i = ±h_i``. Its
    slope is therefore monotone and piecewise linear. The breakpoints nearest the minimum,
    the last where the slope is ≤ 0 and the first where it is ≥ 0, bound one piece, on
    which the slope is linear and its zero exact: no iteration, no sorting.
    """
    low_slope = _box_slope(0.0, px, py, pz, dx, dy, dz, hx, hy, hz)
    if low_slope >= 0.0:
        return 0.0
    high_slope = _box_slope(1.0, px, py, pz, dx, dy, dz, hx, hy, hz)
    if high_slope <= 0.0:
        return 1.0
    low, high = 0.0, 1.0
    for axis in range(3):
        start = px if axis == 0 else (py if axis == 1 else pz)
        direction = dx if axis == 0 else (dy if axis == 1 else dz)
        half = hx if axis == 0 else (hy if axis == 1 else hz)
        if direction == 0.0:
            continue
        for bound in (-half, half):
            breakpoint = (bound - start) / direction
            if low < breakpoint < high:
                slope = _box_slope(breakpoint, px, py, pz, dx, dy, dz, hx, hy, hz)
                if slope <= 0.0:
                    low, low_slope = breakpoint, slope
                else:
                    high, high_slope = breakpoint, slope
    return low - (high - low) * low_slope / (high_slope - low_slope)


@no_allocation_jit
def _face_axis_depth(sign: float, p0: float, p1: float, half: float) -> tuple[float, bool]:
    """A segment's overlap with a box along the face normal ``u = sign · e``, and its deepest end.

    ``p0`` and ``p1`` are the segment's ends' coordinates along ``e``: the overlap is
    ``h − min(u · p)``, and the second value whether the end (not the start) is that minimum.
    """
    end_is_deepest = sign * p1 < sign * p0
    return half - sign * (p1 if end_is_deepest else p0), end_is_deepest


@no_allocation_jit
def capsule_box(
    start: FloatArray,
    end: FloatArray,
    radius: float,
    centre: FloatArray,
    rotation: FloatArray,
    half_extents: FloatArray,
    result: FloatArray,
) -> None:
    """The signed distance from a capsule to a box, into ``result`` (module docstring).

    In the box's coordinates. Apart (farther than :data:`COINCIDENT`), the segment's point
    closest to the box is found exactly (:func:`_closest_box_parameter`) and the box's
    closest point is its clamp. Where the segment touches or reaches into the box, its
    depth is the distance from the origin to the boundary of the Minkowski difference box −
    segment, a polytope whose facet normals are the box's face normals and the cross
    products of the box's edges with the segment: the smallest overlap over those six axes
    (both senses) is the segment's depth, the radius adds to it, and the axis reversed is
    the normal. Its witness points are the segment's deepest endpoint and its foot on the
    face, or for an edge axis the closest points of the box's supporting edge and the
    segment.

    Args:
        start: The capsule's segment start, (3,) [m].
        end: Its end, (3,) [m].
        radius: Its radius [m].
        centre: The box's centre, (3,) [m].
        rotation: The box's axes in the world, (3, 3), a rotation matrix.
        half_extents: The box's half sizes along its axes, (3,) [m].
        result: Output, (:data:`RESULT_SIZE`,).
    """
    # The segment in the box's coordinates: Rᵀ (p − c).
    ox, oy, oz = start[0] - centre[0], start[1] - centre[1], start[2] - centre[2]
    ex, ey, ez = end[0] - centre[0], end[1] - centre[1], end[2] - centre[2]
    r = rotation
    px = r[0, 0] * ox + r[1, 0] * oy + r[2, 0] * oz
    py = r[0, 1] * ox + r[1, 1] * oy + r[2, 1] * oz
    pz = r[0, 2] * ox + r[1, 2] * oy + r[2, 2] * oz
    qx = r[0, 0] * ex + r[1, 0] * ey + r[2, 0] * ez
    qy = r[0, 1] * ex + r[1, 1] * ey + r[2, 1] * ez
    qz = r[0, 2] * ex + r[1, 2] * ey + r[2, 2] * ez
    dx, dy, dz = qx - px, qy - py, qz - pz
    hx, hy, hz = half_extents[0], half_extents[1], half_extents[2]
    s = _closest_box_parameter(px, py, pz, dx, dy, dz, hx, hy, hz)
    sx, sy, sz = px + s * dx, py + s * dy, pz + s * dz
    bx, by, bz = _clamp(sx, -hx, hx), _clamp(sy, -hy, hy), _clamp(sz, -hz, hz)
    gx, gy, gz = bx - sx, by - sy, bz - sz
    gap = math.sqrt(gx * gx + gy * gy + gz * gz)
    if gap > COINCIDENT:
        nx, ny, nz = gx / gap, gy / gap, gz / gap
        distance = gap - radius
        ax, ay, az = sx + radius * nx, sy + radius * ny, sz + radius * nz
    else:
        depth = math.inf
        nx, ny, nz = 1.0, 0.0, 0.0
        # The box's face normals u = ±e, + then −: the segment's deepest endpoint along u,
        # and its foot on the face; n = −u.
        for axis in range(3):
            p0 = px if axis == 0 else (py if axis == 1 else pz)
            p1 = qx if axis == 0 else (qy if axis == 1 else qz)
            half = hx if axis == 0 else (hy if axis == 1 else hz)
            for sign in (1.0, -1.0):
                overlap, end_is_deepest = _face_axis_depth(sign, p0, p1, half)
                if overlap < depth:
                    depth = overlap
                    nx = -sign if axis == 0 else 0.0
                    ny = -sign if axis == 1 else 0.0
                    nz = -sign if axis == 2 else 0.0
                    sx, sy, sz = (qx, qy, qz) if end_is_deepest else (px, py, pz)
                    bx, by, bz = sx - overlap * nx, sy - overlap * ny, sz - overlap * nz
        # The cross products of the box's edges with the segment: u ⊥ d, so the whole
        # segment is at u · p; the box's supporting edge is at sign(u_j) h_j off the axis.
        length_squared = dx * dx + dy * dy + dz * dz
        for axis in range(3):
            if axis == 0:
                ux, uy, uz = 0.0, -dz, dy
            elif axis == 1:
                ux, uy, uz = dz, 0.0, -dx
            else:
                ux, uy, uz = -dy, dx, 0.0
            norm_squared = ux * ux + uy * uy + uz * uz
            if norm_squared <= _EDGE_AXIS * length_squared or norm_squared == 0.0:
                continue
            norm = math.sqrt(norm_squared)
            ux, uy, uz = ux / norm, uy / norm, uz / norm
            support = abs(ux) * hx + abs(uy) * hy + abs(uz) * hz
            level = ux * px + uy * py + uz * pz
            for sign in (1.0, -1.0):
                overlap = support - sign * level
                if overlap < depth:
                    depth = overlap
                    nx, ny, nz = -sign * ux, -sign * uy, -sign * uz
                    # The edge of the box farthest along sign · u, along the box's axis.
                    cx = math.copysign(hx, sign * ux) if axis != 0 else -hx
                    cy = math.copysign(hy, sign * uy) if axis != 1 else -hy
                    cz = math.copysign(hz, sign * uz) if axis != 2 else -hz
                    wx = 2.0 * hx if axis == 0 else 0.0
                    wy = 2.0 * hy if axis == 1 else 0.0
                    wz = 2.0 * hz if axis == 2 else 0.0
                    t, e = _segment_parameters(px, py, pz, dx, dy, dz, cx, cy, cz, wx, wy, wz)
                    sx, sy, sz = px + t * dx, py + t * dy, pz + t * dz
                    bx, by, bz = cx + e * wx, cy + e * wy, cz + e * wz
        distance = -depth - radius
        ax, ay, az = sx + radius * nx, sy + radius * ny, sz + radius * nz
    # Back to the world: c + R x for points, R n for the normal.
    _write(
        distance,
        centre[0] + r[0, 0] * ax + r[0, 1] * ay + r[0, 2] * az,
        centre[1] + r[1, 0] * ax + r[1, 1] * ay + r[1, 2] * az,
        centre[2] + r[2, 0] * ax + r[2, 1] * ay + r[2, 2] * az,
        centre[0] + r[0, 0] * bx + r[0, 1] * by + r[0, 2] * bz,
        centre[1] + r[1, 0] * bx + r[1, 1] * by + r[1, 2] * bz,
        centre[2] + r[2, 0] * bx + r[2, 1] * by + r[2, 2] * bz,
        r[0, 0] * nx + r[0, 1] * ny + r[0, 2] * nz,
        r[1, 0] * nx + r[1, 1] * ny + r[1, 2] * nz,
        r[2, 0] * nx + r[2, 1] * ny + r[2, 2] * nz,
        result,
    )


@no_allocation_jit
def sphere_box(
    centre: FloatArray,
    radius: float,
    box_centre: FloatArray,
    rotation: FloatArray,
    half_extents: FloatArray,
    result: FloatArray,
) -> None:
    """The signed distance from a sphere to a box, into ``result`` (module docstring).

    Args:
        centre: The sphere's centre, (3,) [m].
        radius: Its radius [m].
        box_centre: The box's centre, (3,) [m].
        rotation: The box's axes in the world, (3, 3), a rotation matrix.
        half_extents: The box's half sizes along its axes, (3,) [m].
        result: Output, (:data:`RESULT_SIZE`,).
    """
    capsule_box(centre, centre, radius, box_centre, rotation, half_extents, result)


@no_allocation_jit
def distance_jacobian_row(
    result: FloatArray,
    pose_a: FloatArray,
    jacobian_a: FloatArray,
    pose_b: FloatArray,
    jacobian_b: FloatArray,
    row: FloatArray,
) -> None:
    """The row ``r`` with ``ḋ = r · v`` of a pair's signed distance, from its ``result``.

    Each witness point moves with its link's frame: ``ṗ = ṗ_o + ω × (p − o)``, the frame
    origin's velocity and angular velocity being ``J v = [ṗ_o; ω]`` (the tree's
    ``LOCAL_WORLD_ALIGNED`` frame Jacobians, linear rows first, the floating base's columns
    included as the tree gives them). To first order ``ḋ = n · (ṗ_b − ṗ_a)``, and with
    ``n · (ω × l) = (l × n) · ω``::

        r = nᵀ (J_b,lin − J_a,lin) + ((p_b − o_b) × n)ᵀ J_b,ang − ((p_a − o_a) × n)ᵀ J_a,ang

    The witness points also slide over the surfaces as the shapes move, but that does not
    enter: the distance is a minimum over pairs of points (a maximum over directions in
    penetration), and by the envelope theorem (Danskin's theorem; for this rate, Faverjon
    and Tournassoud, ICRA 1987) its derivative is that of the objective at the optimum held
    fixed, the sliding being tangent to the surfaces, orthogonal to ``n``. Where the optimum
    is not unique (a face on a face) the distance is only directionally differentiable and
    this is the rate of the witness points chosen.

    Args:
        result: A pair kernel's output, (:data:`RESULT_SIZE`,).
        pose_a: The world pose of the frame the first shape moves with, (4, 4) [m].
        jacobian_a: That frame's Jacobian, (6, n_v).
        pose_b: The world pose of the frame the second shape moves with, (4, 4) [m].
        jacobian_b: That frame's Jacobian, (6, n_v).
        row: Output, (n_v,).
    """
    nx, ny, nz = result[NORMAL], result[NORMAL + 1], result[NORMAL + 2]
    lx = result[WITNESS_A] - pose_a[0, 3]
    ly = result[WITNESS_A + 1] - pose_a[1, 3]
    lz = result[WITNESS_A + 2] - pose_a[2, 3]
    ax, ay, az = ly * nz - lz * ny, lz * nx - lx * nz, lx * ny - ly * nx
    lx = result[WITNESS_B] - pose_b[0, 3]
    ly = result[WITNESS_B + 1] - pose_b[1, 3]
    lz = result[WITNESS_B + 2] - pose_b[2, 3]
    bx, by, bz = ly * nz - lz * ny, lz * nx - lx * nz, lx * ny - ly * nx
    for k in range(row.shape[0]):
        row[k] = (
            nx * (jacobian_b[0, k] - jacobian_a[0, k])
            + ny * (jacobian_b[1, k] - jacobian_a[1, k])
            + nz * (jacobian_b[2, k] - jacobian_a[2, k])
            + bx * jacobian_b[3, k]
            + by * jacobian_b[4, k]
            + bz * jacobian_b[5, k]
            - ax * jacobian_a[3, k]
            - ay * jacobian_a[4, k]
            - az * jacobian_a[5, k]
        )
