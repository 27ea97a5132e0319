"""Collision shapes per link of a :class:`~pyclik.robot.tree.KinematicTree`, and pairs to check.

Each link (a tree frame) carries simple shapes in its own frame: :class:`Capsule`,
:class:`Sphere` and :class:`Box`, which distance kernels handle at every step. They come
from a URDF's ``<collision>`` elements (:func:`urdf_shapes`), from a simulation file's
``collision:`` section (docs/formats/collision.md), or from code (the paper's humanoid,
:func:`pyclik.paper.humanoid.humanoid_shapes`). A :class:`CollisionModel` attaches them to
the tree and packs them by type into plain arrays; :meth:`CollisionModel.place` moves
them into the world at the tree's frame poses with one compiled kernel
(:mod:`pyclik.robot.collision_kernels`).

Pairs of links to check: by default every two links that carry shapes, minus adjacent ones
(:func:`automatic_pairs`), or a list given explicitly (:func:`checked_pairs`); either minus
what ``exclude`` filters match (:func:`exclude_pairs`). Automatic pairs that already overlap
at the tree's neutral configuration (links whose shapes meet at a joint) are dropped too
(:func:`drop_overlapping`, measured by :meth:`CollisionModel.link_distance`); a list given
explicitly is kept as given.
"""

from __future__ import annotations

import fnmatch
import itertools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from pyclik._validation import as_non_negative, as_rotation, as_vector
from pyclik.errors import InvalidInputError, UrdfError
from pyclik.files import read_text
from pyclik.geometry.distance import (
    ShapeDistance,
    capsule_box_distance,
    capsule_capsule_distance,
    capsule_sphere_distance,
    sphere_box_distance,
    sphere_sphere_distance,
)
from pyclik.geometry.distance_kernels import RESULT_SIZE
from pyclik.robot import collision_kernels as kernels
from pyclik.robot.configuration import Configuration
from pyclik.robot.meshes import mesh_capsule
from pyclik.robot.tree import KinematicTree
from pyclik.robot.urdf import _mesh_file, _parse
from pyclik.typing import FloatArray, IntArray

CAPSULE, SPHERE, BOX = 0, 1, 2
"""Shape kinds in :attr:`CollisionModel.shape_pairs`, in the order a pair lists them."""

SHAPE_KINDS = ("capsule", "sphere", "box")
"""The shapes' names, indexed by kind."""

LinkPair = tuple[str, str]
"""Two link (frame) names, in the tree's frame order."""


def _readonly(array: FloatArray) -> FloatArray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Capsule:
    """The points within ``radius`` of the segment from ``start`` to ``end``, in a link's frame.

    Attributes:
        start: One end of the segment, (3,) [m].
        end: The other end, (3,) [m]; equal to ``start`` for a sphere.
        radius: Distance from the segment to the surface [m], ≥ 0.
    """

    start: FloatArray
    end: FloatArray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _readonly(as_vector("Capsule.start [m]", self.start, 3)))
        object.__setattr__(self, "end", _readonly(as_vector("Capsule.end [m]", self.end, 3)))
        object.__setattr__(self, "radius", as_non_negative("Capsule.radius [m]", self.radius))

    def placed(self, pose: FloatArray) -> Capsule:
        """This capsule moved by the rigid transform ``pose``, (4, 4) [m]."""
        return Capsule(_point(pose, self.start), _point(pose, self.end), self.radius)


@dataclass(frozen=True, eq=False)
class Sphere:
    """The points within ``radius`` of ``center``, in a link's frame.

    Attributes:
        center: The centre, (3,) [m].
        radius: The radius [m], ≥ 0.
    """

    center: FloatArray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "center", _readonly(as_vector("Sphere.center [m]", self.center, 3))
        )
        object.__setattr__(self, "radius", as_non_negative("Sphere.radius [m]", self.radius))

    def placed(self, pose: FloatArray) -> Sphere:
        """This sphere moved by the rigid transform ``pose``, (4, 4) [m]."""
        return Sphere(_point(pose, self.center), self.radius)


