"""The compiled step of a stack, in the pieces a dispatch module puts together.

A step is: the forward pass (:func:`begin`), each task's ``fill`` writing its rows of ``J``
and ``e`` (the dispatch module's loop over the task table, :mod:`pyclik.stack.dispatch`),
then :func:`finish_sns`: ``v = feed_forward + K_p e − ρ/dt`` row by row (ρ/dt the
curvature of :func:`curvature_remainder`, 0 without compensation), the rows scaled by
``sqrt(w)``, the box of :func:`pyclik.control.bounds.velocity_box_kernel`, the joint-limit
gradient as θ̇₀ and :func:`pyclik.control.compiled_sns.sns_kernel`, the single-arm step's
kernels. :func:`finish_qp` ends the step with the QP instead: its ``(H, f)`` and box
(:func:`finish_qp_terms`) and the rows ``G v ≤ h`` solved by
:func:`pyclik.control.active_set_qp.qp_kernel`, in the buffers of :func:`carve_qp`.

Every array is a view of the packed buffers (:mod:`pyclik.stack.packing`), of the QP's
buffers or of the step's scratch: the pieces allocate nothing but what ``sns_kernel`` and
the rotation log (:func:`pyclik.control.compiled.so3_log_of_product`) do. A step carves
its views once (:func:`carve_step`) and hands them to each piece.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import Any

import numpy as np

from pyclik._jit import inline_jit
from pyclik.control.active_set_qp import DEFAULT_MAX_ITERATIONS, QpStatus, qp_kernel
from pyclik.control.active_set_qp import workspace_sizes as solver_workspace_sizes
from pyclik.control.bounds import velocity_box_kernel
from pyclik.control.compiled_sns import all_finite, sns_kernel
from pyclik.control.sns import SATURATION_TOLERANCE
from pyclik.geometry.rotation_kernels import so3_log_of_product
from pyclik.robot import tree_kernels
from pyclik.stack.null_space import null_space_sns
from pyclik.stack.packing import SOLVER_SIZE, TABLE_WIDTH, Column, Header, SolverSetting
from pyclik.stack.solvers import MIN_QP_DAMPING
from pyclik.tasks.base import Curvature
from pyclik.tasks.frame import FrameRows
from pyclik.typing import FloatArray, IntArray

_OPTIMAL = int(QpStatus.OPTIMAL)
_TINY = float(np.finfo(np.float64).tiny)
_ORIENTATION_ROWS = int(FrameRows.ORIENTATION)


class QpInt(IntEnum):
    """The header of the QP's integer buffer (:func:`carve_qp`)."""

    ROWS = 0
    """p + m, the rows of ``G``: the constraints' p equalities, then the limits' m rows
    ``G v ≤ h``."""
    WARM_START = 1
    """1: start from the active set of the last solve (after an optimal one), else 0."""
    STATUS = 2
    """Written: the :class:`~pyclik.control.active_set_qp.QpStatus` of the last solve."""
    ITERATIONS = 3
    """Written: the constraints it added and dropped."""
    LAST_OPTIMAL = 4
    """Written: 1 where the last solve was optimal, so its active set can start the next."""
    EQUALITIES = 5
    """p, the first rows of ``G`` that hold with equality: a constrained stack's level 0."""


QP_INT_HEADER = len(QpInt)


def qp_buffer_sizes(n_v: int, m: int) -> tuple[int, int]:
    """Entries of the QP's float and int64 buffers (:func:`carve_qp`) for n_v and m rows."""
    solver_floats, solver_ints = solver_workspace_sizes(n_v, m)
    floats = m * n_v + m + n_v * n_v + 3 * n_v + (n_v + m) + solver_floats
    return int(floats), int(QP_INT_HEADER + (n_v + m) + solver_ints + n_v)


@inline_jit
def carve_qp(n_v: int, qp_floats: FloatArray, qp_ints: IntArray) -> Any:
    """The QP's arrays, views of its two buffers (:func:`qp_buffer_sizes`).

    Returns:
        G (p + m, n_v) and h (p + m,), the constraints' rows (``J_c v = v_c``, p of
        :attr:`QpInt.EQUALITIES`) then the limits'; H (n_v, n_v), f, the box's lower
        and upper bounds (n_v each) of the step; the multipliers and the active set
        (n_v + m each, :func:`~pyclik.control.active_set_qp.qp_kernel`'s); the solver's
        float and int workspaces; the columns scratch of :func:`finish_qp_terms` (n_v).
    """
    m = qp_ints[QpInt.ROWS]
    rows = qp_floats[: m * n_v].reshape((m, n_v))
    offset = m * n_v
    limits = qp_floats[offset : offset + m]
    offset += m
    hessian = qp_floats[offset : offset + n_v * n_v].reshape((n_v, n_v))
    offset += n_v * n_v
    gradient = qp_floats[offset : offset + n_v]
    lower = qp_floats[offset + n_v : offset + 2 * n_v]
    upper = qp_floats[offset + 2 * n_v : offset + 3 * n_v]
    offset += 3 * n_v
    multipliers = qp_floats[offset : offset + n_v + m]
    solver_floats = qp_floats[offset + n_v + m :]
    active = qp_ints[QP_INT_HEADER : QP_INT_HEADER + n_v + m]
    solver_ints = qp_ints[QP_INT_HEADER + n_v + m : qp_ints.shape[0] - n_v]
    columns = qp_ints[qp_ints.shape[0] - n_v :]
    return (
        rows,
        limits,
        hessian,
        gradient,
        lower,
        upper,
        multipliers,
        active,
        solver_floats,
        solver_ints,
        columns,
    )


