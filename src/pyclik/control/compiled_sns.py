"""The SNS solver of :mod:`pyclik.control.sns` compiled with numba, for the per-step loop.

The same algorithm step for step, held to the numpy reference by the tests. Where the
reference takes an SVD of each restricted task ``M = J_k P`` (m_k, n), the kernel
diagonalises ``M Mᵀ = U diag(σ²) Uᵀ`` (m_k, m_k) by cyclic Jacobi rotations (Golub & Van
Loan, Matrix Computations, 4th ed., Algorithm 8.5.3) and forms the damped inverse as
``Mᵀ U diag(1/(σ² + λ²)) Uᵀ``, which equals ``V diag(σ/(σ² + λ²)) Uᵀ``. Squaring M resolves
a singular value only down to ``sqrt(ε_machine) σ_max``, far below
:data:`~pyclik.control.sns.RANK_TOLERANCE` and the damping threshold ε, so both routes take
the same decisions. Blocks of up to 3 rows take σ_min² in closed form from the cubic
(:func:`_smallest_eigenvalue`) where that is as accurate as Jacobi, and Jacobi where it is
not (two small singular values close together, :data:`_CUBIC_CONDITION`): an inaccurate
σ_min² would put the rank cut elsewhere than the reference's SVD and saturate other joints.

Levels of more than :data:`CHOLESKY_ROWS` rows (the stack's: two hands' poses, a posture)
skip the eigen-decomposition where a Cholesky factorisation proves it unneeded
(:func:`_undamped_inverse`): a pivoted factorisation of ``M Mᵀ`` bounds the eigenvalues it
leaves out from above and those it keeps from below, and where these bounds put the rank
cut and ε on the same side as the eigenvalues themselves, with a margin for rounding, the
level is undamped and its inverse is ``(M Mᵀ)⁺ M`` over the pivots' span, as the reference's.
Elsewhere (near a singularity, where the level is damped or its rank in doubt) it takes
Jacobi as before. Levels of up to :data:`CHOLESKY_ROWS` rows keep the routes above exactly.

For speed (the kernel runs in every control period): the reference's n × n projectors are
never formed. A stack of levels is kept as its restricted tasks ``R_i`` and their damped
inverses, from which products with the projector follow (:func:`_factor_stack`); a
joint's compensated move is computed from these factors once per saturated set, not once
per joint. All scratch is carved from two arrays allocated once per solve, and the helpers,
which allocate nothing, run without numba's reference counting
(:func:`pyclik._jit.no_allocation_jit`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from pyclik._jit import TYPED_ZERO, inline_jit, jit, no_allocation_jit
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

CONDITION_LIMIT = 1e6
"""``tr(A)·tr(A⁻¹)`` above which a Cholesky route gives way to the SVD or Jacobi: Cholesky
solves then lose up to ``1e6·ε ≈ 2e-10`` relative accuracy, still far below anything a
controller can see."""

CHOLESKY_ROWS = 6
"""Levels of more rows than this try the Cholesky route (:func:`_undamped_inverse`) before
Jacobi; those of up to this many (the single arm's) keep their arithmetic."""

_DECISION_MARGIN = 1e-6
"""Relative margin by which the Cholesky route's bounds on the eigenvalues of ``M Mᵀ``
must clear the rank cut and ε²: far above the rounding of the bounds (``ε_machine`` times
a condition below :data:`CONDITION_LIMIT`), so that a level it takes is decided as the
reference's SVD decides it."""

_RESIDUAL_SHARE = 0.5
"""Share of the rank cut ``(RANK_TOLERANCE·size)²`` that the eigenvalues a pivoted
factorisation leaves out may sum to, at most: the rounding of ``M Mᵀ`` (about ``rows
ε_machine tr``) stays far below it, an eigenvalue near the cut does not."""

_NEGLECTED_SHARE = 1e-10
"""Largest ratio of the eigenvalues a pivoted factorisation leaves out (their sum) to the
smallest it keeps (its lower bound): the inverse over the pivots' span then differs from
the SVD's truncated one by about a tenth of this share, relative (measured on levels with
a singular value just below the cut), below the rounding the kernels are held to."""

_CUBIC_CONDITION = 16.0
"""Largest condition of the closed-form smallest eigenvalue (:func:`_smallest_eigenvalue`)
that is trusted: its error is then below about ``17 ε_machine tr``, as accurate as Jacobi's
to within a small factor; above it, where the two smallest eigenvalues meet, the error grows
as ``ε_machine tr²/gap`` and would decide the rank cut and the damping other than the
reference's SVD does, so the level goes to Jacobi."""


def compiled_sns_solve(
    tasks: Sequence[Task],
    lower: Any,
    upper: Any,
    *,
    secondary: Any = None,
    threshold: float = DEFAULT_THRESHOLD,
    max_damping_sq: float = DEFAULT_MAX_DAMPING_SQ,
    hard_levels: int = 0,
) -> SnsResult:
    """:func:`pyclik.control.sns.sns_solve` through the compiled kernel :func:`sns_kernel`.

    Raises:
        InvalidInputError: See :meth:`pyclik.control.sns.SnsProblem.check`.
        NumericalError: The kernel returned a non-finite θ̇ (it never should).
    """
    problem = SnsProblem.check(
        tasks, lower, upper, secondary, threshold, max_damping_sq, hard_levels
    )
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
        problem.hard_levels,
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


@no_allocation_jit
def _adaptive_damping_sq(sigma_min: float, threshold: float, max_damping_sq: float) -> float:
    """As :func:`pyclik.control.sns.adaptive_damping_sq`."""
    if sigma_min >= threshold:
        return 0.0
    ratio = sigma_min / threshold
    return (1.0 - ratio * ratio) * max_damping_sq


@no_allocation_jit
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


@no_allocation_jit
def _cholesky(a: FloatArray, damping_sq: float, factor: FloatArray) -> bool:
    """``L Lᵀ = a + λ²I`` into ``factor`` (lower); False if not positive definite."""
    m = a.shape[0]
    for i in range(m):
        for k in range(i + 1):
            value = a[i, k] + (damping_sq if i == k else 0.0)
            for p in range(k):
                value -= factor[i, p] * factor[k, p]
            if i == k:
                if not value > 0.0:
                    return False
                factor[i, i] = math.sqrt(value)
            else:
                factor[i, k] = value / factor[k, k]
    return True


@inline_jit
def _cholesky_solve(factor: FloatArray, right: FloatArray, out: FloatArray) -> None:
    """``out = (L Lᵀ)⁻¹ right`` by forward and back substitution on the lower factor L.

    ``out`` may be ``right``: row i of ``right`` is read before ``out[i]`` is written.
    """
    m = factor.shape[0]
    for i in range(m):
        value = right[i]
        for p in range(i):
            value -= factor[i, p] * out[p]
        out[i] = value / factor[i, i]
    for i in range(m - 1, -1, -1):
        value = out[i]
        for p in range(i + 1, m):
            value -= factor[p, i] * out[p]
        out[i] = value / factor[i, i]


@no_allocation_jit
def _inverse_from_cholesky(factor: FloatArray, inverse: FloatArray) -> None:
    """``(L Lᵀ)⁻¹`` from the lower factor L, into ``inverse``; allocates nothing.

    ``L⁻¹`` is built in the lower triangle of ``inverse`` first; the product ``L⁻ᵀ L⁻¹``
    then overwrites each entry of it only after the last read of that entry.
    """
    m = factor.shape[0]
    for i in range(m):
        inverse[i, i] = 1.0 / factor[i, i]
        for k in range(i):
            value = 0.0
            for p in range(k, i):
                value -= factor[i, p] * inverse[p, k]
            inverse[i, k] = value / factor[i, i]
    for i in range(m):
        for k in range(i + 1):
            value = 0.0
            for p in range(i, m):
                value += inverse[p, i] * inverse[p, k]
            inverse[i, k] = value
            inverse[k, i] = value


@inline_jit
def _well_conditioned_inverse(gram: FloatArray, factor: FloatArray, inverse: FloatArray) -> bool:
    """``A⁻¹`` of ``A = J Jᵀ`` by Cholesky, if it exists and ``tr(A)·tr(A⁻¹) ≤ CONDITION_LIMIT``.

    The trace product bounds the condition number from above, so the fast path is taken
    only where Cholesky is as accurate as the reference's SVD. ``factor`` gets L (its lower
    triangle), ``inverse`` A⁻¹; both at least the size of ``gram``; nothing is allocated.
    """
    if not _cholesky(gram, 0.0, factor):
        return False
    _inverse_from_cholesky(factor, inverse)
    trace = 0.0
    trace_inverse = 0.0
    for a in range(gram.shape[0]):
        trace += gram[a, a]
        trace_inverse += inverse[a, a]
    return trace * trace_inverse <= CONDITION_LIMIT


@no_allocation_jit
def _select_pivots(
    square: FloatArray, rows: int, schur: FloatArray, pivots: IntArray, floor: float
) -> tuple[int, float]:
    """The pivots of a diagonally pivoted Cholesky factorisation of ``square`` (rows × rows).

    Each step takes the row of the largest diagonal of the Schur complement left (Higham,
    Accuracy and Stability of Numerical Algorithms, 2nd ed., §10.3), until that diagonal
    is at most ``floor``; ``schur`` (at least rows × rows) holds the Schur complement.

    Returns:
        k, the pivots taken (the first k of ``pivots``, the other rows after them), and the
        trace of the Schur complement left, which bounds the eigenvalues of ``square``
        beyond the k-th from above (Weyl).
    """
    for i in range(rows):
        pivots[i] = i
        for s in range(rows):
            schur[i, s] = square[i, s]
    taken = 0
    while taken < rows:
        best = taken
        for a in range(taken + 1, rows):
            if schur[pivots[a], pivots[a]] > schur[pivots[best], pivots[best]]:
                best = a
        pivot = pivots[best]
        largest = schur[pivot, pivot]
        if not largest > floor:
            break
        pivots[best] = pivots[taken]
        pivots[taken] = pivot
        taken += 1
        for a in range(taken, rows):
            r = pivots[a]
            scaled = schur[r, pivot] / largest
            for b in range(taken, a + 1):
                s = pivots[b]
                schur[r, s] -= scaled * schur[s, pivot]
                schur[s, r] = schur[r, s]
    residual = 0.0
    for a in range(taken, rows):
        residual += schur[pivots[a], pivots[a]]
    return taken, residual


@no_allocation_jit
def _spread_inverse(
    square: FloatArray,
    rows: int,
    taken: int,
    pivots: IntArray,
    block_inverse: FloatArray,
    dense: FloatArray,
    pseudo: FloatArray,
) -> bool:
    """``pseudo = G_k⁺`` of the rank-k part of ``G = square`` that the pivots span.

    With the pivot rows first, ``G_k = W G₁₁ Wᵀ`` for ``W = [I; X]``, ``X = G₂₁ G₁₁⁻¹``,
    so ``G_k⁺ = W K⁻¹ G₁₁⁻¹ K⁻¹ Wᵀ`` with ``K = WᵀW = I + XᵀX`` (Ben-Israel & Greville,
    Generalized Inverses, 2nd ed., the full-rank factorisation). K is at least I, so its
    inverse (:func:`_well_conditioned_inverse`) costs no accuracy; ``dense`` is scratch.

    Returns:
        False where K's inverse is not accurate enough (nothing useful written).
    """
    k = taken
    rest = rows - k
    spread = dense[: rest * k].reshape((rest, k))
    offset = rest * k
    gram_k = dense[offset : offset + k * k].reshape((k, k))
    factor = dense[offset + k * k : offset + 2 * k * k].reshape((k, k))
    gram_k_inverse = dense[offset + 2 * k * k : offset + 3 * k * k].reshape((k, k))
    middle = dense[offset + 3 * k * k : offset + 4 * k * k].reshape((k, k))
    for a in range(rest):
        r = pivots[k + a]
        for c in range(k):
            value = 0.0
            for d in range(k):
                value += square[r, pivots[d]] * block_inverse[d, c]
            spread[a, c] = value
    for c in range(k):
        for d in range(c + 1):
            value = 1.0 if c == d else 0.0
            for a in range(rest):
                value += spread[a, c] * spread[a, d]
            gram_k[c, d] = value
            gram_k[d, c] = value
    if not _well_conditioned_inverse(gram_k, factor, gram_k_inverse):
        return False
    # middle = K⁻¹ G₁₁⁻¹ K⁻¹, through factor as scratch for G₁₁⁻¹ K⁻¹.
    for c in range(k):
        for d in range(k):
            value = 0.0
            for e in range(k):
                value += block_inverse[c, e] * gram_k_inverse[e, d]
            factor[c, d] = value
    for c in range(k):
        for d in range(k):
            value = 0.0
            for e in range(k):
                value += gram_k_inverse[c, e] * factor[e, d]
            middle[c, d] = value
    # W middle, row by row into the rows of G_k⁺ it is multiplied into (Wᵀ's columns).
    for a in range(rows):
        for d in range(k):
            if a < k:
                value = middle[a, d]
            else:
                value = 0.0
                for c in range(k):
                    value += spread[a - k, c] * middle[c, d]
            factor[0, d] = value
        r = pivots[a]
        for b in range(rows):
            if b < k:
                value = factor[0, b]
            else:
                value = 0.0
                for d in range(k):
                    value += factor[0, d] * spread[b - k, d]
            pseudo[r, pivots[b]] = value
    return True


@no_allocation_jit
def _undamped_inverse(
    restricted: FloatArray,
    first: int,
    rows: int,
    size: float,
    threshold: float,
    max_damping_sq: float,
    inverse: FloatArray,
    square: FloatArray,
    schur: FloatArray,
    dense: FloatArray,
    pivots: IntArray,
) -> int:
    """:func:`_damped_inverse` by Cholesky, where that proves the level undamped.

    ``square`` holds ``G = M Mᵀ`` (rows × rows, kept). A pivoted factorisation
    (:func:`_select_pivots`) stops at k pivots once what it leaves out sums to at most
    :data:`_RESIDUAL_SHARE` of the rank cut: the eigenvalues beyond the k-th are below the
    cut. The k-th is at least ``λ_min(G₁₁) >= 1/‖G₁₁⁻¹‖_F`` (G ⪰ ``W G₁₁ Wᵀ`` and
    ``WᵀW ⪰ I``, :func:`_spread_inverse`); where that clears the cut, and ε² where the
    level would be damped, by :data:`_DECISION_MARGIN`, the rank is k and λ² is 0, as the
    reference's SVD finds, and where what is left out is negligible beside it
    (:data:`_NEGLECTED_SHARE`), ``inverse[first : first + rows] = G_k⁺ M``. ``schur`` (at
    least rows × rows), ``dense`` (at least 8 rows²) and ``pivots`` (rows) are scratch.

    Returns:
        The rank, or −1 where the bounds do not decide or the factorisations are not
        accurate enough (:data:`CONDITION_LIMIT`): the caller takes Jacobi.
    """
    n = restricted.shape[1]
    cutoff = (RANK_TOLERANCE * size) ** 2
    if not size > 0.0:
        return -1
    taken, residual = _select_pivots(square, rows, schur, pivots, _RESIDUAL_SHARE * cutoff / rows)
    if taken == 0 or not residual <= _RESIDUAL_SHARE * cutoff:
        return -1
    k = taken
    block = dense[: k * k].reshape((k, k))
    factor = dense[k * k : 2 * k * k].reshape((k, k))
    block_inverse = dense[2 * k * k : 3 * k * k].reshape((k, k))
    for c in range(k):
        for d in range(k):
            block[c, d] = square[pivots[c], pivots[d]]
    if not _well_conditioned_inverse(block, factor, block_inverse):
        return -1
    frobenius = 0.0
    for c in range(k):
        for d in range(k):
            frobenius += block_inverse[c, d] * block_inverse[c, d]
    needed = max(cutoff, threshold * threshold if max_damping_sq > 0.0 else 0.0)
    if not needed * math.sqrt(frobenius) < (1.0 - _DECISION_MARGIN):
        return -1
    if not residual * math.sqrt(frobenius) <= _NEGLECTED_SHARE:
        return -1
    pseudo = schur[:rows, :rows]
    if k == rows:
        for c in range(k):
            for d in range(k):
                pseudo[pivots[c], pivots[d]] = block_inverse[c, d]
    elif not _spread_inverse(square, rows, k, pivots, block_inverse, dense[3 * k * k :], pseudo):
        return -1
    for a in range(rows):
        for j in range(n):
            value = 0.0
            for b in range(rows):
                value += pseudo[a, b] * restricted[first + b, j]
            inverse[first + a, j] = value
    return k


@inline_jit
def _smallest_eigenvalue(
    g00: float, g01: float, g02: float, g11: float, g12: float, g22: float, m: int
) -> tuple[float, float]:
    """The smallest eigenvalue of a symmetric m × m matrix, m <= 3, in closed form.

    For m = 3 the trigonometric solution of the characteristic cubic (Smith, "Eigenvalues
    of a symmetric 3 × 3 matrix", Commun. ACM 4(4), 1961): with ``B = (G − mean I)/p``,
    ``r = det(B)/2`` and ``φ = arccos(r)/3``, ``λ_min = mean + 2p cos(φ + 2π/3)``. Rounding
    perturbs r by about ``ε_machine (1 + tr/p)`` (the entries of B lose ``tr/p`` digits where
    the eigenvalues cluster), and arccos multiplies that by ``κ = 2|sin(φ + 2π/3)|/(3
    sqrt(1 − r²))``, unbounded where the two smallest eigenvalues meet: there the closed
    form is no longer accurate to ``ε_machine tr`` as Jacobi is (Kopp, "Efficient numerical
    diagonalization of hermitian 3 × 3 matrices", Int. J. Mod. Phys. C 19(3), 2008, whose
    hybrid method likewise falls back to an iterative one where its error estimate is large).

    Returns:
        λ_min and its condition ``κ (1 + tr/p)``: the error of λ_min is below about
        ``ε_machine tr (1 + condition)`` (0 for m <= 2, whose formulas are accurate to
        ``ε_machine tr``; inf where r rounds to ±1).
    """
    if m == 1:
        return g00, 0.0
    if m == 2:
        half = 0.5 * (g00 - g11)
        return 0.5 * (g00 + g11) - math.sqrt(half * half + g01 * g01), 0.0
    off = g01 * g01 + g02 * g02 + g12 * g12
    trace = g00 + g11 + g22
    mean = trace / 3.0
    spread = (g00 - mean) ** 2 + (g11 - mean) ** 2 + (g22 - mean) ** 2 + 2.0 * off
    if spread == 0.0:
        return mean, 0.0
    p = math.sqrt(spread / 6.0)
    b00, b11, b22 = (g00 - mean) / p, (g11 - mean) / p, (g22 - mean) / p
    b01, b02, b12 = g01 / p, g02 / p, g12 / p
    half_det = 0.5 * (
        b00 * (b11 * b22 - b12 * b12)
        - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02)
    )
    half_det = min(1.0, max(-1.0, half_det))
    angle = math.acos(half_det) / 3.0
    smallest = mean + 2.0 * p * math.cos(angle + 2.0 * math.pi / 3.0)
    sine_triple = math.sqrt(1.0 - half_det * half_det)
    if sine_triple == 0.0:
        return smallest, math.inf
    kappa = 2.0 * abs(math.sin(angle + 2.0 * math.pi / 3.0)) / (3.0 * sine_triple)
    return smallest, kappa * (1.0 + abs(trace) / p)


