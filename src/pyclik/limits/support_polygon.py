"""SupportPolygon: the centre of mass's ground projection kept inside the feet's polygon.

Static balance: a robot standing still stays up while its centre of mass projects inside
the convex hull of its contacts with the ground (the support polygon). The limit holds
the projection ``c_xy`` inside that polygon shrunk by a margin, one control period ahead:
each edge ``i``, with inward unit normal ``n_i`` and ``n_iᵀ p ≥ d_i`` inside, gives the row

    n_iᵀ (c_xy + J_xy v dt) ≥ d_i + margin   ⇔   −n_iᵀ J_xy v ≤ (n_iᵀ c_xy − d_i − margin) / dt,

``J_xy`` the first two rows of the centre-of-mass Jacobian (the linearised position after
one period at v, as Sentis & Khatib and PlaCo's CoM polygon constraint take it). From a
start inside the shrunk polygon every step then ends inside it to first order; the
curvature of one period (``O(|v|² dt²)``) is what the margin absorbs besides the model's
error. The polygon is fixed in the world: the feet in contact do not move.

One period's rows let the centre of mass run at an edge at full speed and stop it there
within a period: a jolt a robot on its feet feels (its centres of pressure jump to the
toes). With a ``gain`` ξ [1/s] the rows are the velocity damper instead (Faverjon &
Tournassoud; Kanoun's and Del Prete's task-priority balance):

    −n_iᵀ J_xy v ≤ ξ (n_iᵀ c_xy − d_i − margin),

each edge's clearance shrinking at most at the rate ξ times itself, so that the centre of
mass slows down as it nears the edge and reaches it only asymptotically. ξ = 1/dt is one
period's rows; a larger ξ asks a step to go past the edge's next period, so the rows take
``min(ξ, 1/dt)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pyclik._jit import inline_jit
from pyclik._validation import as_array, as_non_negative, as_positive
from pyclik.errors import InvalidInputError
from pyclik.limits.base import Inequalities, Limit, register_limit
from pyclik.robot import tree_kernels
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray, IntArray

AREA_TOLERANCE = 1e-9
"""Smallest area of a support polygon [m²]: points on a line (or one point) support nothing."""


def convex_hull(points: FloatArray) -> FloatArray:
    """The convex hull of points in the plane, counter-clockwise, (k, 2) [m].

    Andrew's monotone chain (Andrew 1979); collinear points on an edge are dropped.
    """
    ordered = sorted({(float(x), float(y)) for x, y in points})
    if len(ordered) < 3:
        return np.array(ordered, dtype=np.float64).reshape(-1, 2)

    def half(chain: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
        hull: list[tuple[float, float]] = []
        for point in chain:
            while len(hull) >= 2 and _cross(hull[-2], hull[-1], point) <= 0.0:
                hull.pop()
            hull.append(point)
        return hull

    lower, upper = half(ordered), half(ordered[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=np.float64)


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def foot_corners(pose: FloatArray, size: tuple[float, float]) -> FloatArray:
    """The ground projections of a sole's four corners, (4, 2) [m].

    Args:
        pose: The sole frame's world pose, (4, 4), its origin at the sole's centre and its
            x and y axes along the sole.
        size: The sole's length along x and width along y [m].
    """
    length, width = size
    corners = np.array(
        [[sx * length / 2.0, sy * width / 2.0, 0.0] for sx in (-1, 1) for sy in (-1, 1)]
    )
    world: FloatArray = corners @ pose[:3, :3].T + pose[:3, 3]
    return world[:, :2]


class SupportPolygon(Limit):
    """Keep the centre of mass's ground projection inside a polygon shrunk by ``margin``.

    Args:
        points: Points whose convex hull is the support polygon, (k, 2) world x, y [m]
            (:meth:`of_feet` takes them from the soles in contact).
        margin: How far inside the polygon's edges the projection must stay [m], >= 0.
        gain: The velocity damper's ξ [1/s], > 0: how fast each edge's clearance may shrink
            relative to itself; None (default): one period's rows, ξ = 1/dt (module
            docstring).
        name: The limit's name in messages.

    Raises:
        InvalidInputError: Points that are not (k, 2) finite values, fewer than three
            points or points on a line (no area), a negative margin, a margin that leaves
            nothing of the polygon, or a gain that is not a finite positive rate.
    """

    kind = "support_polygon"

    def __init__(
        self,
        points: object,
        *,
        margin: float = 0.0,
        gain: float | None = None,
        name: str = "support polygon",
    ) -> None:
        super().__init__(name)
        given = as_array(f"{name}: points [m]", points, (None, 2))
        self.margin = as_non_negative(f"{name}: margin [m]", margin)
        self.gain = None if gain is None else as_positive(f"{name}: gain [1/s]", gain)
        """The velocity damper's ξ [1/s]; None: one period's rows."""
        self.vertices = convex_hull(given)
        """The polygon's corners, counter-clockwise, (k, 2) [m]."""
        if self.vertices.shape[0] < 3 or _area(self.vertices) < AREA_TOLERANCE:
            raise InvalidInputError(
                f"{name}: expected at least three points not on a line (a polygon with an "
                f"area), got {given.shape[0]} spanning {_area(self.vertices):.3g} m²"
            )
        edges = np.roll(self.vertices, -1, axis=0) - self.vertices
        inward = np.column_stack([-edges[:, 1], edges[:, 0]])
        self.normals: FloatArray = inward / np.linalg.norm(inward, axis=1, keepdims=True)
        """Each edge's inward unit normal, (k, 2)."""
        self.offsets: FloatArray = np.einsum("ij,ij->i", self.normals, self.vertices)
        """Each edge's ``d_i``: ``n_iᵀ p ≥ d_i`` inside, (k,) [m]."""
        if _shrunk_is_empty(self.normals, self.offsets + self.margin):
            raise InvalidInputError(
                f"{name}: a margin of {self.margin:.4g} m leaves nothing of the polygon"
            )
        self.normals.setflags(write=False)
        self.offsets.setflags(write=False)
        self.vertices.setflags(write=False)

    @classmethod
    def of_feet(
        cls,
        configuration: Configuration,
        feet: Mapping[str, tuple[float, float]],
        *,
        margin: float = 0.0,
        gain: float | None = None,
        name: str = "support polygon",
    ) -> SupportPolygon:
        """The polygon of the soles ``feet`` (frame: (length, width) [m]) at ``configuration``.

        ``margin`` and ``gain`` are :class:`SupportPolygon`'s.

        Raises:
            InvalidInputError: No foot, a frame the tree lacks, a size that is not two
                positive lengths, or a polygon as :class:`SupportPolygon` refuses it.
        """
        if not feet:
            raise InvalidInputError(f"{name}: expected at least one foot in contact, got none")
        corners = []
        for frame, size in feet.items():
            dims = as_array(f"{name}: size of foot {frame!r} [m]", size, (2,))
            if not np.all(dims > 0.0):
                raise InvalidInputError(
                    f"{name}: expected a positive length and width [m] of foot {frame!r}, "
                    f"got {dims.tolist()}"
                )
            try:
                pose = configuration.frame_pose(frame)
            except InvalidInputError as exc:
                raise InvalidInputError(f"{name}: foot: {exc}") from None
            corners.append(foot_corners(pose, (float(dims[0]), float(dims[1]))))
        return cls(np.vstack(corners), margin=margin, gain=gain, name=name)

    def check(self, tree: KinematicTree) -> None:
        """Raise if ``tree`` has no centre of mass (:meth:`Limit.check`).

        Raises:
            InvalidInputError: Its moving bodies have no mass; the message names the limit.
        """
        try:
            tree.check_mass()
        except InvalidInputError as exc:
            raise InvalidInputError(f"{self.name}: {exc}") from None

    def clearance(self, point: object) -> float:
        """Signed distance [m] of a ground point (2,) to the shrunk polygon: > 0 inside."""
        xy = as_array(f"{self.name}: point [m]", point, (2,))
        return float(np.min(self.normals @ xy - self.offsets) - self.margin)

    def check_start(self, configuration: Configuration) -> None:
        """Raise if the centre of mass starts outside the shrunk polygon.

        Raises:
            InvalidInputError: It does; the message says where and by how much.
        """
        centre = configuration.center_of_mass()[:2]
        clearance = self.clearance(centre)
        if clearance < 0.0:
            raise InvalidInputError(
                f"{self.name}: the centre of mass starts at ({centre[0]:.4f}, {centre[1]:.4f}) m, "
                f"{-clearance:.4g} m outside the support polygon shrunk by {self.margin:.4g} m"
            )

    @property
    def rows(self) -> int:
        """One row per edge (:attr:`Limit.rows`)."""
        return int(self.normals.shape[0])

    def kernel_floats(self) -> FloatArray:
        """Each edge's inward normal, its ``d_i + margin``, then ξ (:meth:`Limit.kernel_floats`).

        ξ is infinite without a gain: the kernel takes ``min(ξ, 1/dt)`` as :meth:`rate`.
        """
        gain = np.inf if self.gain is None else self.gain
        return np.concatenate([self.normals.ravel(), self.offsets + self.margin, [gain]])

    def kernel_frames(self, tree: KinematicTree) -> tuple[int, ...]:
        """No frame: the centre of mass is the joints' (:meth:`Limit.kernel_frames`)."""
        return ()

    def rate(self, dt: float) -> float:
        """How fast each clearance may shrink relative to itself [1/s]: ``min(ξ, 1/dt)``."""
        return 1.0 / dt if self.gain is None else min(self.gain, 1.0 / dt)

    def end_slack(self, configuration: Configuration) -> FloatArray:
        """Each edge's clearance of the centre of mass's ground point [m], (m,).

        The rows' state function (:meth:`Limit.end_slack`), as :meth:`clearance` edge by edge.
        """
        centre = configuration.center_of_mass()[:2]
        slack: FloatArray = self.normals @ centre - self.offsets - self.margin
        return slack

    def inequalities(self, configuration: Configuration, dt: float) -> Inequalities:
        """One row per edge, its clearance shrinking at most at :meth:`rate` (module docstring)."""
        centre = configuration.center_of_mass()[:2]
        planar = configuration.com_jacobian()[:2]
        matrix: FloatArray = -self.normals @ planar
        clearances = self.normals @ centre - self.offsets - self.margin
        bound: FloatArray = self.rate(dt) * clearances
        return matrix, bound


