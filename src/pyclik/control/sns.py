"""Saturation in the Null Space (SNS): prioritised tasks under a hard joint-velocity box.

Flacco, De Luca & Khatib, "Prioritized multi-task motion control of redundant robots under
hard joint constraints" (IROS 2012) and "Control of redundant robots under hard joint
constraints: Saturation in the null space" (IEEE Trans. Robotics 2015). Each task k of a
stack with strict priorities asks ``J_k θ̇ = v_k``; the box ``lower <= θ̇ <= upper`` comes from
:mod:`pyclik.control.bounds` and is never violated.

**One level.** Starting from the solution of the levels above, ``θ̇_{k−1}`` (for the first
level, the point of the box nearest 0), level k adds a correction ``Δ`` that keeps the tasks
above as they are (it moves in their null space, the projector ``P_{k−1}``) and the joints
saturated so far fixed at their bounds. With the set S of saturated joints and their moves
``Δ_S = d_S``, the correction is affine in the task scale s (Flacco et al. 2015, eq. 36–37):

    Δ(s) = b + s a,  a = (J_k P)^# r_k,  b = x − (J_k P)^# J_k x,  r_k = v_k − J_k θ̇_{k−1},

where P projects onto the free joints within the null space of the levels above and x is the
move ``d_S`` of the saturated joints compensated, level by level, so that the tasks above do
not see it (the recursive task-priority formula of Siciliano & Slotine, ICAR 1991). The
largest s in [0, 1] that keeps every free joint inside the box is the task scale; while it is
below 1 the most critical joint (the first to leave the box as s grows) is saturated at the
bound it would cross and the level is solved again (Flacco et al. 2015, Algorithm 1 with the
scaling of Algorithm 3). The level stops when the task is met, or when one more saturation
would lower the rank of the stack: then the best scale seen is kept. Fewer free joints than
that rank cannot carry it, so the loop stops there without solving again. At s = 1 the task is met
exactly, ``J_k θ̇ = v_k``; at s < 1, ``J_k θ̇ = J_k θ̇_{k−1} + s r_k``: the part of the task
the levels above left undone is scaled. This generalises the paper's ``J_k θ̇ = s v_k``
(equal for the first level whenever 0 is inside the box) so that s = 0, "level dropped",
always means ``Δ = 0`` and is always feasible; that is what makes the result lie in the box
whatever the input.

**Minimum norm.** Where a level is met exactly without damping, the saturated set found by
SNS is then refined by the primal active-set method of Nocedal & Wright (Numerical
Optimization, 2nd ed., Algorithm 16.3): a saturated joint whose multiplier has the wrong
sign is released and the correction moves towards the new minimum until a free joint meets
its bound. The result is the minimum-norm correction inside the box, the solution of the QP
``min ‖Δ‖² s.t. J_k Δ = r_k, tasks above kept, lower <= θ̇ <= upper``, which is what makes
a single level agree with :mod:`pyclik.control.qp` as damping tends to 0.

**Secondary velocity.** An optional θ̇₀ is a last level with ``J = I`` and ``r = θ̇₀``: it
adds ``s P θ̇₀``, projected in the null space left by all tasks and saturated like any level.

**Adaptive damping.** Each inverse ``(J_k P)^#`` is damped as the level nears a singularity:
with σ_min its smallest singular value (above the rank tolerance),

    λ² = (1 − (σ_min / ε)²) λ²_max  if σ_min < ε,  else 0

(Chiaverini, Siciliano & Egeland, IEEE Trans. Control Syst. Technol. 2(2), 1994, after
Nakamura & Hanafusa, ASME J. Dyn. Syst. Meas. Control 108, 1986), and
``(J_k P)^# = V diag(σ/(σ² + λ²)) Uᵀ``. Away from singularities the inverse is the
pseudoinverse and priorities are exact; near one, the projector of the damped level lets the
levels below disturb it slightly, as in any damped task-priority scheme.

**Hard levels.** The first ``hard_levels`` levels are equalities that must hold exactly (a
stack's contacts, the limits' rows held as equalities): they are never damped, neither
where they are solved nor where a level below compensates its saturated joints through
them. Where the joints left free meet them only ill-conditioned, the exact inverse asks
more of the box, and the level below that needs it scales; where a hard level itself does
not fit the box, its scale falls below 1, which says it is missed, instead of a damped
inverse missing it by a residual that scale 1 would hide.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from pyclik._validation import as_array, as_non_negative, as_positive
from pyclik.control._checks import as_interval
from pyclik.errors import InvalidInputError
from pyclik.typing import FloatArray

DEFAULT_THRESHOLD = 1e-2
"""ε: the σ_min below which damping sets in [units of J]."""

DEFAULT_MAX_DAMPING_SQ = 1e-3
"""λ²_max: the damping at an exact singularity, the paper's constant λ² (Section V-A)."""

