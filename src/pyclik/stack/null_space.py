"""SNS of a stack through orthonormal bases of the null spaces, where its decisions are certain.

A candidate of SNS (:func:`pyclik.control.compiled_sns.sns_kernel`, the reference's
``_candidate``) restricts each level to the free joints' motions that keep the levels
before it. This route keeps an orthonormal basis N (n × d) of those motions, from the
free joints' columns of I, restricts each level to it, ``M = J_k N`` (``J_k P = M Nᵀ`` for
the reference's projector ``P = N Nᵀ``), and factors M by Householder QR (of Mᵀ where the
level has at most d rows, of M where it has more), whose triangle has M's singular values.
The level's inverse is ``N M⁺``, and the next basis N times the columns of Q that M does
not reach. On the dual-arm stack (12 + 14 rows, 14 joints) a candidate costs a few
thousand multiply-adds, where the general kernel's factorisations of the restricted
n-column levels cost several times more, and its Jacobi eigen-decomposition of a level
whose smallest singular value is at the damping threshold ε (a posture weighted ε² beside a
task of weight 1 in its level, whose rows are then ε times the identity) some ten times
more.

Around the candidates, SNS's own loop: the critical joint saturates, one at a time, until
the scaled level fits, and the best scale is kept (the reference's ``_saturate``). What this
route does not take it leaves to the general kernel, returning False (the caller then
solves the step again from the start):

- an uncertain decision: a level is full rank and undamped where the lower bound
  ``λ_min(L Lᵀ) ≥ 1/‖(L Lᵀ)⁻¹‖_F`` of its triangle L clears the rank cut and ε² by
  :data:`DECISION_MARGIN`; a triangle of at most 2 rows has σ_min in closed form, so it
  may also be damped where it is the last level (below a damped level ``P − R⁺R`` is no
  projector, which the bases assume); past :data:`~pyclik.control.compiled_sns.
  CONDITION_LIMIT` it gives way, as the general kernel's Cholesky route does;
- a level that stays below scale 1 with joints saturated (the reference then searches
  swaps of the saturated set), a refinement that would release a saturated joint, and
  θ̇₀ (the secondary objective) where it does not fit whole.

Its numbers are the general kernel's and the numpy reference's to rounding: the same
decisions, the same pseudo-inverses by an orthogonal factorisation instead of an SVD. It
allocates nothing: its scratch is one array of :func:`workspace_size` entries.
"""

from __future__ import annotations

import math
from typing import Any