@inline_jit
def unpack(ints: IntArray, floats: FloatArray) -> Any:
    """Views of the packed buffers: the tree, the table, the row terms and the settings."""
    n = ints[Header.JOINTS]
    m = ints[Header.FRAMES]
    tasks = ints[Header.TASKS]
    levels = ints[Header.LEVELS]
    rows = ints[Header.ROWS]
    start = ints[Header.JOINT_PARENTS]
    parents = ints[start : start + n]
    start = ints[Header.FRAME_JOINTS]
    frame_joints = ints[start : start + m]
    start = ints[Header.LEVEL_ENDS]
    level_ends = ints[start : start + levels]
    start = ints[Header.TABLE]
    table = ints[start : start + tasks * TABLE_WIDTH].reshape((tasks, TABLE_WIDTH))
    task_ints = ints[ints[Header.TASK_INTS] :]
    start = ints[Header.JOINT_PLACEMENTS]
    placements = floats[start : start + 16 * n].reshape((n, 4, 4))
    axes = floats[start + 16 * n : start + 20 * n].reshape((n, 4))
    start = ints[Header.FRAME_PLACEMENTS]
    frame_placements = floats[start : start + 16 * m].reshape((m, 4, 4))
    start = ints[Header.BODIES]
    masses = floats[start : start + n + 1]
    coms = floats[start + n + 1 : start + 4 * (n + 1)].reshape((n + 1, 3))
    start = ints[Header.LIMITS]
    limits = floats[start : start + 4 * n].reshape((4, n))
    start = ints[Header.ROW_TERMS]
    terms = floats[start : start + 3 * rows].reshape((3, rows))
    task_floats = floats[ints[Header.TASK_FLOATS] :]
    start = ints[Header.SOLVER]
    settings = floats[start : start + SOLVER_SIZE]
    start += SOLVER_SIZE
    normalisation = floats[start : start + 2 * n].reshape((2, n))
    return (
        parents,
        frame_joints,
        level_ends,
        table,
        task_ints,
        placements,
        axes,
        frame_placements,
        masses,
        coms,
        limits,
        terms,
        task_floats,
        settings,
        normalisation,
    )


@inline_jit
def carve_work(ints: IntArray, work: FloatArray) -> Any:
    """The step's scratch arrays, views of ``work`` (:func:`pyclik.stack.packing.work_size`).

    Returns:
        Joint poses (n + 1, 4, 4), frame poses (m_f, 4, 4), J (M, n_v), v (M,), e (M,), a
        scratch Jacobian (6, n_v), a scratch pose (4, 4), the box's lower and upper bounds
        and θ̇₀ (n_v each), the limits' rows ``limit_matrix`` G (m, n_v) and
        ``limit_bound`` h (m,) (which the dispatch module's fill step writes right after
        the tasks' rows), SNS's rounds (:func:`finish_sns`): J and v each after a block of
        m rows for the held rows of G, (m + M, n_v) and (m + M,), a flag per row of G (1
        where held), their norms (m each), a round's level scales and λ² (L + 2 each); and
        the scratch of :func:`~pyclik.stack.null_space.null_space_sns` (up to the
        curvature's scratch, :func:`carve_curvature`).
    """
    n = ints[Header.JOINTS]
    m_f = ints[Header.FRAMES]
    n_v = ints[Header.VELOCITIES]
    rows = ints[Header.ROWS]
    m = ints[Header.LIMIT_ROWS]
    levels = ints[Header.LEVELS]
    joint_poses = work[: 16 * (n + 1)].reshape((n + 1, 4, 4))
    offset = 16 * (n + 1)
    frame_poses = work[offset : offset + 16 * m_f].reshape((m_f, 4, 4))
    offset += 16 * m_f
    held_jacobian = work[offset : offset + (m + rows) * n_v].reshape((m + rows, n_v))
    jacobian = held_jacobian[m:]
    offset += (m + rows) * n_v
    held_velocity = work[offset : offset + m + rows]
    velocity = held_velocity[m:]
    offset += m + rows
    error = work[offset : offset + rows]
    offset += rows
    scratch = work[offset : offset + 6 * n_v].reshape((6, n_v))
    offset += 6 * n_v
    pose = work[offset : offset + 16].reshape((4, 4))
    offset += 16
    bounds = work[offset : offset + 3 * n_v].reshape((3, n_v))
    offset += 3 * n_v
    limit_matrix = work[offset : offset + m * n_v].reshape((m, n_v))
    offset += m * n_v
    limit_bound = work[offset : offset + m]
    offset += m
    held = work[offset : offset + m]
    norms = work[offset + m : offset + 2 * m]
    offset += 2 * m
    round_scales = work[offset : offset + levels + 2]
    round_damping = work[offset + levels + 2 : offset + 2 * levels + 4]
    offset += 2 * levels + 4
    solver = work[offset : ints[Header.CURVATURE_WORK]]
    rounds = (held_jacobian, held_velocity, held, norms, round_scales, round_damping)
    return (
        joint_poses,
        frame_poses,
        jacobian,
        velocity,
        error,
        scratch,
        pose,
        bounds,
        limit_matrix,
        limit_bound,
        rounds,
        solver,
    )


