"""The weighted-task QP route: every task in one least-squares cost, the same hard box.

    min_θ̇  Σ_k w_k ‖J_k θ̇ − v_k‖² + δ ‖θ̇‖²   s.t.  lower <= θ̇ <= upper  (and G θ̇ <= h),

the formulation of pink and mink (Caron et al.), solved by DAQP (Arnström, Bemporad &
Axehill, "A dual active-set solver for embedded quadratic programming using recursive LDLᵀ
updates", IEEE Trans. Automatic Control 67(8), 2022), whose active set puts the bounds that
bind exactly on the box. As daqp's standard form ``½ xᵀHx + fᵀx``:
``H = 2 (Σ w_k J_kᵀJ_k + δ I)``, ``f = −2 Σ w_k J_kᵀ v_k``.

Unlike :mod:`pyclik.control.sns` there are no priorities, only weights: a task weighted
``1e4`` over another is nearly, never strictly, first. daqp is an optional dependency, the
``qp`` extra; it also serves the tests as an oracle independent of SNS.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pyclik._validation import as_positive, as_vector
from pyclik.control.sns import SnsProblem, Task
from pyclik.errors import InvalidInputError, NumericalError, PyclikError
from pyclik.typing import FloatArray

DEFAULT_DAMPING = 1e-9
"""δ: a regularisation that keeps H positive definite at singular configurations."""

INFINITY = 1e30
"""daqp's infinity: bounds beyond it are treated as absent."""


class MissingDependencyError(PyclikError, ImportError):
    """An optional dependency of pyclik is not installed; the message names the extra."""


def daqp_available() -> bool:
    """Whether daqp, and so :func:`qp_solve`, is installed (the ``qp`` extra)."""
    return importlib.util.find_spec("daqp") is not None


@dataclass(frozen=True, eq=False)
class QpResult:
    """Solution of the weighted QP.

    Attributes:
        joint_velocity: θ̇ [rad/s], (n,), inside the box.
        cost: ``Σ w_k ‖J_k θ̇ − v_k‖² + δ ‖θ̇‖²`` at θ̇.
        iterations: daqp's active-set iterations.
    """

    joint_velocity: FloatArray
    cost: float
    iterations: int


def weighted_qp_matrices(
    problem: SnsProblem, weights: FloatArray, damping: float
) -> tuple[FloatArray, FloatArray]:
    """The ``(H, f)`` of daqp's standard form for the weighted cost of the module docstring."""
    n = problem.lower.shape[0]
    hessian = 2.0 * damping * np.eye(n)
    gradient = np.zeros(n)
    for weight, (jacobian, velocity) in zip(weights, problem.levels, strict=True):
        hessian += 2.0 * weight * jacobian.T @ jacobian
        gradient -= 2.0 * weight * jacobian.T @ velocity
    return hessian, gradient


def check_weighted_problem(
    tasks: Sequence[Task], lower: Any, upper: Any, weights: Any, damping: float
) -> tuple[SnsProblem, FloatArray, float]:
    """The checked tasks and box, the weights (all 1 for None) and δ of a weighted QP.

    Raises:
        InvalidInputError: As :func:`pyclik.control.sns.sns_solve`, or weights of the wrong
            size or not positive, or a δ that is not positive.
    """
    problem = SnsProblem.check(tasks, lower, upper, None, 1.0, 0.0)
    n_tasks = problem.level_ends.shape[0]
    if weights is None:
        weight = np.ones(n_tasks)
    else:
        weight = as_vector("weights", weights, n_tasks)
        if np.any(weight <= 0.0):
            raise InvalidInputError(f"weights: expected positive weights, got {weight.tolist()}")
    return problem, weight, as_positive("damping (δ)", damping)


def qp_solve(
    tasks: Sequence[Task],
    lower: Any,
    upper: Any,
    *,
    weights: Any = None,
    damping: float = DEFAULT_DAMPING,
    inequalities: tuple[FloatArray, FloatArray] | None = None,
    equalities: tuple[FloatArray, FloatArray] | None = None,
) -> QpResult:
    """Solve the weighted-task QP inside the box with daqp.

    Args:
        tasks: ``[(J_k, v_k), …]``: Jacobians (m_k, n) and desired velocities (m_k,).
        lower: Lower bound of θ̇ [rad/s], (n,) or a scalar, −inf allowed.
        upper: Upper bound of θ̇ [rad/s], (n,) or a scalar, +inf allowed.
        weights: w_k > 0 per task; None for all 1.
        damping: δ > 0, the weight of ``‖θ̇‖²``.
        inequalities: ``(G, h)``, (m, n) and (m,), rows ``G θ̇ <= h`` beside the box (a
            stack's linear limits, checked where they were made); None for none.
        equalities: ``(A, b)``, (p, n) and (p,), rows ``A θ̇ = b`` (a stack's constraints,
            checked where they were made); None for none.

    Raises:
        InvalidInputError: As :func:`pyclik.control.sns.sns_solve`, or weights of the
            wrong size or not positive.
        MissingDependencyError: daqp is not installed.
        NumericalError: daqp reports no optimal solution (rows ``G θ̇ <= h`` or ``A θ̇ =
            b`` that cannot hold inside the box).
    """
    problem, weight, delta = check_weighted_problem(tasks, lower, upper, weights, damping)
    n_tasks = problem.level_ends.shape[0]
    n = problem.lower.shape[0]
    matrix, bound = (np.zeros((0, n)), np.zeros(0)) if inequalities is None else inequalities
    fixed, target = (np.zeros((0, n)), np.zeros(0)) if equalities is None else equalities
    m, p = bound.shape[0], target.shape[0]
    try:
        import daqp
    except ImportError as exc:
        raise MissingDependencyError(
            "qp_solve: the QP route needs daqp, which is not installed; install the extra "
            "with `pip install pyclik[qp]`"
        ) from exc
    hessian, gradient = weighted_qp_matrices(problem, weight, delta)
    # daqp's sense 5 marks a row as an equality, blower = bupper = b.
    sense = np.concatenate([np.zeros(n + m, dtype=np.int32), np.full(p, 5, dtype=np.int32)])
    velocity, _, exit_flag, info = daqp.solve(
        hessian,
        gradient,
        np.vstack([matrix, fixed]),
        np.concatenate([np.clip(problem.upper, -INFINITY, INFINITY), bound, target]),
        np.concatenate(
            [
                np.clip(problem.lower, -INFINITY, INFINITY),
                np.full(bound.shape, -INFINITY),
                target,
            ]
        ),
        sense,
    )
    if exit_flag != 1:
        raise NumericalError(
            f"qp_solve: daqp found no optimal solution (exit flag {exit_flag}, expected 1) "
            f"for a box of {n} joints, {n_tasks} tasks, {m} rows G v <= h and {p} equalities"
        )
    solution = np.clip(np.asarray(velocity, dtype=np.float64), problem.lower, problem.upper)
    residual = 0.5 * solution @ hessian @ solution + gradient @ solution
    constant = sum(w * v @ v for w, (_, v) in zip(weight, problem.levels, strict=True))
    return QpResult(
        joint_velocity=solution,
        cost=float(residual + constant),
        iterations=int(info["iterations"]),
    )
