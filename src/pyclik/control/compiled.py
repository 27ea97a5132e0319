"""The CLIK step compiled with numba: the hot path of real-time loops and batch simulation.

:meth:`ClikController.step <pyclik.control.controller.ClikController.step>` is the reference: numpy,
one SVD per step, written to be read. This module computes the same step with no Python in
the loop, and the tests hold the two together at seeded random configurations.

Where the reference takes the SVD ``J = U S Vᵀ``, the compiled step works with the Cholesky
factor ``L Lᵀ = A = J Jᵀ``, which costs a fraction of an SVD and gives the same quantities
exactly in exact arithmetic:

- ``J⁺ v = Jᵀ A⁻¹ v`` (eq. 2), ``J* v = Jᵀ (A + λ²I)⁻¹ v`` (eq. 3; the push-through
  identity ``(JᵀJ + λ²I)⁻¹Jᵀ = Jᵀ(JJᵀ + λ²I)⁻¹``), ``N s = s − Jᵀ A⁻¹ J s`` (eq. 4–5);
- ``w = sqrt(det A) = Π L_ii`` (eq. 8) and ``(J Jᵀ)⁻¹ J = A⁻¹ J`` in the manipulability
  gradient (Haviland & Corke 2023, eq. 62).

Solving with ``A`` loses accuracy as ``κ(J)²``, so where ``tr(A)·tr(A⁻¹)`` (between
``κ(J)²`` and ``36 κ(J)²``) exceeds :data:`CONDITION_LIMIT`, or the factorisation fails,
the step falls back to a one-sided Jacobi SVD and the reference's formulas, rank
truncation included. Either way the result agrees with the reference to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, NoReturn

import numpy as np
import numpy.typing as npt

from pyclik._jit import TYPED_ZERO, inline_jit, jit
from pyclik._validation import as_kernel_array, is_kernel_array
from pyclik.control.active_set_qp import (
    DEFAULT_MAX_ITERATIONS,
    QpStatus,
    least_squares_qp_kernel,
    least_squares_workspace_sizes,
)
from pyclik.control.bounds import velocity_box_kernel
from pyclik.control.compiled_sns import CONDITION_LIMIT as CONDITION_LIMIT
from pyclik.control.compiled_sns import (
    _cholesky,
    _inverse_from_cholesky,
    _well_conditioned_inverse,
    sns_kernel,
)
from pyclik.control.controller import TASK_ROWS, ClikController, OrientationFeedback
from pyclik.control.objectives import JointLimitAvoidance, Manipulability
from pyclik.control.sns import SATURATION_TOLERANCE, IntArray
from pyclik.control.solvers import SolverKind
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.geometry.rotation_kernels import so3_log_of_product as so3_log_of_product
from pyclik.geometry.rotations import GIMBAL_LOCK_TOLERANCE
from pyclik.robot.kinematics import RANK_TOLERANCE
from pyclik.trajectory.pose import TrajectorySample
from pyclik.typing import FloatArray


class Setting(IntEnum):
    """Layout of the settings vector of one controller (:func:`pack_settings`)."""

    SOLVER = 0
    """0: pseudoinverse, 1: damped least squares."""
    FEEDBACK = 1
    """0: log map, 1: ZYX Euler differences."""
    DAMPING_SQ = 2
    MANIPULABILITY_GAIN = 3
    JOINT_LIMIT_GAIN = 4
    GAINS = 5
    """K_p, 6 entries from here; then θ_mean (n) and 1/(θ_max − θ_min) (n)."""


SETTINGS_HEAD = Setting.GAINS + 6


class Diagnostic(IntEnum):
    """Layout of the diagnostics vector written by one step."""

    POSITION = 0
    """Tool position [m], 3 entries."""
    ROTATION = 3
    """Tool rotation, 9 entries, row-major."""
    POSITION_ERROR = 12
    """``p_d − p`` [m], 3 entries."""
    ORIENTATION_ERROR = 15
    """``log(R_d Rᵀ)`` [rad], 3 entries."""
    MANIPULABILITY = 18
    JOINT_LIMIT_COST = 19
    """W of eq. (10), 0 without joint-limit avoidance."""
    USED_SVD = 20
    """1 where the step fell back to the SVD, else 0."""
    TASK_DAMPING_SQ = 21
    """The SNS step only: the largest λ² of the adaptive damping over the task levels, 0
    where every level was inverted undamped (then a level at scale 1 is met exactly)."""


DIAGNOSTICS_SIZE = 22


def pack_settings(controller: ClikController) -> FloatArray:
    """The controller's solver, gains, λ², β and limits as the kernels' settings vector.

    Raises:
        InvalidInputError: The controller has an objective the compiled step does not
            know (it knows :class:`Manipulability` and one :class:`JointLimitAvoidance`).
    """
    n = controller.chain.dof
    settings = np.zeros(SETTINGS_HEAD + 2 * n)
    settings[Setting.SOLVER] = 0.0 if controller.solver is SolverKind.PSEUDOINVERSE else 1.0
    euler = controller.orientation_feedback is OrientationFeedback.EULER
    settings[Setting.FEEDBACK] = 1.0 if euler else 0.0
    settings[Setting.DAMPING_SQ] = controller.damping_sq
    settings[Setting.GAINS : SETTINGS_HEAD] = controller.gains
    limits_seen = False
    for objective in controller.objectives:
        if isinstance(objective, Manipulability):
            settings[Setting.MANIPULABILITY_GAIN] += objective.gain
        elif isinstance(objective, JointLimitAvoidance) and not limits_seen:
            limits_seen = True
            settings[Setting.JOINT_LIMIT_GAIN] = objective.gain
            mean, inverse_span = objective.normalisation
            settings[SETTINGS_HEAD : SETTINGS_HEAD + n] = mean
            settings[SETTINGS_HEAD + n :] = inverse_span
        else:
            raise InvalidInputError(
                f"compiled step: expected Manipulability objectives and at most one "
                f"JointLimitAvoidance, got {objective.name} ({type(objective).__name__}) "
                f"among {[o.name for o in controller.objectives]}"
            )
    return settings


class HardSolver(IntEnum):
    """The solver a controller's hard settings name (:attr:`Hard.SOLVER`)."""

    NONE = 0
    """A soft solver (``"pinv"``, ``"dls"``): :func:`clik_step`."""
    SNS = 1
    """Strict priorities in the box (:func:`~pyclik.control.compiled_sns.sns_kernel`)."""
    QP = 2
    """The weighted tasks in the box
    (:func:`~pyclik.control.active_set_qp.least_squares_qp_kernel`)."""


_QP_SOLVER = float(HardSolver.QP)
_OPTIMAL = int(QpStatus.OPTIMAL)
# The kernels compare these floats and ints: numba cannot compare a float with an IntEnum.


