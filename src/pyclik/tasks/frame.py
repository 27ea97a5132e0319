"""FrameTask: the pose, position or orientation of one frame, fixed or along a trajectory.

The error is today's CLIK error (:mod:`pyclik.control.controller`): ``p_d − p`` [m] for the
position rows and the log map ``log(R_d Rᵀ)`` [rad] for the orientation rows, both in the
world frame; the Jacobian is the frame's (``J v = [ṗ; ω]``, linear rows first). Following a
:class:`~pyclik.trajectory.pose.PoseTrajectory`, the target is its pose at the step's time
and the feed-forward its twist ``V_d = [ṗ_d; ω_d]``, so that a stack of one pose task is
eq. (6)–(7)'s ``V_d + K_p (X_d − X)``.

The paper's ZYX Euler-angle difference can replace the log map as the orientation error
(``orientation_feedback="euler"``, the single arm's comparison mode, ill-defined at gimbal
lock): the numpy step only, the compiled one refuses it.

Over one period at ``v`` the frame moves by ``[p' − p; log(R' Rᵀ)]``, the
:func:`pose_error` of its new pose from its old, which is ``J v dt`` only to first order:
:meth:`FrameTask.displacement` gives it to the stack's curvature compensation
(:meth:`pyclik.stack.Stack.curvature_remainder`).
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any

import numpy as np

from pyclik._jit import inline_jit
from pyclik._validation import as_array, as_choice
from pyclik.errors import InvalidInputError
from pyclik.geometry.rotation_kernels import so3_log_of_product
from pyclik.geometry.rotations import euler_zyx, rotation_error, wrap_angle
from pyclik.robot import tree_kernels as kernels
from pyclik.robot.chain import check_rigid
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.tasks.base import Curvature, Task, joint_columns_of_frames, register_task
from pyclik.trajectory.pose import PoseTrajectory, TrajectorySample
from pyclik.typing import FloatArray, IntArray


class FrameRows(IntEnum):
    """Which rows of a frame's 6-D pose a task takes (the kernel's mode integer)."""

    POSE = 0
    """All six: position [m] then orientation [rad]."""
    POSITION = 1
    """The three position rows [m]."""
    ORIENTATION = 2
    """The three orientation rows [rad]."""


ROW_NAMES = {
    "pose": FrameRows.POSE,
    "position": FrameRows.POSITION,
    "orientation": FrameRows.ORIENTATION,
}
"""The ``rows`` argument's names."""

FIRST_ROW = {FrameRows.POSE: 0, FrameRows.POSITION: 0, FrameRows.ORIENTATION: 3}
"""The first row of the 6-D pose each mode takes."""

ROW_COUNT = {FrameRows.POSE: 6, FrameRows.POSITION: 3, FrameRows.ORIENTATION: 3}
"""The number of rows each mode takes."""

ORIENTATION_FEEDBACKS = ("log", "euler")
"""The orientation errors a frame task can feed back: the log map, the paper's Euler angles."""