@dataclass(frozen=True, eq=False)
class Box:
    """A box centred at ``center`` with axes the columns of ``rotation``, in a link's frame.

    Attributes:
        center: The centre, (3,) [m].
        rotation: The box's axes in the link's frame, (3, 3), a rotation.
        half_extents: Half the box's size along each of its axes, (3,) [m], each > 0.
    """

    center: FloatArray
    rotation: FloatArray
    half_extents: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _readonly(as_vector("Box.center [m]", self.center, 3)))
        object.__setattr__(self, "rotation", _readonly(as_rotation("Box.rotation", self.rotation)))
        half = as_vector("Box.half_extents [m]", self.half_extents, 3)
        if not np.all(half > 0.0):
            raise InvalidInputError(
                f"Box.half_extents [m]: expected three positive numbers, got {half.tolist()}"
            )
        object.__setattr__(self, "half_extents", _readonly(half))

    @property
    def pose(self) -> FloatArray:
        """The box's pose in the link's frame, (4, 4) [m]."""
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = self.rotation, self.center
        return pose

    def placed(self, pose: FloatArray) -> Box:
        """This box moved by the rigid transform ``pose``, (4, 4) [m]."""
        moved = pose @ self.pose
        return Box(moved[:3, 3], moved[:3, :3], self.half_extents)


Shape = Capsule | Sphere | Box
"""A link's collision shape."""

_KIND_OF: dict[type, int] = {Capsule: CAPSULE, Sphere: SPHERE, Box: BOX}


def _point(pose: FloatArray, point: FloatArray) -> FloatArray:
    moved: FloatArray = pose[:3, :3] @ point + pose[:3, 3]
    return moved


def cylinder_capsule(radius: float, length: float) -> Capsule:
    """The capsule that bounds a cylinder along z centred on the origin (a URDF ``<cylinder>``).

    Same radius, its segment the cylinder's axis: it holds the cylinder and adds a
    hemisphere of ``radius`` beyond each flat end.

    Args:
        radius: The cylinder's radius [m].
        length: Its length along z [m].
    """
    half = as_non_negative("cylinder length [m]", length) / 2.0
    return Capsule(np.array([0.0, 0.0, -half]), np.array([0.0, 0.0, half]), radius)


@dataclass(frozen=True)
class WorldShapes:
    """Every shape of a :class:`CollisionModel` in the world frame, packed by type.

    Filled by :meth:`CollisionModel.place`; a shape's index is its index in its type's
    arrays (:attr:`CollisionModel.shape_pairs`). Radii and half extents are the model's
    own (read-only) arrays, as shapes do not change size.

    Attributes:
        capsule_ends: Each capsule's two segment ends, (c, 2, 3) [m].
        capsule_radii: Each capsule's radius, (c,) [m].
        sphere_centres: Each sphere's centre, (s, 3) [m].
        sphere_radii: Each sphere's radius, (s,) [m].
        box_centres: Each box's centre, (b, 3) [m].
        box_rotations: Each box's axes (columns), (b, 3, 3).
        box_half_extents: Each box's half size along its axes, (b, 3) [m].
    """

    capsule_ends: FloatArray
    capsule_radii: FloatArray
    sphere_centres: FloatArray
    sphere_radii: FloatArray
    box_centres: FloatArray
    box_rotations: FloatArray
    box_half_extents: FloatArray

    def joined(self, other: WorldShapes) -> WorldShapes:
        """These shapes followed by ``other``'s, per type, in new arrays.

        One layout for pairs across the two sets (a robot's shapes and a scene's
        obstacles): a shape of ``other`` is at its own index plus this set's count of its
        type.
        """
        return WorldShapes(
            *(
                np.concatenate([mine, theirs])
                for mine, theirs in zip(_fields(self), _fields(other), strict=True)
            )
        )


_Fields = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
"""A :class:`WorldShapes`' arrays in the order the pair kernels take them."""