@inline_jit
def limit_parts(ints: IntArray, floats: FloatArray, views: Any) -> Any:
    """The limit table, the row limits' integers and floats, and ``G`` and ``h`` to fill.

    ``views``: :func:`carve_step`'s.
    """
    count = ints[Header.ROW_LIMITS]
    start = ints[Header.LIMIT_TABLE]
    table = ints[start : start + count * TABLE_WIDTH].reshape((count, TABLE_WIDTH))
    limit_ints = ints[ints[Header.LIMIT_INTS] :]
    limit_floats = floats[ints[Header.LIMIT_FLOATS] :]
    limit_matrix, limit_bound = views[1][8:10]
    return table, limit_ints, limit_floats, limit_matrix, limit_bound


@inline_jit
def begin(ints: IntArray, views: Any, q: FloatArray) -> Any:
    """The forward pass at ``q``; returns what the fills read and write.

    The pass computes the frames the tasks and limits read
    (:func:`pyclik.stack.packing.pass_frames`), from the joint poses of the last moved pass
    where that was at ``q`` (:func:`_moved_pass_at`); ``views``: :func:`carve_step`'s.

    Returns:
        The kinematics tuple every ``fill`` takes (:data:`pyclik.tasks.base.KINEMATICS_FIELDS`),
        the task table, the tasks' integers and floats, and the stacked J and e to fill.
    """
    floating = ints[Header.FLOATING] == 1
    (
        parents,
        frame_joints,
        _,
        table,
        task_ints,
        placements,
        axes,
        frame_placements,
        masses,
        coms,
        _,
        _,
        task_floats,
        _,
        _,
    ) = views[0]
    joint_poses, frame_poses, jacobian, _, error, scratch, pose = views[1][:7]
    start = ints[Header.PASS_FRAMES]
    frames = ints[start : start + ints[Header.PASS_FRAME_COUNT]]
    moved, moved_joints = views[2][0], views[2][1]
    if _moved_pass_at(q, moved, moved_joints):
        # The last step's hold ended its passes at this q (the plant followed its v): the
        # joint poses are that pass's, to the bit, for a copy of 16 (n + 1) floats.
        for j in range(joint_poses.shape[0]):
            for a in range(4):
                for b in range(4):
                    joint_poses[j, a, b] = moved_joints[j, a, b]
        for f in frames:
            tree_kernels.frame_pose(f, frame_joints, frame_placements, joint_poses, frame_poses[f])
    else:
        tree_kernels.forward_pass_of(
            q,
            floating,
            parents,
            placements,
            axes,
            frame_joints,
            frame_placements,
            frames,
            joint_poses,
            frame_poses,
        )
    kinematics = (
        q,
        floating,
        parents,
        axes,
        frame_joints,
        masses,
        coms,
        joint_poses,
        frame_poses,
        scratch,
        pose,
    )
    return kinematics, table, task_ints, task_floats, jacobian, error


@inline_jit
def _moved_pass_at(q: FloatArray, moved: FloatArray, moved_joints: FloatArray) -> bool:
    """Whether the last moved pass (:func:`carve_curvature`'s q and joint poses) was at ``q``.

    The hold and the curvature compensation write the moved q and then its joint poses
    (:func:`~pyclik.robot.tree_kernels.joint_pass`), which set the root pose's last entry to
    1: 0 there is the zeroed scratch of a stack that has made no such pass yet.
    """
    if moved_joints[moved_joints.shape[0] - 1, 3, 3] != 1.0:
        return False
    # A loop, not all(): numba compiles generator expressions poorly.
    for c in range(q.shape[0]):  # noqa: SIM110
        if moved[c] != q[c]:
            return False
    return True


@inline_jit
def task_rows(
    t: int,
    table: IntArray,
    task_ints: IntArray,
    task_floats: FloatArray,
    jacobian: FloatArray,
    error: FloatArray,
) -> Any:
    """Task ``t``'s kind, its integers and floats, and its rows of J and e."""
    first = table[t, Column.FIRST_ROW]
    last = first + table[t, Column.ROWS]
    start = table[t, Column.INT_OFFSET]
    numbers = task_ints[start : start + table[t, Column.INT_COUNT]]
    start = table[t, Column.FLOAT_OFFSET]
    values = task_floats[start : start + table[t, Column.FLOAT_COUNT]]
    return table[t, Column.KIND], numbers, values, jacobian[first:last], error[first:last]