class FrameTask(Task):
    """Drive frame ``frame`` to a target pose (all of it, its position or its orientation).

    Args:
        frame: The frame's name in the tree.
        target: A fixed target pose in the world, (4, 4) rigid [m]; or a
            :class:`~pyclik.trajectory.pose.PoseTrajectory` to follow, whose twist is then
            the feed-forward. Default: the identity until :meth:`set_target`.
        rows: ``"pose"`` (6 rows), ``"position"`` or ``"orientation"`` (3 each).
        gain: K_p [1/s], one value or one per row (position rows first).
        weight: w > 0 against the other tasks of its level.
        name: The task's name in messages, default ``frame`` and ``rows``.
        orientation_feedback: ``"log"`` (default): ``log(R_d Rᵀ)``; ``"euler"``: the
            paper's ZYX Euler-angle difference wrapped to (−π, π], for comparison only
            (numpy step only).

    Raises:
        InvalidInputError: An unknown ``rows`` or feedback, a target that is not a rigid
            transform or a trajectory, gains of the wrong size or sign, a weight that is
            not positive.
    """

    kind = "frame"
    curvature = Curvature.FRAME

    def __init__(
        self,
        frame: str,
        target: object = None,
        *,
        rows: str = "pose",
        gain: object = 1.0,
        weight: float = 1.0,
        name: str | None = None,
        orientation_feedback: str = "log",
    ) -> None:
        self.frame = frame
        self.mode = ROW_NAMES[as_choice(f"FrameTask({frame!r}).rows", rows, tuple(ROW_NAMES))]
        self.euler_feedback = (
            as_choice(
                f"FrameTask({frame!r}).orientation_feedback",
                orientation_feedback,
                ORIENTATION_FEEDBACKS,
            )
            == "euler"
        )
        super().__init__(name or f"{frame} {rows}", ROW_COUNT[self.mode], gain, weight)
        self.trajectory: PoseTrajectory | None = None
        self.target: FloatArray = np.eye(4)
        self.target_euler: FloatArray = np.zeros(3)
        """The target's ZYX Euler angles [rad], what the Euler feedback compares."""
        if isinstance(target, PoseTrajectory):
            self.trajectory = target
            self.update(0.0)
        elif target is not None:
            self.set_target(target)

    def set_target(self, pose: object, twist: object = None) -> None:
        """Set a fixed target pose (4, 4) [m] and the feed-forward twist (6,) [m/s, rad/s].

        Raises:
            InvalidInputError: A pose that is not rigid, a twist that is not 6 finite values.
        """
        what = f"task {self.name!r}: target"
        target = as_array(what, pose, (4, 4))
        check_rigid(what, target)
        self.target = target
        if self.euler_feedback:
            self.target_euler = euler_zyx(target[:3, :3])
        full = np.zeros(6) if twist is None else as_array(f"{what} twist", twist, (6,))
        self.feed_forward = pose_rows(full, self.mode).copy()

    def follow(self, sample: TrajectorySample) -> None:
        """Take a trajectory sample's pose and twist as target and feed-forward.

        The sample checked its own arrays when it was made, so this is the per-step path
        of a loop that samples the trajectory itself (the single-arm controller).
        """
        pose = np.eye(4)
        pose[:3, :3] = sample.rotation
        pose[:3, 3] = sample.position
        self.target = pose
        self.target_euler = sample.euler
        self.feed_forward = pose_rows(sample.twist, self.mode).copy()

    def update(self, time: float) -> bool:
        """Take the trajectory's pose and twist at ``time`` [s], if the task follows one."""
        if self.trajectory is None:
            return False
        self.follow(self.trajectory.sample(time))
        return True

    def check(self, tree: KinematicTree) -> None:
        """Raise if the task cannot run on ``tree`` (:meth:`Task.check`)."""
        what = "the frame of its trajectory" if self.trajectory is not None else "frame"
        self.frame_index(tree, self.frame, what)

    def columns(self, tree: KinematicTree) -> IntArray:
        """The columns of ``v`` that can move the task (:meth:`Task.columns`)."""
        return joint_columns_of_frames(tree, (tree.frame_index(self.frame),))

    def error(self, configuration: Configuration) -> FloatArray:
        """The error e (:meth:`Task.error`)."""
        pose = configuration.frame_pose(self.frame)
        error = pose_error(self.target, pose, self.mode)
        if self.euler_feedback and self.mode is not FrameRows.POSITION:
            error[-3:] = wrap_angle(self.target_euler - euler_zyx(pose[:3, :3]))
        return error

    def jacobian(self, configuration: Configuration) -> FloatArray:
        """The Jacobian J (:meth:`Task.jacobian`)."""
        return pose_rows(configuration.frame_jacobian(self.frame), self.mode)

    def displacement(self, before: Configuration, after: Configuration) -> FloatArray:
        """The frame's motion from ``before`` to ``after`` (:meth:`Task.displacement`)."""
        # [p' − p; log(R' Rᵀ)]: the error of the new pose from the old.
        return pose_error(after.frame_pose(self.frame), before.frame_pose(self.frame), self.mode)

    def kernel_ints(self, tree: KinematicTree) -> tuple[int, ...]:
        """The integers ``fill`` reads (:meth:`Task.kernel_ints`).

        Raises:
            InvalidInputError: The task feeds back Euler angles, which no kernel computes.
        """
        if self.euler_feedback:
            raise InvalidInputError(
                f"task {self.name!r}: orientation_feedback 'euler' is for the numpy step "
                "(Stack.solve) only; the compiled step feeds back 'log'"
            )
        return (tree.frame_index(self.frame), int(self.mode))

    def kernel_frames(self, tree: KinematicTree) -> tuple[int, ...]:
        """The frame ``fill`` reads (:meth:`Task.kernel_frames`)."""
        return (tree.frame_index(self.frame),)

    def kernel_floats(self) -> FloatArray:
        """The floats ``fill`` reads: the target (:meth:`Task.kernel_floats`)."""
        return np.ravel(self.target)


