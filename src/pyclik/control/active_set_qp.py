"""A dense dual active-set QP solver compiled with numba, for the per-step loop.

Solves

    min_x  ½ xᵀ H x + cᵀ x   s.t.  lower <= x <= upper,   G x <= h,   (G x)ᵢ = hᵢ for i < p,

H symmetric positive definite, by the dual method of Goldfarb & Idnani ("A numerically
stable dual method for solving strictly convex quadratic programs", Math. Programming 27,
1983), the method of quadprog. It starts at the unconstrained minimum ``−H⁻¹c``, which is
dual feasible, and adds the most violated constraint at each step, dropping the active
constraints whose multipliers would turn negative, so that every iterate solves the problem
restricted to its active set; a violated constraint that no step can satisfy proves the
problem infeasible. The active normals ``N`` are kept as ``J = L⁻ᵀ Q`` and ``R`` with
``L⁻¹ N = Q [R; 0]``, ``H = L Lᵀ``, updated by Givens rotations when a constraint enters or
leaves (O(n²) each). J is stored transposed, its columns as rows: a rotation turns two
columns of J, which then run along memory (the whole-body QP's 38 columns took 2–3 times
longer to turn strided).

Bounds are a constraint kind of their own, not 2n rows of G: the normal of a bound is a
unit vector, so its projection ``Jᵀ eᵢ`` is a row of J (n values instead of n² products) and its
slack one subtraction. A bound with ``lower == upper`` is an equality: it enters first and
never leaves, its multiplier of either sign. Infinite bounds are absent constraints. The
first p rows of G are equalities the same way (a stack's contacts): they enter after the
fixed variables, before anything else, and never leave; one that depends on those before
it cannot enter, and is met by them or proves the problem infeasible.

Constraints are numbered 0 … n−1 for the lower bounds, n … 2n−1 for the upper bounds and
2n … 2n+m−1 for the rows of G. An active set is given and returned as a vector of n + m
codes, one per variable then one per row: −1 at its lower bound, +1 at its upper bound (or
the row active), 0 free. Multipliers follow daqp's convention, ``H x + c + λ_box +
Gᵀ μ = 0``: λᵢ <= 0 at a lower bound, >= 0 at an upper bound, μ >= 0 (of either sign for
an equality row).

J = L⁻ᵀ is an explicit inverse, so a solve through it is accurate to about ``κ(H)
ε_machine`` relative. The CLIK's weighted problems reach κ = 1e7 (a task weighted 1e4
beside δ = 1e-3) to 1e14 (beside δ = 1e-9), where that lost the third digit. Above
:data:`PROXIMAL_CONDITION` the kernel therefore takes proximal-point iterations, as daqp
does for the same reason (Arnström, Bemporad & Axehill, "A dual active-set solver for
embedded quadratic programming using recursive LDLᵀ updates", IEEE Trans. Automatic
Control 67(8), 2022): each solves the problem with ``H + ρI`` (well conditioned) and
``c − ρ x_k`` from the last active set, and they converge to the minimum of the problem as
given; along directions of no curvature at all (the null space of the tasks) they stay
near the start, 0, as the least-squares problem itself does, where a direct solve would
be off by rounding amplified by κ.

A warm start factors the given active set, solves the equality-constrained problem on it,
and drops the constraints whose multipliers come out negative (the most negative first)
until the point is dual feasible, from where the dual method continues: one factorisation
and no step for an active set that is still right, as in a control loop whose problem
changes little from one period to the next.

The equality rows' reflections wait: where they enter first and the problem is solved once
(no fixed variable, no proximal shift), they are kept as the Householder QR of ``L⁻¹ Aᵀ``
and J is left at ``L⁻ᵀ``; the minimum on the equalities alone is found through them on
vectors, and J takes them only where a constraint then enters or leaves. In a control loop
whose equalities (a humanoid's contacts) are all that binds, J is then never turned, the
largest part of the solve on the whole-body QP (38 variables, 12 contact rows).

The kernel :func:`qp_kernel` takes checked arrays and a workspace
(:func:`workspace_sizes`) and allocates nothing, so a compiled caller can run it in every
control period; :func:`solve_qp` is its checked numpy front. :func:`least_squares_qp_solve`
solves the weighted-task problem of :mod:`pyclik.control.qp` with it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from pyclik._jit import inline_jit, jit, no_allocation_jit
from pyclik._validation import as_array, as_vector
from pyclik.control._checks import as_interval
from pyclik.control.qp import DEFAULT_DAMPING, QpResult, check_weighted_problem
from pyclik.control.sns import IntArray, Task
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.typing import FloatArray

PRIMAL_TOLERANCE = 1e-12
"""A constraint counts as violated when its slack is below ``−PRIMAL_TOLERANCE (‖aᵢ‖ +
|bᵢ|)``: a relative rounding margin, so that a constraint just made active (slack of the
order of ``ε_machine``) is not added again."""

DEPENDENCE_TOLERANCE = 1e-12
"""A constraint whose normal, in the metric of H⁻¹, has a share below this outside the span
of the active normals is taken as linearly dependent on them: it can only be reached by
dropping one of them (a dual step)."""

PROXIMAL_CONDITION = 1e6
"""Estimated condition of H (:func:`_proximal_shift`) above which the kernel solves by
proximal-point iterations: J = L⁻ᵀ is an explicit inverse, so a solve with it is accurate
to about ``κ ε_machine`` relative, 1e-10 at this bound."""

PROXIMAL_SHIFT = 1e-8
"""ρ of the proximal iterations relative to ``max diag(H)``: each iteration solves with
``H + ρI``, of condition below ``n/PROXIMAL_SHIFT``, and contracts the error along a
direction of curvature μ by ``ρ/(ρ + μ)``. On the CLIK's weighted problems 1e-8 gave
daqp's answer to 3e-11; 1e-12 left the solves inaccurate (1e-3 off), 1e-4 contracted the
orientation task's directions too slowly to converge in :data:`PROXIMAL_ROUNDS`."""

PROXIMAL_TOLERANCE = 1e-13
"""The proximal iterations stop when x moves less than this, relative to ``max(1, |x|)``."""

PROXIMAL_STALL = 0.5
"""The proximal iterations also stop when x moves more than this share of its last move:
the error no longer contracts, it is at the floor of rounding (along directions of
curvature below ρ, which contract by less than this, the QP determines x no better)."""

PROXIMAL_ROUNDS = 50
"""Proximal iterations at most, before :attr:`QpStatus.ITERATION_LIMIT`."""

SYMMETRY_TOLERANCE = 1e-10
"""Largest ``max|H − Hᵀ|`` accepted of H, relative to ``max|H|``."""

EQUALITY_TOLERANCE = 1e-9
"""An equality row that depends on the ones entered before it is met when its residual is
below this, relative to ``‖aᵢ‖ max(1, ‖x‖_∞) + |bᵢ|``; else no x meets them all. Looser
than :data:`PRIMAL_TOLERANCE`: the row is met through the others' solve, not on its own."""

DEFAULT_MAX_ITERATIONS = 1000
"""Steps (a constraint added or dropped) before :attr:`QpStatus.ITERATION_LIMIT`. Each
step raises the dual objective, so the limit only stops a cycle in degenerate problems."""


class QpStatus(IntEnum):
    """How a solve ended; the values are daqp's exit flags for the same outcomes."""

    OPTIMAL = 1
    """x is the minimum: primal and dual feasible, complementary."""
    INFEASIBLE = -1
    """No x satisfies the constraints: a violated constraint that no step can satisfy."""
    ITERATION_LIMIT = -4
    """The step limit (a cycle) or :data:`PROXIMAL_ROUNDS` was reached before the optimum."""
    NOT_POSITIVE_DEFINITE = -5
    """The Cholesky factorisation of H failed (from :func:`qp_kernel` only:
    :func:`solve_qp` raises :class:`~pyclik.errors.InvalidInputError` instead)."""