@inline_jit
def fill_rows(
    kinematics: Any,
    ints: IntArray,
    floats: FloatArray,
    dt: float,
    matrix: FloatArray,
    bound: FloatArray,
) -> None:
    """The polygon's rows of ``G`` and ``h`` (:mod:`pyclik.limits.base`), as :meth:`inequalities`.

    The centre of mass and its Jacobian from the step's forward pass, in the kinematics'
    scratch Jacobian (its first three rows, the centre in the fourth, which is the
    Jacobian's scratch before).
    """
    _, floating, parents, axes, _, masses, coms, joint_poses, _, scratch, _ = kinematics
    edges = matrix.shape[0]
    planar = scratch[:3]
    centre = scratch[3, :3]
    tree_kernels.com_jacobian(
        floating, parents, axes, masses, coms, joint_poses, planar, scratch[3]
    )
    tree_kernels.center_of_mass(floating, masses, coms, joint_poses, centre)
    rate = min(floats[3 * edges], 1.0 / dt)
    for i in range(edges):
        nx, ny = floats[2 * i], floats[2 * i + 1]
        for c in range(matrix.shape[1]):
            matrix[i, c] = -(nx * planar[0, c] + ny * planar[1, c])
        bound[i] = rate * (nx * centre[0] + ny * centre[1] - floats[2 * edges + i])


