"""What a task is: an error and its Jacobian at a configuration, a gain, a weight; and the registry.

A task asks the joint velocity ``v`` (n_v,) for ``J v = feed_forward + K_p e``: its error
``e`` (k,) is what is left to do (target minus actual), its Jacobian ``J`` (k, n_v) maps
``v`` to the rate of change of the measured quantity, so that ``ė = −J v`` for a fixed
target and the feedback ``K_p e`` closes the loop (the CLIK law ``V_d + K_p (X_d − X)``). The
weight ``w`` weighs a task against the others of its priority level (SNS: rows scaled by
``sqrt(w / w_max)``, w_max the level's heaviest weight) or of the whole stack (the QP:
``w ‖J v − v_d‖²``).

Each task is two things, in its own file:

- a class, deriving from :class:`Task`, that checks itself against the tree when a stack is
  built, computes ``e`` and ``J`` in plain numpy from a
  :class:`~pyclik.robot.configuration.Configuration` (the reference the tests hold the
  kernels to), and packs what its kernel needs into integers and floats;
- a compiled ``fill(kinematics, ints, floats, jacobian, error)`` (an ``@inline_jit``
  function), which writes the task's rows of the stacked ``J`` and ``e`` from the step's one
  forward pass. ``kinematics`` is the tuple :data:`KINEMATICS_FIELDS` names; ``ints`` and
  ``floats`` are the task's own slices of the packed buffers (what :meth:`Task.kernel_ints`
  and :meth:`Task.kernel_floats` gave); ``jacobian`` (k, n_v) and ``error`` (k,) are its rows.

The file registers its kind (:func:`register_task`), which binds the class's
:attr:`Task.kind` to the module holding ``fill``: the compiled step dispatches on it
(:mod:`pyclik.stack.dispatch`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from enum import IntEnum
from typing import ClassVar

import numpy as np

from pyclik._registry import KernelRegistry
from pyclik._validation import as_gain_vector, as_positive
from pyclik.errors import InvalidInputError
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray, IntArray

KINEMATICS_FIELDS = (
    "q",
    "floating",
    "joint_parents",
    "joint_axes",
    "frame_joints",
    "body_masses",
    "body_coms",
    "joint_poses",
    "frame_poses",
    "scratch",
    "pose",
)
"""The tuple every ``fill`` kernel receives first, in this order: the configuration (n_q,),
whether the base floats, the tree's kernel arrays (:mod:`pyclik.robot.tree_kernels`), the
step's forward pass (joint and frame poses), a scratch Jacobian (6, n_v) and a scratch pose
(4, 4), both free for the task to overwrite."""


class Curvature(IntEnum):
    """Which displacement the compiled curvature compensation computes for a task's rows.

    The kernel twin of :meth:`Task.displacement` (:func:`pyclik.stack.kernels.curvature_remainder`
    switches on it): the frame-like kinds the step knows; any other task has none.
    """

    NONE = 0
    """A quantity linear in ``q`` (joints, posture), or a kind the kernel does not know."""
    FRAME = 1
    """A frame's pose rows; the task's first two integers are the frame and the rows mode."""
    RELATIVE_FRAME = 2
    """The pose rows of frame B in frame A; integers A, B and the rows mode."""
    COM = 3
    """The centre of mass."""


_REGISTRY = KernelRegistry("register_task")


def register_task(kind: str, module: str) -> None:
    """Bind task kind ``kind`` to the module whose ``fill`` kernel computes its rows.

    Called once by the file that defines the task (``register_task(MyTask.kind,
    __name__)``). Registering a kind again with the same module is a no-op.

    The ``fill`` kernel is inlined into the compiled step, which runs without numba's
    runtime: it writes into the arrays it is given and allocates none (``np.empty`` or a
    slice assignment in it fails to compile, numba naming the call).

    Raises:
        InvalidInputError: ``kind`` is not an identifier, or is registered to another module.
    """
    _REGISTRY.register(kind, module)


def registered_kinds() -> tuple[tuple[str, str], ...]:
    """Every registered ``(kind, module)``, in the order of registration."""
    return _REGISTRY.kinds()


class Task(ABC):
    """A task on a kinematic tree: an error, its Jacobian, a gain and a weight.

    Args:
        name: The task's name, used in messages and diagnostics.
        rows: k, the number of rows.
        gain: K_p [1/s], one value or one per row, >= 0.
        weight: w > 0 against the other tasks of its level (SNS) or stack (QP).

    Raises:
        InvalidInputError: A gain of the wrong size or negative, a weight that is not
            positive.
    """

    kind: ClassVar[str]
    """The registered kind whose kernel fills this task's rows (:func:`register_task`)."""

    curvature: ClassVar[Curvature] = Curvature.NONE
    """The compiled twin of :meth:`displacement`, for the compiled curvature compensation."""

    def __init__(self, name: str, rows: int, gain: object, weight: float) -> None:
        self.name = name
        self.gain: FloatArray = as_gain_vector(f"{name}: gain (K_p) [1/s]", gain, rows)
        self.weight = as_positive(f"{name}: weight", weight)
        self.feed_forward: FloatArray = np.zeros(rows)
        """The task velocity asked beside the feedback, (k,): a trajectory's twist."""

    @property
    def rows(self) -> int:
        """k, the number of rows of ``e`` and ``J``."""
        return int(self.gain.shape[0])

    @abstractmethod
    def check(self, tree: KinematicTree) -> None:
        """Raise if the task cannot run on ``tree``; the message names the task.

        Raises:
            InvalidInputError: An unknown frame or joint, or a quantity no joint moves.
        """

    @abstractmethod
    def columns(self, tree: KinematicTree) -> IntArray:
        """The columns of ``v`` that can move the task: at most this many rows can be met."""

    @abstractmethod
    def error(self, configuration: Configuration) -> FloatArray:
        """The error e (k,): the target minus the measured quantity, in the units of its rows."""

    @abstractmethod
    def jacobian(self, configuration: Configuration) -> FloatArray:
        """The Jacobian J (k, n_v): the rate of the measured quantity per unit ``v``."""

    def displacement(self, before: Configuration, after: Configuration) -> FloatArray | None:
        """How far the measured quantity moved from ``before`` to ``after``, (k,), or None.

        In the units of the rows, the finite motion whose first-order part is ``J Δv``: the
        stack's curvature compensation subtracts what is left beyond it
        (:meth:`pyclik.stack.Stack.curvature_remainder`). None (the default) for a task
        whose quantity is linear in ``q`` (joints, posture), which has no remainder.
        """
        del before, after
        return None

    @abstractmethod
    def kernel_ints(self, tree: KinematicTree) -> tuple[int, ...]:
        """The integers the task's ``fill`` kernel reads (frame or joint indices, a mode)."""

    @abstractmethod
    def kernel_floats(self) -> FloatArray:
        """The floats the task's ``fill`` kernel reads (its target), 1-D."""

    def kernel_frames(self, tree: KinematicTree) -> tuple[int, ...] | None:
        """The frames whose poses the task's ``fill`` reads from the step's pass, or None.

        The compiled step's forward pass computes only the frames its tasks and limits
        list (a humanoid's four of sixty); None, the default, is every frame, for a kernel
        that does not say.
        """
        del tree
        return None

    def update(self, time: float) -> bool:
        """Move the target to time ``time`` [s]; whether it moves with time at all.

        A task that follows a trajectory sets its target and feed-forward here; the others
        keep theirs and return False.
        """
        del time
        return False

    def frame_index(self, tree: KinematicTree, frame: str, what: str = "frame") -> int:
        """``tree``'s index of ``frame``, for :meth:`check` and :meth:`kernel_ints`.

        Raises:
            InvalidInputError: ``tree`` has no such frame; the message names the task and
                ``what`` the frame is to it.
        """
        try:
            return tree.frame_index(frame)
        except InvalidInputError as exc:
            raise InvalidInputError(f"task {self.name!r}: {what}: {exc}") from None

    def joint_index(self, tree: KinematicTree, joint: str) -> int:
        """``tree``'s index of ``joint`` (its rate is ``v[tree.joint_offset + index]``).

        Raises:
            InvalidInputError: ``tree`` has no such joint; the message names the task.
        """
        try:
            return tree.joint_index(joint)
        except InvalidInputError as exc:
            raise InvalidInputError(f"task {self.name!r}: joint: {exc}") from None


def joint_columns_of_frames(tree: KinematicTree, frames: tuple[int, ...]) -> IntArray:
    """The columns of ``v`` that move any of ``frames`` (indices): their joints and ancestors."""
    columns: set[int] = set()
    for frame in frames:
        joint = int(tree.frame_joints[frame])
        while joint >= 0:
            columns.add(tree.joint_offset + joint)
            joint = int(tree.joint_parents[joint])
        if tree.floating_base:
            columns.update(range(tree.joint_offset))
    return np.array(sorted(columns), dtype=np.int64)