@inline_jit
def carve_curvature(ints: IntArray, work: FloatArray, n_q: int) -> Any:
    """The curvature compensation's scratch, views of ``work`` (:func:`curvature_remainder`).

    It starts at :attr:`~pyclik.stack.packing.Header.CURVATURE_WORK` and is
    :func:`pyclik.stack.packing.curvature_work_size` long.

    Returns:
        The moved configuration (n_q,), its joint poses (n + 1, 4, 4) and frame poses
        (m, 4, 4), ρ/dt of every row (M,), two scratch poses (4, 4), a displacement (6,).
    """
    n = ints[Header.JOINTS]
    m = ints[Header.FRAMES]
    rows = ints[Header.ROWS]
    offset = ints[Header.CURVATURE_WORK]
    moved = work[offset : offset + n_q]
    offset += n_q
    joint_poses = work[offset : offset + 16 * (n + 1)].reshape((n + 1, 4, 4))
    offset += 16 * (n + 1)
    frame_poses = work[offset : offset + 16 * m].reshape((m, 4, 4))
    offset += 16 * m
    remainder = work[offset : offset + rows]
    offset += rows
    before = work[offset : offset + 16].reshape((4, 4))
    after = work[offset + 16 : offset + 32].reshape((4, 4))
    displacement = work[offset + 32 : offset + 38]
    return moved, joint_poses, frame_poses, remainder, before, after, displacement


@inline_jit
def carve_step(ints: IntArray, floats: FloatArray, work: FloatArray, n_q: int) -> Any:
    """A step's views, carved once: :func:`unpack`'s, :func:`carve_work`'s and the curvature's.

    The last are :func:`carve_curvature`'s. Each piece of the step takes them from here:
    one carve of a humanoid's buffers costs about a quarter of a µs (each view's reference
    count, each reshape's check), and pieces that carved their own paid it some fifteen
    times a step.
    """
    return unpack(ints, floats), carve_work(ints, work), carve_curvature(ints, work, n_q)


@inline_jit
def integrate(
    q: FloatArray, v: FloatArray, dt: float, floating: bool, out: FloatArray, frame: FloatArray
) -> None:
    """``q ⊕ v dt`` into ``out``, as :meth:`pyclik.robot.tree.KinematicTree.integrate`.

    Joints add ``v dt``; a floating base follows the body twist ``v[:6] dt`` on SE(3)
    (``T ← T exp(ξ)``, the quaternion renormalised), ``frame`` (4, 4) its scratch.
    """
    offset_q = tree_kernels.BASE_CONFIGURATION if floating else 0
    offset_v = tree_kernels.BASE_VELOCITY if floating else 0
    for j in range(q.shape[0] - offset_q):
        out[offset_q + j] = q[offset_q + j] + v[offset_v + j] * dt
    if not floating:
        return
    nx, ny, nz = v[0] * dt, v[1] * dt, v[2] * dt
    wx, wy, wz = v[3] * dt, v[4] * dt, v[5] * dt
    theta = math.sqrt(wx * wx + wy * wy + wz * wz)
    if theta < 1e-4:
        a, b = 0.5 - theta * theta / 24.0, 1.0 / 6.0 - theta * theta / 120.0
    else:
        a = (1.0 - math.cos(theta)) / (theta * theta)
        b = (theta - math.sin(theta)) / (theta * theta * theta)
    # V ν = ν + a ω × ν + b ω × (ω × ν) (Lynch & Park, eq. 3.88).
    cx, cy, cz = wy * nz - wz * ny, wz * nx - wx * nz, wx * ny - wy * nx
    ccx, ccy, ccz = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
    sx, sy, sz = nx + a * cx + b * ccx, ny + a * cy + b * ccy, nz + a * cz + b * ccz
    tree_kernels.base_pose(q, frame)
    for r in range(3):
        out[r] = q[r] + frame[r, 0] * sx + frame[r, 1] * sy + frame[r, 2] * sz
    half = 0.5 * theta
    scale = math.sin(half) / theta if theta > 0.0 else 0.5
    dx, dy, dz, dw = wx * scale, wy * scale, wz * scale, math.cos(half)
    x, y, z, w = q[3], q[4], q[5], q[6]
    qx = w * dx + x * dw + y * dz - z * dy
    qy = w * dy - x * dz + y * dw + z * dx
    qz = w * dz + x * dy - y * dx + z * dw
    qw = w * dw - x * dx - y * dy - z * dz
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    out[3], out[4], out[5], out[6] = qx / norm, qy / norm, qz / norm, qw / norm


@inline_jit
def _pose_displacement(before: FloatArray, after: FloatArray, out: FloatArray) -> None:
    """``[p' − p; log(R' Rᵀ)]`` into ``out`` (6,).

    :func:`~pyclik.tasks.frame.pose_error` of ``after`` from ``before``.
    """
    for a in range(3):
        out[a] = after[a, 3] - before[a, 3]
    so3_log_of_product(after[:3, :3], before[:3, :3], out[3:])


