"""SNS of a stack where no joint saturates, through orthonormal bases of the null spaces.

Most steps of a stack that tracks its tasks saturate no joint: each level's move fits in
the box from where the levels above left the velocity, and SNS
(:func:`pyclik.control.compiled_sns.sns_kernel`) then takes one candidate per level, the
prioritised pseudo-inverse solution. :func:`unsaturated_sns` computes that solution
directly. It keeps an orthonormal basis N (n × d) of the motions that leave every level
above unchanged, from the identity, and restricts each level to it, ``M = J_k N``
(``J_k P = M Nᵀ`` for the reference's projector ``P = N Nᵀ``). A Householder QR (of Mᵀ
where the level has at most d rows, of M where it has more) gives a triangle with M's
singular values; the level's inverse is ``N M⁺``, and the next basis is N times the
columns of Q that M does not reach. That is a few thousand multiply-adds on the dual-arm
stack, where the general kernel's factorisations of the restricted n-column levels cost
several times more, and its Jacobi eigen-decomposition of a level whose smallest singular
value is at the damping threshold ε (a posture of weight ε², whose rows are ε times the
identity) some ten times more.

It takes SNS's decisions only where they are certain, and otherwise returns False, for the
caller to solve the step with the general kernel (which sets every output again):

- rank and damping: a level is full rank and undamped where the lower bound
  ``λ_min(L Lᵀ) ≥ 1/‖(L Lᵀ)⁻¹‖_F`` of its triangle L clears the rank cut and ε² by
  :data:`DECISION_MARGIN`; a triangle of at most 2 rows has σ_min in closed form, so it
  may also be damped where it is the last level (below a damped level ``P − R⁺R`` is no
  projector, which the bases assume); past :data:`~pyclik.control.compiled_sns.
  CONDITION_LIMIT` it gives way, as the general kernel's Cholesky route does;
- saturation: each level's move must fit in the box by SNS's own test (:func:`_fits`).

Its numbers are the general kernel's and the numpy reference's to rounding: the same
pseudo-inverses, by an orthogonal factorisation instead of an SVD. It allocates nothing:
its scratch is one array of :func:`workspace_size` entries.
"""

from __future__ import annotations

import math
from typing import Any

from pyclik._jit import no_allocation_jit
from pyclik.control.compiled_sns import CONDITION_LIMIT, all_finite
from pyclik.control.sns import (
    BOX_TOLERANCE,
    RANK_TOLERANCE,
    SATURATION_TOLERANCE,
    SCALE_TOLERANCE,
)
from pyclik.typing import FloatArray, IntArray

DECISION_MARGIN = 1e-6
"""Relative margin by which a level's bound on ``σ_min²`` must clear the rank cut and ε²:
far above the bound's rounding (``ε_machine`` times a condition below
:data:`~pyclik.control.compiled_sns.CONDITION_LIMIT`), so that a level decided here is
decided as the reference's SVD decides it."""


def workspace_size(n: int, widest: int) -> int:
    """Entries of :func:`unsaturated_sns`'s scratch: n columns, levels of ≤ ``widest`` rows."""
    longest = max(n, widest)
    return 3 * n * n + widest * n + 2 * n + widest + 2 * longest


@no_allocation_jit
def _householder(columns: FloatArray, count: int, length: int, tau: FloatArray) -> bool:
    """QR of the matrix A whose columns are ``columns[:count, :length]``, in place.

    LAPACK's layout, transposed so that each column is a contiguous row: row c gets R's
    column c above the diagonal (``columns[k, c] = R[c, k]`` for k ≥ c, so the first
    ``count`` columns' lower triangle is ``L = Rᵀ``) and the reflector ``v_c`` below
    (``v_c[c] = 1``), ``H_c = I − tau[c] v_c v_cᵀ`` and ``A = H_0 ⋯ H_{count−1} [R; 0]``.

    Returns:
        False where a column is zero below the diagonal and on it (R singular).
    """
    for c in range(count):
        column = columns[c]
        norm_sq = 0.0
        for i in range(c, length):
            norm_sq += column[i] * column[i]
        if not norm_sq > 0.0:
            return False
        head = column[c]
        beta = -math.copysign(math.sqrt(norm_sq), head)
        tau[c] = (beta - head) / beta
        scale = 1.0 / (head - beta)
        for i in range(c + 1, length):
            column[i] *= scale
        column[c] = beta
        for k in range(c + 1, count):
            other = columns[k]
            along = other[c]
            for i in range(c + 1, length):
                along += column[i] * other[i]
            along *= tau[c]
            other[c] -= along
            for i in range(c + 1, length):
                other[i] -= along * column[i]
    return True


