"""CompiledStack: one step of a stack in one compiled call, no Python per task.

Build it once per stack (the stack is packed, :mod:`pyclik.stack.packing`, and the dispatch
module of its task kinds loaded, :mod:`pyclik.stack.dispatch`); each :meth:`CompiledStack.step`
is one call into machine code: the forward pass, every task's rows and every row limit's
``G v ≤ h`` (each by its kind's kernel), the box and SNS (which holds the rows it would
break as equalities, :func:`pyclik.stack.kernels.finish_sns`), or for the QP its ``(H, f)``,
the box, the constraints' rows as equalities and the limits' rows solved by the dual
active-set kernel :func:`pyclik.control.active_set_qp.qp_kernel` in buffers made once, from
the last step's active set. Its numbers are :meth:`pyclik.stack.Stack.solve`'s (daqp's for
the QP), to which the tests hold it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NoReturn

import numpy as np

from pyclik._validation import as_choice, as_kernel_array, is_kernel_array
from pyclik.control.active_set_qp import QpStatus
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.stack.dispatch import dispatch_module
from pyclik.stack.hold import HOLD_TOLERANCE, MAX_RESOLVES
from pyclik.stack.hold_kernels import carve_hold
from pyclik.stack.kernels import QpInt, carve_qp, qp_buffer_sizes
from pyclik.stack.packing import PackedStack, pack
from pyclik.stack.stack import Stack
from pyclik.typing import FloatArray

COMPILED_SOLVERS = ("sns", "qp")
"""The solvers of a compiled stack."""


@dataclass(frozen=True, eq=False)
class CompiledStepDiagnostics:
    """What the last compiled step could not do, as :class:`pyclik.stack.StackResult` says it.

    Attributes:
        task_errors: Each task's error e, in stack order.
        level_scales: SNS: each level's scale in [0, 1]; empty for the QP.
        dropped_levels: SNS: the levels with scale 0.
        level_damping_sq: SNS: the λ² applied to each level.
        level_residuals: ``‖diag(sqrt(w)) (J_k v − v_k)‖`` of each level, w as the solver
            weighs the rows (SNS: relative to the level's heaviest weight).
        saturated: Columns of ``v`` at a bound of the box.
        active_inequalities: The rows of ``G v ≤ h`` held with equality: the QP's active
            set; the rows SNS held as equalities of its level 0 (met below their bound
            where the box scales that level).
    """

    task_errors: tuple[FloatArray, ...]
    level_scales: tuple[float, ...]
    dropped_levels: tuple[int, ...]
    level_damping_sq: tuple[float, ...]
    level_residuals: tuple[float, ...]
    saturated: tuple[int, ...]
    active_inequalities: tuple[int, ...] = ()


class CompiledStack:
    """A :class:`~pyclik.stack.Stack` run through one compiled step.

    The stack's tasks, limits and settings are packed at construction; a task's new target
    reaches the step through :meth:`refresh` (or ``time`` in :meth:`step`, for the tasks
    that follow a trajectory), and so do new rows of a
    :class:`~pyclik.limits.linear.LinearLimit`. A limit whose rows follow the state (the
    :class:`~pyclik.limits.support_polygon.SupportPolygon`) has them computed in the step.

    Args:
        stack: The stack.
        solver: ``"sns"`` or ``"qp"``.
        warm_start: QP: start each solve from the active set of the last optimal one (the
            same optimum, fewer steps where the limits that bind change little).

    Raises:
        InvalidInputError: An unknown solver; the QP with secondary objectives; a limit
            giving rows without a registered kind (no kernel); a task kind that is not
            registered; an objective other than one
            :class:`~pyclik.control.objectives.JointLimitAvoidance`.
    """

    def __init__(self, stack: Stack, solver: str = "sns", *, warm_start: bool = True) -> None:
        self.stack = stack
        self.solver = as_choice("solver", solver, COMPILED_SOLVERS)
        row_limits = [limit for limit in stack.limits if not limit.gives_box]
        if self.solver == "qp" and stack.objectives:
            raise InvalidInputError(
                "solver 'qp': the weighted QP takes no secondary objectives; use 'sns'"
            )
        self._kernels = dispatch_module(
            {task.kind for task in stack.tasks},
            {limit.kind for limit in row_limits if limit.kind is not None},
        )
        self.packed: PackedStack = pack(stack, self._kernels.KINDS, self._kernels.LIMIT_KINDS)
        tree = stack.tree
        layout = self.packed.outputs
        self._outputs = np.zeros(layout.size)
        self._saturated_by = np.full(tree.n_v, -1, dtype=np.int64)
        self._zeros = np.zeros(tree.n_v)
        self._resolves = stack.resolves_to_hold
        self._hold_error = carve_hold(self.packed.ints, self.packed.work)[15]
        self._q_shape = (tree.n_q,)
        self._v_shape = (tree.n_v,)
        self._joint_shape = (tree.joint_count,)
        self._equalities = self.packed.level_ends[0] if stack.constrained else 0
        m = self._equalities + self.packed.places.limit_rows
        float_size, int_size = qp_buffer_sizes(tree.n_v, m) if self.solver == "qp" else (0, 0)
        self._qp_floats = np.zeros(float_size)
        self._qp_ints = np.zeros(int_size, dtype=np.int64)
        if self.solver == "qp":
            self._qp_ints[QpInt.ROWS] = m
            self._qp_ints[QpInt.EQUALITIES] = self._equalities
            self._qp_ints[QpInt.WARM_START] = 1 if warm_start else 0
        # Bound once: each attribute looked up in a step costs as much as a kernel's line.
        self._kernel = self._kernels.qp_step if self.solver == "qp" else self._kernels.sns_step
        self._buffers = (
            self.packed.ints,
            self.packed.floats,
            self.packed.work,
            self._outputs,
            self._saturated_by,
            self._qp_floats,
            self._qp_ints,
        )

    def refresh(self) -> None:
        """Take every task's target and feed-forward (after ``set_target``), and G and h."""
        self.packed.refresh()

    def step(
        self,
        q: FloatArray,
        dt: float,
        previous_velocity: FloatArray | None = None,
        *,
        box_position: FloatArray | None = None,
        time: float | None = None,
    ) -> FloatArray:
        """The joint velocity v [rad/s, m/s] (n_v,) at ``q``, as :meth:`Stack.solve`.

        Every array is checked once per call (about 0.1 µs each) and converted where it is
        not a C-contiguous float64 array of its size; its values are not checked: a
        non-finite v raises.

        Args:
            q: Measured configuration, (n_q,).
            dt: Control period [s], > 0.
            previous_velocity: v of the last period (n_v,), for the acceleration limit;
                default zeros.
            box_position: Joint positions (n,) the box's position bounds are taken at,
                default the joints of ``q``.
            time: If given, the trajectories' time [s]: tasks that follow one move there
                first, and limits that move with the world's time (Python per such task
                or limit).

        Raises:
            InvalidInputError: A vector of the wrong size or not numbers, ``dt`` not > 0.
            NumericalError: v is not finite (no command is returned), or the QP found no
                solution (its rows ``G v ≤ h`` cannot hold inside the box).
        """
        if not is_kernel_array(q, self._q_shape):
            q = as_kernel_array(f"{self.stack.tree.name}: q", q, self._q_shape)
        previous = self._zeros if previous_velocity is None else previous_velocity
        if previous is not self._zeros and not is_kernel_array(previous, self._v_shape):
            previous = as_kernel_array("previous_velocity", previous, self._v_shape)
        if box_position is None:
            # q itself, whose last n entries the kernel takes: a slice would cost as much as
            # an array check.
            box_position = q
        elif not is_kernel_array(box_position, self._joint_shape):
            box_position = as_kernel_array("box_position", box_position, self._joint_shape)
        if not dt > 0.0:
            self._refuse_period(dt)
        if time is not None:
            self.packed.update(time, dt)
        velocity = np.empty(self._v_shape[0])
        self._solve(q, previous, box_position, dt, velocity)
        for _ in range(MAX_RESOLVES if self._resolves else 0):
            if self._hold_error[0] <= HOLD_TOLERANCE:
                break
            # Stack.resolves_to_hold: the curvature predicted from the held v.
            self._solve(q, velocity.copy(), box_position, dt, velocity)
        return velocity

    def _solve(
        self,
        q: FloatArray,
        previous_velocity: FloatArray,
        box_position: FloatArray,
        dt: float,
        velocity: FloatArray,
    ) -> None:
        """One call of the step's kernel into ``velocity``, its arrays checked already."""
        ints, floats, work, outputs, saturated_by, qp_floats, qp_ints = self._buffers
        if self.solver == "qp":
            if not self._kernel(
                ints,
                floats,
                work,
                q,
                previous_velocity,
                box_position,
                dt,
                velocity,
                outputs,
                saturated_by,
                qp_floats,
                qp_ints,
            ):
                self._refuse_qp(q)
            return
        if not self._kernel(
            ints,
            floats,
            work,
            q,
            previous_velocity,
            box_position,
            dt,
            velocity,
            outputs,
            saturated_by,
        ):
            raise NumericalError(
                f"{self.stack.tree.name}: the compiled stack step gave a non-finite joint "
                f"velocity at q = {q.tolist()}"
            )

    def _refuse_qp(self, q: FloatArray) -> NoReturn:
        status = QpStatus(int(self._qp_ints[QpInt.STATUS]))
        rows = int(self._qp_ints[QpInt.ROWS]) - self._equalities
        raise NumericalError(
            f"{self.stack.tree.name}: the compiled QP step found no optimal solution "
            f"({status.name}) for {self.stack.tree.n_v} velocities, {self.stack.rows} task "
            f"rows ({self._equalities} of them equalities) and {rows} rows G v <= h at "
            f"q = {q.tolist()}"
        )

    def _refuse_period(self, dt: object) -> NoReturn:
        raise InvalidInputError(
            f"{self.stack.tree.name}: dt [s]: expected a control period > 0 for the limits, "
            f"got {dt!r}"
        )

    @property
    def last(self) -> CompiledStepDiagnostics:
        """Diagnostics of the last :meth:`step`."""
        layout = self.packed.outputs
        outputs = self._outputs
        errors = outputs[layout.errors]
        starts = self.packed.row_starts
        task_errors = tuple(
            errors[start : start + task.rows].copy()
            for task, start in zip(self.stack.tasks, starts, strict=True)
        )
        levels = layout.levels
        saturated = tuple(int(j) for j in np.flatnonzero(self._saturated_by >= 0))
        residuals = tuple(float(r) for r in outputs[layout.residuals])
        if self.solver == "qp":
            active = carve_qp(self.stack.tree.n_v, self._qp_floats, self._qp_ints)[7]
            rows = active[self.stack.tree.n_v + self._equalities :]
            return CompiledStepDiagnostics(
                task_errors=task_errors,
                level_scales=(),
                dropped_levels=(),
                level_damping_sq=(),
                level_residuals=residuals,
                saturated=saturated,
                active_inequalities=tuple(int(i) for i in np.flatnonzero(rows == 1)),
            )
        scales = tuple(float(s) for s in outputs[layout.scales][:levels])
        return CompiledStepDiagnostics(
            task_errors=task_errors,
            level_scales=scales,
            dropped_levels=tuple(k for k, s in enumerate(scales) if s == 0.0),
            level_damping_sq=tuple(float(d) for d in outputs[layout.damping][:levels]),
            level_residuals=residuals,
            saturated=saturated,
            active_inequalities=self.packed.held_rows(),
        )