@inline_jit
def _full_rank_inverse(
    restricted: FloatArray,
    first: int,
    rows: int,
    size: float,
    threshold: float,
    max_damping_sq: float,
    inverse: FloatArray,
) -> float:
    """:func:`_damped_inverse` of a full-rank block of at most 3 rows, in closed form.

    ``(M Mᵀ + λ²I)⁻¹ M`` from the adjugate of the (padded) 3 × 3 matrix, σ_min² from
    :func:`_smallest_eigenvalue`.

    Returns:
        The λ² used, or −1 where M is rank-deficient or the cubic is ill-conditioned
        (:data:`_CUBIC_CONDITION`; nothing written): the caller falls back to Jacobi.
    """
    n = restricted.shape[1]
    second = first + 1 if rows > 1 else first
    third = first + 2 if rows > 2 else first
    g00 = g01 = g02 = g11 = g12 = g22 = 0.0
    for j in range(n):
        x0 = restricted[first, j]
        x1 = restricted[second, j] if rows > 1 else 0.0
        x2 = restricted[third, j] if rows > 2 else 0.0
        g00 += x0 * x0
        g01 += x0 * x1
        g02 += x0 * x2
        g11 += x1 * x1
        g12 += x1 * x2
        g22 += x2 * x2
    cutoff = (RANK_TOLERANCE * size) ** 2
    damping_sq = 0.0
    trace = g00 + g11 + g22
    determinant = (
        g00 * (g11 * g22 - g12 * g12)
        - g01 * (g01 * g22 - g12 * g02)
        + g02 * (g01 * g12 - g11 * g02)
    )
    # σ_min² = det/(λ₂λ₃) >= 4 det/tr²: well above ε² and the rank cut (with a margin for
    # rounding) it is neither rank-deficient nor damped, and the cubic is not solved.
    clear = 2.0 * max(threshold * threshold, cutoff) + 1e-12 * trace
    if not (rows == 3 and size > 0.0 and 4.0 * determinant > clear * trace * trace):
        smallest, condition = _smallest_eigenvalue(g00, g01, g02, g11, g12, g22, rows)
        if not (size > 0.0 and smallest > cutoff and condition <= _CUBIC_CONDITION):
            return -1.0
        damping_sq = _adaptive_damping_sq(math.sqrt(smallest), threshold, max_damping_sq)
    a00 = g00 + damping_sq
    a11 = g11 + damping_sq if rows > 1 else 1.0
    a22 = g22 + damping_sq if rows > 2 else 1.0
    c00 = a11 * a22 - g12 * g12
    c01 = g02 * g12 - g01 * a22
    c02 = g01 * g12 - g02 * a11
    c11 = a00 * a22 - g02 * g02
    c12 = g01 * g02 - a00 * g12
    c22 = a00 * a11 - g01 * g01
    scale = 1.0 / (a00 * c00 + g01 * c01 + g02 * c02)
    c00, c01, c02, c11, c12, c22 = (
        c00 * scale,
        c01 * scale,
        c02 * scale,
        c11 * scale,
        c12 * scale,
        c22 * scale,
    )
    for j in range(n):
        x0 = restricted[first, j]
        x1 = restricted[second, j] if rows > 1 else 0.0
        x2 = restricted[third, j] if rows > 2 else 0.0
        inverse[first, j] = x0 * c00 + x1 * c01 + x2 * c02
        if rows > 1:
            inverse[second, j] = x0 * c01 + x1 * c11 + x2 * c12
        if rows > 2:
            inverse[third, j] = x0 * c02 + x1 * c12 + x2 * c22
    return damping_sq


