"""The solvers of a stack (numpy reference): they see only stacked rows, a box and ``G v ≤ h``.

No solver knows a task kind: each takes the levels as :class:`~pyclik.stack.stack.StackedRows`
(``J``, ``v`` and the weight of each row, and where each level ends).

- **SNS** (strict priorities): the tasks of a level weighed by scaling their rows by
  ``sqrt(w)``, w relative to the level's heaviest weight (the least-squares solution of the
  level is then the weighted one, and the level's scale against ε that of its heaviest
  task: :meth:`~pyclik.stack.stack.StackedRows.weighed_within_levels`, which
  :meth:`~pyclik.stack.Stack.solve` applies before :func:`solve_sns`), solved by
  :func:`pyclik.control.sns.sns_solve` inside the box; the secondary velocity is its last
  level. SNS saturates joints, and a row of ``G v ≤ h`` is not a joint: a row its solution
  breaks is held as an equality of the first level (the constraints' where the stack has
  them, else a level of its own above the tasks) and the levels are solved again, the most
  broken row first, until none is broken (an active-set search over the rows, as Flacco,
  De Luca & Khatib's SNS saturates joints one at a time). That first level of equalities
  is hard: never damped (:mod:`pyclik.control.sns`'s ``hard_levels``), so that where SNS
  reports it at scale 1 it is met exactly.
- **QP** (weights, no priorities): ``min Σ w ‖J v − v_d‖² + δ ‖v‖²`` over every row of every
  level, inside the box and the rows ``G v ≤ h``: :func:`pyclik.control.qp.qp_solve` (daqp)
  with each task a weighted term, as the single arm's QP. A stack's constraints (its level
  0, contacts) are equality constraints ``J_c v = v_c``, not a cost.
- **Soft** (the paper's eq. 6–7, no limits): level by level the damped (or pseudo-)
  inverse of the level restricted to the null space of the levels above (Siciliano &
  Slotine 1991), then ``N θ̇₀``. With one level this is ``J# v + N θ̇₀`` exactly as
  :class:`~pyclik.control.controller.ClikController` computes it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from pyclik.control.qp import qp_solve
from pyclik.control.sns import SATURATION_TOLERANCE, SnsResult, sns_solve
from pyclik.control.solvers import damped_least_squares, null_space_projector, pseudoinverse
from pyclik.limits.base import Box, Inequalities
from pyclik.robot.kinematics import Svd, thin_svd
from pyclik.typing import FloatArray

if TYPE_CHECKING:
    from pyclik.stack.stack import StackedRows

MIN_QP_DAMPING = 1e-12
"""The QP's δ at least: with no damping asked, ``H = 2 (Jᵀ W J + δ I)`` stays positive
definite along the tasks' null space, where the least-squares problem leaves v at 0."""


def weighted_levels(rows: StackedRows) -> list[tuple[FloatArray, FloatArray]]:
    """``(diag(sqrt(w)) J_k, diag(sqrt(w)) v_k)`` of each level: the weights in the rows."""
    result = []
    for jacobian, velocity, weights in rows.levels():
        root = np.sqrt(weights)
        result.append((root[:, None] * jacobian, root * velocity))
    return result


def solve_sns(
    rows: StackedRows,
    box: Box,
    secondary: FloatArray | None,
    threshold: float,
    max_damping_sq: float,
    inequalities: Inequalities | None = None,
    constrained: bool = False,
) -> tuple[SnsResult, tuple[int, ...]]:
    """SNS over the levels inside the box and the rows ``G v ≤ h``, θ̇₀ as its last level.

    Args:
        rows: The stacked levels, weighed as SNS weighs them (relative to each level's
            heaviest weight: :meth:`~pyclik.stack.stack.StackedRows.weighed_within_levels`).
        box: The box of v.
        secondary: θ̇₀ (n_v,), or None.
        threshold: ε of the adaptive damping.
        max_damping_sq: λ²_max.
        inequalities: ``(G, h)``; None or no rows for none.
        constrained: Whether the first level is the stack's constraints, to which held rows
            are added (else they make a level of their own, left out of the result's scales).

    Returns:
        The solve of the last round (module docstring) and the rows of ``G`` it held as
        equalities, in the order they were taken.
    """
    levels = weighted_levels(rows)
    matrix, bound = (
        (np.zeros((0, rows.jacobian.shape[1])), np.zeros(0))
        if inequalities is None
        else inequalities
    )
    norms = np.maximum(np.linalg.norm(matrix, axis=1), np.finfo(float).tiny)
    held: list[int] = []
    while True:
        rounds = levels
        if held:
            extra = (matrix[held], bound[held])
            if constrained:
                first = (
                    np.vstack([levels[0][0], extra[0]]),
                    np.concatenate([levels[0][1], extra[1]]),
                )
                rounds = [first, *levels[1:]]
            else:
                rounds = [extra, *levels]
        result = sns_solve(
            rounds,
            box[0],
            box[1],
            secondary=secondary,
            threshold=threshold,
            max_damping_sq=max_damping_sq,
            hard_levels=1 if constrained or held else 0,
        )
        with np.errstate(over="ignore"):
            # A zero row (an inactive one) is broken by ±inf, as in the compiled rounds.
            broken = (matrix @ result.joint_velocity - bound) / norms
        broken[held] = -np.inf
        worst = int(np.argmax(broken)) if broken.size else -1
        if worst < 0 or broken[worst] <= SATURATION_TOLERANCE or len(held) == matrix.shape[1]:
            break
        held.append(worst)
    if held and not constrained:
        result = replace(
            result, task_scales=result.task_scales[1:], damping_sq=result.damping_sq[1:]
        )
    return result, tuple(held)