# Plain ints for the kernel, which numba cannot convert IntEnum members to.
_OPTIMAL = int(QpStatus.OPTIMAL)
_INFEASIBLE = int(QpStatus.INFEASIBLE)
_ITERATION_LIMIT = int(QpStatus.ITERATION_LIMIT)
_NOT_POSITIVE_DEFINITE = int(QpStatus.NOT_POSITIVE_DEFINITE)


@dataclass(frozen=True, eq=False)
class QpSolution:
    """The outcome of :func:`solve_qp`.

    Attributes:
        status: How the solve ended; the other fields are meaningful when optimal.
        x: The minimiser (n,); the last iterate when not optimal.
        objective: ``½ xᵀ H x + cᵀ x`` at x.
        active: Active set (n + m,), codes −1 / 0 / +1 (module docstring); pass it back as
            ``active`` to warm-start the next solve.
        multipliers: λ of the bounds then μ of the rows (n + m,), daqp's signs.
        iterations: Constraints added and dropped.
    """

    status: QpStatus
    x: FloatArray
    objective: float
    active: IntArray
    multipliers: FloatArray
    iterations: int


@jit
def workspace_sizes(n: int, m: int) -> tuple[int, int]:
    """Entries of the float and of the int64 workspaces :func:`qp_kernel` needs.

    Compiled, so that a compiled caller sizes the workspaces it makes by the same rule.

    Args:
        n: Variables.
        m: Rows of G.
    """
    return 3 * n * n + 9 * n + m, 5 * n + m


@jit
def least_squares_workspace_sizes(n: int) -> tuple[int, int]:
    """Entries of the float and int64 workspaces of :func:`least_squares_qp_kernel`.

    Args:
        n: Joints.
    """
    solver_float, solver_int = workspace_sizes(n, 0)
    return solver_float + n * n + 2 * n, solver_int


def solve_qp(
    hessian: Any,
    gradient: Any,
    lower: Any,
    upper: Any,
    rows: Any = None,
    limits: Any = None,
    *,
    active: Any = None,
    max_iterations: int = DEFAULT_MAX_ITERATIONS,
    equalities: int = 0,
) -> QpSolution:
    """Solve ``min ½ xᵀHx + cᵀx`` s.t. ``lower <= x <= upper``, ``G x <= h`` (checked).

    The first ``equalities`` rows of G hold with equality, ``(G x)ᵢ = hᵢ``.

    Args:
        hessian: H (n, n), symmetric positive definite.
        gradient: c (n,).
        lower: Lower bounds (n,) or a scalar, −inf for none; ``lower == upper`` fixes x.
        upper: Upper bounds (n,) or a scalar, +inf for none.
        rows: G (m, n); None for no rows.
        limits: h (m,); None for no rows.
        active: An active set to warm-start from, (n + m,) codes as
            :attr:`QpSolution.active`; None to start cold.
        max_iterations: Steps before giving up (:attr:`QpStatus.ITERATION_LIMIT`).
        equalities: p, how many of the first rows of G are equalities, 0 … m.

    Raises:
        InvalidInputError: An argument of the wrong shape, not finite (the bounds may be
            infinite, not NaN), ``lower > upper``, H not symmetric or not positive
            definite, G given without h or h without G, an active code outside −1/0/+1 (a
            row's outside 0/+1), a ``max_iterations`` below 1 or ``equalities`` not an
            integer in 0 … m.
    """
    h_matrix = as_array("H", hessian, (None, None))
    n = h_matrix.shape[0]
    if h_matrix.shape != (n, n) or n == 0:
        raise InvalidInputError(
            f"H: expected a non-empty square matrix, got shape {h_matrix.shape}"
        )
    asymmetry = float(np.max(np.abs(h_matrix - h_matrix.T)))
    if asymmetry > SYMMETRY_TOLERANCE * float(np.max(np.abs(h_matrix))):
        raise InvalidInputError(
            f"H: expected a symmetric matrix, got max|H − Hᵀ| = {asymmetry:.3g}"
        )
    c = as_vector("c", gradient, n)
    low, high = as_interval("lower", lower, "upper", upper, n)
    if (rows is None) != (limits is None):
        raise InvalidInputError("G, h: expected both or neither, got only one")
    g_matrix = np.zeros((0, n)) if rows is None else as_array("G", rows, (None, n))
    m = g_matrix.shape[0]
    h_vector = np.zeros(0) if limits is None else as_vector("h", limits, m)
    codes = np.zeros(n + m, dtype=np.int64)
    if active is not None:
        codes = _as_active_set(active, n, m)
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int | np.integer):
        raise InvalidInputError(f"max_iterations: expected an integer, got {max_iterations!r}")
    if max_iterations < 1:
        raise InvalidInputError(f"max_iterations: expected at least 1, got {max_iterations}")
    if (
        isinstance(equalities, bool)
        or not isinstance(equalities, int | np.integer)
        or not 0 <= equalities <= m
    ):
        raise InvalidInputError(
            f"equalities: expected an integer count of rows of G in 0 … {m}, got {equalities!r}"
        )
    x = np.empty(n)
    multipliers = np.empty(n + m)
    float_size, int_size = workspace_sizes(n, m)
    status, iterations = qp_kernel(
        h_matrix,
        c,
        low,
        high,
        np.ascontiguousarray(g_matrix),
        h_vector,
        int(equalities),
        active is not None,
        int(max_iterations),
        x,
        multipliers,
        codes,
        np.empty(float_size),
        np.empty(int_size, dtype=np.int64),
    )
    if status == QpStatus.NOT_POSITIVE_DEFINITE:
        raise InvalidInputError(
            "H: expected a positive definite matrix, its Cholesky factorisation failed"
        )
    return QpSolution(
        status=QpStatus(status),
        x=x,
        objective=float(0.5 * x @ h_matrix @ x + c @ x),
        active=codes,
        multipliers=multipliers,
        iterations=int(iterations),
    )


def _as_active_set(active: Any, n: int, m: int) -> IntArray:
    """Check a warm-start active set: n + m integer codes, −1/0/+1 for bounds, 0/+1 rows."""
    codes = np.asarray(active)
    if codes.shape != (n + m,) or not np.issubdtype(codes.dtype, np.integer):
        raise InvalidInputError(
            f"active: expected {n + m} integer codes (−1, 0, +1), got an array of shape "
            f"{codes.shape} and dtype {codes.dtype}"
        )
    wrong = (np.abs(codes) > 1) | (np.arange(n + m) >= n) & (codes < 0)
    if np.any(wrong):
        bad = int(np.argmax(wrong))
        raise InvalidInputError(
            f"active: expected −1, 0 or +1 for a bound and 0 or +1 for a row, got {codes[bad]} "
            f"at index {bad}"
        )
    return codes.astype(np.int64)


def least_squares_qp_solve(
    tasks: Sequence[Task],
    lower: Any,
    upper: Any,
    *,
    weights: Any = None,
    damping: float = DEFAULT_DAMPING,
) -> QpResult:
    """:func:`pyclik.control.qp.qp_solve` through :func:`least_squares_qp_kernel`.

    ``min Σ_k w_k ‖J_k θ̇ − v_k‖² + δ ‖θ̇‖²`` s.t. ``lower <= θ̇ <= upper``, with the same
    arguments, checks and result as :func:`~pyclik.control.qp.qp_solve`; ``iterations``
    counts this solver's steps.

    Raises:
        InvalidInputError: As :func:`~pyclik.control.qp.qp_solve`.
        NumericalError: The solver did not reach the optimum (it always should: a box
            with ``lower <= upper`` is feasible and H is positive definite).
    """
    problem, weight, delta = check_weighted_problem(tasks, lower, upper, weights, damping)
    n_tasks = problem.level_ends.shape[0]
    n = problem.lower.shape[0]
    velocity = np.empty(n)
    float_size, int_size = least_squares_workspace_sizes(n)
    status, iterations, cost = least_squares_qp_kernel(
        problem.jacobians,
        problem.velocities,
        problem.level_ends,
        weight,
        delta,
        problem.lower,
        problem.upper,
        False,
        DEFAULT_MAX_ITERATIONS,
        velocity,
        np.zeros(n, dtype=np.int64),
        np.empty(float_size),
        np.empty(int_size, dtype=np.int64),
    )
    if status != QpStatus.OPTIMAL:
        raise NumericalError(
            f"least_squares_qp_solve: no optimal solution ({QpStatus(status).name}) for a box "
            f"of {n} joints and {n_tasks} tasks"
        )
    return QpResult(joint_velocity=velocity, cost=cost, iterations=int(iterations))