class Hard(IntEnum):
    """Layout of the hard-limit settings vector of one controller (:func:`pack_hard_settings`)."""

    SOLVER = 0
    """A :class:`HardSolver`."""
    THRESHOLD = 1
    """ε of the adaptive damping."""
    SECONDARY = 2
    """1 where θ̇₀ is SNS's last level (the controller has objectives)."""
    LEVELS = 3
    """L, the number of priority levels."""
    LEVEL_ENDS = 4
    """Index in the rows after each level, L of :data:`MAX_LEVELS` entries."""
    WEIGHTS = LEVEL_ENDS + 2
    """``"qp"``: the weight w_k > 0 of each level, L of :data:`MAX_LEVELS` entries."""
    ROWS = WEIGHTS + 2
    """Rows of the 6-D task in priority order, 6 entries (the first ``level_ends[L − 1]``
    used)."""
    CURVATURE_COMPENSATION = ROWS + 6
    """1 where the task velocity subtracts the predicted curvature ``ρ/dt``
    (``ClikController.curvature_compensation``); then a_max [rad/s²] (n, inf for none)."""


MAX_LEVELS = 2
"""At most two levels share no row of the 6-D task: position and orientation."""

HARD_HEAD = Hard.CURVATURE_COMPENSATION + 1


def pack_hard_settings(controller: ClikController) -> FloatArray:
    """The controller's solver, priorities, ε and acceleration limit as a vector (:class:`Hard`)."""
    n = controller.chain.dof
    hard = np.zeros(HARD_HEAD + n)
    hard[Hard.SOLVER] = {SolverKind.SNS: HardSolver.SNS, SolverKind.QP: HardSolver.QP}.get(
        controller.solver, HardSolver.NONE
    )
    hard[Hard.THRESHOLD] = controller.damping_threshold
    hard[Hard.SECONDARY] = 1.0 if controller.objectives else 0.0
    levels = [TASK_ROWS[name] for name in controller.priorities]
    hard[Hard.LEVELS] = len(levels)
    ends = np.cumsum([len(level) for level in levels])
    hard[Hard.LEVEL_ENDS : Hard.LEVEL_ENDS + len(levels)] = ends
    hard[Hard.WEIGHTS : Hard.WEIGHTS + len(levels)] = controller.task_weights
    rows = [row for level in levels for row in level]
    hard[Hard.ROWS : Hard.ROWS + len(rows)] = rows
    hard[Hard.CURVATURE_COMPENSATION] = 1.0 if controller.curvature_compensation else 0.0
    acceleration = controller.acceleration_limit
    hard[HARD_HEAD:] = np.inf if acceleration is None else acceleration
    return hard


@inline_jit
def copy_vector(source: FloatArray, target: FloatArray) -> None:
    """``target[:] = source`` for two vectors of one length, which the caller guarantees.

    numba's slice assignment checks the shapes, and the error message it would format
    costs its string machinery: about 3 s of the first compile, for a check the kernels'
    fixed shapes never fail.
    """
    for i in range(source.shape[0]):
        target[i] = source[i]


@jit
def forward_kinematics(
    placements: FloatArray, axes: FloatArray, tool: FloatArray, q: FloatArray, frames: FloatArray
) -> None:
    """Joint frames and tool pose, as :func:`pyclik.robot.kinematics.forward_kinematics_kernel`.

    Args:
        placements: Fixed transform before each joint, (n, 4, 4).
        axes: The chain's kernel axes, (n, 4): unit joint axes in their own frames and 1.0
            for a prismatic joint; (n, 3) for revolute joints only.
        tool: Last joint frame to tool, (4, 4).
        q: Joint positions [rad or m], (n,).
        frames: Output, (n + 1, 3, 4): ``[R | p]`` of each joint after its motion, then
            of the tool.
    """
    packed = axes.shape[1] > 3
    n = q.shape[0]
    rotation = np.empty((3, 3))
    moved = np.empty((3, 4))
    for j in range(n + 1):
        placement = tool if j == n else placements[j]
        for a in range(3):
            for b in range(4):
                if j == 0:
                    moved[a, b] = placement[a, b]
                else:
                    previous = frames[j - 1]
                    value = previous[a, 0] * placement[0, b]
                    value += previous[a, 1] * placement[1, b]
                    value += previous[a, 2] * placement[2, b]
                    moved[a, b] = value + (previous[a, 3] if b == 3 else 0.0)
        if j == n:
            for a in range(3):
                copy_vector(moved[a], frames[n, a])
            break
        x, y, z = axes[j, 0], axes[j, 1], axes[j, 2]
        if packed and axes[j, 3] != 0.0:
            # A prismatic joint slides its frame by q_j along its axis.
            for a in range(3):
                for b in range(3):
                    frames[j, a, b] = moved[a, b]
                frames[j, a, 3] = moved[a, 3] + q[j] * (
                    moved[a, 0] * x + moved[a, 1] * y + moved[a, 2] * z
                )
            continue
        # Rodrigues: R = c I + s [u]x + (1 - c) u uᵀ.
        c, s = math.cos(q[j]), math.sin(q[j])
        v = 1.0 - c
        rotation[0, 0], rotation[0, 1], rotation[0, 2] = (
            c + x * x * v,
            x * y * v - z * s,
            x * z * v + y * s,
        )
        rotation[1, 0], rotation[1, 1], rotation[1, 2] = (
            y * x * v + z * s,
            c + y * y * v,
            y * z * v - x * s,
        )
        rotation[2, 0], rotation[2, 1], rotation[2, 2] = (
            z * x * v - y * s,
            z * y * v + x * s,
            c + z * z * v,
        )
        for a in range(3):
            for b in range(3):
                frames[j, a, b] = (
                    moved[a, 0] * rotation[0, b]
                    + moved[a, 1] * rotation[1, b]
                    + moved[a, 2] * rotation[2, b]
                )
            frames[j, a, 3] = moved[a, 3]


@jit
def geometric_jacobian(frames: FloatArray, axes: FloatArray, jacobian: FloatArray) -> None:
    """``J[:, j] = [z_j × (p_e − p_j); z_j]``, ``[z_j; 0]`` for a prismatic joint.

    Siciliano et al., eq. 3.30, into ``jacobian``; ``axes`` as :func:`forward_kinematics`.
    """
    n = axes.shape[0]
    packed = axes.shape[1] > 3
    tool = frames[n]
    for j in range(n):
        frame = frames[j]
        z0 = frame[0, 0] * axes[j, 0] + frame[0, 1] * axes[j, 1] + frame[0, 2] * axes[j, 2]
        z1 = frame[1, 0] * axes[j, 0] + frame[1, 1] * axes[j, 1] + frame[1, 2] * axes[j, 2]
        z2 = frame[2, 0] * axes[j, 0] + frame[2, 1] * axes[j, 1] + frame[2, 2] * axes[j, 2]
        if packed and axes[j, 3] != 0.0:
            jacobian[0, j], jacobian[1, j], jacobian[2, j] = z0, z1, z2
            jacobian[3, j] = jacobian[4, j] = jacobian[5, j] = 0.0
            continue
        l0 = tool[0, 3] - frame[0, 3]
        l1 = tool[1, 3] - frame[1, 3]
        l2 = tool[2, 3] - frame[2, 3]
        jacobian[0, j] = z1 * l2 - z2 * l1
        jacobian[1, j] = z2 * l0 - z0 * l2
        jacobian[2, j] = z0 * l1 - z1 * l0
        jacobian[3, j] = z0
        jacobian[4, j] = z1
        jacobian[5, j] = z2