@inline_jit
def task_displacement(
    kind: int,
    numbers: IntArray,
    floating: bool,
    frame_joints: IntArray,
    frame_placements: FloatArray,
    masses: FloatArray,
    coms: FloatArray,
    joint_poses: FloatArray,
    frame_poses: FloatArray,
    moved_joints: FloatArray,
    moved_frames: FloatArray,
    before: FloatArray,
    after: FloatArray,
    displacement: FloatArray,
) -> int:
    """A task's :meth:`~pyclik.tasks.base.Task.displacement` between two passes, by its kind.

    From the pass of ``joint_poses`` and ``frame_poses`` to the moved one, whose joints are
    ``moved_joints``; the task's frames of ``moved_frames`` are written first. Into
    ``displacement`` (6,); returns the first of its entries the task's rows take (3 for
    the orientation rows alone, else 0). ``before`` and ``after`` (4, 4) are scratch.
    """
    if kind == Curvature.COM:
        tree_kernels.center_of_mass(floating, masses, coms, joint_poses, displacement[:3])
        tree_kernels.center_of_mass(floating, masses, coms, moved_joints, displacement[3:])
        for a in range(3):
            displacement[a] = displacement[3 + a] - displacement[a]
        return 0
    # The frames the kind reads: the first integer, and the second of a relative one.
    for f in range(2 if kind == Curvature.RELATIVE_FRAME else 1):
        tree_kernels.frame_pose(
            numbers[f], frame_joints, frame_placements, moved_joints, moved_frames[numbers[f]]
        )
    mode = numbers[1] if kind == Curvature.FRAME else numbers[2]
    if kind == Curvature.FRAME:
        for r in range(4):
            for c in range(4):
                before[r, c] = frame_poses[numbers[0], r, c]
                after[r, c] = moved_frames[numbers[0], r, c]
    else:
        tree_kernels.relative_pose(numbers[0], numbers[1], frame_poses, before)
        tree_kernels.relative_pose(numbers[0], numbers[1], moved_frames, after)
    _pose_displacement(before, after, displacement)
    # The rows the mode takes, as copy_pose_rows: the orientation alone starts at 3.
    return 3 if mode == _ORIENTATION_ROWS else 0


@inline_jit
def curvature_remainder(
    ints: IntArray,
    views: Any,
    q: FloatArray,
    previous_velocity: FloatArray,
    dt: float,
) -> Any:
    """``ρ(q, v_prev dt)/dt`` of every row, as :meth:`pyclik.stack.Stack.curvature_remainder`.

    For each task of a :class:`~pyclik.tasks.base.Curvature` kind, its displacement from
    the step's forward pass to a second one at ``q ⊕ v_prev dt``, divided by ``dt``, less
    its rows of ``J v_prev`` (J as the fills left it, before the weights); 0 on the other
    rows, and no second pass where no task has a kind. The second pass moves the joints
    and only the frames of those tasks (a humanoid's four of sixty). Called once the tasks
    have filled J, with :func:`carve_step`'s ``views``; returns the view of the scratch it
    wrote.
    """
    floating = ints[Header.FLOATING] == 1
    (
        parents,
        frame_joints,
        _,
        table,
        task_ints,
        placements,
        axes,
        frame_placements,
        masses,
        coms,
        _,
        _,
        _,
        _,
        _,
    ) = views[0]
    joint_poses, frame_poses, jacobian = views[1][:3]
    moved, moved_joints, moved_frames, remainder, before, after, displacement = views[2]
    remainder[:] = 0.0
    compensated = False
    for t in range(table.shape[0]):
        compensated = compensated or table[t, Column.CURVATURE] != Curvature.NONE
    if not compensated:
        return remainder
    integrate(q, previous_velocity, dt, floating, moved, after)
    tree_kernels.joint_pass(moved, floating, parents, placements, axes, moved_joints)
    for t in range(table.shape[0]):
        kind = table[t, Column.CURVATURE]
        if kind == Curvature.NONE:
            continue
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
        row = table[t, Column.FIRST_ROW]
        rows = table[t, Column.ROWS]
        for i in range(rows):
            remainder[row + i] = displacement[first + i] / dt
        less_rows_times(jacobian[row : row + rows], previous_velocity, remainder[row : row + rows])
    return remainder


@inline_jit
def less_rows_times(matrix: FloatArray, vector: FloatArray, out: FloatArray) -> None:
    """``out −= matrix @ vector``, each row's terms subtracted in the order of the columns.

    Four rows at a time: four independent sums, where one dot product after another waits
    on each subtraction in turn (without fastmath a sum is one add per latency); each
    row's numbers are those of its own loop.
    """
    rows, n = matrix.shape
    blocked = rows // 4 * 4
    for j in range(0, blocked, 4):
        first, second, third, fourth = out[j], out[j + 1], out[j + 2], out[j + 3]
        for i in range(n):
            value = vector[i]
            first -= matrix[j, i] * value
            second -= matrix[j + 1, i] * value
            third -= matrix[j + 2, i] * value
            fourth -= matrix[j + 3, i] * value
        out[j], out[j + 1], out[j + 2], out[j + 3] = first, second, third, fourth
    for j in range(blocked, rows):
        total = out[j]
        for i in range(n):
            total -= matrix[j, i] * vector[i]
        out[j] = total