RANK_TOLERANCE = 1e-6
"""Singular values of a restricted task ``J_k P`` at or below this fraction of ``‖J_k‖_F``
count as exactly 0. Relative to the task before restriction, not to the restricted matrix's
own largest σ: where the levels above leave no freedom, ``J_k P`` is rounding noise, and a
cut relative to the noise itself would count it as rank.

Well above the ``sqrt(ε_machine) ≈ 1.5e-8`` to which the compiled kernel, which works from
``J Jᵀ``, resolves a small singular value."""

BOX_TOLERANCE = 1e-12
"""Largest excursion outside the box [rad/s] that rounding may leave; the result is clipped
to the box, so it is in fact 0, and the tests hold the unclipped result to this."""

SCALE_TOLERANCE = 1e-12
"""A saturated set must raise the task scale by more than this to count as better, and a
level whose best scale is no more than this is dropped (Δ = 0): rounding alone must not
decide which joints saturate."""

SATURATION_TOLERANCE = 1e-10
"""A joint within this of a bound [rad/s] counts as saturated in the diagnostics. Read from
the velocity after each level, not from the saturated sets the search went through: two
searches that reach the same θ̇ by different sets report the same joints."""

REFINEMENT_ITERATIONS_PER_JOINT = 3
"""Active-set iterations allowed per joint; the method ends well before in practice."""

Task = tuple[Any, Any]
"""``(J_k, v_k)``: a task Jacobian (m_k, n) and its desired velocity (m_k,)."""

IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class SnsResult:
    """Joint velocity and diagnostics of one SNS solve.

    Attributes:
        joint_velocity: θ̇ [rad/s], (n,), inside the box.
        task_scales: Scale s_k in [0, 1] of each task, in priority order: 1 where met,
            0 where dropped.
        secondary_scale: Scale of θ̇₀, or None without one.
        saturated_by: (n,): for each joint at a bound of the box at the end, the first
            level (task index, or the number of tasks for θ̇₀) after which it stayed there
            (:data:`SATURATION_TOLERANCE`); −1 for the joints inside.
        damping_sq: λ² applied at each level (then θ̇₀, 0), after its last saturation.
    """

    joint_velocity: FloatArray
    task_scales: FloatArray
    secondary_scale: float | None
    saturated_by: IntArray
    damping_sq: FloatArray

    @property
    def saturated(self) -> npt.NDArray[np.bool_]:
        """Which joints are held at a bound of the box."""
        result: npt.NDArray[np.bool_] = self.saturated_by >= 0
        return result

    @property
    def dropped_levels(self) -> tuple[int, ...]:
        """Indices of the tasks with scale 0 (no contribution at all)."""
        return tuple(int(k) for k in np.flatnonzero(self.task_scales == 0.0))


