"""Stack.pack(): a stack's objects turned into flat arrays once, for the compiled step.

Two buffers hold everything a step reads (one argument each, where a dozen would cost
about 60 ns apiece to pass from Python):

- ``ints`` (int64): a header (:class:`Header`) of sizes and offsets, the tree's joint
  parents and frame joints, the level ends, the **task table** (one row per task,
  :class:`Column`: kind, level, first row, rows, and where its own integers and floats are)
  and the tasks' integers (frame and joint indices, modes); then the **limit table** of the
  limits that give rows ``G v ≤ h`` (the same columns: kind, first row of G, rows, where its
  integers and floats are) and their integers;
- ``floats`` (float64): the tree's placements, axes, inertials and limits, the **row
  terms** (each row's gain K_p, feed-forward and weight), the tasks' floats (targets), the
  solver's settings and the secondary objective's, then the row limits' floats.

A task's target changes without repacking: :meth:`PackedStack.refresh` writes every task's
floats and feed-forward, and every row limit's floats, into their places again (Python per
task, once per change of targets, never inside the step).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
import numpy.typing as npt

from pyclik.control.objectives import JointLimitAvoidance
from pyclik.errors import InvalidInputError
from pyclik.limits.base import Limit
from pyclik.limits.box import JointBox
from pyclik.stack import null_space
from pyclik.stack.stack import Stack
from pyclik.tasks.base import Task
from pyclik.typing import FloatArray, IntArray


class Header(IntEnum):
    """The header of ``ints``: sizes, then offsets into ``ints`` and ``floats``."""

    JOINTS = 0
    FRAMES = 1
    FLOATING = 2
    VELOCITIES = 3
    TASKS = 4
    LEVELS = 5
    ROWS = 6
    HAS_BOX = 7
    HAS_SECONDARY = 8
    JOINT_PARENTS = 9
    """Offset in ``ints`` of the joint parents (n)."""
    FRAME_JOINTS = 10
    """Offset in ``ints`` of the frame joints (m)."""
    LEVEL_ENDS = 11
    """Offset in ``ints`` of the row after each level (L)."""
    TABLE = 12
    """Offset in ``ints`` of the task table (T × :data:`TABLE_WIDTH`)."""
    TASK_INTS = 13
    """Offset in ``ints`` of the tasks' integers."""
    JOINT_PLACEMENTS = 14
    """Offset in ``floats`` of the joint placements (16 n), then the kernel axes (4 n)."""
    FRAME_PLACEMENTS = 15
    """Offset in ``floats`` of the frame placements (16 m)."""
    BODIES = 16
    """Offset in ``floats`` of the body masses (n + 1), then their centres (3 (n + 1))."""
    LIMITS = 17
    """Offset in ``floats`` of q_min, q_max, v_max, a_max (n each)."""
    ROW_TERMS = 18
    """Offset in ``floats`` of the gains, feed-forwards and weights (M each)."""
    TASK_FLOATS = 19
    """Offset in ``floats`` of the tasks' floats."""
    SOLVER = 20
    """Offset in ``floats`` of :class:`SolverSetting`, then θ_mean and 1/(θ_max − θ_min)
    (n each)."""
    CURVATURE_WORK = 21
    """Offset in ``work`` of the curvature compensation's scratch
    (:func:`pyclik.stack.kernels.carve_curvature`)."""
    LIMIT_ROWS = 22
    """m, the rows ``G v ≤ h`` of the limits (:func:`limit_rows`)."""
    CONSTRAINED = 23
    """1 where level 0 holds the stack's constraints, else 0."""
    HELD_ENDS = 24
    """Offset in ``ints`` of the level ends of each SNS round, (m + 1) × (L + 1): row h,
    for h rows of ``G`` held as equalities in front of the task rows, is
    ``[h, h + e_0, …, h + e_{L−1}]`` (:func:`pyclik.stack.kernels.finish_sns`)."""
    ROW_LIMITS = 25
    """The limits that give rows ``G v ≤ h`` (the rows of the limit table)."""
    LIMIT_TABLE = 26
    """Offset in ``ints`` of the limit table (:attr:`ROW_LIMITS` × :data:`TABLE_WIDTH`)."""
    LIMIT_INTS = 27
    """Offset in ``ints`` of the row limits' integers."""
    LIMIT_FLOATS = 28
    """Offset in ``floats`` of the row limits' floats."""
    HOLDS = 29
    """1 where the step holds its constraints and state limits at the period's end
    (:mod:`pyclik.stack.hold`), else 0."""
    HOLD_WORK = 30
    """Offset in ``work`` of the hold's scratch (:func:`pyclik.stack.hold.carve_hold`)."""
    PASS_FRAMES = 31
    """Offset in ``ints`` of the frames the step's forward pass computes
    (:func:`pass_frames`)."""
    PASS_FRAME_COUNT = 32
    """How many frames the step's forward pass computes."""