@no_allocation_jit
def _damped_inverse(
    restricted: FloatArray,
    first: int,
    rows: int,
    size: float,
    threshold: float,
    max_damping_sq: float,
    inverse: FloatArray,
    scratch: Any,
) -> tuple[int, float]:
    """As :func:`pyclik.control.sns.damped_inverse`, transposed, on the block of ``rows``.

    ``M = restricted[first : first + rows]``; ``inverse[first : first + rows]`` gets the
    transpose of its damped inverse, ``U diag(1/(σ² + λ²)) Uᵀ M`` over the numerical rank
    (module docstring). Up to 3 rows at full rank in closed form
    (:func:`_full_rank_inverse`); more than :data:`CHOLESKY_ROWS` by Cholesky where that
    proves the level undamped (:func:`_undamped_inverse`); else by the Jacobi
    eigen-decomposition of ``M Mᵀ``. ``scratch`` is (gram, vectors, dense, pivots): two
    matrices of at least rows × rows, 8 rows² floats and rows int64.
    """
    gram, vectors, dense, pivots = scratch
    n = restricted.shape[1]
    if rows <= 3:
        damping_sq = _full_rank_inverse(
            restricted, first, rows, size, threshold, max_damping_sq, inverse
        )
        if damping_sq >= 0.0:
            return rows, damping_sq
    square = gram[:rows, :rows]
    basis = vectors[:rows, :rows]
    for i in range(rows):
        for k in range(i + 1):
            value = 0.0
            for j in range(n):
                value += restricted[first + i, j] * restricted[first + k, j]
            square[i, k] = value
            square[k, i] = value
    if rows > CHOLESKY_ROWS:
        rank = _undamped_inverse(
            restricted,
            first,
            rows,
            size,
            threshold,
            max_damping_sq,
            inverse,
            square,
            basis,
            dense,
            pivots,
        )
        if rank >= 0:
            return rank, 0.0
    _symmetric_eigen(square, basis)
    cutoff = (RANK_TOLERANCE * size) ** 2
    rank = 0
    smallest = math.inf
    for i in range(rows):
        if size > 0.0 and square[i, i] > cutoff:
            rank += 1
            smallest = min(smallest, square[i, i])
    damping_sq = 0.0
    if rank > 0:
        damping_sq = _adaptive_damping_sq(math.sqrt(smallest), threshold, max_damping_sq)
    for a in range(rows):
        for j in range(n):
            inverse[first + a, j] = 0.0
    for i in range(rows):
        if not (size > 0.0 and square[i, i] > cutoff):
            continue
        gain = 1.0 / (square[i, i] + damping_sq)
        # Row a of U diag(gain) Uᵀ M, one eigenvector at a time.
        for j in range(n):
            along = 0.0
            for b in range(rows):
                along += basis[b, i] * restricted[first + b, j]
            along *= gain
            for a in range(rows):
                inverse[first + a, j] += basis[a, i] * along
    return rank, damping_sq