@inline_jit
def _task_velocity(
    ints: IntArray,
    views: Any,
    q: FloatArray,
    previous_velocity: FloatArray,
    box_position: FloatArray,
    dt: float,
    outputs: FloatArray,
    within_levels: bool,
) -> Any:
    """``v = feed_forward + K_p e`` with the rows scaled by sqrt(w), the box and θ̇₀.

    With ``within_levels`` (SNS) each w is taken relative to the heaviest of its level, as
    :meth:`pyclik.stack.stack.StackedRows.weighed_within_levels`; else (the QP) as given.
    Writes the errors into ``outputs`` and returns what the solvers read: the weighted J
    and v, the level ends, the box's lower and upper bounds, θ̇₀ and the settings.
    ``box_position``: the joint positions (n,) the box is taken at, or a configuration
    whose last n entries they are (q itself, which spares a caller the slice).
    """
    n = ints[Header.JOINTS]
    n_v = ints[Header.VELOCITIES]
    levels = ints[Header.LEVELS]
    _, _, level_ends, _, _, _, _, _, _, _, limits, terms, _, settings, normalisation = views[0]
    _, _, jacobian, velocity, error, _, _, bounds = views[1][:8]
    remainder = curvature_remainder(ints, views, q, previous_velocity, dt)
    errors_at = 3 * levels + 2
    first = 0
    for k in range(levels):
        heaviest = 1.0
        if within_levels:
            heaviest = 0.0
            for i in range(first, level_ends[k]):
                heaviest = max(heaviest, terms[2, i])
        for i in range(first, level_ends[k]):
            outputs[errors_at + i] = error[i]
            root = math.sqrt(terms[2, i] / heaviest)
            velocity[i] = root * (terms[1, i] + terms[0, i] * error[i] - remainder[i])
            if root != 1.0:  # a row at its level's heaviest weight stays as it is
                for c in range(n_v):
                    jacobian[i, c] = root * jacobian[i, c]
        first = level_ends[k]
    offset = n_v - n
    lower, upper, secondary = bounds[0], bounds[1], bounds[2]
    for c in range(n_v):
        lower[c] = -math.inf
        upper[c] = math.inf
        secondary[c] = 0.0
    if ints[Header.HAS_BOX] == 1:
        velocity_box_kernel(
            # The joints: the last n entries, of the positions themselves or of a q.
            box_position[box_position.shape[0] - n :],
            limits[0],
            limits[1],
            limits[2],
            limits[3],
            previous_velocity[offset:],
            dt,
            lower[offset:],
            upper[offset:],
        )
    if ints[Header.HAS_SECONDARY] == 1:
        # Joint-limit avoidance, minimised: θ̇₀ = −β ∂W/∂θ (eq. 10–11).
        beta = settings[SolverSetting.JOINT_LIMIT_GAIN]
        first_joint = q.shape[0] - n
        for j in range(n):
            scaled = (q[first_joint + j] - normalisation[0, j]) * normalisation[1, j]
            secondary[offset + j] = -beta * (2.0 * scaled * normalisation[1, j])
    return jacobian, velocity, level_ends, lower, upper, secondary, settings


@inline_jit
def _residuals(
    jacobian: FloatArray,
    velocity: FloatArray,
    level_ends: IntArray,
    joint_velocity: FloatArray,
    residuals: FloatArray,
    scratch: FloatArray,
) -> None:
    """``‖J_k v − v_k‖`` of each level (rows already weighted) into ``residuals``.

    Every row's ``v_i − J_i v`` into ``scratch`` (M,) first, by :func:`less_rows_times`:
    the curvature's remainder (:func:`carve_curvature`), which the weighting has used.
    """
    rows = level_ends[level_ends.shape[0] - 1] if level_ends.shape[0] > 0 else 0
    for i in range(rows):
        scratch[i] = velocity[i]
    less_rows_times(jacobian[:rows], joint_velocity, scratch[:rows])
    first = 0
    for k in range(level_ends.shape[0]):
        total = 0.0
        for i in range(first, level_ends[k]):
            total += scratch[i] * scratch[i]
        residuals[k] = math.sqrt(total)
        first = level_ends[k]


@inline_jit
def _solve_round(
    jacobian: FloatArray,
    velocity: FloatArray,
    level_ends: IntArray,
    lower: FloatArray,
    upper: FloatArray,
    secondary: FloatArray,
    has_secondary: bool,
    threshold: float,
    max_damping_sq: float,
    hard_levels: int,
    joint_velocity: FloatArray,
    scales: FloatArray,
    saturated_by: IntArray,
    damping: FloatArray,
    scratch: FloatArray,
) -> None:
    """SNS on the levels of one round: the fast route where its decisions are certain.

    :func:`~pyclik.stack.null_space.null_space_sns`, else
    :func:`~pyclik.control.compiled_sns.sns_kernel`; the arguments are theirs
    (``hard_levels``: 1 where the round's first level holds equalities, else 0).
    """
    if not null_space_sns(
        jacobian,
        velocity,
        level_ends,
        lower,
        upper,
        secondary,
        has_secondary,
        threshold,
        max_damping_sq,
        hard_levels,
        joint_velocity,
        scales,
        saturated_by,
        damping,
        scratch,
    ):
        sns_kernel(
            jacobian,
            velocity,
            level_ends,
            lower,
            upper,
            secondary,
            has_secondary,
            threshold,
            max_damping_sq,
            hard_levels,
            joint_velocity,
            scales,
            saturated_by,
            damping,
        )


@inline_jit
def _most_broken_row(
    matrix: FloatArray,
    bound: FloatArray,
    held: FloatArray,
    norms: FloatArray,
    joint_velocity: FloatArray,
) -> tuple[int, float]:
    """The row of ``G v ≤ h`` not held that v breaks most, by ``(G_i v − h_i)/‖G_i‖``.

    Returns:
        Its index and that amount; −1 and −inf where every row is held.
    """
    worst = -1
    worst_value = -math.inf
    for i in range(bound.shape[0]):
        if held[i] != 0.0:
            continue
        value = -bound[i]
        for c in range(joint_velocity.shape[0]):
            value += matrix[i, c] * joint_velocity[c]
        value /= norms[i]
        if worst < 0 or value > worst_value:
            worst, worst_value = i, value
    return worst, worst_value