@dataclass(frozen=True, eq=False)
class SnsProblem:
    """A checked SNS problem, stacked as the kernels take it.

    Attributes:
        jacobians: Every task's Jacobian stacked in priority order (M, n).
        velocities: Their desired velocities stacked (M,).
        level_ends: Row after the last of each task (L,), increasing.
        lower: Lower bound of θ̇ [rad/s] (n,), −inf allowed.
        upper: Upper bound of θ̇ [rad/s] (n,), +inf allowed.
        secondary: θ̇₀ [rad/s] (n,), zeros when ``has_secondary`` is False.
        has_secondary: Whether a θ̇₀ was given.
        threshold: ε of the adaptive damping.
        max_damping_sq: λ²_max of the adaptive damping.
        hard_levels: How many of the first levels are hard: never damped (module
            docstring).
    """

    jacobians: FloatArray
    velocities: FloatArray
    level_ends: IntArray
    lower: FloatArray
    upper: FloatArray
    secondary: FloatArray
    has_secondary: bool
    threshold: float
    max_damping_sq: float
    hard_levels: int = 0

    @classmethod
    def check(
        cls,
        tasks: Sequence[Task],
        lower: Any,
        upper: Any,
        secondary: Any,
        threshold: float,
        max_damping_sq: float,
        hard_levels: int = 0,
    ) -> SnsProblem:
        """Validate the arguments of :func:`sns_solve`.

        Raises:
            InvalidInputError: No task, a Jacobian that is not 2-D or has another number
                of columns than the first, a velocity of the wrong size, NaN or inf in a
                task or θ̇₀, NaN in the box or ``lower > upper``, damping settings that
                are not positive (ε) or not >= 0 (λ²_max), or ``hard_levels`` that is not
                a count of the tasks.
        """
        if isinstance(tasks, str | bytes) or not isinstance(tasks, Sequence) or not tasks:
            raise InvalidInputError(
                f"tasks: expected a non-empty sequence of (J_k, v_k) pairs, got {tasks!r}"
            )
        jacobians = []
        velocities = []
        n: int | None = None
        for k, task in enumerate(tasks):
            if not isinstance(task, Sequence) or len(task) != 2:
                raise InvalidInputError(
                    f"tasks[{k}]: expected a pair (J_k, v_k), got {type(task).__name__}"
                )
            jacobian = as_array(f"tasks[{k}] Jacobian", task[0], (None, n))
            n = jacobian.shape[1]
            if jacobian.shape[0] == 0 or n == 0:
                raise InvalidInputError(
                    f"tasks[{k}] Jacobian: expected at least one row and one column, got "
                    f"shape {jacobian.shape}"
                )
            jacobians.append(jacobian)
            velocities.append(
                as_array(f"tasks[{k}] velocity", task[1], (jacobian.shape[0],)).reshape(-1)
            )
        if not (
            isinstance(hard_levels, int | np.integer)
            and not isinstance(hard_levels, bool)
            and 0 <= hard_levels <= len(jacobians)
        ):
            raise InvalidInputError(
                f"hard_levels: expected a count from 0 to {len(jacobians)} (the tasks), got "
                f"{hard_levels!r}"
            )
        n = jacobians[0].shape[1]
        low, high = as_interval("lower [rad/s]", lower, "upper [rad/s]", upper, n)
        has_secondary = secondary is not None
        return cls(
            jacobians=np.ascontiguousarray(np.vstack(jacobians)),
            velocities=np.concatenate(velocities),
            level_ends=np.cumsum([j.shape[0] for j in jacobians]).astype(np.int64),
            lower=low,
            upper=high,
            secondary=(
                as_array("secondary (θ̇₀) [rad/s]", secondary, (n,))
                if has_secondary
                else np.zeros(n)
            ),
            has_secondary=has_secondary,
            threshold=as_positive("threshold (ε)", threshold),
            max_damping_sq=as_non_negative("max_damping_sq (λ²_max)", max_damping_sq),
            hard_levels=int(hard_levels),
        )

    @property
    def levels(self) -> list[tuple[FloatArray, FloatArray]]:
        """``(J_k, v_k)`` of each task, views into the stacked arrays."""
        starts = np.concatenate([[0], self.level_ends[:-1]])
        return [
            (self.jacobians[a:b], self.velocities[a:b])
            for a, b in zip(starts, self.level_ends, strict=True)
        ]


