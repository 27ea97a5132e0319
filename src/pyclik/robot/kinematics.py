"""Forward kinematics, the geometric Jacobian, manipulability and its analytic gradient.

Two layers: ``*_kernel`` functions take and return plain float64 arrays and do no checking
(the per-step hot path, ready to be compiled); the public functions take a
:class:`~pyclik.robot.chain.SerialChain` and user input, check it, and call the kernels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pyclik.errors import SingularityError
from pyclik.robot.chain import SerialChain
from pyclik.typing import BoolArray, FloatArray

RANK_TOLERANCE = 1e-12
"""Singular values of J below this fraction of the largest count as zero."""


@dataclass(frozen=True, eq=False)
class Pose:
    """A rigid-body pose in the base frame.

    Attributes:
        position: Shape (3,) [m].
        rotation: Rotation matrix, shape (3, 3).
    """

    position: FloatArray
    rotation: FloatArray

    @property
    def matrix(self) -> FloatArray:
        """The pose as a 4×4 homogeneous transform."""
        transform = np.eye(4)
        transform[:3, :3] = self.rotation
        transform[:3, 3] = self.position
        return transform


def axis_rotation(axis: FloatArray, angle: float) -> FloatArray:
    """Rotation by ``angle`` [rad] about the unit ``axis``, by Rodrigues' formula, (3, 3)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    v = 1.0 - c
    return np.array(
        [
            [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
            [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
            [z * x * v - y * s, z * y * v + x * s, c + z * z * v],
        ]
    )


def prismatic_mask(axes: FloatArray) -> BoolArray:
    """Which joints are prismatic, from kernel axes: column 3 of (n, 4), none of (n, 3)."""
    if axes.shape[1] < 4:
        return np.zeros(axes.shape[0], dtype=bool)
    mask: BoolArray = axes[:, 3] != 0.0
    return mask


def forward_kinematics_kernel(
    placements: FloatArray, axes: FloatArray, tool: FloatArray, q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Joint frames and tool pose of a chain at ``q`` (no checks).

    Args:
        placements: Fixed transform before each joint, (n, 4, 4).
        axes: :attr:`~pyclik.robot.chain.SerialChain.kernel_axes`, (n, 4): unit joint
            axes in their own frames and 1.0 for a prismatic joint; (n, 3) for a chain of
            revolute joints only.
        tool: Last joint frame to tool, (4, 4).
        q: Joint positions [rad or m], (n,).

    Returns:
        ``(frames, tool_pose)``: the world frame of each joint after its motion,
        (n, 4, 4), and the tool pose, (4, 4).
    """
    n = q.shape[0]
    prismatic = prismatic_mask(axes)
    frames = np.empty((n, 4, 4))
    current = np.eye(4)
    rotation = np.eye(4)
    slide = np.eye(4)
    for j in range(n):
        if prismatic[j]:
            slide[:3, 3] = axes[j, :3] * q[j]
            current = current @ placements[j] @ slide
        else:
            rotation[:3, :3] = axis_rotation(axes[j, :3], q[j])
            current = current @ placements[j] @ rotation
        frames[j] = current
    return frames, current @ tool


def jacobian_kernel(frames: FloatArray, axes: FloatArray, tool_pose: FloatArray) -> FloatArray:
    """Geometric Jacobian in the base frame from the joint frames (no checks).

    Column j is ``[z_j × (p_e − p_j); z_j]`` for a revolute joint and ``[z_j; 0]`` for a
    prismatic one, with ``z_j`` the joint axis and ``p_j`` the joint origin in the base
    frame (Siciliano et al., *Robotics*, eq. 3.30): linear rows first, then angular rows.
    It maps θ̇ to the tool's linear velocity at its origin and its angular velocity, both
    in the base frame (Pinocchio's ``LOCAL_WORLD_ALIGNED`` Jacobian of the tool frame).

    Args:
        frames: World frame of each joint, (n, 4, 4).
        axes: Kernel axes, (n, 4) or (n, 3), as :func:`forward_kinematics_kernel`.
        tool_pose: Tool pose, (4, 4).

    Returns:
        Jacobian, (6, n).
    """
    prismatic = prismatic_mask(axes)
    z = np.einsum("jab,jb->ja", frames[:, :3, :3], axes[:, :3])
    lever = tool_pose[:3, 3] - frames[:, :3, 3]
    jacobian = np.empty((6, frames.shape[0]))
    jacobian[:3] = np.where(prismatic[:, None], z, np.cross(z, lever)).T
    jacobian[3:] = np.where(prismatic[:, None], 0.0, z).T
    return jacobian


def hessian_kernel(jacobian: FloatArray) -> FloatArray:
    """Kinematic Hessian ``H[k] = ∂J/∂q_k`` of a geometric Jacobian (no checks).

    From Haviland & Corke, "Manipulator Differential Kinematics, Part I" (2023), eq. 16–18,
    which needs only the Jacobian itself: with ``J_v``, ``z`` its linear and angular columns,
    ``∂J_v,j/∂q_k = z_min(j,k) × J_v,max(j,k)`` and ``∂z_j/∂q_k = z_k × z_j`` for ``k < j``
    (0 otherwise). The formula holds with prismatic joints too, whose angular column is
    zero: a prismatic joint turns no column, and its own linear column ``z_j`` turns only
    with the revolute joints before it (``z_k × z_j``, k < j).

    Args:
        jacobian: Geometric Jacobian, (6, n).

    Returns:
        Hessian, (n, 6, n): ``H[k, :, j] = ∂J[:, j]/∂q_k``.
    """
    linear = jacobian[:3].T
    angular = jacobian[3:].T
    n = linear.shape[0]
    index = np.arange(n)
    first = np.minimum.outer(index, index)
    last = np.maximum.outer(index, index)
    hessian = np.empty((n, 6, n))
    # hessian[k, :3, j] = z[min(j, k)] × J_v[max(j, k)]
    hessian[:, :3, :] = np.cross(angular[first], linear[last]).transpose(0, 2, 1)
    # hessian[k, 3:, j] = z[k] × z[j] where k < j
    angular_part = np.cross(angular[:, None, :], angular[None, :, :])
    angular_part[index[:, None] >= index[None, :]] = 0.0
    hessian[:, 3:, :] = angular_part.transpose(0, 2, 1)
    return hessian


Svd = tuple[FloatArray, FloatArray, FloatArray]
"""``(U, σ, Vᵀ)`` of a thin SVD: (m, r), (r,), (r, n)."""


def thin_svd(jacobian: FloatArray) -> Svd:
    """Thin SVD of the Jacobian, singular values descending; one per control step."""
    u, sigma, vt = np.linalg.svd(jacobian, full_matrices=False)
    return u, sigma, vt


def numerical_rank(singular_values: FloatArray) -> int:
    """How many singular values (descending) exceed :data:`RANK_TOLERANCE` of the largest."""
    if singular_values[0] <= 0.0:
        return 0
    return int(np.count_nonzero(singular_values > RANK_TOLERANCE * singular_values[0]))


def is_rank_deficient(singular_values: FloatArray, rows: int) -> bool:
    """Whether a Jacobian with these singular values (descending) has rank below ``rows``."""
    return numerical_rank(singular_values) < rows


def manipulability_from_singular_values(singular_values: FloatArray, rows: int) -> float:
    """``w = Π σ_i`` (eq. 8); 0 for a Jacobian with fewer columns than ``rows``."""
    return float(np.prod(singular_values)) if singular_values.shape[0] == rows else 0.0


def manipulability_kernel(jacobian: FloatArray, svd: Svd) -> tuple[float, FloatArray]:
    """Yoshikawa manipulability ``w = sqrt(det(J Jᵀ)) = Π σ_i`` (eq. 8) and ``∂w/∂q``.

    ``∂w/∂q_k = w · tr((J Jᵀ)⁻¹ H_k Jᵀ) = w · Σ H_k ∘ ((J Jᵀ)⁻¹ J)`` (Haviland & Corke
    2023, eq. 62), with ``H_k = ∂J/∂q_k`` from :func:`hessian_kernel` and, from the thin
    SVD ``J = U S Vᵀ``, ``(J Jᵀ)⁻¹ J = U S⁻¹ Vᵀ``.

    Args:
        jacobian: Geometric Jacobian, (6, n).
        svd: Its :func:`thin_svd`, which the control step has already computed.

    Returns:
        ``(w, gradient)`` with gradient of shape (n,). Where J is rank-deficient (see
        :func:`is_rank_deficient`) w has no gradient; zeros are returned there.
    """
    u, sigma, vt = svd
    w = manipulability_from_singular_values(sigma, jacobian.shape[0])
    if is_rank_deficient(sigma, jacobian.shape[0]):
        return w, np.zeros(jacobian.shape[1])
    weighted = (u / sigma) @ vt
    gradient: FloatArray = w * np.einsum("kaj,aj->k", hessian_kernel(jacobian), weighted)
    return w, gradient


def joint_frames(chain: SerialChain, q: object) -> FloatArray:
    """World frame of every joint of ``chain`` at ``q`` (after its motion), (n, 4, 4)."""
    frames, _ = forward_kinematics_kernel(
        chain.placements, chain.kernel_axes, chain.tool, chain.check_configuration(q)
    )
    return frames


def forward_kinematics(chain: SerialChain, q: object) -> Pose:
    """Tool pose of ``chain`` at joint positions ``q`` [rad].

    Raises:
        InvalidInputError: ``q`` has the wrong length or a non-finite entry.
    """
    _, tool_pose = forward_kinematics_kernel(
        chain.placements, chain.kernel_axes, chain.tool, chain.check_configuration(q)
    )
    return Pose(position=tool_pose[:3, 3].copy(), rotation=tool_pose[:3, :3].copy())


def jacobian(chain: SerialChain, q: object) -> FloatArray:
    """Geometric Jacobian of ``chain`` at ``q`` in the base frame, (6, n), linear rows first."""
    frames, tool_pose = forward_kinematics_kernel(
        chain.placements, chain.kernel_axes, chain.tool, chain.check_configuration(q)
    )
    return jacobian_kernel(frames, chain.kernel_axes, tool_pose)


def manipulability(chain: SerialChain, q: object) -> float:
    """Yoshikawa manipulability ``sqrt(det(J Jᵀ))`` of ``chain`` at ``q`` (eq. 8)."""
    return manipulability_from_singular_values(singular_values(chain, q), 6)


def manipulability_gradient(chain: SerialChain, q: object) -> FloatArray:
    """Analytic gradient ``∂w/∂q`` of the manipulability at ``q``, (n,).

    Raises:
        SingularityError: J is rank-deficient at ``q`` (see :func:`is_rank_deficient`),
            where ``w`` has no gradient.
    """
    matrix = jacobian(chain, q)
    svd = thin_svd(matrix)
    sigma = svd[1]
    if is_rank_deficient(sigma, 6):
        raise SingularityError(
            f"manipulability_gradient: {chain.name} is singular at q = {np.asarray(q).tolist()} "
            f"(smallest singular value {sigma[-1]:.3g}, largest {sigma[0]:.3g})"
        )
    return manipulability_kernel(matrix, svd)[1]


def singular_values(chain: SerialChain, q: object) -> FloatArray:
    """Singular values of the Jacobian at ``q``, descending, (min(6, n),)."""
    return np.linalg.svd(jacobian(chain, q), compute_uv=False).astype(np.float64)