@inline_jit
def finish_sns(
    ints: IntArray,
    views: Any,
    q: FloatArray,
    previous_velocity: FloatArray,
    box_position: FloatArray,
    dt: float,
    joint_velocity: FloatArray,
    outputs: FloatArray,
    saturated_by: IntArray,
) -> bool:
    """The rest of an SNS step once the tasks have filled J and e; whether v is finite.

    Each round is SNS on the levels (:func:`_solve_round`); a row of the limits' ``G v ≤
    h`` its v breaks (beyond :data:`~pyclik.control.sns.SATURATION_TOLERANCE`, normalised
    by ‖G_i‖) is held as an equality of level 0, the most broken first, and the levels
    solved again, until none is broken or n_v rows are held, as
    :func:`pyclik.stack.solvers.solve_sns`. The held rows go into the block of m rows in
    front of J and v (:func:`carve_work`), so that a round with h held rows solves the
    view that starts h rows before the task rows, no copy of J: with constraints the
    held rows and level 0 are one level, without they are a level of their own, whose
    scale and λ² are left out of ``outputs`` (the round's levels are a row of
    :attr:`~pyclik.stack.packing.Header.HELD_ENDS`). ``views``: :func:`carve_step`'s.
    """
    levels = ints[Header.LEVELS]
    n_v = ints[Header.VELOCITIES]
    m = ints[Header.LIMIT_ROWS]
    constrained = ints[Header.CONSTRAINED] == 1
    jacobian, velocity, level_ends, lower, upper, secondary, settings = _task_velocity(
        ints, views, q, previous_velocity, box_position, dt, outputs, True
    )
    carved = views[1]
    matrix, bound, rounds, scratch = carved[8], carved[9], carved[10], carved[11]
    held_jacobian, held_velocity, held, norms, round_scales, round_damping = rounds
    start = ints[Header.HELD_ENDS]
    held_ends = ints[start : start + (m + 1) * (levels + 1)].reshape((m + 1, levels + 1))
    has_secondary = ints[Header.HAS_SECONDARY] == 1
    threshold = settings[SolverSetting.THRESHOLD]
    max_damping_sq = settings[SolverSetting.DAMPING_SQ]
    scales = outputs[: levels + 1]
    damping = outputs[levels + 1 : 2 * levels + 2]
    for i in range(m):
        held[i] = 0.0
        size = 0.0
        for c in range(n_v):
            size += matrix[i, c] * matrix[i, c]
        norms[i] = max(math.sqrt(size), _TINY)
    count = 0
    front = False
    while True:
        front = count > 0 and not constrained
        _solve_round(
            held_jacobian[m - count :],
            held_velocity[m - count :],
            held_ends[count] if front else held_ends[count, 1:],
            lower,
            upper,
            secondary,
            has_secondary,
            threshold,
            max_damping_sq,
            # The first level is hard: the constraints and the held rows, or the held rows'.
            1 if constrained or front else 0,
            joint_velocity,
            round_scales if front else scales,
            saturated_by,
            round_damping if front else damping,
            scratch,
        )
        worst, broken = _most_broken_row(matrix, bound, held, norms, joint_velocity)
        if worst < 0 or broken <= SATURATION_TOLERANCE or count == n_v:
            break
        held[worst] = 1.0
        count += 1
        row = m - count
        for c in range(n_v):
            held_jacobian[row, c] = matrix[worst, c]
        held_velocity[row] = bound[worst]
    if front:
        for k in range(levels + 1):
            scales[k] = round_scales[k + 1]
            damping[k] = round_damping[k + 1]
        for c in range(n_v):
            # The levels as the outputs number them, the held rows' own counted as 0.
            if saturated_by[c] > 0:
                saturated_by[c] -= 1
    _residuals(
        jacobian, velocity, level_ends, joint_velocity, outputs[2 * levels + 2 :], views[2][3]
    )
    return all_finite(joint_velocity)


