"""The compiled twin of :mod:`pyclik.stack.hold`: the period's end held, in the step's pieces.

The dispatch module's steps (:mod:`pyclik.stack.dispatch`) put them together: :func:`keep`
right after the tasks' fills (the constraints' rows at ``q`` before the solvers weigh
them); after the solve, the state limits' ``end_slack`` kernels at q (:func:`at_start`)
into the floors (:func:`floors`) and :func:`rounds`; then each round: :func:`moved` (the
pass at ``q ⊕ v dt`` and the constraints' missing displacements), the ``end_slack``
kernels there into the slacks (+inf first, :func:`unbound`), :func:`settled` (within
:data:`~pyclik.stack.hold.HOLD_TOLERANCE`, or no better?), the constraints' ``fill`` and
the state limits' ``fill_rows`` at the moved pass, and :func:`correct`. Every array is a
view of the packed buffers or of the step's scratch, :func:`carve_hold`'s from
:attr:`~pyclik.stack.packing.Header.HOLD_WORK`.
"""

from __future__ import annotations

import math
from typing import Any

from pyclik._jit import inline_jit
from pyclik.control.compiled_sns import _cholesky, _cholesky_solve
from pyclik.robot import tree_kernels
from pyclik.stack.hold import (
    BOUND_SLACK,
    CORRECTION_DAMPING,
    HOLD_TOLERANCE,
    MAX_HOLD_ROUNDS,
)
from pyclik.stack.kernels import (
    _residuals,
    integrate,
    task_displacement,
    task_rows,
)
from pyclik.stack.packing import Column, Header
from pyclik.tasks.base import Curvature
from pyclik.typing import FloatArray, IntArray

__all__ = [
    "MAX_HOLD_ROUNDS",
    "at_start",
    "carve_hold",
    "constraint_rows",
    "correct",
    "floors",
    "keep",
    "level_residuals",
    "limit_rows",
    "moved",
    "rounds",
    "settled",
    "unbound",
]


@inline_jit
def carve_hold(ints: IntArray, work: FloatArray) -> Any:
    """The hold's scratch, views of ``work`` (:func:`pyclik.stack.packing.hold_work_size`).

    With p the constraints' rows, m the limits' rows and K = p + 2 m. Returns, in order:
    the constraints' J at q (p, n_v) as :func:`keep` kept it, their task velocities (p,)
    as :func:`rounds` takes them; A (K, n_v), whose first p rows the constraints' fills
    at the moved pass write; the limits' G and h there (m, n_v) and (m,); the fills'
    errors (p,); b, the normal matrix, two scratch vectors (K, (K, K), K, K); δ, its
    lower and upper bounds, a flag per free column, the last round's v and the
    correction's list of a row's free nonzero columns (n_v each); the
    limits' slacks (m,), the constraints' missing displacements (p,), a flag per row on v
    held at its bound and its room ``(h − G v) dt`` (m each); the last round's error
    (1,); how low each slack may end (m,, :func:`floors`).
    """
    n_v = ints[Header.VELOCITIES]
    m = ints[Header.LIMIT_ROWS]
    p = ints[ints[Header.LEVEL_ENDS]] if ints[Header.CONSTRAINED] == 1 else 0
    k = p + 2 * m
    offset = ints[Header.HOLD_WORK]
    kept = work[offset : offset + p * n_v].reshape((p, n_v))
    offset += p * n_v
    asked = work[offset : offset + p]
    offset += p
    matrix = work[offset : offset + k * n_v].reshape((k, n_v))
    offset += k * n_v
    state_rows = work[offset : offset + m * n_v].reshape((m, n_v))
    offset += m * n_v
    state_bound = work[offset : offset + m]
    offset += m
    errors = work[offset : offset + p]
    offset += p
    needed = work[offset : offset + k]
    offset += k
    normal = work[offset : offset + k * k].reshape((k, k))
    offset += k * k
    rest = work[offset : offset + k]
    solved = work[offset + k : offset + 2 * k]
    offset += 2 * k
    columns = work[offset : offset + 6 * n_v].reshape((6, n_v))
    offset += 6 * n_v
    slack = work[offset : offset + m]
    offset += m
    missing = work[offset : offset + p]
    offset += p
    held_rows = work[offset : offset + m]
    room = work[offset + m : offset + 2 * m]
    offset += 2 * m
    best = work[offset : offset + 1]
    floor = work[offset + 1 : offset + 1 + m]
    return (
        kept,
        asked,
        matrix,
        state_rows,
        state_bound,
        errors,
        needed,
        normal,
        rest,
        solved,
        columns,
        slack,
        missing,
        held_rows,
        room,
        best,
        floor,
    )


