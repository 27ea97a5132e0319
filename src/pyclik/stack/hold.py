"""Holding a stack's hard constraints at the end of the period, past their first order.

A constrained stack's equalities (its contacts) and the rows of a limit on a function of
the state (the support polygon's clearances) are linear in v: the solve meets them to
first order over the period. The curvature compensation predicts the second order from
the last period's v; what a change of v leaves unpredicted (a start from rest, a joint
reaching its bound, SNS saturating other joints than at the last step) slides a foot for
good, or puts the centre of mass past the polygon's edge. So after the solve the period's
end ``q⁺ = q ⊕ v dt`` is checked:

- each constraint's displacement from ``q`` to ``q⁺`` (its
  :meth:`~pyclik.tasks.base.Task.displacement`; ``J v dt`` for a task linear in ``q``)
  against the one its rows asked for, ``(feed_forward + K_p e) dt``;
- each state limit's slack at ``q⁺`` (:meth:`~pyclik.limits.base.Limit.end_slack`),
  which must not be negative, or, where the state is outside its limit already (a
  measured robot past it) and the rows let it return at their rate (the polygon's
  damper), not below where the rows leave it to first order.

Where a constraint is off, or a slack negative, by more than :data:`HOLD_TOLERANCE`, v is
corrected by ``δ/dt``, δ the least-norm displacement that meets them to first order at
``q⁺`` (a Gauss–Newton step, as SHAKE projects a molecular dynamics step back onto its
bond constraints: Ryckaert, Ciccotti and Berendsen, J. Comput. Phys. 23, 1977): ``A δ =
b``, A the constraints' Jacobians at ``q⁺`` and the rows ``G_i`` there of the negative
slacks (``s(q⁺ + δ) ≈ s(q⁺) − G δ``, so ``G_i δ = s_i`` puts it on the edge), b the
missing displacements and the slacks. δ keeps the limits as the solve's v kept them, by
an active set as SNS's: a joint δ would push past its bound of the box is held there, a
row on v alone (a :class:`~pyclik.limits.linear.LinearLimit`'s) that δ would break is held
at its bound, and so is the row of a slack that is not negative where δ would make it so
to first order (``G_i δ ≤ s_i``: the correction that puts one pair of shapes back on its
margin must not push a neighbouring pair inside theirs), and δ solved again. Then ``q⁺``
is checked again, at most :data:`MAX_HOLD_ROUNDS` corrections; where one leaves the error
no smaller, the v before it is kept. Constraints SNS scaled (they do not fit inside the
limits) are not held: the hold is for the curvature of constraints the solve met.
Newton's step converges quadratically: one round at a humanoid's usual speeds, three at
its joints' top speeds (0.4 rad a period). The correction is of the size of the curvature
(below a micrometre at the usual speeds, millimetres at the top ones), and it moves the
tasks below by as much, which their feedback takes back the next period.

The numpy reference is :func:`hold_constraints` (:meth:`pyclik.stack.Stack.solve`); its
compiled twin is :mod:`pyclik.stack.hold_kernels`, which the dispatch module's steps call
around the limits' ``end_slack`` kernels (:mod:`pyclik.stack.dispatch`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from pyclik.errors import InvalidInputError
from pyclik.typing import FloatArray

if TYPE_CHECKING:
    from pyclik.limits.base import Limit
    from pyclik.robot.configuration import Configuration
    from pyclik.tasks.base import Task

HOLD_TOLERANCE = 1e-9
"""How far a constraint's end may be off [m, rad], and a slack negative [its units], before
the step is corrected. Below it the constraint's feedback takes the rest back: a contact
of gain K_p drifts at most about ``HOLD_TOLERANCE / (K_p dt)`` (1e-8 m at 10 1/s, 100 Hz)."""

MAX_HOLD_ROUNDS = 8
"""Most checks of the period's end per step (each a forward pass); each correction divides
the error by about ``1 / (|v| dt)``, so that one round suffices at ordinary speeds."""

CORRECTION_DAMPING = 1e-12
"""λ² of the correction's ``(A Aᵀ + λ² I) y = b`` [1]: it keeps a row that depends on the
others (a slack row along a contact's) from dividing by zero, far below what the
constraints' rows (of order 1) resolve."""

MAX_RESOLVES = 4
"""Most times a step is solved again where the hold leaves an error
(:attr:`pyclik.stack.Stack.resolves_to_hold`)."""

BOUND_SLACK = 1e-12
"""How far past a bound [rad] δ may put a joint before it is held there (rounding)."""


def hold_constraints(
    configuration: Configuration,
    constraints: Sequence[Task],
    asked: FloatArray,
    state_limits: Sequence[Limit],
    rows_on_v: tuple[FloatArray, FloatArray],
    velocity: FloatArray,
    dt: float,
    box: tuple[FloatArray, FloatArray],
) -> tuple[FloatArray, float]:
    """The joint velocity corrected to meet the constraints and slacks at the period's end.

    As the module docstring says.

    Args:
        configuration: The measured state q.
        constraints: The stack's constraints (level 0), in the order of their rows.
        asked: Their rows' task velocities ``feed_forward + K_p e`` at q [m/s, rad/s], (p,).
        state_limits: The limits that keep a function of the state
            (:attr:`~pyclik.limits.base.Limit.keeps_state`).
        rows_on_v: ``(G, h)`` of the other limits' rows ``G v ≤ h``, which the corrected v
            keeps as the solve's did (the state limits' slacks it keeps at ``q⁺``).
        velocity: v from the solve [rad/s, m/s], (n_v,).
        dt: Control period [s].
        box: The box's lower and upper bounds of v (n_v each).

    Returns:
        The corrected v, (n_v,): ``velocity`` itself where the end already holds, the best
        of the rounds where a correction made it worse; and the error it leaves, the
        largest missing displacement or negative slack [m, rad, the slacks' units].
    """
    v, best, previous = velocity, math.inf, velocity
    matrix_on_v, bound_on_v = rows_on_v
    floors = [
        _floor(*_state_part(limit, configuration, dt), velocity, dt) for limit in state_limits
    ]
    for round_ in range(MAX_HOLD_ROUNDS + 1):
        after = configuration.integrate(v * dt)
        missing = asked * dt - _displacements(constraints, configuration, after, v, dt)
        parts = [_state_part(limit, after, dt) for limit in state_limits]
        slacks = [slack - floor for (slack, _), floor in zip(parts, floors, strict=True)]
        error = max([np.max(np.abs(missing), initial=0.0)] + [-np.min(s) for s in slacks])
        if error <= HOLD_TOLERANCE:
            return v, error
        if error >= best:
            return previous, best
        if round_ == MAX_HOLD_ROUNDS:
            return v, error
        best, previous = error, v
        rows = [task.jacobian(after) for task in constraints]
        needed = [missing]
        kept_rows, kept_room = [matrix_on_v], [(bound_on_v - matrix_on_v @ v) * dt]
        for (_, matrix), slack in zip(parts, slacks, strict=True):
            below = slack < -HOLD_TOLERANCE
            rows.append(matrix[below])
            needed.append(slack[below])
            # A slack not below may not be pushed below by δ: ``G_i δ ≤ s_i`` to first order.
            kept_rows.append(matrix[~below])
            kept_room.append(slack[~below])
        correction = _least_norm_in_limits(
            np.vstack(rows),
            np.concatenate(needed),
            (np.vstack(kept_rows), np.concatenate(kept_room)),
            ((box[0] - v) * dt, (box[1] - v) * dt),
        )
        if correction is None:
            return v, error
        v = v + correction / dt
    return v, best


def _floor(slack: FloatArray, rows: FloatArray, velocity: FloatArray, dt: float) -> FloatArray:
    """How low each slack may end: 0, or where the rows leave a state already outside.

    For ``s(q) < 0`` (the measured robot past its limit), ``min(s(q) − G v dt, 0)``: the
    rows let it return at their rate (the polygon's damper), and the hold corrects the
    curvature, not that rate.
    """
    floor: FloatArray = np.where(slack < 0.0, np.minimum(slack - rows @ velocity * dt, 0.0), 0.0)
    return floor


def _state_part(
    limit: Limit, configuration: Configuration, dt: float
) -> tuple[FloatArray, FloatArray]:
    """A state limit's slack and rows G at ``configuration``.

    Raises:
        InvalidInputError: The limit says it keeps a state but gives no slack or rows.
    """
    slack = limit.end_slack(configuration)
    rows = limit.inequalities(configuration, dt)
    if slack is None or rows is None:
        raise InvalidInputError(
            f"{limit.name}: keeps a function of the state, but gives no end slack or rows"
        )
    return slack, rows[0]


def _displacements(
    constraints: Sequence[Task],
    before: Configuration,
    after: Configuration,
    velocity: FloatArray,
    dt: float,
) -> FloatArray:
    """Each constraint row's displacement from ``before`` to ``after``, (p,)."""
    parts = []
    for task in constraints:
        moved = task.displacement(before, after)
        # A task linear in q has none: its J is the same everywhere.
        parts.append(task.jacobian(before) @ velocity * dt if moved is None else moved)
    return np.concatenate(parts) if parts else np.zeros(0)


def _least_norm_in_limits(
    matrix: FloatArray,
    needed: FloatArray,
    rows: tuple[FloatArray, FloatArray],
    box: tuple[FloatArray, FloatArray],
) -> FloatArray | None:
    """The least-norm δ with ``matrix δ = needed``, ``G δ ≤ g`` and inside the box.

    ``rows`` is ``(G, g)``, ``box`` the bounds of δ. An active set, as SNS's: the rows and
    columns a solution breaks are held at their bounds and δ solved again. None where no
    column is left free or the rows cannot be met (a non-positive pivot).
    """
    n_v = matrix.shape[1]
    inequalities, room = rows
    low, high = np.minimum(box[0], 0.0), np.maximum(box[1], 0.0)
    free = np.ones(n_v, dtype=bool)
    held = np.zeros(inequalities.shape[0], dtype=bool)
    delta = np.zeros(n_v)
    for _ in range(n_v + inequalities.shape[0]):
        if not free.any():
            return None
        system = np.vstack([matrix, inequalities[held]])
        rest = np.concatenate([needed, room[held]]) - system[:, ~free] @ delta[~free]
        columns = system[:, free]
        normal = columns @ columns.T + CORRECTION_DAMPING * np.eye(system.shape[0])
        try:
            factor = np.linalg.cholesky(normal)
        except np.linalg.LinAlgError:
            return None
        solved = np.linalg.solve(factor.T, np.linalg.solve(factor, rest))
        delta[free] = columns.T @ solved
        over = free & ((delta < low - BOUND_SLACK) | (delta > high + BOUND_SLACK))
        if over.any():
            delta[over] = np.clip(delta[over], low[over], high[over])
            free &= ~over
            continue
        broken = ~held & (inequalities @ delta > room + BOUND_SLACK)
        if not broken.any():
            break
        held |= broken
    # Inside the box to the last bit: the bound slack is for deciding, not for the command.
    return np.clip(delta, low, high)