def _fields(shapes: WorldShapes) -> _Fields:
    return (
        shapes.capsule_ends,
        shapes.capsule_radii,
        shapes.sphere_centres,
        shapes.sphere_radii,
        shapes.box_centres,
        shapes.box_rotations,
        shapes.box_half_extents,
    )


def measure_pairs(shapes: WorldShapes, pairs: IntArray) -> list[ShapeDistance]:
    """Each pair of placed shapes' signed distance, by the compiled pair kernel.

    Args:
        shapes: The shapes in the world, packed by type.
        pairs: One row ``(kind_a, index_a, kind_b, index_b)`` per pair, ``kind_a <=
            kind_b``, indices into ``shapes``' arrays of their kinds, (p, 4)
            (:attr:`CollisionModel.shape_pairs`).

    Raises:
        InvalidInputError: A pair of two boxes, which no kernel measures.
    """
    result = np.empty(RESULT_SIZE)
    found = []
    for kind_a, index_a, kind_b, index_b in pairs:
        if kind_a == BOX and kind_b == BOX:
            raise InvalidInputError(
                "no distance kernel for two boxes: give one of the links a capsule or a sphere"
            )
        kernels.pair_distance(kind_a, index_a, kind_b, index_b, *_fields(shapes), result)
        found.append(ShapeDistance.from_result(result))
    return found