def weighted_tasks(rows: StackedRows) -> tuple[list[tuple[FloatArray, FloatArray]], FloatArray]:
    """Each task's ``(J_t, v_t)`` and its weight w_t: the terms ``w_t ‖J_t v − v_t‖²``.

    Each task's rows enter with its weight as :func:`pyclik.control.qp.weighted_qp_matrices`
    weighs a task (``2 w J_tᵀ J_t``), so that a stack of one task per level is the single
    arm's weighted QP to the last bit.
    """
    starts = (0, *rows.task_ends[:-1])
    tasks = [
        (rows.jacobian[a:b], rows.velocity[a:b])
        for a, b in zip(starts, rows.task_ends, strict=True)
    ]
    return tasks, rows.weights[list(starts)]


def solve_qp(
    rows: StackedRows,
    box: Box,
    inequalities: Inequalities,
    damping: float,
    constrained: bool = False,
) -> FloatArray:
    """The weighted QP over every task inside the box and ``G v ≤ h``, by daqp.

    With ``constrained`` the first level's rows are equalities ``J_c v = v_c`` and the
    other levels' tasks the cost.

    Raises:
        MissingDependencyError: daqp is not installed.
        NumericalError: daqp reports no optimal solution (infeasible rows ``G v ≤ h`` or
            constraints).
    """
    tasks, weights = weighted_tasks(rows)
    equalities = None
    if constrained:
        first = rows.level_ends[0]
        count = sum(1 for end in rows.task_ends if end <= first)
        equalities = (rows.jacobian[:first], rows.velocity[:first])
        tasks, weights = tasks[count:], weights[count:]
    return qp_solve(
        tasks,
        box[0],
        box[1],
        weights=weights,
        damping=damping,
        inequalities=inequalities,
        equalities=equalities,
    ).joint_velocity


def solve_soft(
    rows: StackedRows,
    secondary: FloatArray | None,
    damping_sq: float | None,
    first_svd: Svd | None = None,
) -> tuple[FloatArray, FloatArray]:
    """The paper's eq. (6) (``damping_sq`` None) or (7), level by level, plus ``N θ̇₀``.

    Args:
        rows: The stacked levels.
        secondary: θ̇₀ (n_v,), or None.
        damping_sq: λ² of the DLS inverse; None for the pseudoinverse.
        first_svd: The SVD of the first level's weighted Jacobian, where the caller has it
            (:meth:`pyclik.stack.Stack.solve` shares the objectives'); None to compute it.

    Returns:
        v and its null-space part ``N θ̇₀`` (zeros without ``secondary``), (n_v,) each.
    """
    levels = weighted_levels(rows)
    n = rows.jacobian.shape[1]
    velocity = np.zeros(n)
    projector: FloatArray | None = None
    for k, (jacobian, target) in enumerate(levels):
        restricted = jacobian if projector is None else jacobian @ projector
        svd = first_svd if k == 0 and first_svd is not None else thin_svd(restricted)
        inverse = (
            pseudoinverse(svd) if damping_sq is None else damped_least_squares(svd, damping_sq)
        )
        residual = target if projector is None else target - jacobian @ velocity
        velocity = inverse @ residual if projector is None else velocity + inverse @ residual
        if k == len(levels) - 1 and secondary is None:
            break  # no level and no θ̇₀ below: the last projector would go unused
        step = null_space_projector(svd)
        projector = step if projector is None else projector @ step
    if secondary is None or projector is None:
        return velocity, np.zeros(n)
    null_space_velocity = projector @ secondary
    return velocity + null_space_velocity, null_space_velocity


def saturated_columns(velocity: FloatArray, box: Box) -> tuple[int, ...]:
    """The columns of ``velocity`` at a bound of ``box`` (:data:`SATURATION_TOLERANCE`)."""
    lower, upper = box
    at_bound = (np.abs(velocity - lower) <= SATURATION_TOLERANCE) | (
        np.abs(velocity - upper) <= SATURATION_TOLERANCE
    )
    return tuple(int(j) for j in np.flatnonzero(at_bound))


def active_rows(velocity: FloatArray, inequalities: Inequalities) -> tuple[int, ...]:
    """The rows of ``G v ≤ h`` that hold with equality (:data:`SATURATION_TOLERANCE`)."""
    matrix, bound = inequalities
    return tuple(int(i) for i in np.flatnonzero(matrix @ velocity >= bound - SATURATION_TOLERANCE))