@inline_jit
def keep(ints: IntArray, views: Any, hold: Any) -> None:
    """The constraints' J at q, before the solve weighs it.

    Called right after the fills, which leave J unweighted, with the step's ``views``
    (:func:`pyclik.stack.kernels.carve_step`) and :func:`carve_hold`'s.
    """
    if ints[Header.HOLDS] != 1:
        return
    n_v = ints[Header.VELOCITIES]
    jacobian = views[1][2]
    kept = hold[0]
    for i in range(kept.shape[0]):
        for c in range(n_v):
            kept[i, c] = jacobian[i, c]


@inline_jit
def moved(
    ints: IntArray,
    views: Any,
    hold: Any,
    q: FloatArray,
    v: FloatArray,
    dt: float,
) -> Any:
    """The pass at ``q ⊕ v dt`` and each constraint row's missing displacement.

    As :func:`pyclik.stack.hold.hold_constraints`, from the step's ``views``
    (:func:`pyclik.stack.kernels.carve_step`) and :func:`carve_hold`'s. The pass moves
    every joint and the constraints' frames (their displacements write them): a limit's
    ``end_slack`` or ``fill_rows`` that reads another frame computes it from the joints
    (:func:`pyclik.robot.tree_kernels.frame_pose`). Returns the pass's kinematics tuple,
    the one a task's ``fill`` and a limit's ``end_slack`` take.
    """
    n_v = ints[Header.VELOCITIES]
    floating = ints[Header.FLOATING] == 1
    unpacked, carved = views[0], views[1]
    parents, frame_joints, table, task_ints = unpacked[0], unpacked[1], unpacked[3], unpacked[4]
    placements, axes, frame_placements = unpacked[5], unpacked[6], unpacked[7]
    masses, coms = unpacked[8], unpacked[9]
    joint_poses, frame_poses, scratch, pose = carved[0], carved[1], carved[5], carved[6]
    position, moved_joints, moved_frames, _, before, after, displacement = views[2]
    kept, asked, missing = hold[0], hold[1], hold[12]
    integrate(q, v, dt, floating, position, after)
    tree_kernels.joint_pass(position, floating, parents, placements, axes, moved_joints)
    for t in range(table.shape[0]):
        row = table[t, Column.FIRST_ROW]
        if row >= missing.shape[0]:
            break
        kind = table[t, Column.DISPLACEMENT]
        first = 0
        if kind != Curvature.NONE:
            first = task_displacement(
                kind,
                task_ints[table[t, Column.INT_OFFSET] :],
                floating,
                frame_joints,
                frame_placements,
                masses,
                coms,
                joint_poses,
                frame_poses,
                moved_joints,
                moved_frames,
                before,
                after,
                displacement,
            )
        for i in range(table[t, Column.ROWS]):
            if kind == Curvature.NONE:
                # Linear in q: its J is the same at every q.
                value = 0.0
                for c in range(n_v):
                    value += kept[row + i, c] * v[c]
                displacement[i] = value * dt
            missing[row + i] = asked[row + i] * dt - displacement[first + i]
    return (
        position,
        floating,
        parents,
        axes,
        frame_joints,
        masses,
        coms,
        moved_joints,
        moved_frames,
        scratch,
        pose,
    )


@inline_jit
def rounds(views: Any, hold: Any, met: bool) -> int:
    """The checks of the period's end to make: none where the solve scaled the constraints.

    ``met``: level 0 unscaled, or no constraints. Without checks the error is 0: nothing
    to hold. With them, the constraints' task velocities ``feed_forward + K_p e`` are
    taken (:func:`pyclik.stack.hold.hold_constraints`'s ``asked``). ``views``: the step's
    (:func:`pyclik.stack.kernels.carve_step`).
    """
    if not met:
        hold[15][0] = 0.0
        return 0
    asked = hold[1]
    terms = views[0][11]
    error = views[1][4]
    for i in range(asked.shape[0]):
        asked[i] = terms[1, i] + terms[0, i] * error[i]
    return MAX_HOLD_ROUNDS + 1


@inline_jit
def at_start(unpacked: Any, carved: Any, q: FloatArray, floating: bool) -> Any:
    """The kinematics tuple of the step's own pass at q, for the limits' ``end_slack``."""
    return (
        q,
        floating,
        unpacked[0],
        unpacked[6],
        unpacked[1],
        unpacked[8],
        unpacked[9],
        carved[0],
        carved[1],
        carved[5],
        carved[6],
    )