@jit
def _euler_zyx(r: FloatArray, out: FloatArray) -> None:
    """ZYX Euler angles [rad] as :func:`pyclik.geometry.rotations.euler_zyx` (``rotm2eul``)."""
    cos_beta = math.hypot(r[0, 0], r[1, 0])
    if cos_beta < GIMBAL_LOCK_TOLERANCE:
        out[0] = math.atan2(-r[0, 1], r[1, 1])
        out[2] = 0.0
    else:
        out[0] = math.atan2(r[1, 0], r[0, 0])
        out[2] = math.atan2(r[2, 1], r[2, 2])
    out[1] = math.atan2(-r[2, 0], cos_beta)


@jit
def _wrap_angle(angle: float) -> float:
    """``angle`` wrapped into (−π, π] [rad], as :func:`pyclik.geometry.rotations.wrap_angle`."""
    wrapped = (angle + math.pi) % (2.0 * math.pi) - math.pi
    return wrapped + 2.0 * math.pi if wrapped <= -math.pi else wrapped


@jit
def _jacobi_svd(jacobian: FloatArray, u: FloatArray, sigma: FloatArray, vt: FloatArray) -> None:
    """Thin SVD ``J = U diag(σ) Vᵀ`` of a (6, n) Jacobian by one-sided Jacobi (Hestenes).

    Jacobi rotations ``G`` orthogonalise the columns of ``B = Jᵀ G`` (Demmel & Veselić,
    1992); then ``σ_i = ‖b_i‖``, row i of ``Vᵀ`` is ``b_i/σ_i`` and ``U = G``. The six
    values are not sorted; rows whose σ is 0 stay 0. For n < 6, 6 − n of them are 0.
    """
    m, n = jacobian.shape
    b = np.empty((n, m))
    for j in range(n):
        for a in range(m):
            b[j, a] = jacobian[a, j]
    for a in range(m):
        for column in range(m):
            u[a, column] = 1.0 if a == column else 0.0
    for _sweep in range(60):
        rotated = False
        for i in range(m - 1):
            for k in range(i + 1, m):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for j in range(n):
                    alpha += b[j, i] * b[j, i]
                    beta += b[j, k] * b[j, k]
                    gamma += b[j, i] * b[j, k]
                if gamma == 0.0 or abs(gamma) <= 1e-15 * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for j in range(n):
                    first, second = b[j, i], b[j, k]
                    b[j, i] = c * first - s * second
                    b[j, k] = s * first + c * second
                for a in range(m):
                    first, second = u[a, i], u[a, k]
                    u[a, i] = c * first - s * second
                    u[a, k] = s * first + c * second
        if not rotated:
            break
    for i in range(m):
        norm = 0.0
        for j in range(n):
            norm += b[j, i] * b[j, i]
        norm = math.sqrt(norm)
        sigma[i] = norm
        for j in range(n):
            vt[i, j] = b[j, i] / norm if norm > 0.0 else 0.0


@jit
def _triple(
    jacobian: FloatArray,
    first_row: int,
    first: int,
    second_row: int,
    second: int,
    weighted: FloatArray,
    weight_row: int,
    column: int,
) -> float:
    """The triple product ``(x × y)·u`` of three 3-vectors read down columns.

    x is ``jacobian[first_row : first_row + 3, first]``, y likewise from ``second_row``
    and ``second``, u is ``weighted[weight_row : weight_row + 3, column]``.
    """
    x0 = jacobian[first_row, first]
    x1 = jacobian[first_row + 1, first]
    x2 = jacobian[first_row + 2, first]
    y0 = jacobian[second_row, second]
    y1 = jacobian[second_row + 1, second]
    y2 = jacobian[second_row + 2, second]
    return float(
        (x1 * y2 - x2 * y1) * weighted[weight_row, column]
        + (x2 * y0 - x0 * y2) * weighted[weight_row + 1, column]
        + (x0 * y1 - x1 * y0) * weighted[weight_row + 2, column]
    )


@jit
def _manipulability_gradient(
    jacobian: FloatArray, weighted: FloatArray, w: float, gradient: FloatArray
) -> None:
    """``∂w/∂q_k = w Σ_{a,j} H[k,a,j]·((J Jᵀ)⁻¹ J)[a,j]`` (Haviland & Corke 2023, eq. 62).

    The Hessian of :func:`pyclik.robot.kinematics.hessian_kernel` is never stored:
    ``H[k,:3,j] = z_min(j,k) × J_v,max(j,k)`` and ``H[k,3:,j] = z_k × z_j`` for ``k < j``,
    each contracted with the matching column of ``weighted`` as a triple product.
    """
    n = jacobian.shape[1]
    for k in range(n):
        total = 0.0
        for j in range(n):
            total += _triple(jacobian, 3, min(j, k), 0, max(j, k), weighted, 0, j)
            if k < j:
                total += _triple(jacobian, 3, k, 3, j, weighted, 3, j)
        gradient[k] = w * total


@jit
def _product(matrix: FloatArray, vector: FloatArray, out: FloatArray) -> None:
    """``out = matrix vector``."""
    rows, columns = matrix.shape
    for a in range(rows):
        value = 0.0
        for c in range(columns):
            value += matrix[a, c] * vector[c]
        out[a] = value


@jit
def _transposed_product(matrix: FloatArray, vector: FloatArray, out: FloatArray) -> None:
    """``out = matrixᵀ vector``."""
    rows, columns = matrix.shape
    for j in range(columns):
        value = 0.0
        for a in range(rows):
            value += matrix[a, j] * vector[a]
        out[j] = value


@jit
def _add_projected(
    matrix: FloatArray, coefficients: FloatArray, secondary: FloatArray, out: FloatArray
) -> None:
    """``out += secondary − matrixᵀ coefficients``: the null-space term ``N θ̇₀`` (eq. 4–5)."""
    rows, columns = matrix.shape
    for j in range(columns):
        value = secondary[j]
        for a in range(rows):
            value -= matrix[a, j] * coefficients[a]
        out[j] += value


@jit
def _secondary_gradient(
    settings: FloatArray,
    q: FloatArray,
    jacobian: FloatArray,
    weighted: FloatArray,
    w: float,
    secondary: FloatArray,
) -> float:
    """``θ̇₀ = Σ sense·β·∇f`` into ``secondary``; returns the joint-limit cost W (eq. 10)."""
    n = q.shape[0]
    for j in range(n):
        secondary[j] = 0.0
    beta_w = settings[Setting.MANIPULABILITY_GAIN]
    if beta_w != 0.0:
        _manipulability_gradient(jacobian, weighted, w, secondary)
        for j in range(n):
            secondary[j] *= beta_w
    beta_limits = settings[Setting.JOINT_LIMIT_GAIN]
    cost = 0.0
    for j in range(n):
        inverse_span = settings[SETTINGS_HEAD + n + j]
        scaled = (q[j] - settings[SETTINGS_HEAD + j]) * inverse_span
        cost += scaled * scaled
        # Minimised: θ̇₀ = −β ∂W/∂θ (eq. 11 with docs/paper.md's sign).
        secondary[j] -= beta_limits * 2.0 * scaled * inverse_span
    return cost


