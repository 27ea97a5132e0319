"""Obstacles in the world: collision shapes held still or moved along a path of poses.

An :class:`Obstacle` is one :class:`~pyclik.robot.collision.Capsule`,
:class:`~pyclik.robot.collision.Sphere` or :class:`~pyclik.robot.collision.Box` in its own
frame, and a :class:`PosePath` that places that frame in the world over time: one pose
(a static obstacle) or waypoints of poses at times [s], between which the position moves on
the straight line and the rotation on the geodesic at constant rates (each piece a
:class:`~pyclik.trajectory.pose.PoseTrajectory`); before the first time and after the last
the obstacle holds still. A :class:`Scene` packs its obstacles by type into the arrays of
:class:`~pyclik.robot.collision.WorldShapes`, the layout of a robot's shapes in the world,
so that one set of distance kernels reads both; and it gives each obstacle's twist, whose
linear part moves a distance to the robot on its own.

The module sits in :mod:`pyclik.trajectory`: a moving obstacle's path is a trajectory of
poses, and the hard limits (:mod:`pyclik.limits`, a rank above) read a scene. Scene files
(docs/formats/scene.md) are read by :func:`pyclik.config.load_scene`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pyclik._validation import as_array, as_rotation
from pyclik.errors import InvalidInputError
from pyclik.robot.collision import BOX, CAPSULE, SPHERE, Box, Capsule, Shape, Sphere, WorldShapes
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import LinearTimeScaling
from pyclik.typing import FloatArray


def _pose(position: FloatArray, rotation: FloatArray) -> FloatArray:
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, position
    return pose


@dataclass(frozen=True, eq=False)
class PosePath:
    """An obstacle frame's world pose over time: still, or through waypoints at times.

    Args:
        times: When the frame is at each pose [s], (k,), k ≥ 1, increasing, ≥ 0.
        positions: The frame's origin at each time [m], (k, 3).
        rotations: Its axes at each time, (k, 3, 3), each projected onto SO(3).

    Raises:
        InvalidInputError: Shapes that disagree, a time below 0 or not after the one
            before it (named by its index), or a matrix that is not a rotation.
    """

    times: FloatArray
    positions: FloatArray
    rotations: FloatArray
    _pieces: tuple[PoseTrajectory, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        times = as_array("times [s]", self.times, (None,))
        if times.shape[0] == 0:
            raise InvalidInputError("times [s]: expected at least one pose, got none")
        positions = as_array("positions [m]", self.positions, (times.shape[0], 3))
        rotations = np.array(
            [
                as_rotation(f"rotations[{i}]", rotation)
                for i, rotation in enumerate(
                    as_array("rotations", self.rotations, (len(times), 3, 3))
                )
            ]
        )
        if times[0] < 0.0:
            raise InvalidInputError(f"times[0] [s]: expected a time >= 0, got {times[0]:g}")
        for index in range(1, len(times)):
            if not times[index] > times[index - 1]:
                raise InvalidInputError(
                    f"times[{index}] [s]: expected a time after the one before it "
                    f"({times[index - 1]:g} s), got {times[index]:g} s"
                )
        pieces = tuple(
            PoseTrajectory(
                LinePath(positions[k], positions[k + 1]),
                GeodesicRotation(rotations[k], rotations[k + 1]),
                LinearTimeScaling(float(times[k + 1] - times[k])),
            )
            for k in range(len(times) - 1)
        )
        for name, value in (("times", times), ("positions", positions), ("rotations", rotations)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_pieces", pieces)

    @classmethod
    def fixed(cls, pose: npt.ArrayLike) -> PosePath:
        """The path of a static obstacle: its frame at ``pose``, (4, 4) [m], at all times."""
        matrix = as_array("pose", pose, (4, 4))
        return cls(np.zeros(1), matrix[None, :3, 3], matrix[None, :3, :3])

    @property
    def moves(self) -> bool:
        """Whether the frame ever moves (more than one waypoint)."""
        return len(self._pieces) > 0

    def _piece(self, t: float) -> tuple[PoseTrajectory, float] | None:
        """The piece moving at ``t`` [s] and the time into it; None while held still."""
        if not math.isfinite(t):
            raise InvalidInputError(f"t [s]: expected a finite time, got {t}")
        times = self.times
        if not self._pieces or t < times[0] or t >= times[-1]:
            return None
        k = int(np.searchsorted(times, t, side="right")) - 1
        return self._pieces[k], t - float(times[k])

    def pose(self, t: float) -> FloatArray:
        """The frame's world pose at ``t`` [s], (4, 4) [m]; held outside the waypoints' times."""
        moving = self._piece(t)
        if moving is None:
            k = 0 if t < self.times[0] else -1
            return _pose(self.positions[k], self.rotations[k])
        sample = moving[0].sample(moving[1])
        return _pose(sample.position, sample.rotation)

    def twist(self, t: float) -> FloatArray:
        """The frame's twist at ``t`` [s]: ``[v (m/s), ω (rad/s)]`` in world axes, (6,).

        ``v`` is the frame origin's velocity; zero while the frame is held still.
        """
        moving = self._piece(t)
        if moving is None:
            return np.zeros(6)
        twist: FloatArray = moving[0].sample(moving[1]).twist
        return twist


@dataclass(frozen=True, eq=False)
class Obstacle:
    """One shape in the world, placed by its path.

    Attributes:
        name: The obstacle's name, for messages and the view.
        shape: The shape in the obstacle's own frame.
        path: Where that frame is over time.
    """

    name: str
    shape: Shape
    path: PosePath

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInputError(
                f"Obstacle.name: expected a non-empty string, got {self.name!r}"
            )
        if not isinstance(self.shape, Capsule | Sphere | Box):
            raise InvalidInputError(
                f"obstacle {self.name!r}: expected a Capsule, Sphere or Box, got "
                f"{type(self.shape).__name__}"
            )
        if not isinstance(self.path, PosePath):
            raise InvalidInputError(
                f"obstacle {self.name!r}: expected a PosePath, got {type(self.path).__name__}"
            )

    def shape_at(self, t: float) -> Shape:
        """The shape in the world at ``t`` [s] (a new shape object; not for a loop)."""
        return self.shape.placed(self.path.pose(t))


_KINDS: dict[type, int] = {Capsule: CAPSULE, Sphere: SPHERE, Box: BOX}


@dataclass(frozen=True, eq=False, init=False)
class Scene:
    """The obstacles of a world, packed by type as a robot's shapes are.

    Within each type the obstacles keep their order: :attr:`capsule_obstacles` (and the
    sphere's and box's) give each packed index's obstacle in :attr:`obstacles`.

    Args:
        obstacles: The obstacles, their names unique.

    Raises:
        InvalidInputError: An entry that is not an :class:`Obstacle`, or a name given twice.

    Attributes:
        obstacles: The obstacles, in the order given.
        capsule_obstacles: Per packed capsule of :meth:`world_shapes`, its obstacle's index.
        sphere_obstacles: Per packed sphere, its obstacle's index.
        box_obstacles: Per packed box, its obstacle's index.
    """

    obstacles: tuple[Obstacle, ...]
    capsule_obstacles: tuple[int, ...]
    sphere_obstacles: tuple[int, ...]
    box_obstacles: tuple[int, ...]

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        listed = tuple(obstacles)
        seen: set[str] = set()
        for obstacle in listed:
            if not isinstance(obstacle, Obstacle):
                raise InvalidInputError(
                    f"Scene: expected Obstacle entries, got {type(obstacle).__name__}"
                )
            if obstacle.name in seen:
                raise InvalidInputError(f"Scene: obstacle name {obstacle.name!r} given twice")
            seen.add(obstacle.name)
        object.__setattr__(self, "obstacles", listed)
        for kind, name in ((CAPSULE, "capsule"), (SPHERE, "sphere"), (BOX, "box")):
            indices = tuple(i for i, o in enumerate(listed) if _KINDS[type(o.shape)] == kind)
            object.__setattr__(self, f"{name}_obstacles", indices)

    def world_shapes(self, t: float) -> WorldShapes:
        """Every obstacle in the world at ``t`` [s], packed by type in new arrays.

        The layout of :meth:`~pyclik.robot.collision.CollisionModel.place`'s: capsule
        ends (c, 2, 3) [m] and radii, sphere centres (s, 3) [m] and radii, box centres
        (b, 3) [m], axes (b, 3, 3) and half extents (b, 3) [m].
        """
        shapes = [obstacle.shape for obstacle in self.obstacles]
        capsules = [shape for shape in shapes if isinstance(shape, Capsule)]
        spheres = [shape for shape in shapes if isinstance(shape, Sphere)]
        boxes = [shape for shape in shapes if isinstance(shape, Box)]
        out = WorldShapes(
            capsule_ends=np.empty((len(capsules), 2, 3)),
            capsule_radii=np.array([c.radius for c in capsules], dtype=np.float64),
            sphere_centres=np.empty((len(spheres), 3)),
            sphere_radii=np.array([s.radius for s in spheres], dtype=np.float64),
            box_centres=np.empty((len(boxes), 3)),
            box_rotations=np.empty((len(boxes), 3, 3)),
            box_half_extents=np.array([b.half_extents for b in boxes]).reshape(-1, 3),
        )
        self.place(t, out)
        return out

    def place(self, t: float, out: WorldShapes) -> None:
        """Write every obstacle's place in the world at ``t`` [s] into ``out``, in place.

        The capsule ends, sphere centres, box centres and axes of :meth:`world_shapes`'
        layout; ``out``'s radii and half extents are left as they are (shapes do not
        change size). One pose per obstacle, no shape objects: for a loop at every step.

        Raises:
            InvalidInputError: A time that is not finite.
        """
        obstacles = self.obstacles
        for row, index in enumerate(self.capsule_obstacles):
            capsule = obstacles[index].shape
            assert isinstance(capsule, Capsule)  # packed by type in __init__
            pose = obstacles[index].path.pose(t)
            out.capsule_ends[row, 0] = pose[:3, :3] @ capsule.start + pose[:3, 3]
            out.capsule_ends[row, 1] = pose[:3, :3] @ capsule.end + pose[:3, 3]
        for row, index in enumerate(self.sphere_obstacles):
            sphere = obstacles[index].shape
            assert isinstance(sphere, Sphere)
            pose = obstacles[index].path.pose(t)
            out.sphere_centres[row] = pose[:3, :3] @ sphere.center + pose[:3, 3]
        for row, index in enumerate(self.box_obstacles):
            box = obstacles[index].shape
            assert isinstance(box, Box)
            pose = obstacles[index].path.pose(t)
            out.box_centres[row] = pose[:3, :3] @ box.center + pose[:3, 3]
            out.box_rotations[row] = pose[:3, :3] @ box.rotation

    def twists(self, t: float) -> FloatArray:
        """Each obstacle's frame twist at ``t`` [s], in :attr:`obstacles` order, (o, 6).

        ``[v (m/s), ω (rad/s)]`` in world axes, ``v`` the velocity of the obstacle frame's
        origin: a point ``p`` of the obstacle moves at ``v + ω × (p − origin)``.
        """
        return np.array([o.path.twist(t) for o in self.obstacles], dtype=np.float64).reshape(-1, 6)
