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

A limit that gives rows runs in the compiled step as a task does (:mod:`pyclik.tasks.base`):
its class gives a fixed row count (:attr:`Limit.rows`) and packs what its kernel needs
(:meth:`Limit.kernel_ints`, :meth:`Limit.kernel_floats`); its file holds a compiled
``fill_rows(kinematics, ints, floats, dt, matrix, bound)`` (an ``@inline_jit`` function)
that writes its rows of ``G`` (m, n_v) and ``h`` (m,) from the step's one forward pass
(``kinematics`` as a task's ``fill`` takes it, :data:`~pyclik.tasks.base.KINEMATICS_FIELDS`;
``dt`` the control period [s]) and registers its kind (:func:`register_limit`).

Rows that keep a function of the state from going negative, ``s(q) ≥ 0`` (the polygon's
clearances; a distance), hold only to first order over a period: such a limit gives
``s`` as well (:meth:`Limit.end_slack`, and in its file a compiled ``end_slack(kinematics,
ints, floats, slack)`` at a pass of the period's end), and the stack holds it there
(:mod:`pyclik.stack.hold`).

A limit whose rows follow the world's time (obstacles that move: the
:class:`~pyclik.limits.collision.CollisionLimit`'s) moves there in :meth:`Limit.update`, which
the stack calls with the step's time and period before it asks for rows, and rewrites its
kernel floats in place (:attr:`Limit.moves_with_time`), as a task's target moves with its
trajectory.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from pyclik._registry import KernelRegistry
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray

Box = tuple[FloatArray, FloatArray]
"""``(lower, upper)`` bounds of ``v`` [rad/s or m/s], each (n_v,)."""

Inequalities = tuple[FloatArray, FloatArray]
"""``(G, h)`` of ``G v ≤ h``: (m, n_v) and (m,)."""


_REGISTRY = KernelRegistry("register_limit")


def register_limit(kind: str, module: str) -> None:
    """Bind limit kind ``kind`` to the module whose ``fill_rows`` kernel computes its rows.

    Called once by the file that defines the limit (``register_limit(MyLimit.kind,
    __name__)``). Registering a kind again with the same module is a no-op.

    The ``fill_rows`` kernel is inlined into the compiled step, which runs without numba's
    runtime: it writes into the arrays it is given and allocates none (``np.empty`` or a
    slice assignment in it fails to compile, numba naming the call).

    Raises:
        InvalidInputError: ``kind`` is not an identifier, or is registered to another module.
    """
    _REGISTRY.register(kind, module)


def registered_limit_kinds() -> tuple[tuple[str, str], ...]:
    """Every registered limit ``(kind, module)``, in the order of registration."""
    return _REGISTRY.kinds()


class Limit(ABC):
    """A hard limit on the joint velocity ``v`` of a tree.

    Args:
        name: The limit's name, used in messages and diagnostics.
    """

    gives_box: ClassVar[bool] = False
    """Whether :meth:`box` gives the box (else :meth:`inequalities` gives rows)."""

    kind: ClassVar[str | None] = None
    """The registered kind whose ``fill_rows`` kernel computes the limit's rows
    (:func:`register_limit`); None for a box, or rows the compiled step has no kernel of."""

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

    @property
    def rows(self) -> int:
        """m, the rows of ``G v ≤ h`` the limit gives at every step; 0 for a box."""
        return 0

    def kernel_ints(self, tree: KinematicTree) -> tuple[int, ...]:
        """The integers the limit's ``fill_rows`` kernel reads (frame indices, a mode)."""
        del tree
        return ()

    def kernel_floats(self) -> FloatArray:
        """The floats the limit's ``fill_rows`` kernel reads, 1-D."""
        return np.zeros(0)

    def kernel_frames(self, tree: KinematicTree) -> tuple[int, ...] | None:
        """The frames whose poses ``fill_rows`` reads from the step's pass, or None.

        As :meth:`pyclik.tasks.base.Task.kernel_frames`: None, the default, is every frame.
        """
        del tree
        return None

    @property
    def moves_with_time(self) -> bool:
        """Whether :meth:`update` moves the limit: its kernel floats change with time."""
        return False

    def update(self, time: float, dt: float) -> None:
        """Move the limit to a step at ``time`` [s] of period ``dt`` [s]; the default stays.

        Called by :meth:`pyclik.stack.Stack.solve` and
        :meth:`~pyclik.stack.compiled.CompiledStack.step` when they are given a time.
        """
        del time, dt

    @property
    def keeps_state(self) -> bool:
        """Whether the rows keep a function of the state: :meth:`end_slack` gives it."""
        return type(self).end_slack is not Limit.end_slack

    def end_slack(self, configuration: Configuration) -> FloatArray | None:
        """Each row's slack ``s_i(q)`` at ``configuration``, (m,), or None for rows on v alone.

        For a limit whose rows keep a function of the state from going negative, ``s(q) ≥
        0``, their ``G = −∂s/∂q`` per unit of v: the stack holds it at the period's end as
        well, past the rows' first order (:mod:`pyclik.stack.hold`). Its kernel twin is the
        ``end_slack`` of the limit's kind, in the same file as its ``fill_rows``. None, the
        default: rows on v alone, which the solve holds exactly.
        """
        del configuration
        return None

    def check_start(self, configuration: Configuration) -> None:
        """Raise if the limit cannot hold from ``configuration``, the run's start.

        The default checks nothing: a box and fixed rows hold from anywhere.

        Raises:
            InvalidInputError: A start the limit already breaks; the message names it.
        """
        del configuration