def sns_solve(
    tasks: Sequence[Task],
    lower: Any,
    upper: Any,
    *,
    secondary: Any = None,
    threshold: float = DEFAULT_THRESHOLD,
    max_damping_sq: float = DEFAULT_MAX_DAMPING_SQ,
    hard_levels: int = 0,
) -> SnsResult:
    """Solve a stack of prioritised tasks inside a joint-velocity box (numpy reference).

    Args:
        tasks: ``[(J_1, v_1), (J_2, v_2), …]`` in decreasing priority: Jacobians (m_k, n)
            and desired task velocities (m_k,).
        lower: Lower bound of θ̇ [rad/s], (n,) or a scalar, −inf allowed.
        upper: Upper bound of θ̇ [rad/s], (n,) or a scalar, +inf allowed.
        secondary: θ̇₀ [rad/s], (n,), projected in the null space of all tasks; None for
            none.
        threshold: ε, the σ_min below which damping sets in.
        max_damping_sq: λ²_max, the damping at an exact singularity.
        hard_levels: How many of the first tasks are hard equalities, never damped
            (module docstring).

    Returns:
        θ̇ inside the box and the diagnostics (module docstring).

    Raises:
        InvalidInputError: See :meth:`SnsProblem.check`.
    """
    return solve_numpy(
        SnsProblem.check(tasks, lower, upper, secondary, threshold, max_damping_sq, hard_levels)
    )


def adaptive_damping_sq(sigma_min: float, threshold: float, max_damping_sq: float) -> float:
    """``λ² = (1 − (σ_min/ε)²) λ²_max`` below ε, else 0 (Chiaverini et al. 1994)."""
    if sigma_min >= threshold:
        return 0.0
    ratio = sigma_min / threshold
    return (1.0 - ratio * ratio) * max_damping_sq


def damped_inverse(
    matrix: FloatArray, size: float, threshold: float, max_damping_sq: float
) -> tuple[FloatArray, int, float]:
    """``V diag(σ/(σ² + λ²)) Uᵀ`` with the adaptive λ², over the numerical rank.

    The rank counts the σ above ``RANK_TOLERANCE · size``, ``size`` the Frobenius norm of
    the task before restriction (:data:`RANK_TOLERANCE`).

    Returns:
        The inverse (n, m), the numerical rank and the λ² used.
    """
    u, sigma, vt = np.linalg.svd(matrix, full_matrices=False)
    rank = int(np.count_nonzero(sigma > RANK_TOLERANCE * size)) if size > 0.0 else 0
    if rank == 0:
        return np.zeros(matrix.T.shape), 0, 0.0
    damping_sq = adaptive_damping_sq(float(sigma[rank - 1]), threshold, max_damping_sq)
    gains = sigma[:rank] / (sigma[:rank] ** 2 + damping_sq)
    inverse: FloatArray = (vt[:rank].T * gains) @ u[:, :rank].T
    return inverse, rank, damping_sq


@dataclass(frozen=True, eq=False)
class _Candidate:
    """``Δ(s) = b + s a`` for one saturated set, with the stack's rank and the level's λ²."""

    a: FloatArray
    b: FloatArray
    rank: int
    damping_sq: float


def _compensate(
    above: list[FloatArray],
    free: npt.NDArray[np.bool_],
    moves: FloatArray,
    threshold: float,
    max_damping_sq: float,
    hard: int = 0,
) -> tuple[FloatArray, FloatArray, int]:
    """Move the joints outside ``free`` by ``moves`` and compensate with the free ones.

    Level by level, the free joints cancel what the move does to each task above, within
    the null space of the tasks before it (Siciliano & Slotine 1991); the first ``hard``
    of them undamped (module docstring).

    Returns:
        The compensated move (n,), the projector onto the free joints' motions that leave
        every task above unchanged (n, n), and the rank of the stack above.
    """
    correction = np.where(free, 0.0, moves)
    projector = np.diag(free.astype(np.float64))
    rank = 0
    for i, task in enumerate(above):
        restricted = task @ projector
        size = float(np.linalg.norm(task))
        cap = 0.0 if i < hard else max_damping_sq
        inverse, task_rank, _ = damped_inverse(restricted, size, threshold, cap)
        correction = correction - inverse @ (task @ correction)
        projector = projector - inverse @ restricted
        rank += task_rank
    return correction, projector, rank