HEADER_SIZE = len(Header)


class Column(IntEnum):
    """The columns of the task table, and of the limit table (whose LEVEL and CURVATURE are 0)."""

    KIND = 0
    """The kind's id in the dispatch module's ``KINDS`` (``LIMIT_KINDS`` for a limit)."""
    LEVEL = 1
    FIRST_ROW = 2
    """The first row of J (of G for a limit)."""
    ROWS = 3
    INT_OFFSET = 4
    """Where the task's integers start, relative to :attr:`Header.TASK_INTS` (a limit's to
    :attr:`Header.LIMIT_INTS`)."""
    INT_COUNT = 5
    FLOAT_OFFSET = 6
    """Where the task's floats start, relative to :attr:`Header.TASK_FLOATS` (a limit's to
    :attr:`Header.LIMIT_FLOATS`)."""
    FLOAT_COUNT = 7
    CURVATURE = 8
    """The task's :class:`~pyclik.tasks.base.Curvature`, NONE where the stack does not
    compensate it."""
    DISPLACEMENT = 9
    """The task's :class:`~pyclik.tasks.base.Curvature` whether compensated or not: how the
    hold at the period's end measures a constraint's displacement."""


TABLE_WIDTH = len(Column)


class SolverSetting(IntEnum):
    """The solver's settings in ``floats``, from :attr:`Header.SOLVER`."""

    THRESHOLD = 0
    """ε of SNS's adaptive damping."""
    DAMPING_SQ = 1
    """λ²_max of SNS, δ of the QP."""
    JOINT_LIMIT_GAIN = 2
    """β of the joint-limit avoidance (0 without)."""


SOLVER_SIZE = len(SolverSetting)


@dataclass(frozen=True, eq=False)
class OutputLayout:
    """Where a step's diagnostics are in its ``outputs`` vector.

    Attributes:
        levels: L.
        rows: M.
    """

    levels: int
    rows: int

    @property
    def scales(self) -> slice:
        """Each level's SNS scale, then θ̇₀'s (L + 1)."""
        return slice(0, self.levels + 1)

    @property
    def damping(self) -> slice:
        """Each level's λ², then θ̇₀'s (L + 1)."""
        return slice(self.levels + 1, 2 * self.levels + 2)

    @property
    def residuals(self) -> slice:
        """Each level's ``‖diag(sqrt(w)) (J_k v − v_k)‖`` (L)."""
        return slice(2 * self.levels + 2, 3 * self.levels + 2)

    @property
    def errors(self) -> slice:
        """Every task's error e, stacked (M)."""
        return slice(3 * self.levels + 2, 3 * self.levels + 2 + self.rows)

    @property
    def size(self) -> int:
        """The length of ``outputs``."""
        return 3 * self.levels + 2 + self.rows