@inline_jit
def finish_qp_terms(
    ints: IntArray,
    views: Any,
    q: FloatArray,
    previous_velocity: FloatArray,
    box_position: FloatArray,
    dt: float,
    hessian: FloatArray,
    gradient: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    outputs: FloatArray,
    columns: IntArray,
    symmetric: bool,
) -> None:
    """The QP of the step once the tasks have filled J and e: ``H``, ``f`` and the box.

    ``H = 2 (Jᵀ W J + δ I)`` and ``f = −2 Jᵀ W v`` (:func:`pyclik.control.qp.weighted_qp_matrices`,
    δ at least :data:`~pyclik.stack.solvers.MIN_QP_DAMPING`) over the rows of the task
    levels (a constrained stack's level 0 is its equalities, not a cost), the box into
    ``lower`` and ``upper``: what a QP kernel ``(H, f, lower, upper, G, h)`` takes.

    ``Jᵀ W J`` adds each row's products of its nonzero entries only (listed in ``columns``,
    (n_v,) scratch), in the order of the rows: a hand's row moves about 15 of a humanoid's
    38 columns, a posture's one, and the sums are the dense ones to the last bit (a zero
    product adds nothing). Only H's lower triangle is written unless ``symmetric`` (the QP
    kernel reads no more; another solver takes the whole matrix). ``views``:
    :func:`carve_step`'s.
    """
    n_v = ints[Header.VELOCITIES]
    rows = ints[Header.ROWS]
    jacobian, velocity, level_ends, box_lower, box_upper, _, settings = _task_velocity(
        ints, views, q, previous_velocity, box_position, dt, outputs, False
    )
    first = level_ends[0] if ints[Header.CONSTRAINED] == 1 else 0
    damping = max(settings[SolverSetting.DAMPING_SQ], MIN_QP_DAMPING)
    for a in range(n_v):
        lower[a] = box_lower[a]
        upper[a] = box_upper[a]
        gradient[a] = 0.0
        for b in range(a + 1):
            hessian[a, b] = 0.0
    for i in range(first, rows):
        # Jᵀ v row by row (along memory), each column's sum in the order of the rows.
        for a in range(n_v):
            gradient[a] += jacobian[i, a] * velocity[i]
        # Listed without a branch: each column written, the count moved past the nonzero
        # ones (a hand's row alternates zeros and nonzeros in a pattern no branch predicts).
        count = 0
        for a in range(n_v):
            columns[count] = a
            count += jacobian[i, a] != 0.0
        for p in range(count):
            a = columns[p]
            along = jacobian[i, a]
            for r in range(p + 1):
                b = columns[r]
                hessian[a, b] += along * jacobian[i, b]
    for a in range(n_v):
        gradient[a] = -2.0 * gradient[a]
        for b in range(a + 1):
            value = 2.0 * hessian[a, b] + (2.0 * damping if a == b else 0.0)
            hessian[a, b] = value
            if symmetric:
                hessian[b, a] = value


@inline_jit
def finish_qp(
    ints: IntArray,
    views: Any,
    q: FloatArray,
    previous_velocity: FloatArray,
    box_position: FloatArray,
    dt: float,
    joint_velocity: FloatArray,
    outputs: FloatArray,
    saturated_by: IntArray,
    qp_floats: FloatArray,
    qp_ints: IntArray,
) -> bool:
    """The rest of a QP step once the tasks have filled J and e; whether it was optimal.

    ``(H, f)`` and the box (:func:`finish_qp_terms`), then
    :func:`~pyclik.control.active_set_qp.qp_kernel` with the rows of the QP's buffers
    (:func:`carve_qp`): a constrained stack's level 0 as equalities ``J_c v = v_c`` (its
    weighted rows, the curvature's remainder subtracted as from every row), then the row
    limits' ``G v ≤ h`` from the step's fill; from the last solve's active set where
    :attr:`QpInt.WARM_START` asks it and that solve was optimal. ``saturated_by`` gets 0 for
    a column at a bound of the box, −1 for the others. ``views``: :func:`carve_step`'s.
    """
    n_v = ints[Header.VELOCITIES]
    levels = ints[Header.LEVELS]
    (
        rows,
        limits,
        hessian,
        gradient,
        lower,
        upper,
        multipliers,
        active,
        solver_floats,
        solver_ints,
        columns,
    ) = carve_qp(n_v, qp_floats, qp_ints)
    finish_qp_terms(
        ints,
        views,
        q,
        previous_velocity,
        box_position,
        dt,
        hessian,
        gradient,
        lower,
        upper,
        outputs,
        columns,
        False,
    )
    equalities = qp_ints[QpInt.EQUALITIES]
    _, _, jacobian, velocity, _, _, _, _, limit_matrix, limit_bound = views[1][:10]
    for i in range(equalities):
        limits[i] = velocity[i]
        for c in range(n_v):
            rows[i, c] = jacobian[i, c]
    for i in range(limit_bound.shape[0]):
        limits[equalities + i] = limit_bound[i]
        for c in range(n_v):
            rows[equalities + i, c] = limit_matrix[i, c]
    warm = qp_ints[QpInt.WARM_START] == 1 and qp_ints[QpInt.LAST_OPTIMAL] == 1
    status, iterations = qp_kernel(
        hessian,
        gradient,
        lower,
        upper,
        rows,
        limits,
        equalities,
        warm,
        # int(): a constant would be typed Literal[int] and compile qp_kernel once more.
        int(DEFAULT_MAX_ITERATIONS),
        joint_velocity,
        multipliers,
        active,
        solver_floats,
        solver_ints,
    )
    qp_ints[QpInt.STATUS] = status
    qp_ints[QpInt.ITERATIONS] = iterations
    qp_ints[QpInt.LAST_OPTIMAL] = 1 if status == _OPTIMAL else 0
    level_ends = views[0][2]
    _residuals(
        jacobian, velocity, level_ends, joint_velocity, outputs[2 * levels + 2 :], views[2][3]
    )
    for c in range(n_v):
        at_bound = (
            abs(joint_velocity[c] - lower[c]) <= SATURATION_TOLERANCE
            or abs(joint_velocity[c] - upper[c]) <= SATURATION_TOLERANCE
        )
        saturated_by[c] = 0 if at_bound else -1
    return status == _OPTIMAL and all_finite(joint_velocity)
