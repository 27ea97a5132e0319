"""The state tasks and limits read: a tree, a configuration, and its one forward pass.

A :class:`Configuration` is what mink's and pink's ``Configuration`` are: it owns the model
and ``q`` and runs the kinematics once; tasks and limits read frame poses and Jacobians
from it and never compute forward kinematics themselves. It is the state of the numpy
reference (:meth:`pyclik.stack.Stack.solve`); the compiled step keeps the same pass in
arrays of its own (:mod:`pyclik.stack.kernels`).
"""

from __future__ import annotations

import numpy as np

from pyclik.robot import tree_kernels as kernels
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray


class Configuration:
    """A tree at one configuration, with every joint and frame pose computed once.

    Args:
        tree: The robot.
        q: Its configuration, (n_q,) (:class:`~pyclik.robot.tree.KinematicTree`'s
            convention: a floating base's pose first).

    Raises:
        InvalidInputError: ``q`` of the wrong size, not finite, or a floating base's
            quaternion that is not of unit norm.
    """

    def __init__(self, tree: KinematicTree, q: object) -> None:
        self.tree = tree
        self.q: FloatArray = tree.check_configuration(q)
        self.q.setflags(write=False)
        self.joint_poses, self.frame_poses = kernels.pass_buffers(
            tree.joint_count, len(tree.frame_names)
        )
        kernels.forward_pass(
            self.q,
            tree.floating_base,
            tree.joint_parents,
            tree.joint_placements,
            tree.kernel_axes,
            tree.frame_joints,
            tree.frame_placements,
            self.joint_poses,
            self.frame_poses,
        )
        self.joint_poses.setflags(write=False)
        self.frame_poses.setflags(write=False)

    @property
    def joint_positions(self) -> FloatArray:
        """The joints' positions [rad or m], (n,): ``q`` without a floating base's pose."""
        offset = kernels.BASE_CONFIGURATION if self.tree.floating_base else 0
        return self.q[offset:]

    def integrate(self, displacement: FloatArray) -> Configuration:
        """The configuration reached by moving ``displacement`` (n_v,) from this one.

        ``q ⊕ Δv`` (:meth:`KinematicTree.integrate`): the state one period at ``v`` leads
        to, for ``displacement = v dt``.
        """
        return Configuration(self.tree, self.tree.integrate(self.q, displacement))

    def frame_pose(self, frame: str) -> FloatArray:
        """The world pose of ``frame``, (4, 4) [m]."""
        pose: FloatArray = self.frame_poses[self.tree.frame_index(frame)]
        return pose

    def frame_jacobian(self, frame: str) -> FloatArray:
        """The Jacobian of ``frame``, ``J v = [ṗ; ω]`` in the world frame, (6, n_v)."""
        tree = self.tree
        jacobian = np.empty((6, tree.n_v))
        kernels.frame_jacobian(
            tree.frame_index(frame),
            tree.floating_base,
            tree.joint_parents,
            tree.kernel_axes,
            tree.frame_joints,
            self.joint_poses,
            self.frame_poses,
            jacobian,
        )
        return jacobian

    def relative_pose(self, frame_a: str, frame_b: str) -> FloatArray:
        """The pose of ``frame_b`` in ``frame_a``, ``T_A⁻¹ T_B``, (4, 4) [m]."""
        pose_a, pose_b = self.frame_pose(frame_a), self.frame_pose(frame_b)
        rotation_t = pose_a[:3, :3].T
        result = np.eye(4)
        result[:3, :3] = rotation_t @ pose_b[:3, :3]
        result[:3, 3] = rotation_t @ (pose_b[:3, 3] - pose_a[:3, 3])
        return result

    def relative_jacobian(self, frame_a: str, frame_b: str) -> FloatArray:
        """The Jacobian of ``frame_b`` relative to ``frame_a``, in ``frame_a``, (6, n_v).

        ``J v = [ṗ_AB; ω_AB]`` (see :meth:`KinematicTree.relative_jacobian`).
        """
        tree = self.tree
        jacobian = np.empty((6, tree.n_v))
        kernels.relative_jacobian(
            tree.frame_index(frame_a),
            tree.frame_index(frame_b),
            tree.floating_base,
            tree.joint_parents,
            tree.kernel_axes,
            tree.frame_joints,
            self.joint_poses,
            self.frame_poses,
            jacobian,
        )
        return jacobian

    def center_of_mass(self) -> FloatArray:
        """The centre of mass of the moving bodies, world frame, (3,) [m].

        Raises:
            InvalidInputError: The tree has no moving mass (:meth:`KinematicTree.check_mass`).
        """
        self.tree.check_mass()
        com = np.empty(3)
        kernels.center_of_mass(
            self.tree.floating_base,
            self.tree.body_masses,
            self.tree.body_coms,
            self.joint_poses,
            com,
        )
        return com

    def com_jacobian(self) -> FloatArray:
        """The Jacobian of :meth:`center_of_mass`, world frame, (3, n_v).

        Raises:
            InvalidInputError: The tree has no moving mass (:meth:`KinematicTree.check_mass`).
        """
        tree = self.tree
        tree.check_mass()
        jacobian = np.empty((3, tree.n_v))
        kernels.com_jacobian(
            tree.floating_base,
            tree.joint_parents,
            tree.kernel_axes,
            tree.body_masses,
            tree.body_coms,
            self.joint_poses,
            jacobian,
            np.empty(tree.joint_count),
        )
        return jacobian