def _candidate(
    above: list[FloatArray],
    jacobian: FloatArray | None,
    residual: FloatArray,
    free: npt.NDArray[np.bool_],
    moves: FloatArray,
    threshold: float,
    max_damping_sq: float,
    hard: int = 0,
) -> _Candidate:
    """The level's correction with the joints outside ``free`` moved by ``moves``.

    ``jacobian`` None is the secondary level (J = I), whose inverse is the projector itself.
    ``hard``: how many levels of ``[*above, jacobian]`` are hard, never damped.
    """
    correction, projector, rank = _compensate(above, free, moves, threshold, max_damping_sq, hard)
    if jacobian is None:
        return _Candidate(projector @ residual, correction - projector @ correction, rank, 0.0)
    size = float(np.linalg.norm(jacobian))
    cap = 0.0 if len(above) < hard else max_damping_sq
    inverse, task_rank, damping_sq = damped_inverse(jacobian @ projector, size, threshold, cap)
    return _Candidate(
        a=inverse @ residual,
        b=correction - inverse @ (jacobian @ correction),
        rank=rank + task_rank,
        damping_sq=damping_sq,
    )


def largest_scale(
    start: FloatArray,
    direction: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    free: npt.NDArray[np.bool_],
) -> tuple[float, int]:
    """The largest s in [0, 1] keeping the free joints of ``start + s direction`` in the box.

    Returns:
        s, or −1 if no s in [0, 1] keeps them all inside; and the most critical free joint
        (the first to leave as s grows, or one that is never inside), −1 if none leaves.
    """
    low = 0.0
    high = 1.0
    critical = -1
    # Rounding must not turn a joint sitting on its bound into one that leaves it.
    negligible = SCALE_TOLERANCE * max(1.0, float(np.max(np.abs(direction))))
    for j in np.flatnonzero(free):
        x, a = start[j], direction[j]
        if abs(a) <= negligible:
            if lower[j] - BOX_TOLERANCE <= x <= upper[j] + BOX_TOLERANCE:
                continue
            enter, leave = np.inf, -np.inf
        elif a > 0.0:
            enter, leave = (lower[j] - x) / a, (upper[j] - x) / a
        else:
            enter, leave = (upper[j] - x) / a, (lower[j] - x) / a
        low = max(low, enter)
        if leave < high:
            # Ties within SCALE_TOLERANCE go to the lowest index, whatever the rounding.
            if critical < 0 or leave < high - SCALE_TOLERANCE:
                critical = int(j)
            high = leave
    return (high if low <= high else -1.0), critical


def _multiplier_release(
    above: list[FloatArray],
    jacobian: FloatArray,
    delta: FloatArray,
    free: npt.NDArray[np.bool_],
    at_upper: npt.NDArray[np.bool_],
    threshold: float,
) -> int:
    """The saturated joint whose multiplier has the wrongest sign, or −1 if none.

    The multiplier of joint j is ``Δᵀ p_j`` with p_j its unit move compensated so that every
    task of the level keeps its value (any such compensation gives the same product when Δ
    is a minimum-norm correction): releasing j lowers ``‖Δ‖²`` when it is negative at a
    lower bound or positive at an upper bound (Nocedal & Wright, eq. 16.42).
    """
    worst = 0.0
    release = -1
    stack = [*above, jacobian]
    for j in np.flatnonzero(~free):
        unit = np.zeros(delta.shape[0])
        unit[j] = 1.0
        moved, _, _ = _compensate(stack, free, unit, threshold, 0.0)
        multiplier = float(delta @ moved) * (-1.0 if at_upper[j] else 1.0)
        if multiplier < worst - 1e-12 * max(1.0, float(delta @ delta)):
            worst, release = multiplier, int(j)
    return release