@no_allocation_jit
def _reusable_levels(
    stack: IntArray, depth: int, free: Any, max_damping_sq: float, hard_levels: int, memo: Any
) -> int:
    """How many of the first levels of ``stack[:depth]`` the last factorisation left as is.

    A level is as it would be computed now where the free joints and the levels above are
    the same and so is its λ²_max (0 for a hard level, :func:`_factor_stack`), or where
    there is none now and the level was undamped (its λ² is 0 either way, and so is the
    rest of its arithmetic).

    ``memo`` is (integers, floats): the depth factored, the free joints (0/1, n), the
    levels, their ranks (L each); the λ²_max each level was computed with, its λ² (L each).
    """
    memo_ints, memo_floats = memo
    n = free.shape[0]
    levels = memo_floats.shape[0] // 2
    for j in range(n):
        if memo_ints[1 + j] != (1 if free[j] else 0):
            return 0
    reused = 0
    while reused < min(memo_ints[0], depth):
        if memo_ints[1 + n + reused] != stack[reused]:
            break
        used = memo_floats[reused]
        undamped = memo_floats[levels + reused] == 0.0
        wanted = 0.0 if stack[reused] < hard_levels else max_damping_sq
        if not (used == wanted or (wanted == 0.0 and undamped)):
            break
        reused += 1
    return reused


