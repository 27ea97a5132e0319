"""PostureTask: every joint towards a posture, the usual regulariser of a redundant robot.

It is a :class:`~pyclik.tasks.joint.JointTask` over all of the tree's joints, and shares
its kernel (its kind is the joint task's): which joints it holds is only known once the
tree is, so it takes them when the stack is built.
"""

from __future__ import annotations

import numpy as np

from pyclik.robot.tree import KinematicTree
from pyclik.tasks.joint import JointTask


class PostureTask(JointTask):
    """Drive every joint of ``tree`` towards ``target``.

    Args:
        tree: The robot whose joints the task holds.
        target: The posture [rad or m], one value per joint (``q`` without a floating base's
            pose); default all 0.
        gain: K_p [1/s], one value or one per joint.
        weight: w > 0 against the other tasks of its level.
        name: The task's name in messages.

    Raises:
        InvalidInputError: As :class:`~pyclik.tasks.joint.JointTask`.
    """

    def __init__(
        self,
        tree: KinematicTree,
        target: object = None,
        *,
        gain: object = 1.0,
        weight: float = 1.0,
        name: str = "posture",
    ) -> None:
        super().__init__(tree.joint_names, None, gain=gain, weight=weight, name=name)
        self.set_target(np.zeros(tree.joint_count) if target is None else target)
