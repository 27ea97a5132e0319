"""Rotations: SO(3) exponential and logarithm, rotation error, projection, Euler angles.

Conventions: a rotation vector ``φ = θ·u`` (axis ``u``, angle ``θ ∈ [0, π]`` [rad]);
``exp([φ]×)`` by Rodrigues' formula (Lynch & Park, *Modern Robotics*, eq. 3.51) and its
inverse (eq. 3.53–3.54), both with series expansions near 0 and a dedicated branch near π,
where the textbook formulas lose all precision.
"""

from __future__ import annotations

import math

import numpy as np

from pyclik.errors import InvalidInputError
from pyclik.typing import FloatArray

_SMALL_ANGLE = 1e-4
"""Below this angle [rad] the Rodrigues coefficients use their Taylor series."""

_NEAR_PI = 1e-3
"""Within this distance of π [rad] the log takes its axis from the symmetric part of R."""

GIMBAL_LOCK_TOLERANCE = 10 * np.finfo(float).eps
"""``cos β`` below which ZYX Euler angles count as gimbal-locked, as MATLAB's ``rotm2eul``."""


def skew(vector: FloatArray) -> FloatArray:
    """Return the 3×3 skew-symmetric matrix ``[v]×`` with ``[v]× w = v × w``."""
    x, y, z = vector
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def so3_exp(rotation_vector: FloatArray) -> FloatArray:
    """Map a rotation vector ``φ`` [rad] to the rotation matrix ``exp([φ]×)``.

    Args:
        rotation_vector: Shape (3,) [rad].

    Returns:
        Rotation matrix, shape (3, 3).
    """
    phi = np.asarray(rotation_vector, dtype=np.float64)
    theta_sq = float(phi @ phi)
    theta = np.sqrt(theta_sq)
    if theta < _SMALL_ANGLE:
        a = 1.0 - theta_sq / 6.0 + theta_sq * theta_sq / 120.0
        b = 0.5 - theta_sq / 24.0 + theta_sq * theta_sq / 720.0
    else:
        a = np.sin(theta) / theta
        b = (1.0 - np.cos(theta)) / theta_sq
    k = skew(phi)
    return np.eye(3) + a * k + b * (k @ k)


def so3_log(rotation: FloatArray) -> FloatArray:
    """Map a rotation matrix to its rotation vector ``φ`` with ``|φ| ∈ [0, π]`` [rad].

    Accurate to machine precision over the whole range: the angle comes from
    ``atan2(|vee(R − Rᵀ)|/2, (tr R − 1)/2)``, and near π the axis comes from the symmetric
    part of R, whose antisymmetric part then vanishes.

    Args:
        rotation: Rotation matrix, shape (3, 3).

    Returns:
        Rotation vector, shape (3,) [rad].
    """
    r = np.asarray(rotation, dtype=np.float64)
    sin_axis = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    sin_theta = float(np.linalg.norm(sin_axis))
    cos_theta = 0.5 * (float(np.trace(r)) - 1.0)
    theta = float(np.arctan2(sin_theta, cos_theta))
    if theta < _SMALL_ANGLE:
        return sin_axis * (1.0 + theta * theta / 6.0)
    if np.pi - theta > _NEAR_PI:
        return sin_axis * (theta / sin_theta)
    # (R + Rᵀ)/2 − cos θ·I = (1 − cos θ)·u uᵀ: its largest column is the best-conditioned
    # estimate of u; the sign comes from sin θ·u, which is tiny here but still signed.
    outer = 0.5 * (r + r.T) - cos_theta * np.eye(3)
    column = outer[:, int(np.argmax(np.diag(outer)))]
    axis = column / np.linalg.norm(column)
    if axis @ sin_axis < 0.0:
        axis = -axis
    return theta * axis


def so3_exp_many(rotation_vectors: FloatArray) -> FloatArray:
    """:func:`so3_exp` of each row of ``rotation_vectors`` [rad], (K, 3) → (K, 3, 3)."""
    phi = np.asarray(rotation_vectors, dtype=np.float64).reshape(-1, 3)
    theta_sq = np.einsum("ki,ki->k", phi, phi)
    theta = np.sqrt(theta_sq)
    small = theta < _SMALL_ANGLE
    # np.where evaluates both branches: the series' rows hide the 0/0 of the closed form.
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(
            small, 1.0 - theta_sq / 6.0 + theta_sq * theta_sq / 120.0, np.sin(theta) / theta
        )
        b = np.where(
            small,
            0.5 - theta_sq / 24.0 + theta_sq * theta_sq / 720.0,
            (1.0 - np.cos(theta)) / theta_sq,
        )
    x, y, z = phi[:, 0], phi[:, 1], phi[:, 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=1).reshape(-1, 3, 3)
    result: FloatArray = np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k)
    return result