@no_allocation_jit
def _factor_stack(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    stack: IntArray,
    depth: int,
    free: Any,
    threshold: float,
    max_damping_sq: float,
    hard_levels: int,
    restricted: FloatArray,
    inverse: FloatArray,
    scratch: Any,
    memo: Any,
) -> tuple[int, float]:
    """The restricted tasks of ``stack[:depth]`` and their damped inverses, for ``free``.

    The levels numbered below ``hard_levels`` are hard: inverted undamped
    (:mod:`pyclik.control.sns`, its hard levels).

    Level i of the stack, task ``J_i``, is restricted to the motions of the free joints
    that keep the levels before it: ``R_i = J_i P_{i−1}`` with ``P_0 = diag(free)`` and
    ``P_i = P_{i−1} − R_i^# R_i`` (Siciliano & Slotine 1991), so that
    ``P_{i−1} = diag(free) − Σ_{h<i} R_h^# R_h`` and
    ``R_i = J_i diag(free) − Σ_{h<i} (J_i R_h^#) R_h``: the n × n projector of the
    reference is never formed. Rows ``R_i`` go into ``restricted`` and the transposed
    inverses into ``inverse``, stacked in the order of the levels; ``scratch`` is
    :func:`_damped_inverse`'s. The levels the last call left as they would be computed
    now are kept (:func:`_reusable_levels`, ``memo``): a level's candidates, its
    refinement and the levels below all factor the levels above with the same free joints.

    Returns:
        The rank of the stack and the λ² of its last level.
    """
    memo_ints, memo_floats = memo
    n = jacobians.shape[1]
    levels = memo_floats.shape[0] // 2
    reused = _reusable_levels(stack, depth, free, max_damping_sq, hard_levels, memo)
    filled = TYPED_ZERO  # not the literal 0: _damped_inverse compiles once (pyclik._jit)
    rank = 0
    damping_sq = 0.0
    for level in range(depth):
        first = starts[stack[level]]
        rows = ends[stack[level]] - first
        if level < reused:
            rank += memo_ints[1 + n + levels + level]
            damping_sq = memo_floats[levels + level]
            filled += rows
            continue
        for r in range(rows):
            row = filled + r
            for j in range(n):
                restricted[row, j] = jacobians[first + r, j] if free[j] else 0.0
            for s in range(filled):
                coupling = 0.0
                for j in range(n):
                    coupling += jacobians[first + r, j] * inverse[s, j]
                for j in range(n):
                    restricted[row, j] -= coupling * restricted[s, j]
        size = 0.0
        for r in range(rows):
            for j in range(n):
                size += jacobians[first + r, j] * jacobians[first + r, j]
        cap = 0.0 if stack[level] < hard_levels else max_damping_sq
        level_rank, damping_sq = _damped_inverse(
            restricted,
            filled,
            rows,
            math.sqrt(size),
            threshold,
            cap,
            inverse,
            scratch,
        )
        rank += level_rank
        filled += rows
        memo_ints[1 + n + level] = stack[level]
        memo_ints[1 + n + levels + level] = level_rank
        memo_floats[level] = cap
        memo_floats[levels + level] = damping_sq
    if reused < depth:
        memo_ints[0] = depth
        for j in range(n):
            memo_ints[1 + j] = 1 if free[j] else 0
    return rank, damping_sq