@dataclass(frozen=True, eq=False, init=False)
class CollisionModel:
    """The shapes each link of a tree carries, and the pairs of links to check.

    Args:
        tree: The tree whose frames carry the shapes.
        shapes: Per link (frame name), its shapes in that frame; a link with none may be
            left out.
        pairs: The pairs of links to check (:func:`checked_pairs`), default
            :func:`automatic_pairs` of the links with shapes, ``adjacent`` deep, less those
            that overlap at the tree's neutral configuration (:func:`drop_overlapping`; a
            pair of two boxes, which no kernel measures, is not dropped for them).
        adjacent: How many steps between shape-carrying bodies links are still adjacent
            (never checked), ≥ 1 (:func:`automatic_pairs`).
        exclude: Filters of :func:`exclude_pairs`, applied to the pairs (given or not).

    Raises:
        InvalidInputError: A link that is not a frame of the tree, a pair naming a link
            unknown or without shapes, or a filter that matches no link; each named.

    Attributes:
        tree: The tree.
        links: The links with shapes, in the tree's frame order.
        shapes: The shapes of each of :attr:`links`.
        pairs: The pairs of links checked, each in the tree's frame order.
    """

    tree: KinematicTree
    shapes: Mapping[str, tuple[Shape, ...]]
    pairs: tuple[LinkPair, ...]
    links: tuple[str, ...]

    def __init__(
        self,
        tree: KinematicTree,
        shapes: Mapping[str, Sequence[Shape]],
        pairs: Iterable[Sequence[str]] | None = None,
        *,
        adjacent: int = 1,
        exclude: Iterable[str | Sequence[str]] = (),
    ) -> None:
        carried: dict[str, tuple[Shape, ...]] = {}
        for link, link_shapes in shapes.items():
            tree.frame_index(link)
            for shape in link_shapes:
                if not isinstance(shape, Capsule | Sphere | Box):
                    raise InvalidInputError(
                        f"{tree.name}: link {link!r}: expected a Capsule, Sphere or Box, got "
                        f"{type(shape).__name__}"
                    )
            if link_shapes:
                carried[link] = tuple(link_shapes)
        links = tuple(sorted(carried, key=tree.frame_index))
        listed = (
            automatic_pairs(tree, links, adjacent)
            if pairs is None
            else checked_pairs(tree, links, pairs)
        )
        chosen = exclude_pairs(tree, listed, exclude)
        object.__setattr__(self, "tree", tree)
        object.__setattr__(self, "shapes", {link: carried[link] for link in links})
        object.__setattr__(self, "links", links)
        if pairs is None:
            neutral = tree.neutral()
            chosen = drop_overlapping(
                chosen, lambda a, b, q: self.link_distance(a, b, q, measurable=True), neutral
            )
        object.__setattr__(self, "pairs", chosen)

    def with_pairs(self, pairs: Iterable[Sequence[str]]) -> CollisionModel:
        """A copy that checks ``pairs`` instead (as :func:`checked_pairs` reads them)."""
        return CollisionModel(self.tree, self.shapes, pairs)

    # -- packed by type, for the kernels -----------------------------------------------

    @cached_property
    def _packed(self) -> dict[int, list[tuple[int, Shape]]]:
        """Per kind, each shape with its frame index, links in frame order."""
        packed: dict[int, list[tuple[int, Shape]]] = {CAPSULE: [], SPHERE: [], BOX: []}
        for link in self.links:
            for shape in self.shapes[link]:
                packed[_KIND_OF[type(shape)]].append((self.tree.frame_index(link), shape))
        return packed

    def _frames(self, kind: int) -> IntArray:
        frames = np.array([frame for frame, _ in self._packed[kind]], dtype=np.int64)
        frames.setflags(write=False)
        return frames

    def _stacked(
        self, kind: int, values: Callable[[Any], object], shape: tuple[int, ...]
    ) -> FloatArray:
        return _readonly(
            np.array([values(s) for _, s in self._packed[kind]], dtype=np.float64).reshape(
                -1, *shape
            )
        )

    @cached_property
    def capsule_frames(self) -> IntArray:
        """The frame index of each capsule, (c,)."""
        return self._frames(CAPSULE)

    @cached_property
    def capsule_ends(self) -> FloatArray:
        """Each capsule's segment ends in its frame, (c, 2, 3) [m]."""
        return self._stacked(CAPSULE, lambda s: [s.start, s.end], (2, 3))

    @cached_property
    def capsule_radii(self) -> FloatArray:
        """Each capsule's radius, (c,) [m]."""
        return self._stacked(CAPSULE, lambda s: s.radius, ())

    @cached_property
    def sphere_frames(self) -> IntArray:
        """The frame index of each sphere, (s,)."""
        return self._frames(SPHERE)

    @cached_property
    def sphere_centres(self) -> FloatArray:
        """Each sphere's centre in its frame, (s, 3) [m]."""
        return self._stacked(SPHERE, lambda s: s.center, (3,))

    @cached_property
    def sphere_radii(self) -> FloatArray:
        """Each sphere's radius, (s,) [m]."""
        return self._stacked(SPHERE, lambda s: s.radius, ())

    @cached_property
    def box_frames(self) -> IntArray:
        """The frame index of each box, (b,)."""
        return self._frames(BOX)

    @cached_property
    def box_poses(self) -> FloatArray:
        """Each box's pose in its frame, (b, 4, 4) [m]."""
        return self._stacked(BOX, lambda s: s.pose, (4, 4))

    @cached_property
    def box_half_extents(self) -> FloatArray:
        """Each box's half size along its axes, (b, 3) [m]."""
        return self._stacked(BOX, lambda s: s.half_extents, (3,))

    @cached_property
    def packed_shapes(self) -> Mapping[str, tuple[tuple[int, int], ...]]:
        """Per link of :attr:`links`, each of its shapes' ``(kind, index)`` in the packing.

        The one place the packing order is decided: per kind, links in frame order, each
        link's shapes as listed; :attr:`capsule_frames` and the other packed arrays follow it.
        """
        where: dict[str, tuple[tuple[int, int], ...]] = {}
        counts = dict.fromkeys((CAPSULE, SPHERE, BOX), 0)
        for link in self.links:
            listed = []
            for shape in self.shapes[link]:
                kind = _KIND_OF[type(shape)]
                listed.append((kind, counts[kind]))
                counts[kind] += 1
            where[link] = tuple(listed)
        return where

    @cached_property
    def shape_pairs(self) -> IntArray:
        """The pairs of shapes to check, one row ``(kind_a, index_a, kind_b, index_b)``, (p, 4).

        Every shape of one link of :attr:`pairs` with every shape of the other; a kind is
        :data:`CAPSULE`, :data:`SPHERE` or :data:`BOX`, an index is into that kind's
        arrays (:attr:`packed_shapes`), and ``kind_a <= kind_b``.
        """
        where = self.packed_shapes
        rows = [
            (*min(a, b), *max(a, b))
            for first, second in self.pairs
            for a, b in itertools.product(where[first], where[second])
        ]
        packed = np.array(rows, dtype=np.int64).reshape(-1, 4)
        packed.setflags(write=False)
        return packed

    # -- in the world --------------------------------------------------------------------

    def world_buffers(self) -> WorldShapes:
        """Arrays for :meth:`place` to fill, allocated once."""
        return WorldShapes(
            capsule_ends=np.empty((len(self.capsule_frames), 2, 3)),
            capsule_radii=self.capsule_radii,
            sphere_centres=np.empty((len(self.sphere_frames), 3)),
            sphere_radii=self.sphere_radii,
            box_centres=np.empty((len(self.box_frames), 3)),
            box_rotations=np.empty((len(self.box_frames), 3, 3)),
            box_half_extents=self.box_half_extents,
        )

    def place(self, frame_poses: FloatArray, out: WorldShapes) -> None:
        """Fill ``out`` with every shape in the world, the tree's frames at ``frame_poses``.

        Args:
            frame_poses: The frames' world poses of
                :meth:`~pyclik.robot.tree.KinematicTree.forward_kinematics`, (m, 4, 4) [m].
            out: Buffers of :meth:`world_buffers`.
        """
        kernels.place_shapes(
            frame_poses,
            self.capsule_frames,
            self.capsule_ends,
            self.sphere_frames,
            self.sphere_centres,
            self.box_frames,
            self.box_poses,
            out.capsule_ends,
            out.sphere_centres,
            out.box_centres,
            out.box_rotations,
        )

    def world_shapes(self, q: object) -> WorldShapes:
        """Every shape in the world at ``q``, in new arrays.

        Args:
            q: A :class:`~pyclik.robot.configuration.Configuration` (of the tree, its frame
                poses are taken as they are), or a configuration vector, (n_q,).

        Raises:
            InvalidInputError: ``q`` is not a configuration of the tree.
        """
        out = self.world_buffers()
        if isinstance(q, Configuration) and q.tree is self.tree:
            self.place(q.frame_poses, out)
        else:
            vector = q.q if isinstance(q, Configuration) else q
            self.place(self.tree.forward_kinematics(vector)[1], out)
        return out

    def pair_distances(
        self, q: object, obstacles: WorldShapes | None = None, pairs: IntArray | None = None
    ) -> list[ShapeDistance]:
        """Each pair's signed distance at ``q``, the first shape's witness first.

        Args:
            q: A configuration, as :meth:`world_shapes` takes it.
            obstacles: Shapes fixed in the world (a scene's) measured against the robot's:
                the pairs index the robot's shapes followed by these
                (:meth:`WorldShapes.joined`); None: the robot's alone.
            pairs: The pairs, as :attr:`shape_pairs` lists them; default
                :attr:`shape_pairs`.

        Raises:
            InvalidInputError: ``q`` is not a configuration of the tree, or a pair of two
                boxes.
        """
        shapes = self.world_shapes(q)
        if obstacles is not None:
            shapes = shapes.joined(obstacles)
        return measure_pairs(shapes, self.shape_pairs if pairs is None else pairs)

    def link_shapes_at(self, q: object, link: str) -> tuple[Shape, ...]:
        """The shapes of ``link`` in the world at ``q``, as shape objects (not for a loop)."""
        pose = self.tree.frame_pose(q, link)
        return tuple(shape.placed(pose) for shape in self.shapes.get(link, ()))

    def link_distance(
        self, first: str, second: str, q: object, *, measurable: bool = False
    ) -> float:
        """The least signed distance between two links' shapes at ``q`` [m] (not for a loop).

        Each pair of their shapes by :func:`shape_distance`; negative, the deepest
        penetration.

        Args:
            first: A link with shapes.
            second: Another.
            q: The configuration, (n_q,).
            measurable: Skip the pairs of two boxes, which no kernel measures (+inf if no
                other pair is left), instead of refusing them.

        Raises:
            InvalidInputError: ``q`` is not a configuration of the tree, or two boxes
                without ``measurable``.
        """
        least = math.inf
        for a in self.link_shapes_at(q, first):
            for b in self.link_shapes_at(q, second):
                if measurable and isinstance(a, Box) and isinstance(b, Box):
                    continue
                least = min(least, shape_distance(a, b).distance)
        return least