@inline_jit
def _task_velocity(
    settings: FloatArray,
    tool_frame: FloatArray,
    desired_position: FloatArray,
    desired_rotation: FloatArray,
    desired_twist: FloatArray,
    desired_euler: FloatArray,
    error: FloatArray,
    orientation_error: FloatArray,
    task: FloatArray,
) -> None:
    """Pose error ``X_d − X`` and the task velocity ``v_d + K_p (X_d − X)`` of eq. (6)–(7).

    ``error`` gets the position error and, by the feedback setting, the log-map rotation
    error or the paper's wrapped Euler difference; ``orientation_error`` always the log map.
    """
    actual_rotation = tool_frame[:, :3]
    so3_log_of_product(desired_rotation, actual_rotation, orientation_error)
    for a in range(3):
        error[a] = desired_position[a] - tool_frame[a, 3]
    if settings[Setting.FEEDBACK] == 0.0:
        copy_vector(orientation_error, error[3:])
    else:
        actual_euler = np.empty(3)
        _euler_zyx(actual_rotation, actual_euler)
        for a in range(3):
            error[3 + a] = _wrap_angle(desired_euler[a] - actual_euler[a])
    for a in range(6):
        task[a] = desired_twist[a] + settings[Setting.GAINS + a] * error[a]


@inline_jit
def _gram(jacobian: FloatArray, gram: FloatArray) -> None:
    """``J Jᵀ``, (6, 6), filled symmetrically."""
    n = jacobian.shape[1]
    for a in range(6):
        for c in range(a + 1):
            value = 0.0
            for j in range(n):
                value += jacobian[a, j] * jacobian[c, j]
            gram[a, c] = value
            gram[c, a] = value


@inline_jit
def _weighted_from_cholesky(
    jacobian: FloatArray,
    factor: FloatArray,
    gram_inverse: FloatArray,
    weighted: FloatArray,
    settings: FloatArray,
) -> float:
    """``(J Jᵀ)⁻¹ J`` into ``weighted``, for the manipulability gradient; returns w (eq. 8).

    ``weighted`` is left as it is where the settings have no manipulability gain: only
    the gradient reads it.
    """
    n = jacobian.shape[1]
    w = 1.0
    for a in range(6):
        w *= factor[a, a]
    if settings[Setting.MANIPULABILITY_GAIN] == 0.0:
        return w
    for a in range(6):
        for j in range(n):
            value = 0.0
            for c in range(6):
                value += gram_inverse[a, c] * jacobian[c, j]
            weighted[a, j] = value
    return w


@inline_jit
def _weighted_from_svd(
    jacobian: FloatArray,
    u: FloatArray,
    sigma: FloatArray,
    vt: FloatArray,
    in_rank: npt.NDArray[np.bool_],
    weighted: FloatArray,
) -> float:
    """The Jacobi SVD of J, its rank and ``U S⁻¹ Vᵀ = (J Jᵀ)⁻¹ J``; returns w (eq. 8).

    ``in_rank`` marks the σ above the reference's rank cut; ``weighted`` is 0 where J is
    rank-deficient (w has no gradient there).
    """
    n = jacobian.shape[1]
    _jacobi_svd(jacobian, u, sigma, vt)
    largest = 0.0
    # Π σ_i (eq. 8); 0 for fewer joints than task rows, as the reference.
    w = 1.0 if n >= 6 else 0.0
    for i in range(6):
        largest = max(largest, sigma[i])
        w *= sigma[i]
    # numerical_rank: σ above RANK_TOLERANCE of the largest.
    rank = 0
    for i in range(6):
        in_rank[i] = largest > 0.0 and sigma[i] > RANK_TOLERANCE * largest
        rank += 1 if in_rank[i] else 0
    for a in range(6):
        for j in range(n):
            value = 0.0
            if rank == 6:
                for i in range(6):
                    value += u[a, i] * vt[i, j] / sigma[i]
            weighted[a, j] = value
    return w


@inline_jit
def _solve_by_cholesky(
    settings: FloatArray,
    q: FloatArray,
    jacobian: FloatArray,
    gram: FloatArray,
    factor: FloatArray,
    gram_inverse: FloatArray,
    task: FloatArray,
    joint_velocity: FloatArray,
) -> tuple[bool, float, float]:
    """θ̇ of eq. (6)/(7) plus ``N θ̇₀`` where J is well conditioned.

    Args:
        settings: From :func:`pack_settings`.
        q: Joint positions [rad], (n,).
        jacobian: J, (6, n).
        gram: J Jᵀ, (6, 6).
        factor: Its Cholesky factor, (6, 6); overwritten by the damped one for DLS.
        gram_inverse: (J Jᵀ)⁻¹, (6, 6).
        task: ``v_d + K_p (X_d − X)``, (6,).
        joint_velocity: Output θ̇ [rad/s], (n,).

    Returns:
        Whether the damped factorisation succeeded, the manipulability w (eq. 8) and the
        joint-limit cost W (eq. 10).
    """
    n = q.shape[0]
    weighted = np.empty((6, n))
    w = _weighted_from_cholesky(jacobian, factor, gram_inverse, weighted, settings)
    coefficients = np.empty(6)
    if settings[Setting.SOLVER] == 1.0:
        damped = np.empty((6, 6))
        if not _cholesky(gram, settings[Setting.DAMPING_SQ], factor):
            return False, w, 0.0
        _inverse_from_cholesky(factor, damped)
        _product(damped, task, coefficients)
    else:
        _product(gram_inverse, task, coefficients)
    _transposed_product(jacobian, coefficients, joint_velocity)
    secondary = np.empty(n)
    cost = _secondary_gradient(settings, q, jacobian, weighted, w, secondary)
    # N θ̇₀ = θ̇₀ − Jᵀ A⁻¹ J θ̇₀.
    projected = np.empty(6)
    _product(jacobian, secondary, projected)
    _product(gram_inverse, projected, coefficients)
    _add_projected(jacobian, coefficients, secondary, joint_velocity)
    return True, w, cost


@inline_jit
def _solve_by_svd(
    settings: FloatArray,
    q: FloatArray,
    jacobian: FloatArray,
    task: FloatArray,
    joint_velocity: FloatArray,
) -> tuple[float, float]:
    """θ̇ of eq. (6)/(7) plus ``N θ̇₀`` from a Jacobi SVD, with the reference's rank cut.

    Returns:
        The manipulability w (eq. 8) and the joint-limit cost W (eq. 10).
    """
    n = q.shape[0]
    u = np.empty((6, 6))
    sigma = np.empty(6)
    vt = np.empty((6, n))
    in_rank = np.empty(6, dtype=np.bool_)
    weighted = np.empty((6, n))
    w = _weighted_from_svd(jacobian, u, sigma, vt, in_rank, weighted)
    coefficients = np.empty(6)
    _transposed_product(u, task, coefficients)
    dls = settings[Setting.SOLVER] == 1.0
    damping_sq = settings[Setting.DAMPING_SQ]
    for i in range(6):
        if dls:
            coefficients[i] = coefficients[i] * sigma[i] / (sigma[i] * sigma[i] + damping_sq)
        else:
            coefficients[i] = coefficients[i] / sigma[i] if in_rank[i] else 0.0
    _transposed_product(vt, coefficients, joint_velocity)
    secondary = np.empty(n)
    cost = _secondary_gradient(settings, q, jacobian, weighted, w, secondary)
    # N θ̇₀ = θ̇₀ − V_r V_rᵀ θ̇₀.
    _product(vt, secondary, coefficients)
    for i in range(6):
        if not in_rank[i]:
            coefficients[i] = 0.0
    _add_projected(vt, coefficients, secondary, joint_velocity)
    return w, cost