@dataclass(frozen=True)
class WorkPlaces:
    """Offsets in a step's ``work`` of what Python reads or writes there.

    As :func:`pyclik.stack.kernels.carve_work` lays it out (:func:`work_places`).

    Attributes:
        limit_rows: m, the rows ``G v ≤ h``.
        jacobian: The weighted task rows ``diag(sqrt(w)) J`` (M × n_v), after m rows
            for SNS's held rows of ``G``.
        velocity: The weighted task velocities (M), after m for the held rows' h.
        limit_matrix: G (m × n_v), then h (m).
        held: 1 for each row of ``G`` the last SNS step held, else 0 (m).
    """

    limit_rows: int
    jacobian: int
    velocity: int
    limit_matrix: int
    held: int


def work_places(stack: Stack) -> WorkPlaces:
    """Where :func:`pyclik.stack.kernels.carve_work` puts what :class:`WorkPlaces` names."""
    tree = stack.tree
    n_v, rows, m = tree.n_v, stack.rows, limit_rows(stack)
    held_jacobian = 16 * (tree.joint_count + 1) + 16 * len(tree.frame_names)
    held_velocity = held_jacobian + (m + rows) * n_v
    limit_matrix = held_velocity + (m + rows) + rows + 6 * n_v + 16 + 3 * n_v
    return WorkPlaces(
        limit_rows=m,
        jacobian=held_jacobian + m * n_v,
        velocity=held_velocity + m,
        limit_matrix=limit_matrix,
        held=limit_matrix + m * n_v + m,
    )


def limit_rows(stack: Stack) -> int:
    """m, the rows ``G v ≤ h`` of every limit that gives rows."""
    return sum(limit.rows for limit in stack.limits if not limit.gives_box)