@no_allocation_jit
def weighted_least_squares(
    jacobians: FloatArray,
    velocities: FloatArray,
    level_ends: IntArray,
    weights: FloatArray,
    damping: float,
    hessian: FloatArray,
    gradient: FloatArray,
) -> float:
    """The ``(H, c)`` of ``Σ_k w_k ‖J_k x − v_k‖² + δ ‖x‖²`` written as ``½ xᵀHx + cᵀx + κ``.

    ``H = 2 (Σ w_k J_kᵀ J_k + δ I)`` and ``c = −2 Σ w_k J_kᵀ v_k``, as
    :func:`pyclik.control.qp.weighted_qp_matrices` (so the multipliers are daqp's too).

    Args:
        jacobians: Stacked task Jacobians (M, n).
        velocities: Stacked desired velocities (M,).
        level_ends: Row after the last of each task (L,).
        weights: w_k (L,).
        damping: δ.
        hessian: Output H (n, n).
        gradient: Output c (n,).

    Returns:
        The constant κ = ``Σ w_k ‖v_k‖²``, which the cost adds to the QP's objective.
    """
    n = gradient.shape[0]
    for i in range(n):
        gradient[i] = 0.0
        for j in range(n):
            hessian[i, j] = 2.0 * damping if i == j else 0.0
    constant = 0.0
    first = 0
    for k in range(level_ends.shape[0]):
        twice = 2.0 * weights[k]
        for row in range(first, level_ends[k]):
            wanted = velocities[row]
            constant += weights[k] * wanted * wanted
            for i in range(n):
                scaled = twice * jacobians[row, i]
                gradient[i] -= scaled * wanted
                for j in range(i + 1):
                    hessian[i, j] += scaled * jacobians[row, j]
        first = level_ends[k]
    for i in range(n):
        for j in range(i):
            hessian[j, i] = hessian[i, j]
    return constant


@no_allocation_jit
def least_squares_qp_kernel(
    jacobians: FloatArray,
    velocities: FloatArray,
    level_ends: IntArray,
    weights: FloatArray,
    damping: float,
    lower: FloatArray,
    upper: FloatArray,
    warm_start: bool,
    max_iterations: int,
    velocity: FloatArray,
    active: IntArray,
    work: FloatArray,
    indices: IntArray,
) -> tuple[int, int, float]:
    """The weighted-task QP in the box (:func:`least_squares_qp_solve`), built and solved.

    Args:
        jacobians: Stacked task Jacobians (M, n).
        velocities: Stacked desired velocities (M,).
        level_ends: Row after the last of each task (L,).
        weights: w_k > 0 (L,).
        damping: δ > 0.
        lower: Lower bound of θ̇ [rad/s] (n,), −inf allowed.
        upper: Upper bound of θ̇ [rad/s] (n,), +inf allowed, >= lower.
        warm_start: Whether to start from ``active``.
        max_iterations: Steps before :attr:`QpStatus.ITERATION_LIMIT`.
        velocity: Output θ̇ [rad/s] (n,).
        active: The active set of the box (n,): read when ``warm_start``, always written.
        work: Float workspace, the first of :func:`least_squares_workspace_sizes`.
        indices: Int64 workspace, the second of :func:`least_squares_workspace_sizes`.

    Returns:
        The :class:`QpStatus` value, the steps taken and the cost at θ̇.
    """
    n = velocity.shape[0]
    solver_size = workspace_sizes(n, 0)[0]
    hessian = work[solver_size : solver_size + n * n].reshape((n, n))
    gradient = work[solver_size + n * n : solver_size + n * n + n]
    multipliers = work[solver_size + n * n + n : solver_size + n * n + 2 * n]
    constant = weighted_least_squares(
        jacobians, velocities, level_ends, weights, damping, hessian, gradient
    )
    # Zero-sized slices for "no G": the same compiled qp_kernel as every other caller's.
    no_rows = work[:0].reshape((0, n))
    status, iterations = qp_kernel(
        hessian,
        gradient,
        lower,
        upper,
        no_rows,
        work[:0],
        no_rows.shape[0],
        warm_start,
        max_iterations,
        velocity,
        multipliers,
        active,
        work,
        indices,
    )
    cost = constant
    for i in range(n):
        half = 0.5 * hessian[i, i] * velocity[i] + gradient[i]
        for j in range(i):
            half += hessian[i, j] * velocity[j]
        cost += half * velocity[i]
    return status, iterations, cost


@inline_jit
def _slack(
    constraint: int,
    x: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    rows: FloatArray,
    limits: FloatArray,
) -> float:
    """``aᵀx − b`` of constraint ``aᵀx >= b`` (module docstring's numbering); >= 0 holds."""
    n = x.shape[0]
    if constraint < n:
        return float(x[constraint] - lower[constraint])
    if constraint < 2 * n:
        return float(upper[constraint - n] - x[constraint - n])
    row = constraint - 2 * n
    value = float(limits[row])
    for j in range(n):
        value -= rows[row, j] * x[j]
    return value


@inline_jit
def _offset(constraint: int, lower: FloatArray, upper: FloatArray, limits: FloatArray) -> float:
    """The offset b of constraint ``aᵀx >= b``: ``lowerᵢ``, ``−upperᵢ`` or ``−hᵣ``."""
    n = lower.shape[0]
    if constraint < n:
        return float(lower[constraint])
    if constraint < 2 * n:
        return float(-upper[constraint - n])
    return float(-limits[constraint - 2 * n])


@inline_jit
def _is_equality(constraint: int, lower: FloatArray, upper: FloatArray, equalities: int) -> bool:
    """Whether the constraint never leaves: a fixed variable or an equality row.

    A fixed variable (``lower == upper``) enters as its lower bound; the equality rows are
    the first ``equalities`` rows of G.
    """
    n = lower.shape[0]
    if constraint < n:
        return bool(lower[constraint] == upper[constraint])
    return bool(2 * n <= constraint < 2 * n + equalities)


@inline_jit
def _list_nonzero(values: FloatArray, first: int, indices: IntArray) -> int:
    """The indices from ``first`` on where ``values`` is nonzero, into ``indices``; how many.

    Without a branch: each index is written and the count moves past the nonzero ones
    only, where a branch per entry would mispredict on rows that alternate zeros and
    nonzeros (a hand's Jacobian row, a contact's).
    """
    count = 0
    for i in range(first, values.shape[0]):
        indices[count] = i
        count += values[i] != 0.0
    return count