@inline_jit
def floors(hold: Any, carved: Any, v: FloatArray, dt: float) -> None:
    """Each slack's floor from its value at q (written there), as the numpy hold's ``_floor``.

    ``min(s(q) − G v dt, 0)`` for a state limit's row outside its limit at q, else 0 (a
    row on v alone is +inf there).
    """
    floor = hold[16]
    limit_matrix = carved[8]
    for j in range(floor.shape[0]):
        if floor[j] >= 0.0:
            floor[j] = 0.0
            continue
        value = floor[j]
        for c in range(v.shape[0]):
            value -= limit_matrix[j, c] * v[c] * dt
        floor[j] = min(value, 0.0)


@inline_jit
def unbound(slack: FloatArray) -> None:
    """Every slack +inf until its limit's ``end_slack`` writes it: rows on v alone keep it."""
    for i in range(slack.shape[0]):
        slack[i] = math.inf


@inline_jit
def limit_rows(
    r: int,
    table: IntArray,
    limit_ints: IntArray,
    limit_floats: FloatArray,
    rows: FloatArray,
    bound: FloatArray,
    slack: FloatArray,
) -> Any:
    """Row limit ``r``'s kind, integers and floats, and its rows of G, h and the slacks."""
    kind, numbers, values, matrix, limits = task_rows(
        r, table, limit_ints, limit_floats, rows, bound
    )
    first = table[r, Column.FIRST_ROW]
    return kind, numbers, values, matrix, limits, slack[first : first + table[r, Column.ROWS]]


@inline_jit
def constraint_rows(t: int, unpacked: Any, hold: Any) -> Any:
    """Whether task ``t`` is a constraint; its kind, integers and floats, rows of A and errors."""
    table = unpacked[3]
    errors = hold[5]
    kind, numbers, values, matrix, task_errors = task_rows(
        t, table, unpacked[4], unpacked[12], hold[2], errors
    )
    constraint = table[t, Column.FIRST_ROW] + table[t, Column.ROWS] <= errors.shape[0]
    return constraint, kind, numbers, values, matrix, task_errors


@inline_jit
def settled(hold: Any, v: FloatArray, round_: int) -> bool:
    """Whether the hold stops at this round's check, ``v`` then final.

    It stops where no displacement is missing and no slack negative past
    :data:`~pyclik.stack.hold.HOLD_TOLERANCE`, after the last round, or where the last
    correction made the error no smaller: ``v`` is then put back to the last round's. The
    error of the ``v`` it keeps is left in :func:`carve_hold`'s last entry, for
    :attr:`pyclik.stack.Stack.resolves_to_hold`.
    """
    previous = hold[10][4]
    slack, missing, best, floor = hold[11], hold[12], hold[15], hold[16]
    error = 0.0
    for i in range(missing.shape[0]):
        error = max(error, abs(missing[i]))
    for i in range(slack.shape[0]):
        error = max(error, floor[i] - slack[i])
    if round_ > 0 and error >= best[0] and error > HOLD_TOLERANCE:
        for c in range(v.shape[0]):
            v[c] = previous[c]
        return True
    best[0] = error
    if error <= HOLD_TOLERANCE or round_ == MAX_HOLD_ROUNDS:
        return True
    for c in range(v.shape[0]):
        previous[c] = v[c]
    return False


@inline_jit
def correct(carved: Any, hold: Any, dt: float, v: FloatArray) -> bool:
    """Correct v by the least-norm δ/dt in the limits; whether it could be (module docstring).

    A's first p rows are the constraints' J at the moved pass (their fills), then the G
    rows there of the negative slacks; the rows on v alone (the limits without a slack,
    +inf) and the box are the step's (:func:`~pyclik.stack.kernels.carve_work`), and the
    G rows of the other slacks ``G_j δ ≤ s_j``, kept as
    :func:`pyclik.stack.hold._least_norm_in_limits` keeps them (the rows on v alone are
    copied beside the state rows, into the limits' rows at the moved pass, so that one
    matrix holds them all). False where no column is left free or the rows cannot be met
    (a non-positive pivot): v is left as it is.
    """
    (
        _,
        _,
        matrix,
        state_rows,
        _,
        _,
        needed,
        normal,
        rest,
        solved,
        columns,
        slack,
        missing,
        held_rows,
        room,
        _,
        floor,
    ) = hold
    n_v = v.shape[0]
    bounds, limit_matrix, limit_bound = carved[7], carved[8], carved[9]
    p = missing.shape[0]
    k = p
    for i in range(p):
        needed[i] = missing[i]
    for j in range(slack.shape[0]):
        held_rows[j] = 0.0
        above = slack[j] - floor[j]
        if slack[j] == math.inf:
            # A row on v alone: its room left by the solve's v, in δ's units; its row of G
            # (the step's) beside the state rows, which the correction's rows are.
            value = limit_bound[j]
            for c in range(n_v):
                value -= limit_matrix[j, c] * v[c]
                state_rows[j, c] = limit_matrix[j, c]
            room[j] = value * dt
        elif above < -HOLD_TOLERANCE:
            needed[k] = above
            for c in range(n_v):
                matrix[k, c] = state_rows[j, c]
            k += 1
            room[j] = math.inf
        else:
            # A slack not below may not be pushed below by δ: ``G_j δ ≤ s_j``.
            room[j] = above
    delta, low, high = columns[0], columns[1], columns[2]
    for c in range(n_v):
        low[c] = min((bounds[0, c] - v[c]) * dt, 0.0)
        high[c] = max((bounds[1, c] - v[c]) * dt, 0.0)
    if not _least_norm_in_limits(
        matrix, needed, k, state_rows, room, held_rows, columns, normal, rest, solved
    ):
        return False
    for c in range(n_v):
        v[c] += delta[c] / dt
    return True