def so3_log_many(rotations: FloatArray) -> FloatArray:
    """:func:`so3_log` of each of ``rotations``, (K, 3, 3) → (K, 3) [rad]."""
    r = np.asarray(rotations, dtype=np.float64).reshape(-1, 3, 3)
    sin_axis = 0.5 * np.stack(
        [r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1
    )
    sin_theta = np.linalg.norm(sin_axis, axis=1)
    cos_theta = 0.5 * (np.trace(r, axis1=1, axis2=2) - 1.0)
    theta = np.arctan2(sin_theta, cos_theta)
    small = theta < _SMALL_ANGLE
    with np.errstate(divide="ignore", invalid="ignore"):
        factor = np.where(small, 1.0 + theta * theta / 6.0, theta / sin_theta)
    result: FloatArray = sin_axis * factor[:, None]
    # Near π the axis comes from the symmetric part: the few such rows go one by one.
    for k in np.flatnonzero(~small & (np.pi - theta <= _NEAR_PI)):
        result[k] = so3_log(r[k])
    return result


def rotation_error(desired: FloatArray, actual: FloatArray) -> FloatArray:
    """Orientation error ``log(R_d Rᵀ)`` expressed in the base frame [rad].

    Used as the orientation part of ``X_d − X`` in eq. (6)–(7): an angular velocity
    proportional to it turns ``R`` towards ``R_d`` along the geodesic, with no
    singularity anywhere (unlike Euler-angle differences, docs/paper.md).

    Args:
        desired: Desired rotation R_d, shape (3, 3).
        actual: Actual rotation R, shape (3, 3).

    Returns:
        Rotation vector taking R to R_d, shape (3,) [rad].
    """
    return so3_log(desired @ actual.T)


def geodesic_angle(desired: FloatArray, actual: FloatArray) -> float:
    """Angle ``‖log(R_dᵀ R)‖`` between two rotations [rad], in ``[0, π]``."""
    return float(np.linalg.norm(so3_log(desired.T @ actual)))


def project_to_so3(matrix: FloatArray) -> FloatArray:
    """Return the rotation nearest to ``matrix`` in the Frobenius norm.

    Uses the SVD ``M = U S Vᵀ`` and returns ``U diag(1, 1, det(U Vᵀ)) Vᵀ`` (Kabsch), so the
    result is a proper rotation even when ``matrix`` is close to a reflection.

    Args:
        matrix: Shape (3, 3).

    Returns:
        Rotation matrix, shape (3, 3).
    """
    u, _, vt = np.linalg.svd(np.asarray(matrix, dtype=np.float64))
    correction = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(u @ vt)))])
    result: FloatArray = u @ correction @ vt
    return result


def euler_zyx(rotations: FloatArray) -> FloatArray:
    """ZYX Euler angles ``(α, β, γ)`` [rad] of one or many rotations, as MATLAB's ``rotm2eul``.

    ``R = Rz(α) Ry(β) Rx(γ)`` with ``β ∈ [−π/2, π/2]``, by ``rotm2eul``'s closed form:
    ``α = atan2(R21, R11)``, ``β = atan2(−R31, hypot(R11, R21))``, ``γ = atan2(R32, R33)``.
    Every ``atan2`` stays exact arbitrarily close to the lock. At gimbal lock
    (``cos β`` below :data:`GIMBAL_LOCK_TOLERANCE`) only ``α ∓ γ`` is defined; like
    ``rotm2eul`` this function then sets ``γ = 0`` and puts the whole rotation about the
    vertical axis into ``α``. The paper's initial orientation R_i sits exactly on that case
    (docs/paper.md). scipy's ``as_euler`` is not used: it also sets ``γ = 0`` in a band up to
    ``cos β ≈ 1e-7``, which costs ~1e-8 rad on this trajectory; the tests use it as the
    independent reference away from the lock.

    Args:
        rotations: Shape (3, 3) or (k, 3, 3).

    Returns:
        Angles ``[α, β, γ]`` [rad], shape (3,) or (k, 3).
    """
    r = np.asarray(rotations, dtype=np.float64)
    cos_beta = np.hypot(r[..., 0, 0], r[..., 1, 0])
    locked = cos_beta < GIMBAL_LOCK_TOLERANCE
    angles = np.empty((*r.shape[:-2], 3))
    angles[..., 0] = np.where(
        locked,
        np.arctan2(-r[..., 0, 1], r[..., 1, 1]),
        np.arctan2(r[..., 1, 0], r[..., 0, 0]),
    )
    angles[..., 1] = np.arctan2(-r[..., 2, 0], cos_beta)
    angles[..., 2] = np.where(locked, 0.0, np.arctan2(r[..., 2, 1], r[..., 2, 2]))
    return angles


def wrap_angle(angles: FloatArray) -> FloatArray:
    """Wrap angles [rad] into ``(−π, π]``."""
    # mod may round a result just below 0 up to 2π, so fold [−π, π] onto (−π, π] afterwards.
    wrapped: FloatArray = np.mod(np.asarray(angles, dtype=np.float64) + np.pi, 2 * np.pi) - np.pi
    return np.where(wrapped <= -np.pi, wrapped + 2 * np.pi, wrapped)


def rpy_matrix(roll: float, pitch: float, yaw: float) -> FloatArray:
    """Rotation of URDF's ``rpy`` [rad]: fixed-axis X, Y, Z, ``Rz(yaw) Ry(pitch) Rx(roll)``.

    Raises:
        InvalidInputError: An angle is not finite (its sine would be NaN).
    """
    if not all(math.isfinite(angle) for angle in (roll, pitch, yaw)):
        raise InvalidInputError(f"rpy: expected finite angles [rad], got {roll} {pitch} {yaw}")
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def quaternion_matrix(w: float, x: float, y: float, z: float) -> FloatArray:
    """Rotation of the unit quaternion ``w + x i + y j + z k`` (Hamilton convention).

    The quaternion is normalised first, divided by its largest component before its norm
    is taken, so that no square of a large component overflows.

    Raises:
        InvalidInputError: A component is not finite, or all are zero.
    """
    components = (w, x, y, z)
    largest = max(abs(c) for c in components)
    if not (math.isfinite(largest) and largest > 0.0):
        raise InvalidInputError(
            f"quaternion: expected finite numbers, not all zero; got {w} {x} {y} {z}"
        )
    w, x, y, z = (c / largest for c in components)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