@inline_jit
def _project_normal(
    constraint: int, factor: FloatArray, rows: FloatArray, projected: FloatArray, columns: IntArray
) -> float:
    """``projected = Jᵀ a`` of the constraint's normal a; returns ``‖Jᵀ a‖²``.

    A row's products run over its nonzero entries only, listed once in ``columns`` (n,
    scratch): a contact's row has 9 to 12 of a humanoid's 38.
    """
    n = projected.shape[0]
    total = 0.0
    if constraint < 2 * n:
        variable = constraint if constraint < n else constraint - n
        sign = 1.0 if constraint < n else -1.0
        for i in range(n):
            value = sign * factor[i, variable]
            projected[i] = value
            total += value * value
        return total
    row = constraint - 2 * n
    count = _list_nonzero(rows[row], 0, columns)
    # Column by column, each entry's sum in the order of the columns as a row-by-row dot
    # product would take it: the n sums are independent, where one dot product after
    # another waits on each product's rounding in turn.
    for i in range(n):
        projected[i] = 0.0
    for c in range(count):
        j = columns[c]
        entry = rows[row, j]
        for i in range(n):
            projected[i] -= entry * factor[i, j]
    for i in range(n):
        total += projected[i] * projected[i]
    return total


@inline_jit
def _factor_hessian(
    hessian: FloatArray,
    shift: float,
    lower_factor: FloatArray,
    factor: FloatArray,
    columns: IntArray,
) -> bool:
    """``Jᵀ = L⁻¹`` of ``H + shift I = L Lᵀ`` into ``factor``; ``lower_factor`` is scratch.

    Reads the lower triangle of H only. Returns False where it is not positive definite.
    The sums run over the nonzero entries of L's rows only (``columns`` (n,) is scratch):
    a whole-body QP's legs, which no cost term couples (the contacts hold them as
    equalities), leave two thirds of L zero, which the products would add as zeros.
    """
    n = hessian.shape[0]
    for j in range(n):
        count = _list_nonzero(lower_factor[j, :j], 0, columns)
        pivot = hessian[j, j] + shift
        for c in range(count):
            k = columns[c]
            pivot -= lower_factor[j, k] * lower_factor[j, k]
        if not pivot > 0.0:
            return False
        diagonal = math.sqrt(pivot)
        lower_factor[j, j] = diagonal
        # One division per column, products below: a division each of the n − j entries
        # (one every few cycles, dependent or not) took a fifth of the factorisation.
        reciprocal = 1.0 / diagonal
        # Four rows at a time: four independent sums, where one dot product after another
        # waits on each subtraction in turn; each in the order of row j's nonzeros.
        blocked = j + 1 + (n - j - 1) // 4 * 4
        for i in range(j + 1, blocked, 4):
            first, second = hessian[i, j], hessian[i + 1, j]
            third, fourth = hessian[i + 2, j], hessian[i + 3, j]
            for c in range(count):
                k = columns[c]
                along = lower_factor[j, k]
                first -= lower_factor[i, k] * along
                second -= lower_factor[i + 1, k] * along
                third -= lower_factor[i + 2, k] * along
                fourth -= lower_factor[i + 3, k] * along
            lower_factor[i, j] = first * reciprocal
            lower_factor[i + 1, j] = second * reciprocal
            lower_factor[i + 2, j] = third * reciprocal
            lower_factor[i + 3, j] = fourth * reciprocal
        for i in range(blocked, n):
            value = hessian[i, j]
            for c in range(count):
                k = columns[c]
                value -= lower_factor[i, k] * lower_factor[j, k]
            lower_factor[i, j] = value * reciprocal
    # L⁻¹ by forward substitution, row by row: row i less L[i, k] times each row k < i
    # (whole rows, which run along memory), then over L[i, i].
    for i in range(n):
        for c in range(n):
            factor[i, c] = 0.0
        for k in range(i):
            along = lower_factor[i, k]
            if along == 0.0:
                continue
            for c in range(k + 1):
                factor[i, c] -= along * factor[k, c]
        diagonal = lower_factor[i, i]
        for c in range(i):
            factor[i, c] = factor[i, c] / diagonal
        factor[i, i] = 1.0 / diagonal
    return True


@inline_jit
def _proximal_shift(hessian: FloatArray, factor: FloatArray, rows: FloatArray) -> float:
    """ρ of the proximal iterations, or 0 where H is well enough conditioned to solve as is.

    ``max diag(H) · max diag(H⁻¹)`` (the latter the largest squared row of J = L⁻ᵀ, summed
    into ``rows`` (n,) along the rows of ``factor``, L⁻¹: its zero upper half is left
    out) is within a factor n² below κ(H); above :data:`PROXIMAL_CONDITION` the shift is
    :data:`PROXIMAL_SHIFT` of ``max diag(H)``.
    """
    n = hessian.shape[0]
    for i in range(n):
        rows[i] = 0.0
    for j in range(n):
        for i in range(j + 1):
            rows[i] += factor[j, i] * factor[j, i]
    largest = 0.0
    inverse_largest = 0.0
    for i in range(n):
        largest = max(largest, hessian[i, i])
        inverse_largest = max(inverse_largest, rows[i])
    return PROXIMAL_SHIFT * largest if largest * inverse_largest > PROXIMAL_CONDITION else 0.0


@inline_jit
def _add_to_factor(factor: FloatArray, triangle: FloatArray, q: int, projected: FloatArray) -> None:
    """Append the normal whose ``Jᵀ a`` is ``projected`` as active column ``q``.

    Givens rotations fold ``projected[q + 1:]`` into ``projected[q]`` and turn the columns
    of J (the rows of ``factor``) alike, so that column q of R is ``projected[: q + 1]``.
    """
    n = projected.shape[0]
    for i in range(n - 1, q, -1):
        b = projected[i]
        if b == 0.0:
            continue
        a = projected[i - 1]
        length = math.hypot(a, b)
        cosine, sine = a / length, b / length
        projected[i - 1] = length
        projected[i] = 0.0
        for k in range(n):
            first, second = factor[i - 1, k], factor[i, k]
            factor[i - 1, k] = cosine * first + sine * second
            factor[i, k] = cosine * second - sine * first
    for i in range(q + 1):
        triangle[i, q] = projected[i]


@inline_jit
def _householder_vector(projected: FloatArray, q: int) -> tuple[float, float]:
    """The reflection ``I − scale u uᵀ`` that maps ``p = projected[q:]`` onto ``α e_q``.

    ``u = p − α e_q`` replaces p in place, ``|α| = ‖p‖`` of the sign that avoids
    cancellation. Returns scale and α.
    """
    n = projected.shape[0]
    total = 0.0
    for i in range(q, n):
        total += projected[i] * projected[i]
    norm = math.sqrt(total)
    alpha = -norm if projected[q] >= 0.0 else norm
    # uᵀu = 2‖p‖ (‖p‖ + |p_q|).
    projected[q] -= alpha
    return 2.0 / (2.0 * norm * (norm + abs(projected[q] + alpha))), alpha


@inline_jit
def _set_column(triangle: FloatArray, q: int, projected: FloatArray, alpha: float) -> None:
    """Column q of R after a reflection: ``projected[:q]`` above the diagonal, ``|α|`` on it.

    Positive on the diagonal, as the rotations leave it: the reflection's row q of J is
    negated where α < 0 (:func:`_reflect_rows`).
    """
    for i in range(q):
        triangle[i, q] = projected[i]
    triangle[q, q] = abs(alpha)