@inline_jit
def _least_norm_in_limits(
    matrix: FloatArray,
    needed: FloatArray,
    k: int,
    inequalities: FloatArray,
    room: FloatArray,
    held_rows: FloatArray,
    columns: FloatArray,
    normal: FloatArray,
    rest: FloatArray,
    solved: FloatArray,
) -> bool:
    """δ as :func:`pyclik.stack.hold._least_norm_in_limits`, into ``columns[0]``.

    ``matrix[:k] δ = needed[:k]``; the rows ``inequalities`` with ``room`` (inf: none) held
    at their bound as they break, appended to ``matrix`` from row k; ``columns`` holds δ,
    its bounds, the free flags (and the hold's last v, untouched) and scratch. Whether it
    was found.

    Each entry of the Gram matrix sums the products of its first row's free nonzero columns
    only (listed in ``columns[5]``), in the order of the columns: a sole's contact row moves
    12 of a humanoid's 38 columns, and the terms it skips are zeros, which leave each sum as
    it is.
    """
    n_v = matrix.shape[1]
    delta, low, high, free = columns[0], columns[1], columns[2], columns[3]
    listed = columns[5]
    for c in range(n_v):
        delta[c] = 0.0
        free[c] = 1.0
    rows = k
    for _ in range(n_v + room.shape[0]):
        count = 0
        for c in range(n_v):
            if free[c] == 1.0:
                count += 1
        if count == 0:
            return False
        for r in range(rows):
            value = needed[r]
            for c in range(n_v):
                if free[c] == 0.0:
                    value -= matrix[r, c] * delta[c]
            rest[r] = value
        for a in range(rows):
            # Listed without a branch: each column written, the count moved past the free
            # nonzero ones.
            count = 0
            for c in range(n_v):
                listed[count] = c
                count += 1 if free[c] == 1.0 and matrix[a, c] != 0.0 else 0
            for b in range(a + 1):
                value = 0.0
                for i in range(count):
                    c = int(listed[i])
                    value += matrix[a, c] * matrix[b, c]
                normal[a, b] = value
        # In place: the factor's entry (a, b) is written after the Gram matrix's is read.
        factor = normal[:rows, :rows]
        if not _cholesky(factor, CORRECTION_DAMPING, factor):
            return False
        _cholesky_solve(factor, rest[:rows], solved[:rows])
        for c in range(n_v):
            if free[c] == 1.0:
                value = 0.0
                for r in range(rows):
                    value += matrix[r, c] * solved[r]
                delta[c] = value
        over = False
        for c in range(n_v):
            if free[c] == 1.0 and (
                delta[c] < low[c] - BOUND_SLACK or delta[c] > high[c] + BOUND_SLACK
            ):
                delta[c] = min(max(delta[c], low[c]), high[c])
                free[c] = 0.0
                over = True
        if over:
            continue
        broken = False
        for j in range(room.shape[0]):
            if held_rows[j] == 1.0:
                continue
            value = 0.0
            for c in range(n_v):
                value += inequalities[j, c] * delta[c]
            if value > room[j] + BOUND_SLACK:
                held_rows[j] = 1.0
                needed[rows] = room[j]
                for c in range(n_v):
                    matrix[rows, c] = inequalities[j, c]
                rows += 1
                broken = True
        if not broken:
            break
    # Inside the box to the last bit: the bound slack is for deciding, not for the command.
    for c in range(n_v):
        delta[c] = min(max(delta[c], low[c]), high[c])
    return True


@inline_jit
def level_residuals(ints: IntArray, views: Any, v: FloatArray, outputs: FloatArray) -> None:
    """Each level's residual of the held v into ``outputs``, as the solve's were.

    ``views``: the step's (:func:`pyclik.stack.kernels.carve_step`).
    """
    levels = ints[Header.LEVELS]
    level_ends = views[0][2]
    jacobian, velocity = views[1][2:4]
    _residuals(jacobian, velocity, level_ends, v, outputs[2 * levels + 2 :], views[2][3])