@inline_jit
def end_slack(kinematics: Any, ints: IntArray, floats: FloatArray, slack: FloatArray) -> None:
    """Each edge's clearance at the kinematics' pass, as :meth:`SupportPolygon.end_slack`."""
    _, floating, _, _, _, masses, coms, joint_poses, _, scratch, _ = kinematics
    edges = slack.shape[0]
    centre = scratch[0, :3]
    tree_kernels.center_of_mass(floating, masses, coms, joint_poses, centre)
    for i in range(edges):
        nx, ny = floats[2 * i], floats[2 * i + 1]
        slack[i] = nx * centre[0] + ny * centre[1] - floats[2 * edges + i]


register_limit(SupportPolygon.kind, __name__)


def _area(vertices: FloatArray) -> float:
    """The area of a polygon (k, 2) by the shoelace formula [m²]; 0 for fewer than 3 points."""
    if vertices.shape[0] < 3:
        return 0.0
    x, y = vertices[:, 0], vertices[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _shrunk_is_empty(normals: FloatArray, offsets: FloatArray) -> bool:
    """Whether the half-planes ``n_iᵀ p ≥ d_i`` have no common point.

    Their intersection is a convex polygon; if it is not empty, one of its corners is where
    two edges' lines cross, so checking those crossings decides it.
    """
    count = normals.shape[0]
    for i in range(count):
        for j in range(i + 1, count):
            system = np.array([normals[i], normals[j]])
            if abs(np.linalg.det(system)) < 1e-12:
                continue
            point = np.linalg.solve(system, np.array([offsets[i], offsets[j]]))
            if np.all(normals @ point - offsets >= -1e-12):
                return False
    return True