@no_allocation_jit
def _reflect(
    columns: FloatArray, count: int, length: int, tau: FloatArray, x: FloatArray, forward: bool
) -> None:
    """``x ← Qᵀ x`` (``forward``) or ``x ← Q x``, Q of :func:`_householder`, x of ``length``."""
    for step in range(count):
        c = step if forward else count - 1 - step
        column = columns[c]
        along = x[c]
        for i in range(c + 1, length):
            along += column[i] * x[i]
        along *= tau[c]
        x[c] -= along
        for i in range(c + 1, length):
            x[i] -= along * column[i]


@no_allocation_jit
def _smallest_sq(columns: FloatArray, rank: int, inverse: FloatArray) -> tuple[float, float]:
    """σ_min² of L (:func:`_householder`'s ``rank`` × ``rank`` lower triangle) or a bound.

    ``inverse`` gets ``L⁻¹``. For up to 2 rows σ_min² in closed form (``σ_min =
    |det L|/σ_max``, as LAPACK's ``dlas2``, accurate to a few ulps); for more, the lower
    bound ``1/‖L⁻ᵀ L⁻¹‖_F``.

    Returns:
        σ_min² or its lower bound, and ``tr(L Lᵀ) tr((L Lᵀ)⁻¹)``, which bounds the condition
        of ``L Lᵀ`` from above (inf where L is singular).
    """
    trace = 0.0
    trace_inverse = 0.0
    for i in range(rank):
        inverse[i, i] = 1.0 / columns[i, i]
        for k in range(i):
            value = 0.0
            for p in range(k, i):
                value -= columns[i, p] * inverse[p, k]
            inverse[i, k] = value * inverse[i, i]
        for k in range(i + 1):
            trace += columns[i, k] * columns[i, k]
            trace_inverse += inverse[i, k] * inverse[i, k]
    condition = trace * trace_inverse
    if not math.isfinite(condition):
        return 0.0, math.inf
    if rank == 1:
        return columns[0, 0] * columns[0, 0], condition
    if rank == 2:
        a, b, c = columns[0, 0], columns[1, 0], columns[1, 1]
        total = a * a + b * b + c * c
        product = a * c
        largest_sq = 0.5 * (total + math.sqrt(max(total * total - 4.0 * product * product, 0.0)))
        return product * product / largest_sq, condition
    frobenius_sq = 0.0
    for i in range(rank):
        for k in range(i + 1):
            value = 0.0
            for p in range(i, rank):
                value += inverse[p, i] * inverse[p, k]
            frobenius_sq += (2.0 if k < i else 1.0) * value * value
    return 1.0 / math.sqrt(frobenius_sq), condition


@no_allocation_jit
def _level_damping_sq(
    smallest_sq: float,
    exact: bool,
    condition: float,
    size: float,
    threshold: float,
    max_damping_sq: float,
) -> float:
    """The level's λ² as the reference's SVD decides it, or −1 where it is not certain.

    ``smallest_sq`` is σ_min² (``exact``) or a lower bound of it; the level must be full
    rank by a margin, and, with a bound, undamped by one.
    """
    clear = 1.0 + DECISION_MARGIN
    if not (condition <= CONDITION_LIMIT and size > 0.0):
        return -1.0
    if not smallest_sq > clear * (RANK_TOLERANCE * size) ** 2:
        return -1.0
    if max_damping_sq == 0.0:
        return 0.0
    if exact:
        sigma_min = math.sqrt(smallest_sq)
        if sigma_min >= threshold:
            return 0.0
        ratio = sigma_min / threshold
        return (1.0 - ratio * ratio) * max_damping_sq
    return 0.0 if smallest_sq > clear * threshold * threshold else -1.0


@no_allocation_jit
def _fits(base: FloatArray, move: FloatArray, lower: FloatArray, upper: FloatArray) -> bool:
    """Whether SNS takes ``base + move`` whole: its scale 1, no critical joint.

    The test of the reference's ``largest_scale`` with every joint free: a joint whose move
    is negligible must lie in the box, any other must leave it no earlier than at scale 1
    (nor enter it later).
    """
    largest = 1.0
    for j in range(move.shape[0]):
        largest = max(largest, abs(move[j]))
    negligible = SCALE_TOLERANCE * largest
    for j in range(move.shape[0]):
        x, a = base[j], move[j]
        if abs(a) <= negligible:
            if not lower[j] - BOX_TOLERANCE <= x <= upper[j] + BOX_TOLERANCE:
                return False
            continue
        if a > 0.0:
            enter, leave = (lower[j] - x) / a, (upper[j] - x) / a
        else:
            enter, leave = (upper[j] - x) / a, (lower[j] - x) / a
        if not (leave >= 1.0 and enter <= 1.0):
            return False
    return True