@dataclass(frozen=True, eq=False)
class _Level:
    """The best correction of one level found so far.

    Attributes:
        delta: Δ at the best scale (n,).
        scale: That scale.
        free: The joints left free (n,).
        moves: Δ of the saturated joints (n,), 0 elsewhere.
        damping_sq: The level's λ².
        critical: The free joint that limits the scale, −1 at scale 1.
        critical_move: Δ that puts it on the bound it would cross.
    """

    delta: FloatArray
    scale: float
    free: npt.NDArray[np.bool_]
    moves: FloatArray
    damping_sq: float
    critical: int
    critical_move: float


def _saturate(
    base: FloatArray,
    above: list[FloatArray],
    jacobian: FloatArray | None,
    residual: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    free: npt.NDArray[np.bool_],
    moves: FloatArray,
    full_rank: int,
    threshold: float,
    max_damping_sq: float,
    hard: int,
) -> tuple[_Level | None, int]:
    """The SNS loop from a saturated set: saturate the most critical joint until none is.

    Returns:
        The best scale seen (None if no s in [0, 1] was feasible) and the rank of the stack
        at the first solve.
    """
    n = base.shape[0]
    free = free.copy()
    moves = moves.copy()
    best: _Level | None = None
    for _ in range(n + 1):
        if jacobian is not None and np.count_nonzero(free) < full_rank:
            break
        candidate = _candidate(
            above, jacobian, residual, free, moves, threshold, max_damping_sq, hard
        )
        if not (np.all(np.isfinite(candidate.a)) and np.all(np.isfinite(candidate.b))):
            break
        if full_rank < 0:
            full_rank = candidate.rank
        elif candidate.rank < full_rank and jacobian is not None:
            break
        scale, critical = largest_scale(base + candidate.b, candidate.a, lower, upper, free)
        move = 0.0
        if critical >= 0:
            reached = base[critical] + candidate.b[critical] + candidate.a[critical]
            move = float(np.clip(reached, lower[critical], upper[critical]) - base[critical])
        if best is None or scale > best.scale + SCALE_TOLERANCE:
            best = _Level(
                delta=candidate.b + scale * candidate.a,
                scale=scale,
                free=free.copy(),
                moves=moves.copy(),
                damping_sq=candidate.damping_sq,
                critical=critical,
                critical_move=move,
            )
        if critical < 0 or not np.any(free):
            break
        free[critical] = False
        moves[critical] = move
    return (best if best is not None and best.scale >= 0.0 else None), full_rank


def _solve_level(
    base: FloatArray,
    above: list[FloatArray],
    jacobian: FloatArray | None,
    residual: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    threshold: float,
    max_damping_sq: float,
    hard: int,
) -> tuple[FloatArray, float, npt.NDArray[np.bool_], float]:
    """SNS on one level: the correction Δ, its scale, the saturated joints and the λ².

    ``hard``: how many levels of ``[*above, jacobian]`` are hard, never damped.

    Where the best scale is below 1, saturated sets one swap away (a saturated joint
    released, the limiting joint saturated: a pivot of the simplex method on the linear
    programme ``max s``) are tried until none scales further, so that s is the largest
    feasible one (Flacco et al. 2015 find it with their Opt-SNS).
    """
    n = base.shape[0]
    args = (base, above, jacobian, residual, lower, upper)
    everything = np.ones(n, dtype=np.bool_)
    damping = (threshold, max_damping_sq, hard)
    best, full_rank = _saturate(*args, everything, np.zeros(n), -1, *damping)
    if best is None or best.scale <= SCALE_TOLERANCE:
        return np.zeros(n), 0.0, everything, 0.0
    for _ in range(n * n):
        if best.scale >= 1.0 or best.critical < 0:
            break
        better = None
        for j in np.flatnonzero(~best.free):
            free = best.free.copy()
            free[j] = True
            free[best.critical] = False
            moves = best.moves.copy()
            moves[j] = 0.0
            moves[best.critical] = best.critical_move
            trial, _ = _saturate(*args, free, moves, full_rank, *damping)
            if trial is not None and trial.scale > best.scale + SCALE_TOLERANCE:
                better = trial
                break
        if better is None:
            break
        best = better
    delta, free = best.delta, best.free.copy()
    if best.critical >= 0:
        # The joint that limits the scale sits on its bound too.
        free[best.critical] = False
    exact = jacobian is not None and best.damping_sq == 0.0 and best.scale == 1.0
    if exact and jacobian is not None and full_rank == sum(t.shape[0] for t in [*above, jacobian]):
        delta, free = _refine(base, above, jacobian, residual, delta, free, lower, upper, threshold)
    return delta, best.scale, free, best.damping_sq