def shape_distance(first: Shape, second: Shape) -> ShapeDistance:
    """The signed distance between two shapes in one frame (the world's), by its kernel.

    The pair is measured with the lower kind first (capsule, sphere, box), as
    :attr:`CollisionModel.shape_pairs` orders it; the witness points and the normal are
    then swapped back, so that ``witness_a`` lies on ``first`` and the normal points from
    ``first`` to ``second``.

    Raises:
        InvalidInputError: Two boxes: no kernel measures them (give one link a capsule).
    """
    swap = _KIND_OF[type(first)] > _KIND_OF[type(second)]
    a, b = (second, first) if swap else (first, second)
    found: ShapeDistance
    if isinstance(a, Capsule) and isinstance(b, Capsule):
        found = capsule_capsule_distance(a.start, a.end, a.radius, b.start, b.end, b.radius)
    elif isinstance(a, Capsule) and isinstance(b, Sphere):
        found = capsule_sphere_distance(a.start, a.end, a.radius, b.center, b.radius)
    elif isinstance(a, Capsule) and isinstance(b, Box):
        found = capsule_box_distance(a.start, a.end, a.radius, b.center, b.rotation, b.half_extents)
    elif isinstance(a, Sphere) and isinstance(b, Sphere):
        found = sphere_sphere_distance(a.center, a.radius, b.center, b.radius)
    elif isinstance(a, Sphere) and isinstance(b, Box):
        found = sphere_box_distance(a.center, a.radius, b.center, b.rotation, b.half_extents)
    else:
        raise InvalidInputError(
            "no distance kernel for two boxes: give one of the links a capsule or a sphere"
        )
    if not swap:
        return found
    return ShapeDistance(found.distance, found.witness_b, found.witness_a, -found.normal)