from pyclik._jit import TYPED_FALSE, TYPED_TRUE, TYPED_ZERO, no_allocation_jit
from pyclik.control.compiled_sns import CONDITION_LIMIT, _largest_scale, all_finite
from pyclik.control.sns import (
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


def workspace_size(n: int, widest: int, levels: int) -> int:
    """Entries of :func:`null_space_sns`'s scratch: n columns, ``levels`` of ≤ ``widest`` rows."""
    longest = max(n, widest)
    return (
        4 * n * n
        + widest * n
        + 2 * n
        + widest
        + 3 * longest
        + 3
        + levels * widest * (n + 1)
        + levels
        + (n + 7) * n
        + levels
    )


@no_allocation_jit
def _householder(
    columns: FloatArray, count: int, length: int, tau: FloatArray, along: FloatArray
) -> bool:
    """QR of the matrix A whose columns are ``columns[:count, :length]``, in place.

    ``length`` may stop short of the rows of ``columns`` where every column is 0 past it
    (:func:`_reach`): the reflectors are 0 there too, and the sums skip only terms that
    are 0.

    LAPACK's layout, transposed so that each column is a contiguous row: row c gets R's
    column c above the diagonal (``columns[k, c] = R[c, k]`` for k ≥ c, so the first
    ``count`` columns' lower triangle is ``L = Rᵀ``) and the reflector ``v_c`` below
    (``v_c[c] = 1``), ``H_c = I − tau[c] v_c v_cᵀ`` and ``A = H_0 ⋯ H_{count−1} [R; 0]``.
    ``along`` (≥ count) is scratch.

    Returns:
        False where a column is zero below the diagonal and on it (R singular).
    """
    # The loops below the diagonal run over slices from 0: an index numba cannot prove
    # nonnegative gets a wraparound test per access, which also keeps the updates scalar.
    for c in range(count):
        column = columns[c]
        below = column[c + 1 : length]
        head = column[c]
        norm_sq = head * head
        for i in range(below.shape[0]):
            norm_sq += below[i] * below[i]
        if not norm_sq > 0.0:
            return False
        beta = -math.copysign(math.sqrt(norm_sq), head)
        tau[c] = (beta - head) / beta
        scale = 1.0 / (head - beta)
        for i in range(below.shape[0]):
            below[i] *= scale
        column[c] = beta
        # The later columns' products with the reflector side by side: each sums its terms
        # in the order of i, as one dot product at a time would, but a sum no longer waits
        # for the one before it (without fastmath a dot product is one add per latency).
        later = columns[c + 1 : count]
        rest = later[:, c + 1 : length]
        for k in range(later.shape[0]):
            along[k] = later[k, c]
        for i in range(below.shape[0]):
            value = below[i]
            for k in range(later.shape[0]):
                along[k] += value * rest[k, i]
        for k in range(later.shape[0]):
            scaled = along[k] * tau[c]
            other = columns[c + 1 + k]
            other[c] -= scaled
            tail = other[c + 1 : length]
            for i in range(tail.shape[0]):
                tail[i] -= scaled * below[i]
    return True


@no_allocation_jit
def _reach(columns: FloatArray, count: int, length: int) -> int:
    """How far the columns ``columns[:count, :length]`` reach: past it every one is 0.

    A wide level's rows of M are 0 past the last basis vector they move: the humanoid's
    contacts move its base and legs, the first 18 of its 38 velocities, and its
    factorisation, the reflections and the next basis need not run over the other 20. At
    least ``count``.
    """
    reach = count
    for c in range(count):
        end = length
        column = columns[c]
        while end > reach and column[end - 1] == 0.0:
            end -= 1
        reach = end
    return reach


@no_allocation_jit
def _reflect(
    columns: FloatArray, count: int, length: int, tau: FloatArray, x: FloatArray, forward: bool
) -> None:
    """``x ← Qᵀ x`` (``forward``) or ``x ← Q x``, Q of :func:`_householder`, x of ``length``."""
    for step in range(count):
        c = step if forward else count - 1 - step
        below = columns[c, c + 1 : length]  # slices from 0, as in _householder
        rest = x[c + 1 : length]
        along = x[c]
        for i in range(below.shape[0]):
            along += below[i] * rest[i]
        along *= tau[c]
        x[c] -= along
        for i in range(below.shape[0]):
            rest[i] -= along * below[i]


@no_allocation_jit
def _smallest_sq(
    columns: FloatArray, rank: int, inverse: FloatArray, sums: FloatArray
) -> tuple[float, float]:
    """σ_min² of L (:func:`_householder`'s ``rank`` × ``rank`` lower triangle) or a bound.

    ``inverse`` gets ``L⁻¹``; ``sums`` (≥ rank) is scratch. For up to 2 rows σ_min² in
    closed form (``σ_min = |det L|/σ_max``, as LAPACK's ``dlas2``, accurate to a few ulps);
    for more, the lower bound ``1/‖L⁻ᵀ L⁻¹‖_F``.

    Returns:
        σ_min² or its lower bound, and ``tr(L Lᵀ) tr((L Lᵀ)⁻¹)``, which bounds the condition
        of ``L Lᵀ`` from above (inf where L is singular).
    """
    trace = 0.0
    trace_inverse = 0.0
    for i in range(rank):
        # Row i of L⁻¹ by forward substitution, its entries' sums side by side (each in
        # the order of p, as _householder's products).
        row = inverse[i]
        diagonal = 1.0 / columns[i, i]
        for k in range(i):
            row[k] = 0.0
        for p in range(i):
            along = columns[i, p]
            above = inverse[p]
            for k in range(p + 1):
                row[k] -= along * above[k]
        for k in range(i):
            row[k] *= diagonal
        row[i] = diagonal
        for k in range(i + 1):
            trace += columns[i, k] * columns[i, k]
            trace_inverse += row[k] * row[k]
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
    # ‖L⁻ᵀ L⁻¹‖²_F from its lower triangle: entry (i, k) is column i of L⁻¹ dotted with
    # column k, the sums of one i side by side.
    frobenius_sq = 0.0
    for i in range(rank):
        for k in range(i + 1):
            sums[k] = 0.0
        for p in range(i, rank):
            along = inverse[p, i]
            below = inverse[p]
            for k in range(i + 1):
                sums[k] += along * below[k]
        for k in range(i + 1):
            frobenius_sq += (2.0 if k < i else 1.0) * sums[k] * sums[k]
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
def _carve(scratch: FloatArray, n: int, widest: int, levels: int) -> Any:
    """The arrays of :func:`workspace_size`'s scratch: the factorisation's, then SNS's."""
    longest = max(n, widest)
    bases = scratch[: 3 * n * n].reshape((3, n, n))
    offset = 3 * n * n
    inverse = scratch[offset : offset + n * n].reshape((n, n))
    offset += n * n
    factored = scratch[offset : offset + widest * n]
    offset += widest * n
    tau = scratch[offset : offset + n]
    chosen = scratch[offset + n : offset + 2 * n]
    offset += 2 * n
    seen = scratch[offset : offset + widest]
    local = scratch[offset + widest : offset + widest + longest]
    spare = scratch[offset + widest + longest : offset + widest + 2 * longest]
    offset += widest + 2 * longest
    memo = scratch[offset : offset + 3]
    offset += 3
    # Each row's nonzero columns and their count, each level's ‖J_k‖²_F (_find_nonzeros).
    nonzero = scratch[offset : offset + levels * widest * n].reshape((levels * widest, n))
    offset += levels * widest * n
    nonzero_counts = scratch[offset : offset + levels * widest]
    offset += levels * widest
    sizes = scratch[offset : offset + levels]
    offset += levels
    factorisation = (
        bases,
        inverse,
        factored,
        tau,
        chosen,
        seen,
        local,
        spare,
        memo,
        (nonzero, nonzero_counts, sizes),
    )
    carried = scratch[offset : offset + (n + 1) * n].reshape((n + 1, n))
    offset += (n + 1) * n
    vectors = scratch[offset : offset + 6 * n].reshape((6, n))
    offset += 6 * n
    residual = scratch[offset : offset + longest]
    kept = scratch[offset + longest : offset + longest + levels]
    return factorisation, carried, vectors, residual, kept


@no_allocation_jit
def _find_nonzeros(
    jacobians: FloatArray,
    level_ends: IntArray,
    nonzero: FloatArray,
    counts: FloatArray,
    sizes: FloatArray,
) -> None:
    """Each row's nonzero columns (``nonzero[i, :counts[i]]``) and each level's ``‖J_k‖²_F``.

    A level's products skip its rows' zero columns (a posture row has one nonzero, a foot's
    its leg and the base): the same sums, less terms that are 0, found once per solve.
    """
    n = jacobians.shape[1]
    first = 0
    for k in range(level_ends.shape[0]):
        size = 0.0
        for i in range(first, level_ends[k]):
            row, columns = jacobians[i], nonzero[i]
            # Every column written, the nonzero ones kept: no branch to mispredict.
            count = 0
            for j in range(n):
                columns[count] = j
                count += 1 if row[j] != 0.0 else 0
            counts[i] = count
            for q in range(count):
                value = row[int(columns[q])]
                size += value * value
        sizes[k] = size
        first = level_ends[k]


@no_allocation_jit
def _inverse_times(
    columns: FloatArray,
    count: int,
    length: int,
    d: int,
    tau: FloatArray,
    wide: bool,
    damping_sq: float,
    y: FloatArray,
    local: FloatArray,
    spare: FloatArray,
) -> None:
    """``local[:d] = M# y`` for the level factored in ``columns`` (M: rows × d), y (rows,).

    M⁺ where ``damping_sq`` is 0, else the damped ``Mᵀ(MMᵀ + λ²I)⁻¹`` resp.
    ``(MᵀM + λ²I)⁻¹Mᵀ``, through ``L Lᵀ = M Mᵀ`` resp. ``MᵀM`` (L of the QR). ``length``
    is :func:`_householder`'s: a wide level's entries of ``local`` past it are 0.
    """
    if wide:
        for i in range(count):
            local[i] = y[i]
    else:
        for i in range(length):
            spare[i] = y[i]
        _reflect(columns, count, length, tau, spare, True)
        for i in range(count):
            local[i] = spare[i]
    if damping_sq == 0.0:
        _solve_triangle(columns, count, local, wide)
    else:
        _solve_damped(columns, count, damping_sq, local, wide)
    if wide:
        for i in range(count, d):
            local[i] = 0.0
        _reflect(columns, count, length, tau, local, False)


@no_allocation_jit
def _lift(
    local: FloatArray,
    d: int,
    basis: FloatArray,
    selection: bool,
    chosen: FloatArray,
    out: FloatArray,
    add: float,
) -> None:
    """``out += add · N local``: N the free joints' columns of I (``selection``) or ``basis``."""
    if selection:
        for c in range(d):
            out[int(chosen[c])] += add * local[c]
        return
    for c in range(d):
        value = add * local[c]
        for j in range(out.shape[0]):
            out[j] += value * basis[c, j]


@no_allocation_jit
def _next_basis(
    columns: FloatArray,
    count: int,
    length: int,
    tau: FloatArray,
    wide: bool,
    d: int,
    basis: FloatArray,
    selection: bool,
    chosen: FloatArray,
    spare: FloatArray,
    following: FloatArray,
    block: FloatArray,
    touched: FloatArray,
) -> int:
    """The basis of what the level leaves, N times Q's columns past M's rows, as rows.

    Q's columns are :func:`_reflect` of the unit vectors, all at once: ``block`` (at least
    d × (d − rows)) holds them as columns and each reflector meets every one in the same
    pass, each vector's arithmetic in :func:`_reflect`'s order (the same numbers, its dot
    products side by side); ``spare`` gets their reflector coefficients. A reflector is 0
    outside the level's columns (a foot's contact reaches the base and its leg only): a
    unit vector no reflector reaches is Q's column as it is, N's row (``touched``, of d,
    marks the coordinates reached), and the others skip the reflectors' zeros.

    ``length`` is :func:`_householder`'s.

    Returns:
        Its dimension: d − rows past a wide level, 0 past a tall one.
    """
    rows = count if wide else length
    remaining = d - rows if wide else 0
    if remaining == 0:
        return 0
    for t in range(d):
        touched[t] = 1.0 if t < count else 0.0
    for c in range(count):
        column = columns[c]
        for t in range(c + 1, length):
            if column[t] != 0.0:
                touched[t] = 1.0
    # The reached unit vectors, in order, as the first columns of block.
    active = 0
    for i in range(remaining):
        if touched[rows + i] != 0.0:
            for t in range(d):
                block[t, active] = 1.0 if t == rows + i else 0.0
            active += 1
    for step in range(count):
        c = count - 1 - step
        column = columns[c]
        for a in range(active):
            spare[a] = block[c, a]
        for t in range(c + 1, length):
            along = column[t]
            if along != 0.0:
                for a in range(active):
                    spare[a] += along * block[t, a]
        for a in range(active):
            spare[a] *= tau[c]
            block[c, a] -= spare[a]
        for t in range(c + 1, length):
            along = column[t]
            if along != 0.0:
                for a in range(active):
                    block[t, a] -= spare[a] * along
    a = 0
    for i in range(remaining):
        out = following[i]
        for j in range(out.shape[0]):
            out[j] = 0.0
        if touched[rows + i] == 0.0:
            if selection:
                out[int(chosen[rows + i])] = 1.0
            else:
                for j in range(out.shape[0]):
                    out[j] = basis[rows + i, j]
            continue
        for c in range(d):
            value = block[c, a]
            if value == 0.0:
                continue
            if selection:
                out[int(chosen[c])] += value
            else:
                for j in range(out.shape[0]):
                    out[j] += value * basis[c, j]
        a += 1
    return remaining


@no_allocation_jit
def _candidate(
    jacobians: FloatArray,
    level_ends: IntArray,
    kept: FloatArray,
    depth: int,
    residual: FloatArray,
    has_level: bool,
    free: FloatArray,
    carried: FloatArray,
    n_carried: int,
    threshold: float,
    max_damping_sq: float,
    hard_levels: int,
    may_damp: bool,
    move: FloatArray,
    factorisation: Any,
) -> tuple[bool, int, float, int]:
    """One SNS candidate: the levels ``kept[:depth]`` restricted to the ``free`` joints.

    The basis N starts as the free joints' columns of I; each level in turn is restricted to
    it and factored (QR, its decisions as :func:`_level_damping_sq` takes them; damped only
    the last, where ``may_damp``, and never one numbered below ``hard_levels``), each of
    ``carried[:n_carried]`` is compensated through it, ``x ← x − N M# (J_i x)`` (the
    reference's compensation), and N becomes the basis of what the level leaves. Where
    ``has_level`` the last level is the candidate's own: ``move`` gets ``N M# residual``,
    its part a; else ``move`` gets ``N Nᵀ residual``, θ̇₀ projected onto what every level
    leaves.

    Returns:
        Whether every decision was certain, the rank of the levels, the last level's λ²,
        and the dimension d of what the levels leave.
    """
    bases, inverse, factored, tau, chosen, seen, local, spare, memo, sparsity = factorisation
    nonzero, nonzero_counts, sizes = sparsity
    n = free.shape[0]
    d = 0
    for j in range(n):
        if free[j] != 0.0:
            chosen[d] = j
            d += 1
    every_joint = d == n
    selection = True
    current = 0
    start = 0
    rank = 0
    damping_sq = 0.0
    if has_level and every_joint and depth >= 2 and memo[0] == depth - 1:
        # The levels above with every joint free, as the last such candidate left them.
        start, current, d, rank, selection = depth - 1, 2, int(memo[1]), int(memo[2]), False
    for j in range(n):
        move[j] = 0.0
    for i in range(start, depth):
        level = int(kept[i])
        first = 0 if level == 0 else level_ends[level - 1]
        rows = level_ends[level] - first
        last = i == depth - 1
        if d == 0:
            return False, rank, 0.0, 0
        basis = bases[current]
        following = bases[1 if current == 0 else 0]
        wide = rows <= d
        count, length = (rows, d) if wide else (d, rows)
        columns = factored[: count * length].reshape((count, length))
        size = sizes[level]
        for r in range(rows):
            row = jacobians[first + r]
            if selection:
                for c in range(d):
                    value = row[c] if every_joint else row[int(chosen[c])]
                    if wide:
                        columns[r, c] = value
                    else:
                        columns[c, r] = value
                continue
            # M's row r, one column of J at a time: each entry sums its terms in the order
            # of the columns as a dot product would, but d sums run side by side.
            for c in range(d):
                local[c] = 0.0
            for k in range(int(nonzero_counts[first + r])):
                j = int(nonzero[first + r, k])
                along = row[j]
                for c in range(d):
                    local[c] += along * basis[c, j]
            for c in range(d):
                if wide:
                    columns[r, c] = local[c]
                else:
                    columns[c, r] = local[c]
        reach = _reach(columns, count, length) if wide else length
        if not _householder(columns, count, reach, tau, local):
            return False, rank, 0.0, 0
        smallest_sq, condition = _smallest_sq(columns, count, inverse, local)
        cap = 0.0 if level < hard_levels else max_damping_sq
        damping_sq = _level_damping_sq(
            smallest_sq, count <= 2, condition, math.sqrt(size), threshold, cap
        )
        if damping_sq < 0.0 or (damping_sq > 0.0 and not (last and may_damp and has_level)):
            return False, rank, 0.0, 0
        rank += count
        for v in range(n_carried):
            x = carried[v]
            for r in range(rows):
                value = 0.0
                for k in range(int(nonzero_counts[first + r])):
                    j = int(nonzero[first + r, k])
                    value += jacobians[first + r, j] * x[j]
                seen[r] = value
            _inverse_times(columns, count, reach, d, tau, wide, damping_sq, seen, local, spare)
            _lift(local, d, basis, selection, chosen, x, -1.0)
        if last and has_level:
            _inverse_times(columns, count, reach, d, tau, wide, damping_sq, residual, local, spare)
            _lift(local, d, basis, selection, chosen, move, 1.0)
            if every_joint and not may_damp:
                # Kept for the next level's first candidate, which factors the same levels
                # (there is one: only the last level may be damped).
                remaining = _next_basis(
                    columns,
                    count,
                    reach,
                    tau,
                    wide,
                    d,
                    basis,
                    selection,
                    chosen,
                    spare,
                    following,
                    inverse,
                    local,
                )
                for c in range(remaining):
                    for j in range(n):
                        bases[2, c, j] = following[c, j]
                memo[0], memo[1], memo[2] = depth, remaining, rank
            return True, rank, damping_sq, d - count
        d = _next_basis(
            columns,
            count,
            reach,
            tau,
            wide,
            d,
            basis,
            selection,
            chosen,
            spare,
            following,
            inverse,
            local,
        )
        current = 1 if current == 0 else 0
        selection = False
    # No level of its own: θ̇₀ projected, N Nᵀ residual.
    basis = bases[current]
    for c in range(d):
        along = 0.0
        if selection:
            along = residual[int(chosen[c])]
        else:
            for j in range(n):
                along += basis[c, j] * residual[j]
        local[c] = along
    _lift(local, d, basis, selection, chosen, move, 1.0)
    return True, rank, damping_sq, d


@no_allocation_jit
def _solve_level(
    jacobians: FloatArray,
    level_ends: IntArray,
    kept: FloatArray,
    n_kept: int,
    level: int,
    base: FloatArray,
    residual: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    threshold: float,
    max_damping_sq: float,
    hard_levels: int,
    may_damp: bool,
    carried: FloatArray,
    vectors: FloatArray,
    factorisation: Any,
) -> tuple[bool, float, float]:
    """SNS on task level ``level`` below ``kept[:n_kept]``, as the reference's ``_solve_level``.

    Its saturation loop (``_saturate``) as it is: joints saturate one at a time, the
    critical one, until the scaled level fits. What this route does not take it leaves to
    the general kernel (False): a level that does not reach scale 1 with joints saturated
    (the reference then tries swaps of the saturated set), and a refinement that would
    release a joint. ``vectors[0]`` gets the level's Δ.

    Returns:
        Whether it solved the level, its scale and its λ².
    """
    n = base.shape[0]
    delta, free, moves, direction, best_free = (
        vectors[0],
        vectors[1],
        vectors[2],
        vectors[3],
        vectors[4],
    )
    kept[n_kept] = level
    for j in range(n):
        free[j] = 1.0
        moves[j] = 0.0
    best_scale = -2.0
    best_damping = 0.0
    best_critical = -1
    full_rank = -1
    last_is_best = False
    for _ in range(n + 1):
        n_free = 0
        for j in range(n):
            n_free += 1 if free[j] != 0.0 else 0
        if n_free < full_rank:
            break
        # carried[0]: the saturated joints' moves; then a unit move per saturated joint,
        # compensated as the refinement compensates them.
        # (Nothing to compensate while every joint is free: the moves are zero.)
        n_carried = 0 if n_free == n else 1
        for j in range(n):
            carried[0, j] = 0.0 if free[j] != 0.0 else moves[j]
        for j in range(n):
            if free[j] == 0.0:
                for i in range(n):
                    carried[n_carried, i] = 1.0 if i == j else 0.0
                n_carried += 1
        solved, rank, damping_sq, _ = _candidate(
            jacobians,
            level_ends,
            kept,
            n_kept + 1,
            residual,
            TYPED_TRUE,  # as the θ̇₀ level's TYPED_FALSE: one _candidate (pyclik._jit)
            free,
            carried,
            n_carried,
            threshold,
            max_damping_sq,
            hard_levels,
            may_damp,
            direction,
            factorisation,
        )
        if not (solved and all_finite(direction) and all_finite(carried[0])):
            return False, 0.0, 0.0
        last_is_best = False  # carried now holds this candidate's vectors
        if full_rank < 0:
            full_rank = rank
        elif rank < full_rank:
            break
        offset = carried[0]
        scale, critical = _largest_scale(base, offset, direction, lower, upper, free)
        move = 0.0
        if critical >= 0:
            reached = base[critical] + offset[critical] + direction[critical]
            move = min(max(reached, lower[critical]), upper[critical]) - base[critical]
        last_is_best = scale > best_scale + SCALE_TOLERANCE
        if last_is_best:
            best_scale, best_damping, best_critical = scale, damping_sq, critical
            for j in range(n):
                delta[j] = offset[j] + scale * direction[j]
                best_free[j] = free[j]
        if critical < 0 or n_free == 0:
            break
        free[critical] = 0.0
        moves[critical] = move
    scale = max(best_scale, -1.0)
    if scale <= SCALE_TOLERANCE:
        for j in range(n):
            delta[j] = 0.0
        return True, 0.0, 0.0
    if scale < 1.0 and best_critical >= 0:
        for j in range(n):
            if best_free[j] == 0.0:
                return False, 0.0, 0.0
    rows = 0
    for i in range(n_kept + 1):
        k = int(kept[i])
        rows += level_ends[k] - (0 if k == 0 else level_ends[k - 1])
    if best_damping == 0.0 and scale == 1.0 and full_rank == rows:
        # The refinement's first look: would a saturated joint's release improve the level?
        if not last_is_best:
            return False, 0.0, 0.0
        norm = 0.0
        for j in range(n):
            norm += delta[j] * delta[j]
        v = 1
        for j in range(n):
            if best_free[j] != 0.0:
                continue
            multiplier = 0.0
            for i in range(n):
                multiplier += delta[i] * carried[v, i]
            v += 1
            reached = base[j] + delta[j]
            if upper[j] - reached <= reached - lower[j]:
                multiplier = -multiplier
            if multiplier < -1e-12 * max(1.0, norm):
                return False, 0.0, 0.0
    return True, scale, best_damping


@no_allocation_jit
def null_space_sns(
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
    scratch: FloatArray,
) -> bool:
    """:func:`~pyclik.control.compiled_sns.sns_kernel`'s step where its decisions are certain.

    The arguments are ``sns_kernel``'s, and ``scratch`` (:func:`workspace_size`).

    Returns:
        True where it solved the step (every output written as ``sns_kernel`` writes it);
        False where a decision is not certain or needs what this route does not take
        (module docstring): the outputs are then partly written and the caller takes
        ``sns_kernel``.
    """
    n = lower.shape[0]
    n_tasks = level_ends.shape[0]
    # Not the literal 0, nor is n_kept below: _carve, _solve_level and _candidate each
    # compile once (pyclik._jit).
    widest = TYPED_ZERO
    for k in range(n_tasks):
        widest = max(widest, level_ends[k] - (0 if k == 0 else level_ends[k - 1]))
    factorisation, carried, vectors, residual, kept = _carve(scratch, n, widest, n_tasks)
    factorisation[8][0] = -1.0  # no levels factored yet this step
    nonzero, nonzero_counts, sizes = factorisation[9]
    _find_nonzeros(jacobians, level_ends, nonzero, nonzero_counts, sizes)
    for j in range(n):
        velocity[j] = min(max(0.0, lower[j]), upper[j])
        saturated_by[j] = -1
    scales[:] = 0.0
    damping[:] = 0.0
    levels = n_tasks + (1 if has_secondary else 0)
    n_kept = TYPED_ZERO
    for k in range(n_tasks):
        first = 0 if k == 0 else level_ends[k - 1]
        for r in range(level_ends[k] - first):
            value = velocities[first + r]
            for i in range(int(nonzero_counts[first + r])):
                j = int(nonzero[first + r, i])
                value -= jacobians[first + r, j] * velocity[j]
            residual[r] = value
        solved, scale, damping_sq = _solve_level(
            jacobians,
            level_ends,
            kept,
            n_kept,
            k,
            velocity,
            residual,
            lower,
            upper,
            threshold,
            max_damping_sq,
            hard_levels,
            k == levels - 1,
            carried,
            vectors,
            factorisation,
        )
        if not solved:
            return False
        _take(velocity, vectors[0], lower, upper, saturated_by, k)
        scales[k] = scale
        damping[k] = damping_sq
        if scale > 0.0:
            n_kept += 1
    if has_secondary:
        # θ̇₀ as the last level: taken where it fits whole, every joint free.
        free, zeros, direction = vectors[1], vectors[2], vectors[3]
        for j in range(n):
            residual[j] = secondary[j]
            free[j] = 1.0
            zeros[j] = 0.0
        solved = _candidate(
            jacobians,
            level_ends,
            kept,
            n_kept,
            residual,
            TYPED_FALSE,
            free,
            carried,
            TYPED_ZERO,
            threshold,
            max_damping_sq,
            hard_levels,
            TYPED_FALSE,
            direction,
            factorisation,
        )[0]
        if not (solved and all_finite(direction)):
            return False
        scale, critical = _largest_scale(velocity, zeros, direction, lower, upper, free)
        if critical >= 0 or scale != 1.0:
            return False
        _take(velocity, direction, lower, upper, saturated_by, n_tasks)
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