def _refine(
    base: FloatArray,
    above: list[FloatArray],
    jacobian: FloatArray,
    residual: FloatArray,
    delta: FloatArray,
    free: npt.NDArray[np.bool_],
    lower: FloatArray,
    upper: FloatArray,
    threshold: float,
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Primal active-set iterations from a feasible Δ that meets the level exactly.

    Each iteration either releases a saturated joint with a wrong-sign multiplier or, if the
    new minimum leaves the box, steps towards it and saturates the joint that blocks the
    step (Nocedal & Wright, Algorithm 16.3). Undamped throughout: it runs only where the
    level was met without damping.
    """
    free = free.copy()
    n = base.shape[0]
    for _ in range(REFINEMENT_ITERATIONS_PER_JOINT * n):
        # The nearer bound, not ``>= upper``: rounding may leave a saturated joint an ulp
        # short of its bound.
        reached = base + delta
        at_upper = upper - reached <= reached - lower
        release = _multiplier_release(above, jacobian, delta, free, at_upper, threshold)
        if release < 0:
            break
        free[release] = True
        moves = delta.copy()
        target = _candidate(above, jacobian, residual, free, moves, threshold, 0.0)
        step = target.b + target.a - delta
        length, blocking = largest_scale(base + delta, step, lower, upper, free)
        if length < 0.0 or not np.all(np.isfinite(step)):
            break
        delta = delta + length * step
        if blocking >= 0:
            free[blocking] = False
            delta[blocking] = (
                np.clip(base[blocking] + delta[blocking], lower[blocking], upper[blocking])
                - base[blocking]
            )
    return delta, free


def solve_numpy(problem: SnsProblem) -> SnsResult:
    """SNS on a checked problem (:meth:`SnsProblem.check`), readable numpy."""
    lower, upper = problem.lower, problem.upper
    n = lower.shape[0]
    velocity = np.clip(np.zeros(n), lower, upper)
    levels: list[tuple[FloatArray | None, FloatArray]] = [
        (jacobian, target) for jacobian, target in problem.levels
    ]
    if problem.has_secondary:
        levels.append((None, problem.secondary))
    scales = np.zeros(len(levels))
    damping = np.zeros(len(levels))
    saturated_by = np.full(n, -1, dtype=np.int64)
    above: list[FloatArray] = []
    hard_above = 0  # the hard levels kept in above, its first entries
    for k, (jacobian, target) in enumerate(levels):
        hard = k < problem.hard_levels
        residual = target if jacobian is None else target - jacobian @ velocity
        delta, scales[k], _, damping[k] = _solve_level(
            velocity,
            above,
            jacobian,
            residual,
            lower,
            upper,
            problem.threshold,
            problem.max_damping_sq,
            hard_above + (1 if hard else 0),
        )
        velocity = np.clip(velocity + delta, lower, upper)
        at_bound = (np.abs(velocity - lower) <= SATURATION_TOLERANCE) | (
            np.abs(velocity - upper) <= SATURATION_TOLERANCE
        )
        saturated_by[~at_bound] = -1
        saturated_by[at_bound & (saturated_by < 0)] = k
        if jacobian is not None and scales[k] > 0.0:
            above.append(jacobian)
            hard_above += 1 if hard else 0
    n_tasks = problem.level_ends.shape[0]
    return SnsResult(
        joint_velocity=velocity,
        task_scales=scales[:n_tasks],
        secondary_scale=float(scales[n_tasks]) if problem.has_secondary else None,
        saturated_by=saturated_by,
        damping_sq=damping,
    )