@no_allocation_jit
def _take(
    velocity: FloatArray,
    move: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    saturated_by: IntArray,
    level: int,
) -> None:
    """``velocity += move`` in the box, and the joints at a bound marked as SNS marks them."""
    for j in range(velocity.shape[0]):
        velocity[j] = min(max(velocity[j] + move[j], lower[j]), upper[j])
        at_bound = (
            abs(velocity[j] - lower[j]) <= SATURATION_TOLERANCE
            or abs(velocity[j] - upper[j]) <= SATURATION_TOLERANCE
        )
        if not at_bound:
            saturated_by[j] = -1
        elif saturated_by[j] < 0:
            saturated_by[j] = level


@no_allocation_jit
def _carve(scratch: FloatArray, n: int, widest: int) -> Any:
    """The arrays of :func:`workspace_size`'s scratch."""
    longest = max(n, widest)
    bases = scratch[: 2 * n * n].reshape((2, n, n))
    offset = 2 * n * n
    inverse = scratch[offset : offset + n * n].reshape((n, n))
    offset += n * n
    factored = scratch[offset : offset + widest * n]
    offset += widest * n
    tau = scratch[offset : offset + n]
    move = scratch[offset + n : offset + 2 * n]
    residual = scratch[offset + 2 * n : offset + 2 * n + widest]
    offset += 2 * n + widest
    local = scratch[offset : offset + longest]
    spare = scratch[offset + longest : offset + 2 * longest]
    return bases, inverse, factored, tau, move, residual, local, spare