def _body_parents(tree: KinematicTree, links: Sequence[str]) -> dict[int, int | None]:
    """Per body carrying shapes, the nearest ancestor body carrying shapes (None: none).

    A body is a joint's index (-1 the root's); links joined by fixed joints share one.
    Bodies without shapes in between are skipped, as MoveIt's setup assistant does: the
    zero-length links of a spherical shoulder leave the upper arm adjacent to the torso.
    """
    bodies = {int(tree.frame_joints[tree.frame_index(link)]) for link in links}
    parents: dict[int, int | None] = {}
    for body in bodies:
        above = body
        parent: int | None = None
        while above != -1:
            above = int(tree.joint_parents[above])
            if above in bodies:
                parent = above
                break
        parents[body] = parent
    return parents


def automatic_pairs(
    tree: KinematicTree, links: Sequence[str], adjacent: int = 1
) -> tuple[LinkPair, ...]:
    """Every pair of ``links`` but adjacent ones: those to check by default.

    Two links are adjacent when they are on one body (joined by fixed joints), or when one
    body is reached from the other in at most ``adjacent`` steps to a parent, counting only
    bodies that carry shapes (:func:`_body_parents`).

    Args:
        tree: The tree.
        links: The links with shapes.
        adjacent: How many steps apart links are still adjacent, ≥ 1.

    Raises:
        InvalidInputError: ``adjacent`` is not a whole number ≥ 1, or a link is unknown.
    """
    if isinstance(adjacent, bool) or not isinstance(adjacent, int) or adjacent < 1:
        raise InvalidInputError(
            f"{tree.name}: adjacent: expected a whole number >= 1, got {adjacent!r}"
        )
    ordered = sorted(links, key=tree.frame_index)
    parents = _body_parents(tree, ordered)

    def ancestors(body: int) -> list[int]:
        chain: list[int] = []
        parent = parents[body]
        while len(chain) < adjacent and parent is not None:
            chain.append(parent)
            parent = parents[parent]
        return chain

    body_of = {link: int(tree.frame_joints[tree.frame_index(link)]) for link in ordered}
    pairs = []
    for first, second in itertools.combinations(ordered, 2):
        a, b = body_of[first], body_of[second]
        if a == b or a in ancestors(b) or b in ancestors(a):
            continue
        pairs.append((first, second))
    return tuple(pairs)