@inline_jit
def _reflect_rows(
    factor: FloatArray,
    q: int,
    reflector: FloatArray,
    scale: float,
    negate: bool,
    along: FloatArray,
    touched: IntArray,
) -> None:
    """Rows q… of ``factor`` (the columns of J) turned by ``I − scale u uᵀ``, u = ``reflector[q:]``.

    Row q negated after where ``negate`` (α < 0, :func:`_set_column`). Only the rows where
    u is nonzero take part (listed in ``touched``, (n,) scratch): a contact's row reaches
    neither the other leg's columns of J nor those of the joints no cost term couples to
    the base, about a quarter of the rows, where the reflection would add zeros.
    ``along`` (n,) is scratch; ``reflector`` is left as it is.
    """
    n = factor.shape[0]
    count = _list_nonzero(reflector, q, touched)
    for k in range(n):
        along[k] = 0.0
    # Four rows a pass, each sum in the order of the rows: a quarter of the passes over
    # ``along``, which would otherwise be read and written back once per row.
    blocked = count // 4 * 4
    for c in range(0, blocked, 4):
        first, second, third, fourth = touched[c], touched[c + 1], touched[c + 2], touched[c + 3]
        a, b = reflector[first], reflector[second]
        d, e = reflector[third], reflector[fourth]
        for k in range(n):
            along[k] = (
                along[k]
                + a * factor[first, k]
                + b * factor[second, k]
                + d * factor[third, k]
                + e * factor[fourth, k]
            )
    for c in range(blocked, count):
        i = touched[c]
        weight = reflector[i]
        for k in range(n):
            along[k] += weight * factor[i, k]
    # And four rows an update, each entry of ``along`` read once for the four.
    for c in range(0, blocked, 4):
        first, second, third, fourth = touched[c], touched[c + 1], touched[c + 2], touched[c + 3]
        a, b = scale * reflector[first], scale * reflector[second]
        d, e = scale * reflector[third], scale * reflector[fourth]
        for k in range(n):
            value = along[k]
            factor[first, k] -= a * value
            factor[second, k] -= b * value
            factor[third, k] -= d * value
            factor[fourth, k] -= e * value
    for c in range(blocked, count):
        i = touched[c]
        weight = scale * reflector[i]
        for k in range(n):
            factor[i, k] -= weight * along[k]
    if negate:
        for k in range(n):
            factor[q, k] = -factor[q, k]


@inline_jit
def _reflect_into_factor(
    factor: FloatArray,
    triangle: FloatArray,
    q: int,
    projected: FloatArray,
    along: FloatArray,
    touched: IntArray,
) -> None:
    """:func:`_add_to_factor` by one Householder reflection instead of n − q − 1 rotations.

    For the equality rows, which enter together at the start: each rotation's ``hypot``
    is a chain of dependent library calls (about 30 ns each, 1 µs per row of a 38-column
    QP), the reflection one square root and two passes over the rows of ``factor``
    (:func:`_householder_vector`, :func:`_reflect_rows`). ``along`` and ``touched`` (n,)
    are scratch.
    """
    scale, alpha = _householder_vector(projected, q)
    _reflect_rows(factor, q, projected, scale, alpha < 0.0, along, touched)
    _set_column(triangle, q, projected, alpha)


@inline_jit
def _defer_equalities(
    factor: FloatArray,
    triangle: FloatArray,
    rows: FloatArray,
    equalities: int,
    order: IntArray,
    position: IntArray,
    reflections: Any,
    sizes: FloatArray,
    columns: IntArray,
    ends: IntArray,
) -> int:
    """The equality rows entered by Householder reflections kept aside; returns q.

    As :func:`_enter_without_step` with :func:`_reflect_into_factor` for each row in turn,
    J (``factor``, L⁻¹ and so lower triangular: nothing has entered yet) left as it is:
    ``reflections`` gets u of each reflection as a row (n, n), its scale and its sign (n
    each, −1 where row q of J is negated), the ``Jᵀ ← T Jᵀ`` of :func:`_deferred_times`.
    The rows' projections ``Jᵀ a`` are u's rows first, and each reflection turns the
    projections after it (four side by side, each sum in the order of the entries, as
    one after another), the QR of ``L⁻¹ Aᵀ``; a row dependent on those before it is left
    out. At most n rows; ``sizes`` (≥ the rows), ``columns`` and ``ends`` (n each) are
    scratch.

    A column of L⁻¹ is added down to its last nonzero only (``ends``, found once per
    column a row uses): a whole-body QP's leg columns, which no cost term couples, are
    zero below their diagonal, and half a contact row's products were of those zeros.
    """
    reflectors, scales, signs = reflections
    n = factor.shape[0]
    for j in range(n):
        ends[j] = 0
    for row in range(equalities):
        projected = reflectors[row]
        for i in range(n):
            projected[i] = 0.0
        count = _list_nonzero(rows[row], 0, columns)
        # The normal is −G's row (_project_normal); L⁻¹'s column j is 0 above row j. The
        # loops run over slices from 0: an index numba cannot prove nonnegative gets a
        # wraparound test per access, which also keeps the updates scalar.
        for c in range(count):
            j = columns[c]
            entry = rows[row, j]
            end = ends[j]
            if end == 0:
                # Its diagonal 1 / L[j, j] is nonzero: the end is past it.
                end = n
                while end > j + 1 and factor[end - 1, j] == 0.0:
                    end -= 1
                ends[j] = end
            below = projected[j:end]
            column = factor[j:end, j]
            for i in range(below.shape[0]):
                below[i] -= entry * column[i]
        size = 0.0
        for i in range(n):
            size += projected[i] * projected[i]
        sizes[row] = size
    q = 0
    for row in range(equalities):
        if q == n:
            break
        projected = reflectors[row]
        if _outside_share(projected, q) <= DEPENDENCE_TOLERANCE * DEPENDENCE_TOLERANCE * sizes[row]:
            continue
        reflector = reflectors[q]
        if row != q:
            for i in range(n):
                reflector[i] = projected[i]
        scale, alpha = _householder_vector(reflector, q)
        scales[q] = scale
        signs[q] = -1.0 if alpha < 0.0 else 1.0
        _set_column(triangle, q, reflector, alpha)
        _turn_later(reflector[q:], reflectors[row + 1 : equalities, q:], scale, signs[q])
        order[q] = 2 * n + row
        position[2 * n + row] = q
        q += 1
    return q


@inline_jit
def _turn_later(reflector: FloatArray, later: FloatArray, scale: float, sign: float) -> None:
    """Each row of ``later`` ← ``(I − scale u uᵀ)`` of it, its first entry times ``sign``.

    u is ``reflector``; four rows side by side, each sum in the order of the entries.
    """
    blocked = later.shape[0] // 4 * 4
    length = reflector.shape[0]
    for t in range(0, blocked, 4):
        first, second, third, fourth = later[t], later[t + 1], later[t + 2], later[t + 3]
        a = b = d = e = 0.0
        for i in range(length):
            value = reflector[i]
            a += value * first[i]
            b += value * second[i]
            d += value * third[i]
            e += value * fourth[i]
        a, b, d, e = scale * a, scale * b, scale * d, scale * e
        for i in range(length):
            value = reflector[i]
            first[i] -= a * value
            second[i] -= b * value
            third[i] -= d * value
            fourth[i] -= e * value
        first[0] *= sign
        second[0] *= sign
        third[0] *= sign
        fourth[0] *= sign
    for t in range(blocked, later.shape[0]):
        other = later[t]
        along = 0.0
        for i in range(length):
            along += reflector[i] * other[i]
        along *= scale
        for i in range(length):
            other[i] -= along * reflector[i]
        other[0] *= sign


@inline_jit
def _deferred_times(q: int, reflections: Any, y: FloatArray, transposed: bool) -> None:
    """``y ← T y``, or ``Tᵀ y``, T the q deferred reflections (:func:`_defer_equalities`).

    ``T = D_{q−1} H_{q−1} ⋯ D_0 H_0``, ``H_k = I − scale_k u_k u_kᵀ`` and ``D_k`` the sign
    of row k: the ``Jᵀ ← T Jᵀ`` the reflections would have made.
    """
    reflectors, scales, signs = reflections
    for step in range(q):
        k = q - 1 - step if transposed else step
        reflector = reflectors[k, k:]  # slices from 0, as in _defer_equalities
        tail = y[k:]
        if transposed:
            tail[0] *= signs[k]
        along = 0.0
        for i in range(tail.shape[0]):
            along += reflector[i] * tail[i]
        along *= scales[k]
        for i in range(tail.shape[0]):
            tail[i] -= along * reflector[i]
        if not transposed:
            tail[0] *= signs[k]


