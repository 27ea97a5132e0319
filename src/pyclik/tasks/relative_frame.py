"""RelativeFrameTask: the pose of frame B seen from frame A, for two hands holding one object.

The error is :class:`~pyclik.tasks.frame.FrameTask`'s, of the relative pose ``T_AB = T_A⁻¹
T_B`` to its target, in A's axes: ``p_d − p_AB`` [m] and ``log(R_d R_ABᵀ)`` [rad]. The
Jacobian is the tree's relative Jacobian (``J v = [ṗ_AB; ω_AB]``, B's motion as an observer
on A sees it, in A's axes), in which only the joints on the path between the two frames
have columns: a joint that moves both frames moves neither relative to the other.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pyclik._jit import inline_jit
from pyclik._validation import as_array, as_choice
from pyclik.errors import InvalidInputError
from pyclik.robot import tree_kernels as kernels
from pyclik.robot.chain import check_rigid
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.tasks.base import Curvature, Task, register_task
from pyclik.tasks.frame import (
    ROW_COUNT,
    ROW_NAMES,
    copy_pose_rows,
    pose_error,
    pose_rows,
    write_pose_error,
)
from pyclik.typing import FloatArray, IntArray


class RelativeFrameTask(Task):
    """Hold (or drive) the pose of frame ``frame_b`` in frame ``frame_a`` at a target.

    Args:
        frame_a: The frame B is seen from.
        frame_b: The frame that is driven.
        target: The target pose of B in A, (4, 4) rigid [m]; default the identity until
            :meth:`set_target` (B on A).
        rows: ``"pose"`` (6 rows), ``"position"`` or ``"orientation"`` (3 each), in A's axes.
        gain: K_p [1/s], one value or one per row (position rows first).
        weight: w > 0 against the other tasks of its level.
        name: The task's name in messages, default ``frame_b in frame_a``.

    Raises:
        InvalidInputError: As :class:`~pyclik.tasks.frame.FrameTask`.
    """

    kind = "relative_frame"
    curvature = Curvature.RELATIVE_FRAME

    def __init__(
        self,
        frame_a: str,
        frame_b: str,
        target: object = None,
        *,
        rows: str = "pose",
        gain: object = 1.0,
        weight: float = 1.0,
        name: str | None = None,
    ) -> None:
        self.frame_a = frame_a
        self.frame_b = frame_b
        label = f"RelativeFrameTask({frame_a!r}, {frame_b!r}).rows"
        self.mode = ROW_NAMES[as_choice(label, rows, tuple(ROW_NAMES))]
        super().__init__(
            name or f"{frame_b} in {frame_a} {rows}", ROW_COUNT[self.mode], gain, weight
        )
        self.target: FloatArray = np.eye(4)
        if target is not None:
            self.set_target(target)

    def set_target(self, pose: object) -> None:
        """Set the target pose of B in A, (4, 4) [m].

        Raises:
            InvalidInputError: A pose that is not a rigid transform.
        """
        what = f"task {self.name!r}: target"
        target = as_array(what, pose, (4, 4))
        check_rigid(what, target)
        self.target = target

    def check(self, tree: KinematicTree) -> None:
        """Raise if the task cannot run on ``tree`` (:meth:`Task.check`)."""
        indices = [
            self.frame_index(tree, self.frame_a, "frame_a"),
            self.frame_index(tree, self.frame_b, "frame_b"),
        ]
        if tree.frame_joints[indices[0]] == tree.frame_joints[indices[1]]:
            raise InvalidInputError(
                f"task {self.name!r}: no joint connects frames {self.frame_a!r} and "
                f"{self.frame_b!r} (both move with the same body), so nothing can move one "
                "relative to the other"
            )

    def columns(self, tree: KinematicTree) -> IntArray:
        """The columns of ``v`` that can move the task (:meth:`Task.columns`)."""
        on_a = int(tree.frame_joints[tree.frame_index(self.frame_a)])
        on_b = int(tree.frame_joints[tree.frame_index(self.frame_b)])
        path = []
        # Parents come before their children: stepping the larger index meets the
        # common ancestor (as the relative Jacobian's kernel walks).
        while on_a != on_b:
            if on_a > on_b:
                path.append(on_a)
                on_a = int(tree.joint_parents[on_a])
            else:
                path.append(on_b)
                on_b = int(tree.joint_parents[on_b])
        return np.array(sorted(tree.joint_offset + j for j in path), dtype=np.int64)

    def error(self, configuration: Configuration) -> FloatArray:
        """The error e (:meth:`Task.error`)."""
        pose = configuration.relative_pose(self.frame_a, self.frame_b)
        return pose_error(self.target, pose, self.mode)

    def jacobian(self, configuration: Configuration) -> FloatArray:
        """The Jacobian J (:meth:`Task.jacobian`)."""
        return pose_rows(configuration.relative_jacobian(self.frame_a, self.frame_b), self.mode)

    def displacement(self, before: Configuration, after: Configuration) -> FloatArray:
        """B's motion in A from ``before`` to ``after`` (:meth:`Task.displacement`)."""
        return pose_error(
            after.relative_pose(self.frame_a, self.frame_b),
            before.relative_pose(self.frame_a, self.frame_b),
            self.mode,
        )

    def kernel_ints(self, tree: KinematicTree) -> tuple[int, ...]:
        """The integers ``fill`` reads (:meth:`Task.kernel_ints`)."""
        return (tree.frame_index(self.frame_a), tree.frame_index(self.frame_b), int(self.mode))

    def kernel_frames(self, tree: KinematicTree) -> tuple[int, ...]:
        """Frames A and B, which ``fill`` reads (:meth:`Task.kernel_frames`)."""
        return (tree.frame_index(self.frame_a), tree.frame_index(self.frame_b))

    def kernel_floats(self) -> FloatArray:
        """The floats ``fill`` reads: the target (:meth:`Task.kernel_floats`)."""
        return np.ravel(self.target)


@inline_jit
def fill(
    kinematics: Any, ints: IntArray, floats: FloatArray, jacobian: FloatArray, error: FloatArray
) -> None:
    """The task's rows of ``J`` and ``e`` (:mod:`pyclik.tasks.base`); ints: A, B, mode."""
    _, floating, parents, axes, frame_joints, _, _, joint_poses, frame_poses, scratch, pose = (
        kinematics
    )
    frame_a, frame_b = ints[0], ints[1]
    kernels.relative_pose(frame_a, frame_b, frame_poses, pose)
    kernels.relative_jacobian(
        frame_a, frame_b, floating, parents, axes, frame_joints, joint_poses, frame_poses, scratch
    )
    target = floats[:16].reshape((4, 4))
    copy_pose_rows(ints[2], scratch, jacobian)
    write_pose_error(ints[2], target, pose, error)


register_task(RelativeFrameTask.kind, __name__)