def pose_error(target: FloatArray, pose: FloatArray, mode: FrameRows) -> FloatArray:
    """``[p_d − p; log(R_d Rᵀ)]`` [m, rad] of two poses (4, 4), the rows ``mode`` takes."""
    error = np.empty(ROW_COUNT[mode])
    if mode is not FrameRows.ORIENTATION:
        error[:3] = target[:3, 3] - pose[:3, 3]
    if mode is not FrameRows.POSITION:
        error[-3:] = rotation_error(target[:3, :3], pose[:3, :3])
    return error


def pose_rows(values: FloatArray, mode: FrameRows) -> FloatArray:
    """The rows of a 6-row ``values`` (a pose error or Jacobian) that ``mode`` takes."""
    first = FIRST_ROW[mode]
    return values[first : first + ROW_COUNT[mode]]


@inline_jit
def copy_pose_rows(mode: int, full_jacobian: FloatArray, jacobian: FloatArray) -> None:
    """The rows ``mode`` takes of a pose's Jacobian (6, n_v): :func:`pose_rows` compiled."""
    first = 3 if mode == FrameRows.ORIENTATION else 0
    for r in range(jacobian.shape[0]):
        for c in range(jacobian.shape[1]):
            jacobian[r, c] = full_jacobian[first + r, c]


@inline_jit
def write_pose_error(mode: int, target: FloatArray, pose: FloatArray, error: FloatArray) -> None:
    """The rows ``mode`` takes of a pose's error to ``target``: :func:`pose_error` compiled.

    Shared by every task whose rows are a pose's.
    """
    if mode != FrameRows.ORIENTATION:
        for a in range(3):
            error[a] = target[a, 3] - pose[a, 3]
    if mode != FrameRows.POSITION:
        so3_log_of_product(target[:3, :3], pose[:3, :3], error[error.shape[0] - 3 :])


@inline_jit
def fill(
    kinematics: Any, ints: IntArray, floats: FloatArray, jacobian: FloatArray, error: FloatArray
) -> None:
    """The task's rows of ``J`` and ``e`` (:mod:`pyclik.tasks.base`); ints: frame, mode."""
    _, floating, parents, axes, frame_joints, _, _, joint_poses, frame_poses, scratch, _ = (
        kinematics
    )
    frame, mode = ints[0], ints[1]
    if mode == FrameRows.POSE:
        # All six rows: the Jacobian straight into the task's, with no copy.
        kernels.frame_jacobian(
            frame, floating, parents, axes, frame_joints, joint_poses, frame_poses, jacobian
        )
    else:
        kernels.frame_jacobian(
            frame, floating, parents, axes, frame_joints, joint_poses, frame_poses, scratch
        )
        copy_pose_rows(mode, scratch, jacobian)
    write_pose_error(mode, floats[:16].reshape((4, 4)), frame_poses[frame], error)


register_task(FrameTask.kind, __name__)
