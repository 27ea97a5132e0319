"""The SNS solver of :mod:`pyclik.control.sns` compiled with numba, for the per-step loop.

The same algorithm step for step, held to the numpy reference by the tests. Where the
reference takes an SVD of each restricted task ``M = J_k P`` (m_k, n), the kernel
diagonalises ``M Mᵀ = U diag(σ²) Uᵀ`` (m_k, m_k) by cyclic Jacobi rotations (Golub & Van
Loan, Matrix Computations, 4th ed., Algorithm 8.5.3) and forms the damped inverse as
``Mᵀ U diag(1/(σ² + λ²)) Uᵀ``, which equals ``V diag(σ/(σ² + λ²)) Uᵀ``. Squaring M resolves
a singular value only down to ``sqrt(ε_machine) σ_max``, far below
:data:`~pyclik.control.sns.RANK_TOLERANCE` and the damping threshold ε, so both routes take
the same decisions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from pyclik._jit import inline_jit, jit
from pyclik.control.sns import (
    BOX_TOLERANCE,
    DEFAULT_MAX_DAMPING_SQ,
    DEFAULT_THRESHOLD,
    RANK_TOLERANCE,
    REFINEMENT_ITERATIONS_PER_JOINT,
    SATURATION_TOLERANCE,
    SCALE_TOLERANCE,
    IntArray,
    SnsProblem,
    SnsResult,
    Task,
)
from pyclik.errors import NumericalError
from pyclik.typing import FloatArray

_JACOBI_SWEEPS = 30


def compiled_sns_solve(
    tasks: Sequence[Task],
    lower: Any,
    upper: Any,
    *,
    secondary: Any = None,
    threshold: float = DEFAULT_THRESHOLD,
    max_damping_sq: float = DEFAULT_MAX_DAMPING_SQ,
) -> SnsResult:
    """:func:`pyclik.control.sns.sns_solve` through the compiled kernel :func:`sns_kernel`.

    Raises:
        InvalidInputError: See :meth:`pyclik.control.sns.SnsProblem.check`.
        NumericalError: The kernel returned a non-finite θ̇ (it never should).
    """
    problem = SnsProblem.check(tasks, lower, upper, secondary, threshold, max_damping_sq)
    n = problem.lower.shape[0]
    n_tasks = problem.level_ends.shape[0]
    velocity = np.empty(n)
    scales = np.empty(n_tasks + 1)
    saturated_by = np.empty(n, dtype=np.int64)
    damping = np.empty(n_tasks + 1)
    if not sns_kernel(
        problem.jacobians,
        problem.velocities,
        problem.level_ends,
        problem.lower,
        problem.upper,
        problem.secondary,
        problem.has_secondary,
        problem.threshold,
        problem.max_damping_sq,
        velocity,
        scales,
        saturated_by,
        damping,
    ):
        raise NumericalError(f"compiled_sns_solve: non-finite θ̇ {velocity.tolist()}")
    levels = n_tasks + (1 if problem.has_secondary else 0)
    return SnsResult(
        joint_velocity=velocity,
        task_scales=scales[:n_tasks].copy(),
        secondary_scale=float(scales[n_tasks]) if problem.has_secondary else None,
        saturated_by=saturated_by,
        damping_sq=damping[:levels].copy(),
    )


@jit
def _matmul(a: FloatArray, b: FloatArray, out: FloatArray) -> None:
    """``out = a b``; loops beat a BLAS call at these sizes and need no SciPy."""
    rows, inner = a.shape
    columns = b.shape[1]
    for i in range(rows):
        for j in range(columns):
            value = 0.0
            for p in range(inner):
                value += a[i, p] * b[p, j]
            out[i, j] = value


@inline_jit
def _restrict(
    jacobian: FloatArray, projector: FloatArray, free: Any, diagonal: bool, out: FloatArray
) -> None:
    """``out = J P``, with ``diagonal`` where P is ``diag(free)`` (no task lies above).

    Then the product only zeroes the saturated joints' columns: O(m n) instead of O(m n²).
    """
    if not diagonal:
        _matmul(jacobian, projector, out)
        return
    for i in range(jacobian.shape[0]):
        for j in range(jacobian.shape[1]):
            out[i, j] = jacobian[i, j] if free[j] else 0.0


@jit
def _matvec(a: FloatArray, x: FloatArray, out: FloatArray) -> None:
    """``out = a x``."""
    rows, inner = a.shape
    for i in range(rows):
        value = 0.0
        for p in range(inner):
            value += a[i, p] * x[p]
        out[i] = value


@jit
def _frobenius(matrix: FloatArray) -> float:
    """``‖matrix‖_F``, the size against which :data:`RANK_TOLERANCE` cuts the rank."""
    total = 0.0
    for i in range(matrix.shape[0]):
        for j in range(matrix.shape[1]):
            total += matrix[i, j] * matrix[i, j]
    return math.sqrt(total)


@jit
def _adaptive_damping_sq(sigma_min: float, threshold: float, max_damping_sq: float) -> float:
    """As :func:`pyclik.control.sns.adaptive_damping_sq`."""
    if sigma_min >= threshold:
        return 0.0
    ratio = sigma_min / threshold
    return (1.0 - ratio * ratio) * max_damping_sq


@jit
def _symmetric_eigen(a: FloatArray, vectors: FloatArray) -> None:
    """Diagonalise the symmetric ``a`` in place (cyclic Jacobi); eigenvectors as columns."""
    m = a.shape[0]
    for i in range(m):
        for k in range(m):
            vectors[i, k] = 1.0 if i == k else 0.0
    for _sweep in range(_JACOBI_SWEEPS):
        off = 0.0
        scale = 0.0
        for i in range(m):
            scale += a[i, i] * a[i, i]
            for k in range(i + 1, m):
                off += a[i, k] * a[i, k]
        if off <= 1e-32 * scale or off == 0.0:
            return
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(m):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(m):
                    vkp, vkq = vectors[k, p], vectors[k, q]
                    vectors[k, p] = c * vkp - s * vkq
                    vectors[k, q] = s * vkp + c * vkq


@inline_jit
def _smallest_eigenvalue(
    g00: float, g01: float, g02: float, g11: float, g12: float, g22: float, m: int
) -> float:
    """The smallest eigenvalue of a symmetric m × m matrix, m <= 3, in closed form.

    For m = 3 the trigonometric solution of the characteristic cubic (Smith, "Eigenvalues
    of a symmetric 3 × 3 matrix", Commun. ACM 4(4), 1961); its error is about
    ``ε_machine`` times the largest eigenvalue, as for the Jacobi method it replaces.
    """
    if m == 1:
        return g00
    if m == 2:
        half = 0.5 * (g00 - g11)
        return 0.5 * (g00 + g11) - math.sqrt(half * half + g01 * g01)
    off = g01 * g01 + g02 * g02 + g12 * g12
    mean = (g00 + g11 + g22) / 3.0
    spread = (g00 - mean) ** 2 + (g11 - mean) ** 2 + (g22 - mean) ** 2 + 2.0 * off
    if spread == 0.0:
        return mean
    p = math.sqrt(spread / 6.0)
    b00, b11, b22 = (g00 - mean) / p, (g11 - mean) / p, (g22 - mean) / p
    b01, b02, b12 = g01 / p, g02 / p, g12 / p
    half_det = 0.5 * (
        b00 * (b11 * b22 - b12 * b12)
        - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02)
    )
    angle = math.acos(min(1.0, max(-1.0, half_det))) / 3.0
    return mean + 2.0 * p * math.cos(angle + 2.0 * math.pi / 3.0)


@inline_jit
def _full_rank_damped_inverse(
    matrix: FloatArray,
    size: float,
    threshold: float,
    max_damping_sq: float,
    inverse: FloatArray,
) -> float:
    """:func:`_damped_inverse` of a full-rank matrix of at most 3 rows, without allocating.

    ``Mᵀ (M Mᵀ + λ²I)⁻¹`` with the inverse of the (padded) 3 × 3 matrix from its adjugate,
    σ_min² from :func:`_smallest_eigenvalue`.

    Returns:
        The λ² used, or −1 where M is rank-deficient (nothing written).
    """
    m, n = matrix.shape
    g = np.zeros(6)
    # g: 00, 01, 02, 11, 12, 22 of M Mᵀ.
    for j in range(n):
        x0 = matrix[0, j]
        x1 = matrix[1, j] if m > 1 else 0.0
        x2 = matrix[2, j] if m > 2 else 0.0
        g[0] += x0 * x0
        g[1] += x0 * x1
        g[2] += x0 * x2
        g[3] += x1 * x1
        g[4] += x1 * x2
        g[5] += x2 * x2
    smallest = _smallest_eigenvalue(g[0], g[1], g[2], g[3], g[4], g[5], m)
    if not (size > 0.0 and smallest > (RANK_TOLERANCE * size) ** 2):
        return -1.0
    damping_sq = _adaptive_damping_sq(math.sqrt(smallest), threshold, max_damping_sq)
    a00 = g[0] + damping_sq
    a11 = g[3] + damping_sq if m > 1 else 1.0
    a22 = g[5] + damping_sq if m > 2 else 1.0
    a01, a02, a12 = g[1], g[2], g[4]
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    scale = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
    for j in range(n):
        x0 = matrix[0, j]
        x1 = matrix[1, j] if m > 1 else 0.0
        x2 = matrix[2, j] if m > 2 else 0.0
        inverse[j, 0] = (x0 * c00 + x1 * c01 + x2 * c02) * scale
        if m > 1:
            inverse[j, 1] = (x0 * c01 + x1 * c11 + x2 * c12) * scale
        if m > 2:
            inverse[j, 2] = (x0 * c02 + x1 * c12 + x2 * c22) * scale
    return damping_sq


@jit
def _damped_inverse(
    matrix: FloatArray,
    size: float,
    threshold: float,
    max_damping_sq: float,
    inverse: FloatArray,
) -> tuple[int, float]:
    """As :func:`pyclik.control.sns.damped_inverse`, into ``inverse`` (n, m).

    Up to 3 rows at full rank in closed form (:func:`_full_rank_damped_inverse`); else by
    the Jacobi eigen-decomposition of ``M Mᵀ`` over its numerical rank.
    """
    m, n = matrix.shape
    if m <= 3:
        damping_sq = _full_rank_damped_inverse(matrix, size, threshold, max_damping_sq, inverse)
        if damping_sq >= 0.0:
            return m, damping_sq
    gram = np.empty((m, m))
    for i in range(m):
        for k in range(i + 1):
            value = 0.0
            for j in range(n):
                value += matrix[i, j] * matrix[k, j]
            gram[i, k] = value
            gram[k, i] = value
    vectors = np.empty((m, m))
    _symmetric_eigen(gram, vectors)
    cutoff = (RANK_TOLERANCE * size) ** 2
    rank = 0
    smallest = math.inf
    for i in range(m):
        if size > 0.0 and gram[i, i] > cutoff:
            rank += 1
            smallest = min(smallest, gram[i, i])
    damping_sq = 0.0
    if rank > 0:
        damping_sq = _adaptive_damping_sq(math.sqrt(smallest), threshold, max_damping_sq)
    # U diag(1/(σ² + λ²)) Uᵀ over the rank, then Mᵀ times it.
    weights = np.zeros((m, m))
    for i in range(m):
        if size > 0.0 and gram[i, i] > cutoff:
            gain = 1.0 / (gram[i, i] + damping_sq)
            for a in range(m):
                for b in range(m):
                    weights[a, b] += vectors[a, i] * gain * vectors[b, i]
    for j in range(n):
        for b in range(m):
            value = 0.0
            for a in range(m):
                value += matrix[a, j] * weights[a, b]
            inverse[j, b] = value
    return rank, damping_sq


@jit
def _compensate(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    above: IntArray,
    n_above: int,
    free: Any,
    moves: FloatArray,
    threshold: float,
    max_damping_sq: float,
    correction: FloatArray,
    projector: FloatArray,
) -> int:
    """As the reference's ``_compensate``; the tasks above are ``above[:n_above]``."""
    n = moves.shape[0]
    for i in range(n):
        correction[i] = 0.0 if free[i] else moves[i]
        for j in range(n):
            projector[i, j] = 1.0 if (i == j and free[i]) else 0.0
    rank = 0
    for level in range(n_above):
        first, last = starts[above[level]], ends[above[level]]
        rows = last - first
        restricted = np.empty((rows, n))
        _restrict(jacobians[first:last], projector, free, level == 0, restricted)
        inverse = np.empty((n, rows))
        size = _frobenius(jacobians[first:last])
        task_rank, _ = _damped_inverse(restricted, size, threshold, max_damping_sq, inverse)
        seen = np.empty(rows)
        _matvec(jacobians[first:last], correction, seen)
        # correction -= inverse seen; projector -= inverse restricted.
        for i in range(n):
            value = 0.0
            for r in range(rows):
                value += inverse[i, r] * seen[r]
            correction[i] -= value
            for j in range(n):
                value = 0.0
                for r in range(rows):
                    value += inverse[i, r] * restricted[r, j]
                projector[i, j] -= value
        rank += task_rank
    return rank


@jit
def _candidate(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    above: IntArray,
    n_above: int,
    level: int,
    residual: FloatArray,
    free: Any,
    moves: FloatArray,
    threshold: float,
    max_damping_sq: float,
    a: FloatArray,
    b: FloatArray,
) -> tuple[int, float]:
    """As the reference's ``_candidate`` into ``a`` and ``b``; ``level`` −1 is θ̇₀ (J = I).

    Returns:
        The rank of the stack and the level's λ².
    """
    n = moves.shape[0]
    correction = np.empty(n)
    projector = np.empty((n, n))
    rank = _compensate(
        jacobians,
        starts,
        ends,
        above,
        n_above,
        free,
        moves,
        threshold,
        max_damping_sq,
        correction,
        projector,
    )
    if level < 0:
        _matvec(projector, residual, a)
        _matvec(projector, correction, b)
        for j in range(n):
            b[j] = correction[j] - b[j]
        return rank, 0.0
    jacobian = jacobians[starts[level] : ends[level]]
    rows = jacobian.shape[0]
    restricted = np.empty((rows, n))
    _restrict(jacobian, projector, free, n_above == 0, restricted)
    inverse = np.empty((n, rows))
    size = _frobenius(jacobian)
    task_rank, damping_sq = _damped_inverse(restricted, size, threshold, max_damping_sq, inverse)
    _matvec(inverse, residual, a)
    seen = np.empty(rows)
    _matvec(jacobian, correction, seen)
    _matvec(inverse, seen, b)
    for j in range(n):
        b[j] = correction[j] - b[j]
    return rank + task_rank, damping_sq


@jit
def _largest_scale(
    start: FloatArray, direction: FloatArray, lower: FloatArray, upper: FloatArray, free: Any
) -> tuple[float, int]:
    """As :func:`pyclik.control.sns.largest_scale`."""
    low = 0.0
    high = 1.0
    critical = -1
    largest = 1.0
    for j in range(start.shape[0]):
        largest = max(largest, abs(direction[j]))
    negligible = SCALE_TOLERANCE * largest
    for j in range(start.shape[0]):
        if not free[j]:
            continue
        x, a = start[j], direction[j]
        if abs(a) <= negligible:
            if lower[j] - BOX_TOLERANCE <= x <= upper[j] + BOX_TOLERANCE:
                continue
            enter, leave = math.inf, -math.inf
        elif a > 0.0:
            enter, leave = (lower[j] - x) / a, (upper[j] - x) / a
        else:
            enter, leave = (upper[j] - x) / a, (lower[j] - x) / a
        low = max(low, enter)
        if leave < high:
            if critical < 0 or leave < high - SCALE_TOLERANCE:
                critical = j
            high = leave
    return (high if low <= high else -1.0), critical


@jit
def _all_finite(values: FloatArray) -> bool:
    # A loop, not all(): numba compiles generator expressions poorly.
    for value in values:  # noqa: SIM110
        if not math.isfinite(value):
            return False
    return True


@jit
def _saturate(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    above: IntArray,
    n_above: int,
    level: int,
    base: FloatArray,
    residual: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    free: Any,
    moves: FloatArray,
    full_rank: int,
    threshold: float,
    max_damping_sq: float,
    best_delta: FloatArray,
    best_free: Any,
    best_moves: FloatArray,
) -> tuple[float, float, int, float, int]:
    """As the reference's ``_saturate``; the best level goes into the ``best_*`` arrays.

    ``free`` and ``moves`` are modified.

    Returns:
        The best scale (−1 if none was feasible), its λ², its critical joint and that
        joint's move, and the rank of the stack at the first solve.
    """
    n = base.shape[0]
    a = np.empty(n)
    b = np.empty(n)
    best_scale = -2.0
    best_damping = 0.0
    best_critical = -1
    best_move = 0.0
    for _ in range(n + 1):
        n_free = 0
        for j in range(n):
            n_free += 1 if free[j] else 0
        if level >= 0 and n_free < full_rank:
            break
        rank, damping_sq = _candidate(
            jacobians,
            starts,
            ends,
            above,
            n_above,
            level,
            residual,
            free,
            moves,
            threshold,
            max_damping_sq,
            a,
            b,
        )
        if not (_all_finite(a) and _all_finite(b)):
            break
        if full_rank < 0:
            full_rank = rank
        elif rank < full_rank and level >= 0:
            break
        scale, critical = _largest_scale(base + b, a, lower, upper, free)
        move = 0.0
        if critical >= 0:
            reached = base[critical] + b[critical] + a[critical]
            move = min(max(reached, lower[critical]), upper[critical]) - base[critical]
        if scale > best_scale + SCALE_TOLERANCE:
            best_scale, best_damping, best_critical, best_move = (
                scale,
                damping_sq,
                critical,
                move,
            )
            best_delta[:] = b + scale * a
            best_free[:] = free
            best_moves[:] = moves
        any_free = False
        for j in range(n):
            any_free = any_free or free[j]
        if critical < 0 or not any_free:
            break
        free[critical] = False
        moves[critical] = move
    return max(best_scale, -1.0), best_damping, best_critical, best_move, full_rank


@jit
def _refine(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    above: IntArray,
    n_above: int,
    level: int,
    base: FloatArray,
    residual: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    threshold: float,
    delta: FloatArray,
    free: Any,
) -> None:
    """As the reference's ``_refine``, updating ``delta`` and ``free`` in place."""
    n = base.shape[0]
    stack = np.empty(n_above + 1, dtype=np.int64)
    stack[:n_above] = above[:n_above]
    stack[n_above] = level
    unit = np.zeros(n)
    moved = np.empty(n)
    projector = np.empty((n, n))
    a = np.empty(n)
    b = np.empty(n)
    for _ in range(REFINEMENT_ITERATIONS_PER_JOINT * n):
        norm = 0.0
        for j in range(n):
            norm += delta[j] * delta[j]
        worst = 0.0
        release = -1
        for j in range(n):
            if free[j]:
                continue
            unit[j] = 1.0
            _compensate(
                jacobians,
                starts,
                ends,
                stack,
                n_above + 1,
                free,
                unit,
                threshold,
                0.0,
                moved,
                projector,
            )
            unit[j] = 0.0
            multiplier = 0.0
            for i in range(n):
                multiplier += delta[i] * moved[i]
            reached = base[j] + delta[j]
            if upper[j] - reached <= reached - lower[j]:
                multiplier = -multiplier
            if multiplier < worst - 1e-12 * max(1.0, norm):
                worst, release = multiplier, j
        if release < 0:
            return
        free[release] = True
        _candidate(
            jacobians,
            starts,
            ends,
            above,
            n_above,
            level,
            residual,
            free,
            delta,
            threshold,
            0.0,
            a,
            b,
        )
        step = b + a - delta
        if not _all_finite(step):
            return
        length, blocking = _largest_scale(base + delta, step, lower, upper, free)
        if length < 0.0:
            return
        delta += length * step
        if blocking >= 0:
            free[blocking] = False
            reached = base[blocking] + delta[blocking]
            delta[blocking] = min(max(reached, lower[blocking]), upper[blocking]) - base[blocking]


@jit
def _solve_level(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    above: IntArray,
    n_above: int,
    level: int,
    base: FloatArray,
    residual: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    threshold: float,
    max_damping_sq: float,
    delta: FloatArray,
    free: Any,
) -> tuple[float, float]:
    """As the reference's ``_solve_level``, into ``delta`` and ``free``; returns (s, λ²)."""
    n = base.shape[0]
    trial_free = np.ones(n, dtype=np.bool_)
    trial_moves = np.zeros(n)
    trial_delta = np.empty(n)
    trial_best_free = np.empty(n, dtype=np.bool_)
    best_moves = np.empty(n)
    trial_best_moves = np.empty(n)
    scale, damping_sq, critical, move, full_rank = _saturate(
        jacobians,
        starts,
        ends,
        above,
        n_above,
        level,
        base,
        residual,
        lower,
        upper,
        trial_free,
        trial_moves,
        # int64, as full_rank below: one compiled _saturate, not one per literal.
        np.int64(-1),  # type: ignore[arg-type]
        threshold,
        max_damping_sq,
        delta,
        free,
        best_moves,
    )
    if scale <= SCALE_TOLERANCE:
        delta[:] = 0.0
        free[:] = True
        return 0.0, 0.0
    for _ in range(n * n):
        if scale >= 1.0 or critical < 0:
            break
        improved = False
        for j in range(n):
            if free[j]:
                continue
            trial_free[:] = free
            trial_free[j] = True
            trial_free[critical] = False
            trial_moves[:] = best_moves
            trial_moves[j] = 0.0
            trial_moves[critical] = move
            result = _saturate(
                jacobians,
                starts,
                ends,
                above,
                n_above,
                level,
                base,
                residual,
                lower,
                upper,
                trial_free,
                trial_moves,
                full_rank,
                threshold,
                max_damping_sq,
                trial_delta,
                trial_best_free,
                trial_best_moves,
            )
            if result[0] > scale + SCALE_TOLERANCE:
                scale, damping_sq, critical, move = result[0], result[1], result[2], result[3]
                delta[:] = trial_delta
                free[:] = trial_best_free
                best_moves[:] = trial_best_moves
                improved = True
                break
        if not improved:
            break
    if critical >= 0:
        free[critical] = False
    if level >= 0 and damping_sq == 0.0 and scale == 1.0:
        rows = ends[level] - starts[level]
        for i in range(n_above):
            rows += ends[above[i]] - starts[above[i]]
        if full_rank == rows:
            _refine(
                jacobians,
                starts,
                ends,
                above,
                n_above,
                level,
                base,
                residual,
                lower,
                upper,
                threshold,
                delta,
                free,
            )
    return scale, damping_sq


@jit
def sns_kernel(
    jacobians: FloatArray,
    velocities: FloatArray,
    level_ends: IntArray,
    lower: FloatArray,
    upper: FloatArray,
    secondary: FloatArray,
    has_secondary: bool,
    threshold: float,
    max_damping_sq: float,
    velocity: FloatArray,
    scales: FloatArray,
    saturated_by: IntArray,
    damping: FloatArray,
) -> bool:
    """SNS on a checked, stacked problem (:class:`~pyclik.control.sns.SnsProblem`).

    Args:
        jacobians: Stacked task Jacobians (M, n).
        velocities: Stacked desired velocities (M,).
        level_ends: Row after the last of each task (L,).
        lower: Lower bound of θ̇ [rad/s] (n,).
        upper: Upper bound of θ̇ [rad/s] (n,).
        secondary: θ̇₀ [rad/s] (n,), used when ``has_secondary``.
        has_secondary: Whether θ̇₀ is a last level.
        threshold: ε of the adaptive damping.
        max_damping_sq: λ²_max of the adaptive damping.
        velocity: Output θ̇ [rad/s] (n,).
        scales: Output task scales (L + 1,), θ̇₀'s last (0 without one).
        saturated_by: Output (n,), as :attr:`SnsResult.saturated_by`.
        damping: Output λ² per level (L + 1,).

    Returns:
        Whether θ̇ is finite (it is, whatever the input, as long as the box is not NaN).
    """
    n = lower.shape[0]
    n_tasks = level_ends.shape[0]
    starts = np.empty(n_tasks, dtype=np.int64)
    for k in range(n_tasks):
        starts[k] = 0 if k == 0 else level_ends[k - 1]
    above = np.empty(n_tasks, dtype=np.int64)
    # int64, not the literal 0: numba would compile every callee for Literal[int](0) too.
    n_above: int = np.int64(0)  # type: ignore[assignment]
    for j in range(n):
        velocity[j] = min(max(0.0, lower[j]), upper[j])
        saturated_by[j] = -1
    scales[:] = 0.0
    damping[:] = 0.0
    delta = np.empty(n)
    free = np.empty(n, dtype=np.bool_)
    residual = np.empty(max(n, jacobians.shape[0]))
    levels = n_tasks + (1 if has_secondary else 0)
    for k in range(levels):
        level = k if k < n_tasks else -1
        if level >= 0:
            rows = level_ends[level] - starts[level]
            target = residual[:rows]
            _matvec(jacobians[starts[level] : level_ends[level]], velocity, target)
            for i in range(rows):
                target[i] = velocities[starts[level] + i] - target[i]
        else:
            target = residual[:n]
            target[:] = secondary
        scales[k], damping[k] = _solve_level(
            jacobians,
            starts,
            level_ends,
            above,
            n_above,
            level,
            velocity,
            target,
            lower,
            upper,
            threshold,
            max_damping_sq,
            delta,
            free,
        )
        for j in range(n):
            velocity[j] = min(max(velocity[j] + delta[j], lower[j]), upper[j])
            at_bound = (
                abs(velocity[j] - lower[j]) <= SATURATION_TOLERANCE
                or abs(velocity[j] - upper[j]) <= SATURATION_TOLERANCE
            )
            if not at_bound:
                saturated_by[j] = -1
            elif saturated_by[j] < 0:
                saturated_by[j] = k
        if level >= 0 and scales[k] > 0.0:
            above[n_above] = level
            n_above += 1
    return _all_finite(velocity)