@inline_jit
def _integrate(joint_velocity: FloatArray, reference: FloatArray, dt: float) -> bool:
    """``reference += θ̇·dt`` (Section VI's outer loop) if θ̇ is finite; whether it was."""
    n = joint_velocity.shape[0]
    for j in range(n):
        if not math.isfinite(joint_velocity[j]):
            return False
    for j in range(n):
        reference[j] += joint_velocity[j] * dt
    return True


@inline_jit
def _report(
    diagnostics: FloatArray,
    tool_frame: FloatArray,
    error: FloatArray,
    orientation_error: FloatArray,
    w: float,
    cost: float,
) -> None:
    """The step's tool pose, errors, w (eq. 8) and W (eq. 10) into ``diagnostics``."""
    for a in range(3):
        diagnostics[Diagnostic.POSITION + a] = tool_frame[a, 3]
        diagnostics[Diagnostic.POSITION_ERROR + a] = error[a]
        diagnostics[Diagnostic.ORIENTATION_ERROR + a] = orientation_error[a]
        for c in range(3):
            diagnostics[Diagnostic.ROTATION + 3 * a + c] = tool_frame[a, c]
    diagnostics[Diagnostic.MANIPULABILITY] = w
    diagnostics[Diagnostic.JOINT_LIMIT_COST] = cost


