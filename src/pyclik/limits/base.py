"""What a limit is: a box on the joint velocity, or linear inequalities ``G v ≤ h``.

Limits are hard: every level of a stack is solved inside them. A limit gives either

- a box ``lower ≤ v ≤ upper`` [rad/s or m/s] (:meth:`Limit.box`), which SNS saturates
  against joint by joint and the QP takes as simple bounds; or
- rows ``G v ≤ h`` (:meth:`Limit.inequalities`): the support polygon's
  (:mod:`~pyclik.limits.support_polygon`), fixed ones (:mod:`~pyclik.limits.linear`). The QP
  takes them as they are; SNS holds the ones its solution would break as equalities of its
  first level, one at a time, and solves again (:func:`pyclik.stack.solvers.solve_sns`).

Both may depend on the configuration, the control period and the last velocity. A limit
that only holds from where the robot stands (the centre of mass inside its support
polygon) checks that start in :meth:`Limit.check_start`, before the first step.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray

Box = tuple[FloatArray, FloatArray]
"""``(lower, upper)`` bounds of ``v`` [rad/s or m/s], each (n_v,)."""

Inequalities = tuple[FloatArray, FloatArray]
"""``(G, h)`` of ``G v ≤ h``: (m, n_v) and (m,)."""


class Limit(ABC):
    """A hard limit on the joint velocity ``v`` of a tree.

    Args:
        name: The limit's name, used in messages and diagnostics.
    """

    gives_box: ClassVar[bool] = False
    """Whether :meth:`box` gives the box (else :meth:`inequalities` gives rows)."""

    def __init__(self, name: str) -> None:
        self.name = name

    @abstractmethod
    def check(self, tree: KinematicTree) -> None:
        """Raise if the limit cannot apply to ``tree``; the message names the limit.

        Raises:
            InvalidInputError: Sizes that do not fit the tree.
        """

    def box(
        self,
        configuration: Configuration,
        dt: float,
        previous_velocity: FloatArray,
        box_position: FloatArray,
    ) -> Box | None:
        """The box of ``v`` the limit allows over the next period, or None if it gives rows.

        Args:
            configuration: The measured state.
            dt: Control period [s].
            previous_velocity: ``v`` of the last period, (n_v,).
            box_position: The joint positions (n,) the position bounds are taken at (the
                commanded reference, where the robot lags behind it).
        """
        del configuration, dt, previous_velocity, box_position
        return None

    def inequalities(self, configuration: Configuration, dt: float) -> Inequalities | None:
        """``(G, h)`` of the rows ``G v ≤ h`` the limit imposes, or None if it gives a box."""
        del configuration, dt
        return None

    def check_start(self, configuration: Configuration) -> None:
        """Raise if the limit cannot hold from ``configuration``, the run's start.

        The default checks nothing: a box and fixed rows hold from anywhere.

        Raises:
            InvalidInputError: A start the limit already breaks; the message names it.
        """
        del configuration