@no_allocation_jit
def unsaturated_sns(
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
    scratch: FloatArray,
) -> bool:
    """:func:`~pyclik.control.compiled_sns.sns_kernel`'s step where no joint saturates.

    The arguments are ``sns_kernel``'s, and ``scratch`` (:func:`workspace_size`).

    Returns:
        True where it solved the step (every output written as ``sns_kernel`` writes it);
        False where a level saturates or a decision is not certain (module docstring):
        the outputs are then partly written and the caller takes ``sns_kernel``.
    """
    n = lower.shape[0]
    n_tasks = level_ends.shape[0]
    widest = 0
    for k in range(n_tasks):
        widest = max(widest, level_ends[k] - (0 if k == 0 else level_ends[k - 1]))
    bases, inverse, factored, tau, move, residual, local, spare = _carve(scratch, n, widest)
    for j in range(n):
        velocity[j] = min(max(0.0, lower[j]), upper[j])
        saturated_by[j] = -1
    scales[:] = 0.0
    damping[:] = 0.0
    # The basis N as rows (N's columns), bases[which][:d]; the identity is not stored.
    which = 0
    d = n
    identity = True
    levels = n_tasks + (1 if has_secondary else 0)
    for k in range(n_tasks):
        if d == 0:
            return False
        first = 0 if k == 0 else level_ends[k - 1]
        rows = level_ends[k] - first
        basis = bases[which]
        size = 0.0
        for r in range(rows):
            value = velocities[first + r]
            for j in range(n):
                value -= jacobians[first + r, j] * velocity[j]
                size += jacobians[first + r, j] * jacobians[first + r, j]
            residual[r] = value
        # M = J_k N; QR of Mᵀ (columns: M's rows) where rows <= d, else of M (columns: Nᵀ J_kᵀ).
        wide = rows <= d
        count, length = (rows, d) if wide else (d, rows)
        columns = factored[: count * length].reshape((count, length))
        for r in range(rows):
            for c in range(d):
                if identity:
                    value = jacobians[first + r, c]
                else:
                    value = 0.0
                    for j in range(n):
                        value += jacobians[first + r, j] * basis[c, j]
                if wide:
                    columns[r, c] = value
                else:
                    columns[c, r] = value
        if not _householder(columns, count, length, tau):
            return False
        smallest_sq, condition = _smallest_sq(columns, count, inverse)
        damping_sq = _level_damping_sq(
            smallest_sq, count <= 2, condition, math.sqrt(size), threshold, max_damping_sq
        )
        if damping_sq < 0.0 or (damping_sq > 0.0 and k < levels - 1):
            return False
        # The move in N's coordinates, into local[:d]: M⁺ r, or damped Mᵀ(MMᵀ + λ²)⁻¹ r
        # resp. (MᵀM + λ²)⁻¹Mᵀ r, through L Lᵀ = M Mᵀ resp. MᵀM (L of the QR).
        if wide:
            for i in range(count):
                local[i] = residual[i]
        else:
            for i in range(length):
                spare[i] = residual[i]
            _reflect(columns, count, length, tau, spare, True)
            for i in range(count):
                local[i] = spare[i]
        if damping_sq == 0.0:
            _solve_triangle(columns, count, local, wide)
        else:
            _solve_damped(columns, count, damping_sq, local, wide)
        if wide:
            for i in range(count, length):
                local[i] = 0.0
            _reflect(columns, count, length, tau, local, False)
        for j in range(n):
            move[j] = local[j] if identity else 0.0
        if not identity:
            for c in range(d):
                for j in range(n):
                    move[j] += local[c] * basis[c, j]
        if not (all_finite(move) and _fits(velocity, move, lower, upper)):
            return False
        _take(velocity, move, lower, upper, saturated_by, k)
        scales[k] = 1.0
        damping[k] = damping_sq
        # The next basis: N times Q's columns past M's rows (none past a tall level).
        remaining = d - rows if wide else 0
        following = bases[1 - which]
        for i in range(remaining):
            for c in range(d):
                spare[c] = 1.0 if c == rows + i else 0.0
            _reflect(columns, count, length, tau, spare, False)
            for j in range(n):
                following[i, j] = spare[j] if identity else 0.0
            if not identity:
                for c in range(d):
                    for j in range(n):
                        following[i, j] += spare[c] * basis[c, j]
        which = 1 - which
        d = remaining
        identity = False
    if has_secondary:
        # θ̇₀ projected: N Nᵀ θ̇₀, where no level was damped (checked above).
        basis = bases[which]
        for j in range(n):
            move[j] = secondary[j] if identity else 0.0
        if not identity:
            for c in range(d):
                along = 0.0
                for j in range(n):
                    along += basis[c, j] * secondary[j]
                for j in range(n):
                    move[j] += along * basis[c, j]
        if not (all_finite(move) and _fits(velocity, move, lower, upper)):
            return False
        _take(velocity, move, lower, upper, saturated_by, n_tasks)
        scales[n_tasks] = 1.0
    return all_finite(velocity)


@no_allocation_jit
def _solve_triangle(columns: FloatArray, rank: int, x: FloatArray, wide: bool) -> None:
    """``x[:rank] ← L⁻¹ x`` (``wide``: M = L Q₁ᵀ) or ``L⁻ᵀ x`` (M = Q₁ Lᵀ), in place."""
    if wide:
        for i in range(rank):
            value = x[i]
            for p in range(i):
                value -= columns[i, p] * x[p]
            x[i] = value / columns[i, i]
    else:
        for i in range(rank - 1, -1, -1):
            value = x[i]
            for p in range(i + 1, rank):
                value -= columns[p, i] * x[p]
            x[i] = value / columns[i, i]


@no_allocation_jit
def _solve_damped(
    columns: FloatArray, rank: int, damping_sq: float, x: FloatArray, wide: bool
) -> None:
    """``x[:rank] ← Lᵀ (L Lᵀ + λ²I)⁻¹ x`` (``wide``) or ``(L Lᵀ + λ²I)⁻¹ L x``; rank <= 2."""
    l00 = columns[0, 0]
    l10 = columns[1, 0] if rank == 2 else 0.0
    l11 = columns[1, 1] if rank == 2 else 1.0
    x0 = x[0]
    x1 = x[1] if rank == 2 else 0.0
    if not wide:
        x0, x1 = l00 * x0, l10 * x0 + l11 * x1
    g00 = l00 * l00 + damping_sq
    g01 = l00 * l10
    g11 = l10 * l10 + l11 * l11 + damping_sq
    determinant = g00 * g11 - g01 * g01
    y0 = (g11 * x0 - g01 * x1) / determinant
    y1 = (g00 * x1 - g01 * x0) / determinant
    if wide:
        y0, y1 = l00 * y0 + l10 * y1, l11 * y1
    x[0] = y0
    if rank == 2:
        x[1] = y1