@inline_jit
def _kinematics_and_task(
    placements: FloatArray,
    axes: FloatArray,
    tool: FloatArray,
    settings: FloatArray,
    q: FloatArray,
    desired_position: FloatArray,
    desired_rotation: FloatArray,
    desired_twist: FloatArray,
    desired_euler: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """FK, the geometric Jacobian and the task velocity of eq. (6)–(7): the start of a step.

    Returns:
        The joint frames, (n + 1, 3, 4), the tool's last; J, (6, n); the pose error
        ``X_d − X``, (6,); the log-map rotation error, (3,); ``v_d + K_p (X_d − X)``, (6,).
    """
    n = q.shape[0]
    frames = np.empty((n + 1, 3, 4))
    jacobian = np.empty((6, n))
    forward_kinematics(placements, axes, tool, q, frames)
    geometric_jacobian(frames, axes, jacobian)
    error = np.empty(6)
    orientation_error = np.empty(3)
    task = np.empty(6)
    _task_velocity(
        settings,
        frames[n],
        desired_position,
        desired_rotation,
        desired_twist,
        desired_euler,
        error,
        orientation_error,
        task,
    )
    return frames, jacobian, error, orientation_error, task


@jit
def clik_step(
    placements: FloatArray,
    axes: FloatArray,
    tool: FloatArray,
    settings: FloatArray,
    q: FloatArray,
    desired_position: FloatArray,
    desired_rotation: FloatArray,
    desired_twist: FloatArray,
    desired_euler: FloatArray,
    reference: FloatArray,
    dt: float,
    joint_velocity: FloatArray,
    diagnostics: FloatArray,
) -> bool:
    """One CLIK step (eq. 6–7 with the null-space term), as ``ClikController.step``.

    Kinematics, task velocity, the solve (Cholesky where J is well conditioned, else SVD,
    each with its null-space term), diagnostics and integration, each a helper above.

    Args:
        placements: The chain's fixed transforms, (n, 4, 4).
        axes: The chain's kernel axes, (n, 4).
        tool: The chain's tool transform, (4, 4).
        settings: From :func:`pack_settings`.
        q: Measured joint positions [rad], (n,).
        desired_position: p_d [m], (3,).
        desired_rotation: R_d, (3, 3).
        desired_twist: V_d [m/s, rad/s], (6,).
        desired_euler: ZYX Euler angles of R_d [rad], (3,), for the Euler feedback.
        reference: Joint reference [rad], (n,), integrated in place: ``+= θ̇·dt`` where θ̇
            is finite, as the outer loop of Section VI does.
        dt: Control period [s]; 0 leaves ``reference`` as it is.
        joint_velocity: Output θ̇ [rad/s], (n,).
        diagnostics: Output, laid out as :class:`Diagnostic`.

    Returns:
        Whether θ̇ is finite.
    """
    n = q.shape[0]
    frames, jacobian, error, orientation_error, task = _kinematics_and_task(
        placements,
        axes,
        tool,
        settings,
        q,
        desired_position,
        desired_rotation,
        desired_twist,
        desired_euler,
    )
    tool_frame = frames[n]

    gram = np.empty((6, 6))
    _gram(jacobian, gram)
    factor = np.zeros((6, 6))
    gram_inverse = np.empty((6, 6))
    if _well_conditioned_inverse(gram, factor, gram_inverse):
        solved, w, cost = _solve_by_cholesky(
            settings, q, jacobian, gram, factor, gram_inverse, task, joint_velocity
        )
        if not solved:
            return False
        diagnostics[Diagnostic.USED_SVD] = 0.0
    else:
        w, cost = _solve_by_svd(settings, q, jacobian, task, joint_velocity)
        diagnostics[Diagnostic.USED_SVD] = 1.0

    _report(diagnostics, tool_frame, error, orientation_error, w, cost)
    return _integrate(joint_velocity, reference, dt)


@inline_jit
def _secondary_velocity(
    settings: FloatArray, q: FloatArray, jacobian: FloatArray, secondary: FloatArray
) -> tuple[float, float, bool]:
    """θ̇₀ = Σ sense·β·∇f into ``secondary``, by Cholesky or, if J is ill-conditioned, SVD.

    Returns:
        w (eq. 8), the joint-limit cost W (eq. 10) and whether the SVD was used.
    """
    n = q.shape[0]
    gram = np.empty((6, 6))
    _gram(jacobian, gram)
    factor = np.zeros((6, 6))
    gram_inverse = np.empty((6, 6))
    weighted = np.empty((6, n))
    used_svd = not _well_conditioned_inverse(gram, factor, gram_inverse)
    if used_svd:
        u = np.empty((6, 6))
        sigma = np.empty(6)
        vt = np.empty((6, n))
        in_rank = np.empty(6, dtype=np.bool_)
        w = _weighted_from_svd(jacobian, u, sigma, vt, in_rank, weighted)
    else:
        w = _weighted_from_cholesky(jacobian, factor, gram_inverse, weighted, settings)
    cost = _secondary_gradient(settings, q, jacobian, weighted, w, secondary)
    return w, cost, used_svd


@inline_jit
def _compensate_curvature(
    placements: FloatArray,
    axes: FloatArray,
    tool: FloatArray,
    q: FloatArray,
    tool_frame: FloatArray,
    jacobian: FloatArray,
    velocity: FloatArray,
    dt: float,
    task: FloatArray,
) -> None:
    """``task −= ρ(q, θ̇ dt)/dt``, the curvature of one period at ``velocity`` (θ̇_prev).

    As ``ClikController.curvature_remainder``: ``ρ = [p(q + θ̇ dt) − p(q),
    log(R(q + θ̇ dt) R(q)ᵀ)] − J θ̇ dt``.
    """
    n = q.shape[0]
    moved_q = np.empty(n)
    for j in range(n):
        moved_q[j] = q[j] + velocity[j] * dt
    moved = np.empty((n + 1, 3, 4))
    forward_kinematics(placements, axes, tool, moved_q, moved)
    turn = np.empty(3)
    so3_log_of_product(moved[n, :, :3], tool_frame[:, :3], turn)
    for a in range(6):
        displacement = moved[n, a, 3] - tool_frame[a, 3] if a < 3 else turn[a - 3]
        linear = 0.0
        for j in range(n):
            linear += jacobian[a, j] * velocity[j]
        task[a] -= displacement / dt - linear


@jit
def hard_clik_step(
    placements: FloatArray,
    axes: FloatArray,
    tool: FloatArray,
    settings: FloatArray,
    hard: FloatArray,
    q_min: FloatArray,
    q_max: FloatArray,
    v_max: FloatArray,
    q: FloatArray,
    box_position: FloatArray,
    desired_position: FloatArray,
    desired_rotation: FloatArray,
    desired_twist: FloatArray,
    desired_euler: FloatArray,
    previous_velocity: FloatArray,
    reference: FloatArray,
    dt: float,
    integrate: bool,
    joint_velocity: FloatArray,
    diagnostics: FloatArray,
    scales: FloatArray,
    saturated_by: IntArray,
) -> bool:
    """One hard-limit CLIK step, as ``ClikController.step`` with ``solver="sns"`` or ``"qp"``.

    Kinematics and task velocity as :func:`clik_step` (less the predicted curvature ``ρ/dt``
    where compensated, :func:`_compensate_curvature`), θ̇₀ from the objectives, the box of
    :func:`pyclik.control.bounds.velocity_box_kernel`, SNS over the priority levels
    (:func:`pyclik.control.compiled_sns.sns_kernel`) or the weighted QP
    (:func:`pyclik.control.active_set_qp.least_squares_qp_kernel`, without θ̇₀, as
    ``ClikController``'s ``"qp"``) and integration, in one call. The QP reports a scale
    of 1 for every level, and a joint within
    :data:`~pyclik.control.sns.SATURATION_TOLERANCE` of a bound as saturated by level 0.

    Args:
        placements: The chain's fixed transforms, (n, 4, 4).
        axes: The chain's kernel axes, (n, 4).
        tool: The chain's tool transform, (4, 4).
        settings: From :func:`pack_settings`; λ² is SNS's λ²_max.
        hard: From :func:`pack_hard_settings`.
        q_min: The chain's lower position limits [rad], (n,).
        q_max: Its upper position limits [rad], (n,).
        v_max: Its velocity limits [rad/s], (n,).
        q: Measured joint positions [rad], (n,).
        box_position: Joint positions [rad], (n,), the box's position and braking bounds
            are taken at: the commanded reference where an outer loop integrates one that
            the arm lags behind, so that the reference stays inside the limits whatever
            the lag; ``q`` where the two are one.
        desired_position: p_d [m], (3,).
        desired_rotation: R_d, (3, 3).
        desired_twist: V_d [m/s, rad/s], (6,).
        desired_euler: ZYX Euler angles of R_d [rad], (3,).
        previous_velocity: θ̇ of the last period [rad/s], (n,), for the acceleration limit
            and the curvature compensation.
        reference: Joint reference [rad], (n,), ``+= θ̇·dt`` when ``integrate``.
        dt: Control period [s], > 0.
        integrate: Whether to integrate ``reference``.
        joint_velocity: Output θ̇ [rad/s], (n,).
        diagnostics: Output, laid out as :class:`Diagnostic`.
        scales: Output scale per level, (L + 1,) at least, θ̇₀'s after the levels.
        saturated_by: Output (n,), as :attr:`pyclik.control.sns.SnsResult.saturated_by`.

    Returns:
        Whether θ̇ is finite.
    """
    n = q.shape[0]
    frames, jacobian, error, orientation_error, task = _kinematics_and_task(
        placements,
        axes,
        tool,
        settings,
        q,
        desired_position,
        desired_rotation,
        desired_twist,
        desired_euler,
    )
    tool_frame = frames[n]
    if hard[Hard.CURVATURE_COMPENSATION] == 1.0:
        _compensate_curvature(
            placements, axes, tool, q, tool_frame, jacobian, previous_velocity, dt, task
        )
    secondary = np.empty(n)
    w, cost, used_svd = _secondary_velocity(settings, q, jacobian, secondary)
    lower = np.empty(n)
    upper = np.empty(n)
    velocity_box_kernel(
        box_position, q_min, q_max, v_max, hard[HARD_HEAD:], previous_velocity, dt, lower, upper
    )
    levels = int(hard[Hard.LEVELS])
    level_ends = np.empty(levels, dtype=np.int64)
    for k in range(levels):
        level_ends[k] = int(hard[Hard.LEVEL_ENDS + k])
    m = level_ends[levels - 1]
    stacked = np.empty((m, n))
    targets = np.empty(m)
    for i in range(m):
        row = int(hard[Hard.ROWS + i])
        targets[i] = task[row]
        for j in range(n):
            stacked[i, j] = jacobian[row, j]
    damping = np.zeros(levels + 1)
    if hard[Hard.SOLVER] == _QP_SOLVER:
        _weighted_solve(stacked, targets, level_ends, hard, settings, lower, upper, joint_velocity)
        for k in range(levels + 1):
            scales[k] = 1.0
        for j in range(n):
            at_bound = (
                abs(joint_velocity[j] - lower[j]) <= SATURATION_TOLERANCE
                or abs(joint_velocity[j] - upper[j]) <= SATURATION_TOLERANCE
            )
            saturated_by[j] = 0 if at_bound else -1
    else:
        sns_kernel(
            stacked,
            targets,
            level_ends,
            lower,
            upper,
            secondary,
            hard[Hard.SECONDARY] == 1.0,
            hard[Hard.THRESHOLD],
            settings[Setting.DAMPING_SQ],
            TYPED_ZERO,  # no hard level: the controller has no constraints
            joint_velocity,
            scales,
            saturated_by,
            damping,
        )
    _report(diagnostics, tool_frame, error, orientation_error, w, cost)
    diagnostics[Diagnostic.USED_SVD] = 1.0 if used_svd else 0.0
    diagnostics[Diagnostic.TASK_DAMPING_SQ] = np.max(damping[:levels])
    return _integrate(joint_velocity, reference, dt if integrate else 0.0)


@inline_jit
def _weighted_solve(
    stacked: FloatArray,
    targets: FloatArray,
    level_ends: IntArray,
    hard: FloatArray,
    settings: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    joint_velocity: FloatArray,
) -> None:
    """``"qp"``'s θ̇ into ``joint_velocity``: NaN where the solver stops short of the optimum.

    It always reaches it (a box with ``lower <= upper`` is feasible and δ > 0 makes the
    cost strictly convex); NaN makes the step report a non-finite θ̇ rather than a wrong one.
    """
    n = joint_velocity.shape[0]
    levels = level_ends.shape[0]
    weights = np.empty(levels)
    for k in range(levels):
        weights[k] = hard[Hard.WEIGHTS + k]
    float_size, int_size = least_squares_workspace_sizes(n)
    status, _, _ = least_squares_qp_kernel(
        stacked,
        targets,
        level_ends,
        weights,
        settings[Setting.DAMPING_SQ],
        lower,
        upper,
        # bool() and int(): constants would be typed as literals and compile the QP kernels
        # once more for them, as solve_qp's and the stack's calls do not.
        bool(False),  # noqa: UP018 (the literal False is what must not reach numba)
        int(DEFAULT_MAX_ITERATIONS),
        joint_velocity,
        np.zeros(n, dtype=np.int64),
        np.empty(float_size),
        np.empty(int_size, dtype=np.int64),
    )
    if status != _OPTIMAL:
        for j in range(n):
            joint_velocity[j] = math.nan


def pack_constants(controller: ClikController) -> FloatArray:
    """Everything a compiled step needs that is fixed per controller, as one vector.

    The chain's placements (16 n), kernel axes (4 n: axis and kind) and tool (16), its
    position limits q_min and q_max [rad] and velocity limits [rad/s] (n each), then
    :func:`pack_settings` and :func:`pack_hard_settings`: one argument where eight cost
    about 60 ns each to pass from Python (:func:`packed_clik_step`, :func:`packed_hard_step`).

    Raises:
        InvalidInputError: As :func:`pack_settings`.
    """
    chain = controller.chain
    return np.concatenate(
        [
            np.ravel(chain.placements),
            np.ravel(chain.kernel_axes),
            np.ravel(chain.tool),
            chain.lower,
            chain.upper,
            chain.velocity_limits,
            pack_settings(controller),
            pack_hard_settings(controller),
        ]
    )


@inline_jit
def _unpack_constants(
    constants: FloatArray, n: int
) -> tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray
]:
    """Views of :func:`pack_constants`.

    Returns:
        Placements, axes, tool, q_min, q_max, v_max, settings and hard settings.
    """
    placements = constants[: 16 * n].reshape((n, 4, 4))
    offset = 16 * n
    axes = constants[offset : offset + 4 * n].reshape((n, 4))
    offset += 4 * n
    tool = constants[offset : offset + 16].reshape((4, 4))
    offset += 16
    q_min = constants[offset : offset + n]
    q_max = constants[offset + n : offset + 2 * n]
    v_max = constants[offset + 2 * n : offset + 3 * n]
    offset += 3 * n
    settings = constants[offset : offset + SETTINGS_HEAD + 2 * n]
    hard = constants[offset + SETTINGS_HEAD + 2 * n :]
    return placements, axes, tool, q_min, q_max, v_max, settings, hard