@no_allocation_jit
def _compensate_move(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    stack: IntArray,
    depth: int,
    inverse: FloatArray,
    correction: FloatArray,
    seen: FloatArray,
) -> None:
    """``x ← x − R_i^# (J_i x)`` for each level i of ``stack[:depth]``, in place.

    The free joints cancel, level by level, what the move ``x`` of the saturated ones does
    to each task (the reference's ``_compensate``), with the inverses of :func:`_factor_stack`.
    ``seen`` is scratch for ``J_i x``, of at least the rows of a level.
    """
    n = correction.shape[0]
    filled = 0
    for level in range(depth):
        first = starts[stack[level]]
        rows = ends[stack[level]] - first
        for r in range(rows):
            value = 0.0
            for j in range(n):
                value += jacobians[first + r, j] * correction[j]
            seen[r] = value
        for r in range(rows):
            for j in range(n):
                correction[j] -= inverse[filled + r, j] * seen[r]
        filled += rows


@no_allocation_jit
def _project(
    restricted: FloatArray,
    inverse: FloatArray,
    rows: int,
    free: Any,
    x: FloatArray,
    out: FloatArray,
) -> None:
    """``out = P x`` with ``P = diag(free) − Σ R_h^# R_h`` over the first ``rows`` rows."""
    n = out.shape[0]
    for j in range(n):
        out[j] = x[j] if free[j] else 0.0
    for s in range(rows):
        seen = 0.0
        for j in range(n):
            seen += restricted[s, j] * x[j]
        for j in range(n):
            out[j] -= inverse[s, j] * seen


@no_allocation_jit
def _candidate(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    stack: IntArray,
    n_above: int,
    level: int,
    residual: FloatArray,
    free: Any,
    moves: FloatArray,
    threshold: float,
    max_damping_sq: float,
    hard_levels: int,
    factors: Any,
    a: FloatArray,
    b: FloatArray,
) -> tuple[int, float]:
    """As the reference's ``_candidate`` into ``a`` and ``b``; ``level`` −1 is θ̇₀ (J = I).

    ``stack`` holds the levels above in its first ``n_above`` entries and ``level`` after
    them; ``factors`` is the scratch (restricted, inverse, the scratch of
    :func:`_damped_inverse`, correction, seen, the memo of :func:`_factor_stack`).

    Returns:
        The rank of the stack and the level's λ².
    """
    restricted, inverse, scratch, correction, seen, memo = factors
    n = moves.shape[0]
    depth = n_above + (1 if level >= 0 else 0)
    rank, damping_sq = _factor_stack(
        jacobians,
        starts,
        ends,
        stack,
        depth,
        free,
        threshold,
        max_damping_sq,
        hard_levels,
        restricted,
        inverse,
        scratch,
        memo,
    )
    for j in range(n):
        correction[j] = 0.0 if free[j] else moves[j]
    _compensate_move(jacobians, starts, ends, stack, n_above, inverse, correction, seen)
    above_rows = TYPED_ZERO  # not the literal 0: _project compiles once (pyclik._jit)
    for i in range(n_above):
        above_rows += ends[stack[i]] - starts[stack[i]]
    if level < 0:
        # J = I: the inverse of the restricted level is the projector itself.
        _project(restricted, inverse, above_rows, free, residual, a)
        _project(restricted, inverse, above_rows, free, correction, b)
        for j in range(n):
            b[j] = correction[j] - b[j]
        return rank, 0.0
    first = starts[level]
    rows = ends[level] - first
    for j in range(n):
        a[j] = 0.0
        b[j] = correction[j]
    for r in range(rows):
        observed = 0.0
        for j in range(n):
            observed += jacobians[first + r, j] * correction[j]
        wanted = residual[r]
        for j in range(n):
            a[j] += inverse[above_rows + r, j] * wanted
            b[j] -= inverse[above_rows + r, j] * observed
    return rank, damping_sq