@dataclass(frozen=True, eq=False)
class PackedStack:
    """A stack as flat arrays (module docstring).

    Attributes:
        stack: The stack packed.
        ints: The integer buffer.
        floats: The float buffer.
        work: Scratch the step carves its arrays from (never read across steps).
        outputs: The layout of a step's ``outputs``.
        row_starts: Each task's first row.
        float_starts: Each task's first float in ``floats``.
        places: Where the arrays Python reads are in :attr:`work`.
        row_limits: The limits that give rows ``G v ≤ h``, in the order of their rows.
        limit_float_starts: Each row limit's first float in ``floats``.
        limit_float_sizes: How many floats each row limit packed.
    """

    stack: Stack
    ints: IntArray
    floats: FloatArray
    work: FloatArray
    outputs: OutputLayout
    row_starts: tuple[int, ...]
    float_starts: tuple[int, ...]
    places: WorkPlaces
    row_limits: tuple[Limit, ...] = ()
    limit_float_starts: tuple[int, ...] = ()
    limit_float_sizes: tuple[int, ...] = ()

    @property
    def level_ends(self) -> tuple[int, ...]:
        """The row after each level."""
        start = int(self.ints[Header.LEVEL_ENDS])
        return tuple(int(e) for e in self.ints[start : start + self.outputs.levels])

    def weighted_rows(self) -> tuple[FloatArray, FloatArray]:
        """The last step's ``diag(sqrt(w)) J`` (M, n_v) and ``diag(sqrt(w)) v`` (M,), views.

        Where :func:`pyclik.stack.kernels.carve_work` puts them in :attr:`work`.
        """
        n_v, rows = self.stack.tree.n_v, self.outputs.rows
        jacobian = self.work[self.places.jacobian : self.places.jacobian + rows * n_v]
        velocity = self.work[self.places.velocity : self.places.velocity + rows]
        return jacobian.reshape(rows, n_v), velocity

    def limit_rows(self) -> tuple[FloatArray, FloatArray]:
        """``G`` (m, n_v) and ``h`` (m,) as the step reads them, views of :attr:`work`.

        :func:`pyclik.stack.kernels.carve_work`'s ``limit_matrix`` and ``limit_bound``.
        """
        n_v, m = self.stack.tree.n_v, self.places.limit_rows
        start = self.places.limit_matrix
        matrix = self.work[start : start + m * n_v].reshape(m, n_v)
        return matrix, self.work[start + m * n_v : start + m * n_v + m]

    def held_rows(self) -> tuple[int, ...]:
        """The rows of ``G`` the last SNS step held as equalities, in index order."""
        start = self.places.held
        flags = self.work[start : start + self.places.limit_rows]
        return tuple(int(i) for i in np.flatnonzero(flags))

    def refresh(self) -> None:
        """Write every task's target and feed-forward, and every row limit's floats, again.

        Raises:
            InvalidInputError: A row limit whose floats changed size since it was packed
                (new rows: its row count is fixed in the packed step).
        """
        floats = self.floats
        terms = int(self.ints[Header.ROW_TERMS])
        rows = self.outputs.rows
        for task, first, start in zip(
            self.stack.tasks, self.row_starts, self.float_starts, strict=True
        ):
            values = task.kernel_floats()
            floats[start : start + values.shape[0]] = values
            floats[terms + rows + first : terms + rows + first + task.rows] = task.feed_forward
        for limit, start, size in zip(
            self.row_limits, self.limit_float_starts, self.limit_float_sizes, strict=True
        ):
            values = limit.kernel_floats()
            if values.shape[0] != size:
                raise InvalidInputError(
                    f"limit {limit.name!r}: {values.shape[0]} kernel floats, but {size} were "
                    "packed: its rows changed in number; build a new CompiledStack"
                )
            floats[start : start + size] = values

    def update(self, time: float, dt: float | None = None) -> None:
        """Move the tasks that follow a trajectory to ``time`` [s] and write their targets.

        With the period ``dt`` [s], the row limits that move with time too
        (:meth:`~pyclik.limits.base.Limit.update`): their floats are written in place.
        """
        moved = [task.update(time) for task in self.stack.tasks]
        if any(moved):
            self.refresh()
        if dt is None:
            return
        for limit, start, size in zip(
            self.row_limits, self.limit_float_starts, self.limit_float_sizes, strict=True
        ):
            if limit.moves_with_time:
                limit.update(time, dt)
                self.floats[start : start + size] = limit.kernel_floats()

    def task_slots(self, t: int) -> IntArray:
        """Where task ``t``'s floats, then its feed-forward, are in :attr:`floats`.

        The places :meth:`refresh` writes, for a compiled loop that writes a task's targets
        itself (:mod:`pyclik.sim.stack_batch`).
        """
        task = self.stack.tasks[t]
        start = self.float_starts[t]
        feed_forward = int(self.ints[Header.ROW_TERMS]) + self.outputs.rows + self.row_starts[t]
        return np.concatenate(
            [
                np.arange(start, start + task.kernel_floats().shape[0]),
                np.arange(feed_forward, feed_forward + task.rows),
            ]
        ).astype(np.int64)


def work_size(stack: Stack) -> int:
    """The length of a step's scratch (:func:`pyclik.stack.kernels.carve_work`).

    SNS holds up to m rows of ``G`` as equalities: in level 0 (the constraints') or as a
    level of their own in front, so its solver's scratch is sized for both.
    """
    places = work_places(stack)
    n_v, m = stack.tree.n_v, places.limit_rows
    levels = [sum(task.rows for task in level) for level in stack.levels]
    widest = max(levels[0] + m, *levels) if stack.constrained else max(m, *levels)
    return (
        places.held
        + 2 * m
        + 2 * (len(levels) + 2)
        + null_space.workspace_size(n_v, widest, len(levels) + 1)
    )


def curvature_work_size(stack: Stack) -> int:
    """The length of the curvature scratch (:func:`pyclik.stack.kernels.carve_curvature`)."""
    tree = stack.tree
    return tree.n_q + 16 * (tree.joint_count + 1) + 16 * len(tree.frame_names) + stack.rows + 44