@inline_jit
def _apply_deferred(
    factor: FloatArray, q: int, reflections: Any, along: FloatArray, touched: IntArray
) -> None:
    """The q deferred reflections applied to J (the rows of ``factor``), in their order."""
    reflectors, scales, signs = reflections
    for k in range(q):
        _reflect_rows(factor, k, reflectors[k], scales[k], signs[k] < 0.0, along, touched)


@inline_jit
def _drop_from_factor(
    factor: FloatArray,
    triangle: FloatArray,
    q: int,
    leaving: int,
    order: IntArray,
    position: IntArray,
    multipliers: FloatArray,
) -> None:
    """Remove active column ``leaving`` of ``q``: shift R left and restore its triangle.

    The rotations that zero the subdiagonal left by the shift turn the columns of J alike;
    the active list and the multipliers shift with the columns.
    """
    n = factor.shape[0]
    position[order[leaving]] = -1
    for column in range(leaving, q - 1):
        for i in range(column + 2):
            triangle[i, column] = triangle[i, column + 1]
        order[column] = order[column + 1]
        position[order[column]] = column
        multipliers[column] = multipliers[column + 1]
    for i in range(leaving, q - 1):
        a, b = triangle[i, i], triangle[i + 1, i]
        if b == 0.0:
            continue
        length = math.hypot(a, b)
        cosine, sine = a / length, b / length
        for column in range(i, q - 1):
            first, second = triangle[i, column], triangle[i + 1, column]
            triangle[i, column] = cosine * first + sine * second
            triangle[i + 1, column] = cosine * second - sine * first
        triangle[i + 1, i] = 0.0
        for k in range(n):
            first, second = factor[i, k], factor[i + 1, k]
            factor[i, k] = cosine * first + sine * second
            factor[i + 1, k] = cosine * second - sine * first


@inline_jit
def _solve_triangle(triangle: FloatArray, q: int, right: FloatArray, out: FloatArray) -> None:
    """``out[:q] = R⁻¹ right[:q]`` (back substitution)."""
    for i in range(q - 1, -1, -1):
        value = right[i]
        for k in range(i + 1, q):
            value -= triangle[i, k] * out[k]
        out[i] = value / triangle[i, i]


@inline_jit
def _solve_transposed_triangle(triangle: FloatArray, q: int, values: FloatArray) -> None:
    """``values[:q] = R⁻ᵀ values[:q]`` in place (forward substitution)."""
    for i in range(q):
        value = values[i]
        for k in range(i):
            value -= triangle[k, i] * values[k]
        values[i] = value / triangle[i, i]


@inline_jit
def _rows_times(matrix: FloatArray, vector: FloatArray, out: FloatArray, lower: bool) -> None:
    """``out = matrix @ vector``, each row's sum in the order of the columns.

    Four rows at a time: four independent sums, where one dot product after another
    waits on each addition in turn. ``lower``: the matrix is lower triangular (square),
    and each block of rows sums only up to its last row's diagonal; the zeros it leaves
    out would add nothing.
    """
    rows, n = matrix.shape
    blocked = rows // 4 * 4
    for j in range(0, blocked, 4):
        first = second = third = fourth = 0.0
        for i in range(j + 4 if lower else n):
            value = vector[i]
            first += matrix[j, i] * value
            second += matrix[j + 1, i] * value
            third += matrix[j + 2, i] * value
            fourth += matrix[j + 3, i] * value
        out[j], out[j + 1], out[j + 2], out[j + 3] = first, second, third, fourth
    for j in range(blocked, rows):
        total = 0.0
        for i in range(j + 1 if lower else n):
            total += matrix[j, i] * vector[i]
        out[j] = total


@inline_jit
def _restricted_solution(
    factor: FloatArray,
    triangle: FloatArray,
    q: int,
    residual: FloatArray,
    offsets: FloatArray,
    x: FloatArray,
    multipliers: FloatArray,
    scratch: FloatArray,
) -> None:
    """Solve ``H x + g = N u``, ``Nᵀ x = b`` over the q active normals N.

    With ``J = [J₁ J₂]`` split after column q and ``N = L Q₁ R``: ``w = R⁻ᵀ b``,
    ``x = J₁ w − J₂ J₂ᵀ g`` and ``u = R⁻¹ (w + J₁ᵀ g)``.

    Args:
        factor: Jᵀ (n, n), the columns of J as rows.
        triangle: R, upper triangular in its first q rows and columns.
        q: Active constraints.
        residual: g (n,).
        offsets: b in its first q entries; overwritten with w.
        x: Output (n,).
        multipliers: Output u in its first q entries.
        scratch: (n,).
    """
    n = x.shape[0]
    _solve_transposed_triangle(triangle, q, offsets)
    _rows_times(factor, residual, scratch, False)
    for j in range(q):
        scratch[j] += offsets[j]
    # x = J c row by row of factor (J's columns), each x[i] summed over j in order.
    for i in range(n):
        x[i] = 0.0
    for j in range(n):
        along = offsets[j] if j < q else -scratch[j]
        for i in range(n):
            x[i] += factor[j, i] * along
    _solve_triangle(triangle, q, scratch, multipliers)


@inline_jit
def _deferred_solution(
    factor: FloatArray,
    triangle: FloatArray,
    q: int,
    reflections: Any,
    gradient: FloatArray,
    offsets: FloatArray,
    x: FloatArray,
    multipliers: FloatArray,
    scratch: FloatArray,
) -> None:
    """:func:`_restricted_solution` with J's reflections deferred: ``J = factorᵀ Tᵀ``.

    ``Jᵀ g = T (factor g)`` and ``J c = factorᵀ (Tᵀ c)``: two passes over ``factor`` and
    the reflections on vectors, where applying them to J costs two passes per reflection.
    ``factor`` is still L⁻¹, lower triangular: the passes skip its upper half.
    """
    n = x.shape[0]
    _solve_transposed_triangle(triangle, q, offsets)
    _rows_times(factor, gradient, scratch, True)
    _deferred_times(q, reflections, scratch, False)
    for j in range(q):
        scratch[j] += offsets[j]
    _solve_triangle(triangle, q, scratch, multipliers)
    # c = [w; −(Jᵀ g)[q:]], then x = J c.
    for j in range(q):
        scratch[j] = offsets[j]
    for j in range(q, n):
        scratch[j] = -scratch[j]
    _deferred_times(q, reflections, scratch, True)
    for i in range(n):
        x[i] = 0.0
    for j in range(n):
        along = scratch[j]
        for i in range(j + 1):
            x[i] += factor[j, i] * along


@inline_jit
def _warm_constraint(
    entry: int,
    code: int,
    lower: FloatArray,
    upper: FloatArray,
    limits: FloatArray,
    equalities: int,
) -> int:
    """The constraint that code ``code`` of active-set entry ``entry`` names, or −1.

    −1 too for a free entry, a fixed variable or an equality row (already entered) and an
    infinite bound.
    """
    n: int = lower.shape[0]
    if code == 0:
        return -1
    if entry >= n:
        return n + entry if entry - n >= equalities else -1
    if lower[entry] == upper[entry]:
        return -1
    constraint = entry if code < 0 else n + entry
    return constraint if math.isfinite(_offset(constraint, lower, upper, limits)) else -1


@inline_jit
def _enter_without_step(
    constraint: int,
    q: int,
    factor: FloatArray,
    triangle: FloatArray,
    rows: FloatArray,
    projected: FloatArray,
    order: IntArray,
    position: IntArray,
    reflect: bool,
    along: FloatArray,
    columns: IntArray,
) -> int:
    """Add the constraint to the factorisation alone (x follows later); returns the new q.

    A constraint dependent on the active ones is left out. ``reflect``: by
    :func:`_reflect_into_factor` (``along`` its scratch), else by rotations; ``columns``
    is :func:`_project_normal`'s scratch.
    """
    n = projected.shape[0]
    if q == n:
        return q
    size = _project_normal(constraint, factor, rows, projected, columns)
    if _outside_share(projected, q) <= DEPENDENCE_TOLERANCE * DEPENDENCE_TOLERANCE * size:
        return q
    if reflect:
        _reflect_into_factor(factor, triangle, q, projected, along, columns)
    else:
        _add_to_factor(factor, triangle, q, projected)
    order[q] = constraint
    position[constraint] = q
    return q + 1