@no_allocation_jit
def _largest_scale(
    base: FloatArray,
    offset: FloatArray,
    direction: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    free: Any,
) -> tuple[float, int]:
    """As :func:`pyclik.control.sns.largest_scale` from ``start = base + offset``."""
    low = 0.0
    high = 1.0
    critical = -1
    largest = 1.0
    for j in range(base.shape[0]):
        largest = max(largest, abs(direction[j]))
    negligible = SCALE_TOLERANCE * largest
    for j in range(base.shape[0]):
        if not free[j]:
            continue
        x, a = base[j] + offset[j], direction[j]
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


@no_allocation_jit
def all_finite(values: FloatArray) -> bool:
    """Whether every entry of ``values`` (1-D) is finite; compiled, allocates nothing."""
    # A loop, not all(): numba compiles generator expressions poorly.
    for value in values:  # noqa: SIM110
        if not math.isfinite(value):
            return False
    return True


@no_allocation_jit
def _saturate(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    stack: IntArray,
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
    hard_levels: int,
    factors: Any,
    a: FloatArray,
    b: FloatArray,
    best_delta: FloatArray,
    best_free: Any,
    best_moves: FloatArray,
) -> tuple[float, float, int, float, int]:
    """As the reference's ``_saturate``; the best level goes into the ``best_*`` arrays.

    ``free`` and ``moves`` are modified; ``a`` and ``b`` are scratch.

    Returns:
        The best scale (−1 if none was feasible), its λ², its critical joint and that
        joint's move, and the rank of the stack at the first solve.
    """
    n = base.shape[0]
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
            stack,
            n_above,
            level,
            residual,
            free,
            moves,
            threshold,
            max_damping_sq,
            hard_levels,
            factors,
            a,
            b,
        )
        if not (all_finite(a) and all_finite(b)):
            break
        if full_rank < 0:
            full_rank = rank
        elif rank < full_rank and level >= 0:
            break
        scale, critical = _largest_scale(base, b, a, lower, upper, free)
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
            for j in range(n):
                best_delta[j] = b[j] + scale * a[j]
                best_free[j] = free[j]
                best_moves[j] = moves[j]
        if critical < 0 or n_free == 0:
            break
        free[critical] = False
        moves[critical] = move
    return max(best_scale, -1.0), best_damping, best_critical, best_move, full_rank


@no_allocation_jit
def _refine(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    stack: IntArray,
    n_above: int,
    level: int,
    base: FloatArray,
    residual: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    threshold: float,
    delta: FloatArray,
    free: Any,
    factors: Any,
    vectors: FloatArray,
) -> None:
    """As the reference's ``_refine``, updating ``delta`` and ``free`` in place.

    ``vectors`` is scratch (4, n). A joint's multiplier needs its unit move compensated
    through the whole stack; the stack is factored once per saturated set for all joints.
    """
    restricted, inverse, scratch, _, seen, memo = factors
    n = base.shape[0]
    moved = vectors[0]
    a = vectors[1]
    b = vectors[2]
    step = vectors[3]
    for _ in range(REFINEMENT_ITERATIONS_PER_JOINT * n):
        norm = 0.0
        for j in range(n):
            norm += delta[j] * delta[j]
        _factor_stack(
            jacobians,
            starts,
            ends,
            stack,
            n_above + 1,
            free,
            threshold,
            0.0,
            TYPED_ZERO,  # undamped throughout: no level needs telling apart
            restricted,
            inverse,
            scratch,
            memo,
        )
        worst = 0.0
        release = -1
        for j in range(n):
            if free[j]:
                continue
            for i in range(n):
                moved[i] = 1.0 if i == j else 0.0
            _compensate_move(jacobians, starts, ends, stack, n_above + 1, inverse, moved, seen)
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
            stack,
            n_above,
            level,
            residual,
            free,
            delta,
            threshold,
            0.0,
            TYPED_ZERO,
            factors,
            a,
            b,
        )
        for j in range(n):
            step[j] = b[j] + a[j] - delta[j]
        if not all_finite(step):
            return
        length, blocking = _largest_scale(base, delta, step, lower, upper, free)
        if length < 0.0:
            return
        for j in range(n):
            delta[j] += length * step[j]
        if blocking >= 0:
            free[blocking] = False
            reached = base[blocking] + delta[blocking]
            delta[blocking] = min(max(reached, lower[blocking]), upper[blocking]) - base[blocking]