def hold_work_size(stack: Stack) -> int:
    """The length of the hold's scratch (:func:`pyclik.stack.hold.carve_hold`)."""
    n_v, m = stack.tree.n_v, limit_rows(stack)
    p = sum(task.rows for task in stack.constraints)
    rows = p + 2 * m
    return (p + rows + m) * n_v + rows * rows + 3 * rows + 6 * n_v + 5 * m + 3 * p + 1


def joint_limit_settings(stack: Stack) -> tuple[float, FloatArray, FloatArray]:
    """β, θ_mean and 1/(θ_max − θ_min) of the stack's secondary objective (β 0 without).

    Raises:
        InvalidInputError: An objective the compiled step does not know: it knows one
            :class:`~pyclik.control.objectives.JointLimitAvoidance`.
    """
    n = stack.tree.joint_count
    if not stack.objectives:
        return 0.0, np.zeros(n), np.zeros(n)
    objective = stack.objectives[0]
    if len(stack.objectives) > 1 or not isinstance(objective, JointLimitAvoidance):
        raise InvalidInputError(
            "compiled stack: expected at most one JointLimitAvoidance objective, got "
            f"{[o.name for o in stack.objectives]} (the others run in Stack.solve)"
        )
    mean, inverse_span = objective.normalisation
    return objective.gain, mean, inverse_span