@jit
def packed_clik_step(
    constants: FloatArray,
    q: FloatArray,
    desired_position: FloatArray,
    desired_rotation: FloatArray,
    desired_twist: FloatArray,
    desired_euler: FloatArray,
    reference: FloatArray,
    dt: float,
    joint_velocity: FloatArray,
    diagnostics: FloatArray,
) -> bool:
    """:func:`clik_step` with the controller's constants in one vector (:func:`pack_constants`)."""
    placements, axes, tool, _, _, _, settings, _ = _unpack_constants(constants, q.shape[0])
    return clik_step(
        placements,
        axes,
        tool,
        settings,
        q,
        desired_position,
        desired_rotation,
        desired_twist,
        desired_euler,
        reference,
        dt,
        joint_velocity,
        diagnostics,
    )


@jit
def packed_hard_step(
    constants: FloatArray,
    q: FloatArray,
    desired_position: FloatArray,
    desired_rotation: FloatArray,
    desired_twist: FloatArray,
    desired_euler: FloatArray,
    previous_velocity: FloatArray,
    reference: FloatArray,
    box_position: FloatArray,
    dt: float,
    integrate: bool,
    joint_velocity: FloatArray,
    outputs: FloatArray,
    saturated_by: IntArray,
) -> bool:
    """:func:`hard_clik_step` with the constants in one vector (:func:`pack_constants`).

    ``outputs`` holds the diagnostics (:class:`Diagnostic`), then the scale per level.
    """
    n = q.shape[0]
    placements, axes, tool, q_min, q_max, v_max, settings, hard = _unpack_constants(constants, n)
    return hard_clik_step(
        placements,
        axes,
        tool,
        settings,
        hard,
        q_min,
        q_max,
        v_max,
        q,
        box_position,
        desired_position,
        desired_rotation,
        desired_twist,
        desired_euler,
        previous_velocity,
        reference,
        dt,
        integrate,
        joint_velocity,
        outputs[:DIAGNOSTICS_SIZE],
        outputs[DIAGNOSTICS_SIZE:],
        saturated_by,
    )


@dataclass(frozen=True, eq=False)
class CompiledStepResult:
    """Diagnostics of the last compiled step (the fields of ``StepResult`` it computes).

    Attributes:
        position: Tool position [m], (3,).
        rotation: Tool rotation, (3, 3).
        position_error: ``p_d − p`` [m], (3,).
        orientation_error: ``log(R_d Rᵀ)`` [rad], (3,).
        manipulability: ``sqrt(det(J Jᵀ))``.
        joint_limit_cost: W of eq. (10), 0 without joint-limit avoidance.
        used_svd: Whether J was too ill-conditioned for the Cholesky path.
        saturated: Joints held at a bound of the box (``"sns"``, ``"qp"``), in index order.
        task_scales: Scale of each priority level (``"sns"``), empty otherwise.
        dropped_levels: Priority levels with scale 0 (``"sns"``).
        task_damping_sq: Largest λ² SNS's adaptive damping applied to a task level, 0
            where none was damped (``"sns"``; 0 for the other solvers).
    """

    position: FloatArray
    rotation: FloatArray
    position_error: FloatArray
    orientation_error: FloatArray
    manipulability: float
    joint_limit_cost: float
    used_svd: bool
    saturated: tuple[int, ...] = ()
    task_scales: tuple[float, ...] = ()
    dropped_levels: tuple[int, ...] = ()
    task_damping_sq: float = 0.0