def exclude_pairs(
    tree: KinematicTree, pairs: Sequence[LinkPair], exclude: Iterable[str | Sequence[str]]
) -> tuple[LinkPair, ...]:
    """``pairs`` without those a filter matches.

    A filter is a link pattern (every pair with a matching link goes) or a pair of
    patterns (pairs whose links match them, in either order); patterns are shell-style
    (``*``, ``?``, ``[…]``, :mod:`fnmatch`) over the tree's frame names.

    Raises:
        InvalidInputError: A filter that is neither, or a pattern that matches no frame of
            the tree (a typo would otherwise filter nothing), named.
    """
    kept = list(pairs)
    for entry in exclude:
        patterns = (entry,) if isinstance(entry, str) else tuple(entry)
        if len(patterns) not in (1, 2) or not all(isinstance(p, str) for p in patterns):
            raise InvalidInputError(
                f"{tree.name}: an exclude filter is a link pattern or a pair of them, got {entry!r}"
            )
        for pattern in patterns:
            if not fnmatch.filter(tree.frame_names, pattern):
                raise InvalidInputError(f"{tree.name}: exclude pattern {pattern!r} matches no link")

        def matches(pair: LinkPair, patterns: tuple[str, ...] = patterns) -> bool:
            if len(patterns) == 1:
                return any(fnmatch.fnmatchcase(link, patterns[0]) for link in pair)
            first, second = patterns
            a, b = pair
            return (fnmatch.fnmatchcase(a, first) and fnmatch.fnmatchcase(b, second)) or (
                fnmatch.fnmatchcase(a, second) and fnmatch.fnmatchcase(b, first)
            )

        kept = [pair for pair in kept if not matches(pair)]
    return tuple(kept)


def checked_pairs(
    tree: KinematicTree, links: Sequence[str], pairs: Iterable[Sequence[str]]
) -> tuple[LinkPair, ...]:
    """An explicit list of pairs, each in the tree's frame order, duplicates dropped.

    Raises:
        InvalidInputError: An entry that is not two names, a link that is not a frame of
            the tree or carries no shape, or a link paired with itself; each named.
    """
    with_shapes = set(links)
    chosen: list[LinkPair] = []
    for entry in pairs:
        names = (entry,) if isinstance(entry, str) else tuple(entry)
        if len(names) != 2 or not all(isinstance(name, str) for name in names):
            raise InvalidInputError(f"{tree.name}: a pair is two link names, got {entry!r}")
        for name in names:
            if name not in with_shapes:
                problem = (
                    f"link {name!r} of a pair carries no collision shape"
                    if name in tree.frame_names
                    else f"unknown link {name!r} in a pair"
                )
                raise InvalidInputError(
                    f"{tree.name}: {problem} (links with shapes: {', '.join(links) or 'none'})"
                )
        if names[0] == names[1]:
            raise InvalidInputError(f"{tree.name}: link {names[0]!r} is paired with itself")
        pair = tuple(sorted(names, key=tree.frame_index))
        ordered: LinkPair = (pair[0], pair[1])
        if ordered not in chosen:
            chosen.append(ordered)
    return tuple(chosen)