@inline_jit
def _unmet_equality(
    x: FloatArray, rows: FloatArray, limits: FloatArray, equalities: int, position: IntArray
) -> bool:
    """Whether an equality row left out as dependent is not met at x (:data:`EQUALITY_TOLERANCE`).

    It depends on the equalities entered before it, which never leave: x meets it now or
    no x meets them all.
    """
    n = x.shape[0]
    size = 1.0
    for i in range(n):
        size = max(size, abs(x[i]))
    for row in range(equalities):
        if position[2 * n + row] >= 0:
            continue
        value = limits[row]
        norm = 0.0
        for j in range(n):
            value -= rows[row, j] * x[j]
            norm += rows[row, j] * rows[row, j]
        if abs(value) > EQUALITY_TOLERANCE * (math.sqrt(norm) * size + abs(limits[row])):
            return True
    return False


@inline_jit
def _outside_share(projected: FloatArray, q: int) -> float:
    """``‖(Jᵀa)[q:]‖²``: the normal's part outside the active span, in H⁻¹'s metric."""
    total = 0.0
    for i in range(q, projected.shape[0]):
        total += projected[i] * projected[i]
    return total


@inline_jit
def _most_violated(
    x: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    rows: FloatArray,
    limits: FloatArray,
    row_norms: FloatArray,
    position: IntArray,
    equalities: int,
) -> int:
    """The inactive constraint of the most negative slack per unit normal, or −1 if none.

    An equality row is never taken: the ones not active depend on the active ones, which
    meet them or not whatever the dual method does (:func:`_unmet_equality`).

    A bound whose opposite bound is active is never violated: x sits on the active one,
    ``upper − lower >= 0`` from the other, whatever rounding leaves in x (a fixed variable,
    whose equality is its lower bound, or bounds a few roundings apart). Taken as violated,
    its normal would depend on the active bound's with no multiplier to drop, which reads
    as infeasibility.
    """
    n = x.shape[0]
    entering = -1
    worst = 0.0
    for constraint in range(position.shape[0]):
        if position[constraint] >= 0 or 2 * n <= constraint < 2 * n + equalities:
            continue
        if (
            constraint < 2 * n
            and position[constraint + n if constraint < n else constraint - n] >= 0
        ):
            continue
        slack = _slack(constraint, x, lower, upper, rows, limits)
        if slack >= 0.0:
            continue
        norm = row_norms[constraint - 2 * n] if constraint >= 2 * n else 1.0
        if slack >= -PRIMAL_TOLERANCE * (norm + abs(_offset(constraint, lower, upper, limits))):
            continue
        # A zero row with h < 0 cannot be met: it goes first and proves infeasibility.
        score = slack / norm if norm > 0.0 else -math.inf
        if score < worst:
            entering, worst = constraint, score
    return entering


@inline_jit
def _step_towards(
    entering: int,
    q: int,
    iterations: int,
    max_iterations: int,
    lower: FloatArray,
    upper: FloatArray,
    rows: FloatArray,
    limits: FloatArray,
    factor: FloatArray,
    triangle: FloatArray,
    order: IntArray,
    position: IntArray,
    x: FloatArray,
    duals: FloatArray,
    projected: FloatArray,
    dual_step: FloatArray,
    equalities: int,
    columns: IntArray,
) -> tuple[int, int, int]:
    """Steps of the dual method until the violated constraint ``entering`` is active.

    Each step moves x along ``z = J₂ (Jᵀa)[q:]``, which keeps the active constraints, and
    the multipliers along ``−R⁻¹ (Jᵀa)[:q]``, by the shorter of the step that satisfies the
    entering constraint (it enters) and the one that brings an active multiplier to zero
    (that constraint leaves, and the steps go on). Where the entering normal depends on the
    active ones (z = 0) only the multipliers move; if no multiplier can bound that step,
    no x satisfies the constraints.

    Returns:
        The new q, the status and the steps counted so far.
    """
    n = x.shape[0]
    slack = _slack(entering, x, lower, upper, rows, limits)
    entering_dual = 0.0
    while True:
        if iterations >= max_iterations:
            return q, _ITERATION_LIMIT, iterations
        iterations += 1
        size = _project_normal(entering, factor, rows, projected, columns)
        outside = _outside_share(projected, q)
        _solve_triangle(triangle, q, projected, dual_step)
        partial = math.inf
        leaving = -1
        for i in range(q):
            if dual_step[i] > 0.0 and not _is_equality(order[i], lower, upper, equalities):
                ratio = duals[i] / dual_step[i]
                if ratio < partial:
                    partial, leaving = ratio, i
        dependent = outside <= DEPENDENCE_TOLERANCE * DEPENDENCE_TOLERANCE * size
        full = math.inf if dependent else -slack / outside
        step = min(partial, full)
        if step == math.inf:
            return q, _INFEASIBLE, iterations
        if not dependent:
            for i in range(n):
                along = 0.0
                for j in range(q, n):
                    along += factor[j, i] * projected[j]
                x[i] += step * along
            slack += step * outside
        for i in range(q):
            duals[i] -= step * dual_step[i]
        entering_dual += step
        if full <= partial:
            _add_to_factor(factor, triangle, q, projected)
            order[q] = entering
            position[entering] = q
            duals[q] = entering_dual
            return q + 1, _OPTIMAL, iterations
        _drop_from_factor(factor, triangle, q, leaving, order, position, duals)
        q -= 1


@inline_jit
def _dual_method(
    gradient: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    rows: FloatArray,
    limits: FloatArray,
    row_norms: FloatArray,
    max_iterations: int,
    factor: FloatArray,
    triangle: FloatArray,
    q: int,
    iterations: int,
    order: IntArray,
    position: IntArray,
    x: FloatArray,
    duals: FloatArray,
    vectors: Any,
    equalities: int,
    columns: IntArray,
) -> tuple[int, int, int]:
    """The dual method from the factored active set of q constraints, with gradient c.

    x and the multipliers start at the minimum restricted to the active set. Dual
    feasibility is the method's invariant, so a negative multiplier drops its constraint
    first (and the restricted minimum is solved again); then steps towards the most
    violated constraint (:func:`_step_towards`) until none is. ``vectors`` are four (n,)
    scratch vectors, ``columns`` an (n,) integer one.

    Returns:
        The new q, the status and the steps counted so far.
    """
    projected, dual_step, scratch, offsets = vectors
    status = _OPTIMAL
    restart = True
    while True:
        if restart:
            for i in range(q):
                offsets[i] = _offset(order[i], lower, upper, limits)
            _restricted_solution(factor, triangle, q, gradient, offsets, x, duals, scratch)
            restart = False
        leaving = -1
        most = 0.0
        for i in range(q):
            if duals[i] < most and not _is_equality(order[i], lower, upper, equalities):
                leaving, most = i, duals[i]
        if leaving >= 0:
            if iterations >= max_iterations:
                return q, _ITERATION_LIMIT, iterations
            _drop_from_factor(factor, triangle, q, leaving, order, position, duals)
            q -= 1
            iterations += 1
            restart = True
            continue
        entering = _most_violated(x, lower, upper, rows, limits, row_norms, position, equalities)
        if entering < 0:
            return q, status, iterations
        q, status, iterations = _step_towards(
            entering,
            q,
            iterations,
            max_iterations,
            lower,
            upper,
            rows,
            limits,
            factor,
            triangle,
            order,
            position,
            x,
            duals,
            projected,
            dual_step,
            equalities,
            columns,
        )
        if status != _OPTIMAL:
            return q, status, iterations


