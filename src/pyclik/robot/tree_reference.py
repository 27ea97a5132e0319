"""The kinematics of a :class:`~pyclik.robot.tree.KinematicTree` in plain numpy, to be read.

The oracle of :mod:`pyclik.robot.tree_kernels`: the same quantities from the textbook
formulas, one matrix product or cross product at a time, with no concern for speed. The
relative Jacobian comes from the two frames' world Jacobians here, where the kernel walks
only the joints between the frames.
"""

from __future__ import annotations

import numpy as np

from pyclik.geometry.rotations import skew
from pyclik.robot.chain import PRISMATIC
from pyclik.robot.kinematics import axis_rotation
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray


def quaternion_rotation(quaternion: FloatArray) -> FloatArray:
    """The rotation of the quaternion ``(x, y, z, w)`` after normalising it, (3, 3)."""
    x, y, z, w = quaternion / np.linalg.norm(quaternion)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def joint_poses(tree: KinematicTree, q: FloatArray) -> FloatArray:
    """Each joint's world pose after its motion, the root body's last, (n + 1, 4, 4)."""
    root = np.eye(4)
    if tree.floating_base:
        root[:3, :3] = quaternion_rotation(q[3:7])
        root[:3, 3] = q[:3]
    joint_q = q[tree.n_q - tree.joint_count :]
    poses = [root] * (tree.joint_count + 1)
    for j in range(tree.joint_count):
        motion = np.eye(4)
        if tree.joint_kinds[j] == PRISMATIC:
            motion[:3, 3] = tree.joint_axes[j] * joint_q[j]
        else:
            motion[:3, :3] = axis_rotation(tree.joint_axes[j], joint_q[j])
        poses[j] = poses[tree.joint_parents[j]] @ tree.joint_placements[j] @ motion
    return np.array(poses)


def frame_poses(tree: KinematicTree, q: FloatArray) -> FloatArray:
    """Each frame's world pose, (m, 4, 4)."""
    joints = joint_poses(tree, q)
    return np.array(
        [
            joints[joint] @ placement
            for joint, placement in zip(tree.frame_joints, tree.frame_placements, strict=True)
        ]
    )


def point_jacobian(tree: KinematicTree, q: FloatArray, joint: int, point: FloatArray) -> FloatArray:
    """``[ṗ; ω]`` of ``point`` (world [m]) moving with ``joint`` (-1: the root), (6, n_v)."""
    poses = joint_poses(tree, q)
    jacobian = np.zeros((6, tree.n_v))
    j = joint
    while j >= 0:
        pose = poses[j]
        axis = pose[:3, :3] @ tree.joint_axes[j]
        column = tree.joint_offset + j
        if tree.joint_kinds[j] == PRISMATIC:
            jacobian[:3, column] = axis
        else:
            jacobian[:3, column] = np.cross(axis, point - pose[:3, 3])
            jacobian[3:, column] = axis
        j = tree.joint_parents[j]
    if tree.floating_base:
        base = poses[-1]
        # ṗ = R_b ν + (R_b ω) × (p − p_b), ω_world = R_b ω for the body twist (ν, ω).
        jacobian[:3, :3] = base[:3, :3]
        jacobian[:3, 3:6] = -skew(point - base[:3, 3]) @ base[:3, :3]
        jacobian[3:, 3:6] = base[:3, :3]
    return jacobian


def frame_jacobian(tree: KinematicTree, q: FloatArray, frame: int) -> FloatArray:
    """The geometric Jacobian of frame ``frame``, world frame, (6, n_v)."""
    origin = frame_poses(tree, q)[frame][:3, 3]
    return point_jacobian(tree, q, int(tree.frame_joints[frame]), origin)


def relative_jacobian(tree: KinematicTree, q: FloatArray, frame_a: int, frame_b: int) -> FloatArray:
    """``R_Aᵀ [J_B,v − J_A,v + [p_B − p_A]× J_A,ω; J_B,ω − J_A,ω]``, (6, n_v)."""
    poses = frame_poses(tree, q)
    rotation, lever = poses[frame_a][:3, :3], poses[frame_b][:3, 3] - poses[frame_a][:3, 3]
    a, b = frame_jacobian(tree, q, frame_a), frame_jacobian(tree, q, frame_b)
    world = np.vstack([b[:3] - a[:3] + skew(lever) @ a[3:], b[3:] - a[3:]])
    return np.vstack([rotation.T @ world[:3], rotation.T @ world[3:]])


def _moving_bodies(tree: KinematicTree) -> range:
    """The bodies the centre of mass counts: a fixed root body (the last) is the world's."""
    return range(tree.joint_count + 1 if tree.floating_base else tree.joint_count)


def center_of_mass(tree: KinematicTree, q: FloatArray) -> FloatArray:
    """``Σ m_k c_k / Σ m_k`` over the moving bodies, world frame, (3,) [m]."""
    poses = joint_poses(tree, q)
    weighted = sum(
        tree.body_masses[k] * (poses[k][:3, :3] @ tree.body_coms[k] + poses[k][:3, 3])
        for k in _moving_bodies(tree)
    )
    result: FloatArray = np.asarray(weighted) / tree.total_mass
    return result


def com_jacobian(tree: KinematicTree, q: FloatArray) -> FloatArray:
    """``Σ m_k J_k / Σ m_k`` of the bodies' centre-of-mass point Jacobians, (3, n_v)."""
    poses = joint_poses(tree, q)
    jacobian = np.zeros((3, tree.n_v))
    for k in _moving_bodies(tree):
        centre = poses[k][:3, :3] @ tree.body_coms[k] + poses[k][:3, 3]
        joint = k if k < tree.joint_count else -1
        jacobian += tree.body_masses[k] * point_jacobian(tree, q, joint, centre)[:3]
    return jacobian / tree.total_mass