@no_allocation_jit
def _solve_level(
    jacobians: FloatArray,
    starts: IntArray,
    ends: IntArray,
    stack: IntArray,
    n_above: int,
    level: int,
    base: FloatArray,
    residual: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    threshold: float,
    max_damping_sq: float,
    hard_levels: int,
    delta: FloatArray,
    free: Any,
    factors: Any,
    vectors: FloatArray,
    flags: Any,
) -> tuple[float, float]:
    """As the reference's ``_solve_level``, into ``delta`` and ``free``; returns (s, λ²).

    ``stack[n_above]`` must be ``level``; ``vectors`` (8, n) and ``flags`` (2, n) are
    scratch.
    """
    n = base.shape[0]
    trial_moves = vectors[0]
    trial_delta = vectors[1]
    best_moves = vectors[2]
    trial_best_moves = vectors[3]
    a = vectors[4]
    b = vectors[5]
    trial_free = flags[0]
    trial_best_free = flags[1]
    for j in range(n):
        trial_free[j] = True
        trial_moves[j] = 0.0
    scale, damping_sq, critical, move, full_rank = _saturate(
        jacobians,
        starts,
        ends,
        stack,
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
        hard_levels,
        factors,
        a,
        b,
        delta,
        free,
        best_moves,
    )
    if scale <= SCALE_TOLERANCE:
        for j in range(n):
            delta[j] = 0.0
            free[j] = True
        return 0.0, 0.0
    for _ in range(n * n):
        if scale >= 1.0 or critical < 0:
            break
        improved = False
        for j in range(n):
            if free[j]:
                continue
            for i in range(n):
                trial_free[i] = free[i]
                trial_moves[i] = best_moves[i]
            trial_free[j] = True
            trial_free[critical] = False
            trial_moves[j] = 0.0
            trial_moves[critical] = move
            result = _saturate(
                jacobians,
                starts,
                ends,
                stack,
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
                hard_levels,
                factors,
                a,
                b,
                trial_delta,
                trial_best_free,
                trial_best_moves,
            )
            if result[0] > scale + SCALE_TOLERANCE:
                scale, damping_sq, critical, move = result[0], result[1], result[2], result[3]
                for i in range(n):
                    delta[i] = trial_delta[i]
                    free[i] = trial_best_free[i]
                    best_moves[i] = trial_best_moves[i]
                improved = True
                break
        if not improved:
            break
    if critical >= 0:
        free[critical] = False
    if level >= 0 and damping_sq == 0.0 and scale == 1.0:
        rows = 0
        for i in range(n_above + 1):
            rows += ends[stack[i]] - starts[stack[i]]
        if full_rank == rows:
            _refine(
                jacobians,
                starts,
                ends,
                stack,
                n_above,
                level,
                base,
                residual,
                lower,
                upper,
                threshold,
                delta,
                free,
                factors,
                vectors[4:],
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
    hard_levels: int,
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
        hard_levels: How many of the first levels are hard, never damped
            (:attr:`~pyclik.control.sns.SnsProblem.hard_levels`).
        velocity: Output θ̇ [rad/s] (n,).
        scales: Output task scales (L + 1,), θ̇₀'s last (0 without one).
        saturated_by: Output (n,), as :attr:`SnsResult.saturated_by`.
        damping: Output λ² per level (L + 1,).

    Returns:
        Whether θ̇ is finite (it is, whatever the input, as long as the box is not NaN).
    """
    n = lower.shape[0]
    m = jacobians.shape[0]
    n_tasks = level_ends.shape[0]
    widest = 0
    for k in range(n_tasks):
        widest = max(widest, level_ends[k] - (0 if k == 0 else level_ends[k - 1]))
    # The Cholesky route's scratch, for levels that take it (_undamped_inverse).
    dense_size = 8 * widest * widest if widest > CHOLESKY_ROWS else 0
    # All scratch in two blocks: the solve allocates nothing else.
    indices = np.empty(2 * n_tasks + 1 + widest + 1 + n + 2 * n_tasks, dtype=np.int64)
    starts = indices[:n_tasks]
    stack = indices[n_tasks : 2 * n_tasks + 1]
    pivots = indices[2 * n_tasks + 1 : 2 * n_tasks + 1 + widest]
    memo_ints = indices[2 * n_tasks + 1 + widest :]
    memo_ints[0] = 0
    for k in range(n_tasks):
        starts[k] = 0 if k == 0 else level_ends[k - 1]
    work = np.empty(2 * m * n + 2 * m * m + 10 * n + m + dense_size + 2 * n_tasks + max(n, m))
    restricted = work[: m * n].reshape((m, n))
    inverse = work[m * n : 2 * m * n].reshape((m, n))
    offset = 2 * m * n
    gram = work[offset : offset + m * m].reshape((m, m))
    eigenvectors = work[offset + m * m : offset + 2 * m * m].reshape((m, m))
    offset += 2 * m * m
    vectors = work[offset : offset + 8 * n].reshape((8, n))
    correction = work[offset + 8 * n : offset + 9 * n]
    delta = work[offset + 9 * n : offset + 10 * n]
    seen = work[offset + 10 * n : offset + 10 * n + m]
    offset += 10 * n + m
    dense = work[offset : offset + dense_size]
    offset += dense_size
    memo = (memo_ints, work[offset : offset + 2 * n_tasks])
    residual = work[offset + 2 * n_tasks :]
    scratch = (gram, eigenvectors, dense, pivots)
    factors = (restricted, inverse, scratch, correction, seen, memo)
    flags = np.empty((3, n), dtype=np.bool_)
    free = flags[2]
    # int64, not the literal 0: numba would compile every callee for Literal[int](0) too.
    n_above: int = np.int64(0)  # type: ignore[assignment]
    for j in range(n):
        velocity[j] = min(max(0.0, lower[j]), upper[j])
        saturated_by[j] = -1
    scales[:] = 0.0
    damping[:] = 0.0
    levels = n_tasks + (1 if has_secondary else 0)
    for k in range(levels):
        level = k if k < n_tasks else -1
        if level >= 0:
            stack[n_above] = level
            first = starts[level]
            rows = level_ends[level] - first
            for i in range(rows):
                value = velocities[first + i]
                for j in range(n):
                    value -= jacobians[first + i, j] * velocity[j]
                residual[i] = value
        else:
            for j in range(n):
                residual[j] = secondary[j]
        scales[k], damping[k] = _solve_level(
            jacobians,
            starts,
            level_ends,
            stack,
            n_above,
            level,
            velocity,
            residual,
            lower,
            upper,
            threshold,
            max_damping_sq,
            hard_levels,
            delta,
            free,
            factors,
            vectors,
            flags[:2],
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
            n_above += 1
    return all_finite(velocity)