class CompiledController:
    """A :class:`~pyclik.control.controller.ClikController` run through the compiled step.

    Build it once per controller; each :meth:`step` is one call into machine code. The
    controller's settings are copied at construction.

    Args:
        controller: The reference controller, whose chain and settings are used.

    Raises:
        InvalidInputError: The controller has an objective the compiled step does not know.
    """

    def __init__(self, controller: ClikController) -> None:
        self.controller = controller
        chain = controller.chain
        self.constants = pack_constants(controller)
        """The controller's chain and settings as the kernels take them (:func:`pack_constants`)."""
        self._hard = controller.hard
        self._outputs = np.zeros(DIAGNOSTICS_SIZE + MAX_LEVELS + 1)
        self._diagnostics = self._outputs[:DIAGNOSTICS_SIZE]
        self._scales = self._outputs[DIAGNOSTICS_SIZE:]
        self._no_reference = np.zeros(chain.dof)
        self._saturated_by = np.full(chain.dof, -1, dtype=np.int64)
        self._vector_shape = (chain.dof,)

    def step(
        self,
        q: FloatArray,
        desired: TrajectorySample,
        reference: FloatArray | None = None,
        dt: float = 0.0,
        previous_velocity: FloatArray | None = None,
        *,
        box_position: FloatArray | None = None,
    ) -> FloatArray:
        """Joint velocity θ̇ [rad/s] at measured ``q`` [rad], as ``ClikController.step``.

        The kernels index their arrays unchecked, so every array is checked once per call
        (about 0.1 µs each): ``desired`` must be a :class:`TrajectorySample` (which checks
        its own arrays), the vectors float64 arrays of the chain's size, C-contiguous and
        writable; an input that is not (a list, float32, read-only or strided) is
        converted, a complex or misshapen one refused. ``reference``, updated in place,
        is refused unless it is such an array already. The values are not checked: a
        non-finite θ̇ raises.

        Args:
            q: Measured joint positions [rad], (n,).
            desired: Desired pose and twist.
            reference: Joint reference [rad], (n,), updated in place to
                ``reference + θ̇·dt`` (the integration of the outer loop); None for none.
            dt: Control period [s] of that integration; a hard solver needs it (> 0) for its
                box even without ``reference``.
            previous_velocity: θ̇ of the last period [rad/s], (n,); a hard solver with an
                acceleration limit needs it, and curvature compensation predicts with it
                (None: zeros, no compensation).
            box_position: A hard solver: the joint positions [rad], (n,), the box's position and
                braking bounds are taken from; default ``q``. An outer loop that integrates
                a reference the arm lags behind passes that reference, so that
                ``reference + θ̇ dt`` stays inside the limits.

        Raises:
            InvalidInputError: ``desired`` not a :class:`TrajectorySample`; a vector of the
                wrong size, complex or not numbers; a ``reference`` that is not a writable
                float64 array; a hard solver without a positive ``dt``, or with an acceleration
                limit and no ``previous_velocity``.
            NumericalError: θ̇ is not finite; no command is returned.
        """
        shape = self._vector_shape
        if not isinstance(desired, TrajectorySample):
            raise InvalidInputError(
                f"{self.controller.chain.name}: desired: expected a TrajectorySample, got "
                f"{type(desired).__name__}"
            )
        if not is_kernel_array(q, shape):
            q = self._vector("q [rad]", q)
        if reference is not None and not is_kernel_array(reference, shape):
            self._refuse_reference(reference)
        if previous_velocity is not None and not is_kernel_array(previous_velocity, shape):
            previous_velocity = self._vector("previous_velocity [rad/s]", previous_velocity)
        if box_position is not None and not is_kernel_array(box_position, shape):
            box_position = self._vector("box_position [rad]", box_position)
        joint_velocity = np.empty(shape[0])
        if self._hard:
            self._hard_step(
                q, desired, reference, dt, previous_velocity, box_position, joint_velocity
            )
            return joint_velocity
        if not packed_clik_step(
            self.constants,
            q,
            desired.position,
            desired.rotation,
            desired.twist,
            desired.euler,
            self._no_reference if reference is None else reference,
            dt if reference is not None else 0.0,
            joint_velocity,
            self._diagnostics,
        ):
            raise NumericalError(
                f"{self.controller.chain.name}: the compiled CLIK step gave a non-finite "
                f"joint velocity at t = {desired.time:g} s, q = {q.tolist()}"
            )
        return joint_velocity

    def _vector(self, name: str, value: object) -> FloatArray:
        """``value`` converted to a float64 vector of the chain's size, or refused."""
        return as_kernel_array(f"{self.controller.chain.name}: {name}", value, self._vector_shape)

    def _refuse_reference(self, value: object) -> NoReturn:
        """Raise for ``reference``, which the step cannot update in place."""
        given = (
            f"{value.dtype} array of shape {value.shape}"
            + ("" if value.flags.writeable else ", read-only")
            + ("" if value.flags.c_contiguous else ", not contiguous")
            if isinstance(value, np.ndarray)
            else type(value).__name__
        )
        raise InvalidInputError(
            f"{self.controller.chain.name}: reference [rad]: expected a writable, contiguous "
            f"float64 array of shape ({self.controller.chain.dof},), updated in place, got "
            f"{given}"
        )

    def _hard_step(
        self,
        q: FloatArray,
        desired: TrajectorySample,
        reference: FloatArray | None,
        dt: float,
        previous_velocity: FloatArray | None,
        box_position: FloatArray | None,
        joint_velocity: FloatArray,
    ) -> None:
        """:meth:`step` through :func:`packed_hard_step`."""
        controller = self.controller
        if not dt > 0.0:
            raise InvalidInputError(
                f"{controller.chain.name}: solver {str(controller.solver)!r} needs the control "
                f"period dt [s] > 0 "
                f"for its joint-velocity box, got {dt!r}"
            )
        if previous_velocity is None:
            if controller.acceleration_limit is not None:
                raise InvalidInputError(
                    f"{controller.chain.name}: previous_velocity [rad/s]: expected the last "
                    "period's θ̇ (n,) with an acceleration limit, got None"
                )
            previous_velocity = self._no_reference
        if not packed_hard_step(
            self.constants,
            q,
            desired.position,
            desired.rotation,
            desired.twist,
            desired.euler,
            previous_velocity,
            self._no_reference if reference is None else reference,
            q if box_position is None else box_position,
            dt,
            reference is not None,
            joint_velocity,
            self._outputs,
            self._saturated_by,
        ):
            raise NumericalError(
                f"{controller.chain.name}: the compiled {str(controller.solver).upper()} step "
                f"gave a non-finite joint velocity at t = {desired.time:g} s, q = {q.tolist()}"
            )

    @property
    def diagnostics(self) -> FloatArray:
        """The last step's diagnostics, indexed by :class:`Diagnostic` (a live view)."""
        return self._diagnostics

    @property
    def last(self) -> CompiledStepResult:
        """Diagnostics of the last :meth:`step`."""
        d = self._diagnostics
        hard: dict[str, Any] = {}
        if self._hard:
            hard["saturated"] = tuple(int(j) for j in np.flatnonzero(self._saturated_by >= 0))
        if self.controller.solver is SolverKind.SNS:
            scales = self._scales[: len(self.controller.priorities)]
            hard |= {
                "task_scales": tuple(float(x) for x in scales),
                "dropped_levels": tuple(int(k) for k in np.flatnonzero(scales == 0.0)),
                "task_damping_sq": float(d[Diagnostic.TASK_DAMPING_SQ]),
            }
        return CompiledStepResult(
            position=d[Diagnostic.POSITION : Diagnostic.POSITION + 3].copy(),
            rotation=d[Diagnostic.ROTATION : Diagnostic.ROTATION + 9].reshape(3, 3).copy(),
            position_error=d[Diagnostic.POSITION_ERROR : Diagnostic.POSITION_ERROR + 3].copy(),
            orientation_error=d[
                Diagnostic.ORIENTATION_ERROR : Diagnostic.ORIENTATION_ERROR + 3
            ].copy(),
            manipulability=float(d[Diagnostic.MANIPULABILITY]),
            joint_limit_cost=float(d[Diagnostic.JOINT_LIMIT_COST]),
            used_svd=bool(d[Diagnostic.USED_SVD]),
            **hard,
        )