def pack(stack: Stack, kinds: tuple[str, ...], limit_kinds: tuple[str, ...] = ()) -> PackedStack:
    """The stack as flat arrays, task and row limit kinds numbered as in ``kinds``, ``limit_kinds``.

    Raises:
        InvalidInputError: A task whose kind is not in ``kinds`` (not registered), a limit
            giving rows whose kind is None or not in ``limit_kinds``, or an objective the
            compiled step does not know (:func:`joint_limit_settings`).
    """
    tree = stack.tree
    tasks = stack.tasks
    n = tree.joint_count
    beta, mean, inverse_span = joint_limit_settings(stack)
    level_of = [k for k, level in enumerate(stack.levels) for _ in level]
    table = np.zeros((len(tasks), TABLE_WIDTH), dtype=np.int64)
    task_ints: list[int] = []
    task_floats: list[FloatArray] = []
    row = 0
    float_count = 0
    for t, task in enumerate(tasks):
        table[t, Column.KIND] = _kind_id(task, kinds)
        values = np.asarray(task.kernel_floats(), dtype=np.float64)
        numbers = task.kernel_ints(tree)
        table[t, Column.LEVEL] = level_of[t]
        table[t, Column.FIRST_ROW] = row
        table[t, Column.ROWS] = task.rows
        table[t, Column.INT_OFFSET] = len(task_ints)
        table[t, Column.INT_COUNT] = len(numbers)
        table[t, Column.FLOAT_OFFSET] = float_count
        table[t, Column.FLOAT_COUNT] = values.shape[0]
        # Every compiled solver is a hard one, for which None means on.
        compensated = stack.curvature_compensation is not False
        table[t, Column.CURVATURE] = task.curvature if compensated else 0
        table[t, Column.DISPLACEMENT] = task.curvature
        task_ints.extend(numbers)
        task_floats.append(values)
        row += task.rows
        float_count += values.shape[0]
    level_ends = np.cumsum([sum(task.rows for task in level) for level in stack.levels])
    m = limit_rows(stack)
    held_ends = np.arange(m + 1)[:, None] + np.concatenate([[0], level_ends])[None, :]
    row_limits = tuple(limit for limit in stack.limits if not limit.gives_box)
    limit_table = np.zeros((len(row_limits), TABLE_WIDTH), dtype=np.int64)
    limit_ints: list[int] = []
    limit_floats: list[FloatArray] = []
    limit_row = 0
    limit_float_count = 0
    for r, limit in enumerate(row_limits):
        values = np.asarray(limit.kernel_floats(), dtype=np.float64)
        numbers = limit.kernel_ints(tree)
        limit_table[r, Column.KIND] = _limit_kind_id(limit, limit_kinds)
        limit_table[r, Column.FIRST_ROW] = limit_row
        limit_table[r, Column.ROWS] = limit.rows
        limit_table[r, Column.INT_OFFSET] = len(limit_ints)
        limit_table[r, Column.INT_COUNT] = len(numbers)
        limit_table[r, Column.FLOAT_OFFSET] = limit_float_count
        limit_table[r, Column.FLOAT_COUNT] = values.shape[0]
        limit_ints.extend(numbers)
        limit_floats.append(values)
        limit_row += limit.rows
        limit_float_count += values.shape[0]

    ints = _Buffer(HEADER_SIZE)
    header = np.zeros(HEADER_SIZE, dtype=np.int64)
    header[Header.JOINT_PARENTS] = ints.add(tree.joint_parents)
    header[Header.FRAME_JOINTS] = ints.add(tree.frame_joints)
    header[Header.LEVEL_ENDS] = ints.add(level_ends)
    header[Header.TABLE] = ints.add(table)
    header[Header.TASK_INTS] = ints.add(np.array(task_ints, dtype=np.int64))
    header[Header.HELD_ENDS] = ints.add(held_ends)
    header[Header.LIMIT_TABLE] = ints.add(limit_table)
    header[Header.LIMIT_INTS] = ints.add(np.array(limit_ints, dtype=np.int64))
    frames = pass_frames(stack)
    header[Header.PASS_FRAMES] = ints.add(frames)
    header[Header.PASS_FRAME_COUNT] = frames.shape[0]

    floats = _Buffer(0)
    box = stack.box
    if box is not None and not isinstance(box, JointBox):
        raise InvalidInputError(
            f"compiled stack: expected the box of a JointBox, got {box.name!r} "
            f"({type(box).__name__}), which has no kernel"
        )
    accelerations = box.accelerations(tree) if box is not None else np.full(n, np.inf)
    header[Header.JOINT_PLACEMENTS] = floats.add(tree.joint_placements)
    floats.add(tree.kernel_axes)
    header[Header.FRAME_PLACEMENTS] = floats.add(tree.frame_placements)
    header[Header.BODIES] = floats.add(tree.body_masses)
    floats.add(tree.body_coms)
    header[Header.LIMITS] = floats.add(tree.lower)
    floats.add(tree.upper)
    floats.add(tree.velocity_limits)
    floats.add(accelerations)
    header[Header.ROW_TERMS] = floats.add(np.concatenate([task.gain for task in tasks]))
    floats.add(np.concatenate([task.feed_forward for task in tasks]))
    floats.add(np.concatenate([np.full(task.rows, task.weight) for task in tasks]))
    header[Header.TASK_FLOATS] = floats.add(
        np.concatenate(task_floats) if task_floats else np.zeros(0)
    )
    settings = np.zeros(SOLVER_SIZE)
    settings[SolverSetting.THRESHOLD] = stack.threshold
    settings[SolverSetting.DAMPING_SQ] = stack.damping_sq
    settings[SolverSetting.JOINT_LIMIT_GAIN] = beta
    header[Header.SOLVER] = floats.add(settings)
    floats.add(mean)
    floats.add(inverse_span)
    header[Header.LIMIT_FLOATS] = floats.add(
        np.concatenate(limit_floats) if limit_floats else np.zeros(0)
    )

    header[Header.JOINTS] = n
    header[Header.FRAMES] = len(tree.frame_names)
    header[Header.FLOATING] = 1 if tree.floating_base else 0
    header[Header.VELOCITIES] = tree.n_v
    header[Header.TASKS] = len(tasks)
    header[Header.LEVELS] = len(stack.levels)
    header[Header.ROWS] = stack.rows
    header[Header.HAS_BOX] = 1 if box is not None else 0
    header[Header.HAS_SECONDARY] = 1 if stack.objectives else 0
    header[Header.CURVATURE_WORK] = work_size(stack)
    header[Header.LIMIT_ROWS] = m
    header[Header.CONSTRAINED] = 1 if stack.constrained else 0
    header[Header.ROW_LIMITS] = len(row_limits)
    header[Header.HOLDS] = 1 if stack.holds_at_end else 0
    header[Header.HOLD_WORK] = work_size(stack) + curvature_work_size(stack)
    int_buffer = ints.array(np.int64)
    int_buffer[:HEADER_SIZE] = header
    float_buffer = floats.array(np.float64)
    task_start = int(header[Header.TASK_FLOATS])
    return PackedStack(
        stack=stack,
        ints=int_buffer,
        floats=float_buffer,
        work=np.zeros(work_size(stack) + curvature_work_size(stack) + hold_work_size(stack)),
        outputs=OutputLayout(len(stack.levels), stack.rows),
        row_starts=tuple(int(r) for r in table[:, Column.FIRST_ROW]),
        float_starts=tuple(task_start + int(f) for f in table[:, Column.FLOAT_OFFSET]),
        places=work_places(stack),
        row_limits=row_limits,
        limit_float_starts=tuple(
            int(header[Header.LIMIT_FLOATS]) + int(f) for f in limit_table[:, Column.FLOAT_OFFSET]
        ),
        limit_float_sizes=tuple(int(f) for f in limit_table[:, Column.FLOAT_COUNT]),
    )


