"""JointTask: chosen joints at target positions.

The error is ``q_d − q`` [rad or m] of each chosen joint and the Jacobian its unit row:
``J v`` is the joint's rate. :class:`~pyclik.tasks.posture.PostureTask` is this task over
every joint.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pyclik._jit import inline_jit
from pyclik._validation import as_vector
from pyclik.errors import InvalidInputError
from pyclik.robot import tree_kernels as kernels
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.tasks.base import Task, register_task
from pyclik.typing import FloatArray, IntArray


class JointTask(Task):
    """Drive the joints ``joints`` to ``target``.

    Args:
        joints: Joint names, at least one, none twice.
        target: Their target positions [rad or m], one per joint; default 0 until
            :meth:`set_target`.
        gain: K_p [1/s], one value or one per joint.
        weight: w > 0 against the other tasks of its level.
        name: The task's name in messages, default ``joints <names>``.

    Raises:
        InvalidInputError: No joint or a joint twice, a target of the wrong size, gains of
            the wrong size or sign, a weight that is not positive.
    """

    kind = "joint"

    def __init__(
        self,
        joints: Sequence[str],
        target: object = None,
        *,
        gain: object = 1.0,
        weight: float = 1.0,
        name: str | None = None,
    ) -> None:
        names = tuple(joints)
        label = name or f"joints {', '.join(names)}"
        if not names or len(set(names)) != len(names):
            raise InvalidInputError(
                f"task {label!r}: expected at least one joint and none twice, got {list(names)}"
            )
        self.joints = names
        super().__init__(label, len(names), gain, weight)
        self.target: FloatArray = np.zeros(len(names))
        if target is not None:
            self.set_target(target)

    def set_target(self, positions: object) -> None:
        """Set the joints' target positions [rad or m], one per joint."""
        self.target = as_vector(f"task {self.name!r}: target", positions, self.rows)

    def check(self, tree: KinematicTree) -> None:
        """Raise if the task cannot run on ``tree`` (:meth:`Task.check`)."""
        for joint in self.joints:
            self.joint_index(tree, joint)

    def columns(self, tree: KinematicTree) -> IntArray:
        """The columns of ``v`` that can move the task (:meth:`Task.columns`)."""
        return np.array(
            [tree.joint_offset + tree.joint_index(joint) for joint in self.joints], dtype=np.int64
        )

    def error(self, configuration: Configuration) -> FloatArray:
        """The error e (:meth:`Task.error`)."""
        tree = configuration.tree
        indices = [tree.joint_index(joint) for joint in self.joints]
        result: FloatArray = self.target - configuration.joint_positions[indices]
        return result

    def jacobian(self, configuration: Configuration) -> FloatArray:
        """The Jacobian J (:meth:`Task.jacobian`)."""
        tree = configuration.tree
        jacobian = np.zeros((self.rows, tree.n_v))
        jacobian[np.arange(self.rows), self.columns(tree)] = 1.0
        return jacobian

    def kernel_ints(self, tree: KinematicTree) -> tuple[int, ...]:
        """The integers ``fill`` reads (:meth:`Task.kernel_ints`)."""
        return tuple(tree.joint_index(joint) for joint in self.joints)

    def kernel_frames(self, tree: KinematicTree) -> tuple[int, ...]:
        """No frame: ``fill`` reads q (:meth:`Task.kernel_frames`)."""
        return ()

    def kernel_floats(self) -> FloatArray:
        """The floats ``fill`` reads: the target (:meth:`Task.kernel_floats`)."""
        return self.target.copy()


@inline_jit
def fill(
    kinematics: Any, ints: IntArray, floats: FloatArray, jacobian: FloatArray, error: FloatArray
) -> None:
    """The task's rows of ``J`` and ``e`` (:mod:`pyclik.tasks.base`); ints: the joints."""
    q, floating = kinematics[0], kinematics[1]
    offset_q = kernels.BASE_CONFIGURATION if floating else 0
    offset_v = kernels.BASE_VELOCITY if floating else 0
    for r in range(jacobian.shape[0]):
        joint = ints[r]
        error[r] = floats[r] - q[offset_q + joint]
        for c in range(jacobian.shape[1]):
            jacobian[r, c] = 0.0
        jacobian[r, offset_v + joint] = 1.0


register_task(JointTask.kind, __name__)