@no_allocation_jit
def qp_kernel(
    hessian: FloatArray,
    gradient: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    rows: FloatArray,
    limits: FloatArray,
    equalities: int,
    warm_start: bool,
    max_iterations: int,
    x: FloatArray,
    multipliers: FloatArray,
    active: IntArray,
    work: FloatArray,
    indices: IntArray,
) -> tuple[int, int]:
    """The dual active-set method (module docstring) on checked arrays; allocates nothing.

    Args:
        hessian: H (n, n), symmetric positive definite (its lower triangle is read).
        gradient: c (n,).
        lower: Lower bounds (n,), −inf for none, not NaN.
        upper: Upper bounds (n,), +inf for none, >= lower.
        rows: G (m, n), finite.
        limits: h (m,), finite.
        equalities: p: the first p rows of G hold with equality, 0 … m.
        warm_start: Whether to start from ``active``.
        max_iterations: Steps before :attr:`QpStatus.ITERATION_LIMIT`.
        x: Output minimiser (n,).
        multipliers: Output λ then μ (n + m,), daqp's signs.
        active: Active set (n + m,): read when ``warm_start``, always written.
        work: Float workspace, at least the first of :func:`workspace_sizes`.
        indices: Int64 workspace, at least the second of :func:`workspace_sizes`.

    Returns:
        The :class:`QpStatus` value and the steps taken (warm-start drops included).
    """
    n = x.shape[0]
    m = limits.shape[0]
    factor = work[: n * n].reshape((n, n))
    triangle = work[n * n : 2 * n * n].reshape((n, n))
    reflectors = work[2 * n * n : 3 * n * n].reshape((n, n))
    offset = 3 * n * n
    projected = work[offset : offset + n]
    dual_step = work[offset + n : offset + 2 * n]
    duals = work[offset + 2 * n : offset + 3 * n]
    scratch = work[offset + 3 * n : offset + 4 * n]
    offsets = work[offset + 4 * n : offset + 5 * n]
    shifted = work[offset + 5 * n : offset + 6 * n]
    center = work[offset + 6 * n : offset + 7 * n]
    scales = work[offset + 7 * n : offset + 8 * n]
    signs = work[offset + 8 * n : offset + 9 * n]
    row_norms = work[offset + 9 * n : offset + 9 * n + m]
    reflections = (reflectors, scales, signs)
    order = indices[:n]
    position = indices[n : 3 * n + m]
    columns = indices[3 * n + m : 4 * n + m]
    ends = indices[4 * n + m : 5 * n + m]
    # R's storage holds L until the first constraint enters.
    if not _factor_hessian(hessian, 0.0, triangle, factor, columns):
        for i in range(n):
            x[i] = 0.0
        return _NOT_POSITIVE_DEFINITE, 0
    shift = _proximal_shift(hessian, factor, center)
    if shift > 0.0:
        _factor_hessian(hessian, shift, triangle, factor, columns)
    # Of the inequality rows only: the equality rows are never scored (_most_violated).
    for row in range(equalities, m):
        norm = 0.0
        for j in range(n):
            norm += rows[row, j] * rows[row, j]
        row_norms[row] = math.sqrt(norm)
    for constraint in range(position.shape[0]):
        position[constraint] = -1
    # The fixed variables first, the equality rows, then the warm start's constraints, all
    # entered as equalities: those of the warm start leave where their multipliers say so.
    q = 0
    for variable in range(n):
        if lower[variable] == upper[variable]:
            q = _enter_without_step(
                variable,
                q,
                factor,
                triangle,
                rows,
                projected,
                order,
                position,
                False,
                scratch,
                columns,
            )
    # The equality rows' reflections wait where they come first and the problem is solved
    # once (no shift): the minimum on them alone is found through them without J
    # (:func:`_deferred_solution`), and where it breaks no constraint, as in a control
    # loop's usual step, J is never needed.
    deferred = 0
    if q == 0 and shift == 0.0 and equalities <= n:
        q = _defer_equalities(
            factor,
            triangle,
            rows,
            equalities,
            order,
            position,
            reflections,
            projected,
            columns,
            ends,
        )
        deferred = q
    else:
        for row in range(equalities):
            q = _enter_without_step(
                2 * n + row,
                q,
                factor,
                triangle,
                rows,
                projected,
                order,
                position,
                True,
                scratch,
                columns,
            )
    if warm_start:
        for entry in range(n + m):
            constraint = _warm_constraint(entry, active[entry], lower, upper, limits, equalities)
            if constraint >= 0:
                if deferred > 0:
                    _apply_deferred(factor, deferred, reflections, scratch, columns)
                    deferred = 0
                q = _enter_without_step(
                    constraint,
                    q,
                    factor,
                    triangle,
                    rows,
                    projected,
                    order,
                    position,
                    False,
                    scratch,
                    columns,
                )
    for i in range(n):
        center[i] = 0.0
        shifted[i] = gradient[i]
    iterations = 0
    status = _OPTIMAL
    converged = False
    if deferred > 0:
        # As _dual_method's first look, which drops no equality: the restricted minimum,
        # then the most violated constraint.
        for i in range(q):
            offsets[i] = _offset(order[i], lower, upper, limits)
        _deferred_solution(factor, triangle, q, reflections, gradient, offsets, x, duals, scratch)
        entering = _most_violated(x, lower, upper, rows, limits, row_norms, position, equalities)
        converged = entering < 0
        if not converged:
            _apply_deferred(factor, deferred, reflections, scratch, columns)
    # With a shift, the proximal-point iterations: each solves the problem with
    # H + ρI and c − ρ x_k from the active set of the last, until x stops moving.
    previous = math.inf
    for _ in range(0 if converged else PROXIMAL_ROUNDS if shift > 0.0 else 1):
        q, status, iterations = _dual_method(
            shifted,
            lower,
            upper,
            rows,
            limits,
            row_norms,
            max_iterations,
            factor,
            triangle,
            q,
            iterations,
            order,
            position,
            x,
            duals,
            (projected, dual_step, scratch, offsets),
            equalities,
            columns,
        )
        if status != _OPTIMAL or shift == 0.0:
            converged = True
            break
        moved = 0.0
        size = 1.0
        for i in range(n):
            moved = max(moved, abs(x[i] - center[i]))
            size = max(size, abs(x[i]))
            center[i] = x[i]
            shifted[i] = gradient[i] - shift * x[i]
        # Converged, or no longer contracting: at the floor of rounding, which the
        # directions of almost no curvature reach first.
        if moved <= PROXIMAL_TOLERANCE * size or moved > PROXIMAL_STALL * previous:
            converged = True
            break
        previous = moved
    if not converged:
        status = _ITERATION_LIMIT
    if status == _OPTIMAL and _unmet_equality(x, rows, limits, equalities, position):
        status = _INFEASIBLE
    for entry in range(n + m):
        active[entry] = 0
        multipliers[entry] = 0.0
    # The box holds to rounding (a bound may bind without being active, where a row binds
    # at the same point): x is clipped into it, and set on the bounds that are active.
    for i in range(n):
        x[i] = min(max(x[i], lower[i]), upper[i])
    for i in range(q):
        constraint = order[i]
        if constraint < n:
            x[constraint] = lower[constraint]
            # A fixed variable's multiplier may have either sign: it sits at both bounds.
            multipliers[constraint] = -duals[i]
            fixed = _is_equality(constraint, lower, upper, equalities)
            active[constraint] = 1 if fixed and duals[i] < 0.0 else -1
        else:
            if constraint < 2 * n:
                x[constraint - n] = upper[constraint - n]
            multipliers[constraint - n] = duals[i]
            active[constraint - n] = 1
    return status, iterations