def pass_frames(stack: Stack) -> IntArray:
    """The frames the compiled step's forward pass computes, in increasing order.

    Those its tasks' and row limits' kernels read (``kernel_frames``); every frame where
    one of them does not say. The others' poses are never read: a humanoid's pass computes
    four of its sixty.
    """
    tree = stack.tree
    readers = [task.kernel_frames(tree) for task in stack.tasks]
    readers += [limit.kernel_frames(tree) for limit in stack.limits if not limit.gives_box]
    if any(frames is None for frames in readers):
        return np.arange(len(tree.frame_names), dtype=np.int64)
    return np.array(sorted({f for frames in readers if frames for f in frames}), dtype=np.int64)


def _kind_id(task: Task, kinds: tuple[str, ...]) -> int:
    """The id of ``task``'s kind in ``kinds``, or raise naming the task."""
    if task.kind not in kinds:
        raise InvalidInputError(
            f"task {task.name!r}: its kind {task.kind!r} is not registered (register_task in "
            f"its file; registered: {', '.join(kinds)})"
        )
    return kinds.index(task.kind)


def _limit_kind_id(limit: Limit, kinds: tuple[str, ...]) -> int:
    """The id of ``limit``'s kind in ``kinds``, or raise naming the limit."""
    if limit.kind is None:
        raise InvalidInputError(
            f"compiled stack: limit {limit.name!r} ({type(limit).__name__}) gives rows G v <= h "
            "but has no kernel kind (a kind and register_limit in its file); use Stack.solve"
        )
    if limit.kind not in kinds:
        raise InvalidInputError(
            f"limit {limit.name!r}: its kind {limit.kind!r} is not registered (register_limit "
            f"in its file; registered: {', '.join(kinds)})"
        )
    return kinds.index(limit.kind)


class _Buffer:
    """Arrays laid end to end, each flattened, their offsets recorded."""

    def __init__(self, start: int) -> None:
        self.parts: list[npt.NDArray[Any]] = []
        self.size = start

    def add(self, values: npt.NDArray[Any]) -> int:
        """Append ``values`` flattened; return where they start."""
        offset = self.size
        self.parts.append(np.ravel(values))
        self.size += int(np.size(values))
        return offset

    def array(self, dtype: type[np.generic]) -> npt.NDArray[Any]:
        """The buffer, with the first ``start`` entries zero (a header to fill)."""
        result = np.zeros(self.size, dtype=dtype)
        offset = self.size - sum(int(part.size) for part in self.parts)
        for part in self.parts:
            result[offset : offset + part.size] = part
            offset += part.size
        return result
