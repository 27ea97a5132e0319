"""JointBox: today's position, velocity, acceleration and braking box, on a tree's joints.

The box of :mod:`pyclik.control.bounds` (Flacco, De Luca & Khatib 2015), computed from the
tree's position and velocity limits and an optional acceleration limit: the numpy
reference is :func:`~pyclik.control.bounds.velocity_box` and the compiled step calls
:func:`~pyclik.control.bounds.velocity_box_kernel`, the same functions the single-arm
controller uses. A floating base's six velocities are not bounded.
"""

from __future__ import annotations

import numpy as np

from pyclik.control._checks import as_positive_limits
from pyclik.control.bounds import velocity_box
from pyclik.errors import InvalidInputError
from pyclik.limits.base import Box, Limit
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray


class JointBox(Limit):
    """The tree's joint position and velocity limits, and an optional acceleration limit.

    Args:
        acceleration_limit: a_max [rad/s² or m/s²], one value or one per joint; None (the
            default) for none. With one, a step needs the last period's velocity.
        name: The limit's name in messages.
    """

    gives_box = True

    def __init__(self, acceleration_limit: object = None, *, name: str = "joint box") -> None:
        super().__init__(name)
        self.acceleration_limit = acceleration_limit

    def check(self, tree: KinematicTree) -> None:
        """Raise if the limit does not fit ``tree`` (:meth:`Limit.check`)."""
        if self.acceleration_limit is not None:
            self.accelerations(tree)

    def accelerations(self, tree: KinematicTree) -> FloatArray:
        """a_max per joint [rad/s² or m/s²], (n,), +inf without an acceleration limit.

        Raises:
            InvalidInputError: Not positive, or not one value or one per joint.
        """
        if self.acceleration_limit is None:
            return np.full(tree.joint_count, np.inf)
        try:
            return as_positive_limits(
                f"{self.name}: acceleration_limit", self.acceleration_limit, tree.joint_count
            )
        except InvalidInputError as exc:
            raise InvalidInputError(f"{exc} (tree {tree.name!r})") from None

    def box(
        self,
        configuration: Configuration,
        dt: float,
        previous_velocity: FloatArray,
        box_position: FloatArray,
    ) -> Box:
        """The box of the next period (:meth:`Limit.box`)."""
        tree = configuration.tree
        offset = tree.joint_offset
        lower, upper = velocity_box(
            box_position,
            tree.lower,
            tree.upper,
            tree.velocity_limits,
            dt,
            previous_velocity=previous_velocity[offset:],
            a_max=self.accelerations(tree),
        )
        base = np.full(offset, np.inf)
        return np.concatenate([-base, lower]), np.concatenate([base, upper])