def drop_overlapping(
    pairs: Sequence[LinkPair],
    distance: Callable[[str, str, FloatArray], float],
    q: FloatArray,
    clearance: float = 0.0,
) -> tuple[LinkPair, ...]:
    """``pairs`` without those closer than ``clearance`` at ``q``: overlapping by design.

    Links whose shapes meet at ``q`` (a neutral configuration) would hold the arm where it
    is, so they are not checked, as MoveIt's "default" collisions are disabled.

    Args:
        pairs: The pairs of links.
        distance: The least distance between two links' shapes at a configuration [m]
            (negative for a penetration), ``distance(link_a, link_b, q)``.
        q: The configuration, (n_q,).
        clearance: Pairs closer than this are dropped [m], ≥ 0.
    """
    least = as_non_negative("clearance [m]", clearance)
    return tuple(pair for pair in pairs if distance(pair[0], pair[1], q) > least)


def urdf_shapes(
    tree: KinematicTree, urdf: str | Path, cache: Path | None = None
) -> dict[str, tuple[Shape, ...]]:
    """The ``<collision>`` shapes of the tree's links in a URDF, each in its link's frame.

    ``<sphere>`` is a :class:`Sphere`, ``<box>`` a :class:`Box`, ``<cylinder>`` the
    capsule that bounds it (:func:`cylinder_capsule`), and ``<mesh>`` the capsule fitted
    to its vertices, scaled (:func:`pyclik.robot.meshes.mesh_capsule`, cached in
    ``cache``); each placed at its ``<origin>``. ``package://`` and relative files are
    found as for the chains' visuals (:mod:`pyclik.robot.urdf`). Links of the URDF that
    are not frames of the tree (above its root) are skipped.

    Args:
        tree: The tree read from the same URDF (:meth:`KinematicTree.from_urdf`).
        urdf: A URDF file, or a URDF document (a string starting with ``<``).
        cache: The fitted capsules' folder, default
            :func:`~pyclik.robot.meshes.capsule_cache_dir`.

    Raises:
        UrdfError: A malformed document, or a mesh missing or unreadable, naming the link
            and the file.
    """
    if isinstance(urdf, str) and urdf.lstrip().startswith("<"):
        source, text, folder = "<URDF string>", urdf, Path.cwd()
    else:
        source, text = str(urdf), read_text(Path(urdf), "URDF")
        folder = Path(urdf).resolve().parent
    robot = _parse(text, source)
    frames = set(tree.frame_names)
    shapes: dict[str, tuple[Shape, ...]] = {}
    for link in robot.links:
        if link.name not in frames:
            continue
        found = tuple(
            _collision_shape(collision, f"{source}: link {link.name!r}", folder, cache)
            for collision in link.collisions
            if collision.geometry is not None
        )
        if found:
            shapes[str(link.name)] = found
    return shapes


def _collision_shape(collision: Any, where: str, folder: Path, cache: Path | None) -> Shape:
    """One ``<collision>``'s shape in its link's frame; ``where`` names the URDF and link."""
    origin = np.eye(4) if collision.origin is None else np.asarray(collision.origin, float)
    geometry = collision.geometry
    try:
        shape = _primitive(geometry) if geometry.mesh is None else None
    except InvalidInputError as exc:  # a negative radius or a flat box, which yourdfpy takes
        raise UrdfError(f"{where}: <collision>: {exc}") from exc
    if shape is None:
        mesh = geometry.mesh
        path, exists = _mesh_file(str(mesh.filename), folder)
        if not exists:
            raise UrdfError(f"{where}: collision mesh {mesh.filename!r} not found")
        scale = np.ones(3) if mesh.scale is None else np.broadcast_to(mesh.scale, 3)
        try:
            start, end, radius = mesh_capsule(Path(path), np.asarray(scale, float), cache)
        except UrdfError as exc:
            raise UrdfError(f"{where}: {exc}") from exc
        shape = Capsule(start, end, radius)
    return shape.placed(origin)


def _primitive(geometry: Any) -> Shape:
    """A ``<sphere>``, ``<box>`` or ``<cylinder>`` (as its bounding capsule), at the origin."""
    if geometry.sphere is not None:
        return Sphere(np.zeros(3), geometry.sphere.radius)
    if geometry.box is not None:
        return Box(np.zeros(3), np.eye(3), np.asarray(geometry.box.size, float) / 2.0)
    return cylinder_capsule(geometry.cylinder.radius, geometry.cylinder.length)
