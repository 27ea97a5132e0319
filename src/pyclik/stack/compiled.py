"""CompiledStack: one step of a stack in one compiled call, no Python per task.

Build it once per stack (the stack is packed, :mod:`pyclik.stack.packing`, and the dispatch
module of its task kinds loaded, :mod:`pyclik.stack.dispatch`); each :meth:`CompiledStack.step`
is one call into machine code: the forward pass, every task's rows, the box and SNS. Its
numbers are :meth:`pyclik.stack.Stack.solve`'s, to which the tests hold it at 1e-10.

The QP runs its assembly compiled (``H``, ``f`` and the box from the same kernels) and
solves with daqp from Python, until a compiled QP kernel taking ``(H, f, lower, upper, G,
h)`` joins it inside the step (``docs/architecture.md``, "Tasks and limits").
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import NoReturn

import numpy as np

from pyclik._validation import as_choice, as_kernel_array, is_kernel_array
from pyclik.control.qp import INFINITY, MissingDependencyError
from pyclik.control.sns import SATURATION_TOLERANCE
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.stack.dispatch import dispatch_module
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
        level_residuals: ``‖diag(sqrt(w)) (J_k v − v_k)‖`` of each level.
        saturated: Columns of ``v`` at a bound of the box.
    """

    task_errors: tuple[FloatArray, ...]
    level_scales: tuple[float, ...]
    dropped_levels: tuple[int, ...]
    level_damping_sq: tuple[float, ...]
    level_residuals: tuple[float, ...]
    saturated: tuple[int, ...]


class CompiledStack:
    """A :class:`~pyclik.stack.Stack` run through one compiled step.

    The stack's tasks and settings are packed at construction; a task's new target reaches
    the step through :meth:`refresh` (or ``time`` in :meth:`step`, for the tasks that follow
    a trajectory).

    Args:
        stack: The stack.
        solver: ``"sns"`` or ``"qp"``.

    Raises:
        InvalidInputError: An unknown solver; SNS with linear rows; the QP with secondary
            objectives; a task kind that is not registered; an objective other than one
            :class:`~pyclik.control.objectives.JointLimitAvoidance`.
        MissingDependencyError: ``"qp"`` without daqp.
    """

    def __init__(self, stack: Stack, solver: str = "sns") -> None:
        self.stack = stack
        self.solver = as_choice("solver", solver, COMPILED_SOLVERS)
        rows = [limit.name for limit in stack.limits if not limit.gives_box]
        if self.solver == "sns" and rows:
            raise InvalidInputError(
                f"solver 'sns': saturates joints against a box and takes no linear rows "
                f"G v <= h; this stack has {rows} (use 'qp')"
            )
        if rows:
            raise InvalidInputError(
                f"compiled stack: linear rows {rows} have no kernel yet; use Stack.solve"
            )
        if self.solver == "qp" and stack.objectives:
            raise InvalidInputError(
                "solver 'qp': the weighted QP takes no secondary objectives; use 'sns'"
            )
        self._daqp: ModuleType | None = _daqp() if self.solver == "qp" else None
        self._kernels = dispatch_module({task.kind for task in stack.tasks})
        self.packed: PackedStack = pack(stack, self._kernels.KINDS)
        tree = stack.tree
        layout = self.packed.outputs
        self._outputs = np.zeros(layout.size)
        self._saturated_by = np.full(tree.n_v, -1, dtype=np.int64)
        self._zeros = np.zeros(tree.n_v)
        self._q_shape = (tree.n_q,)
        self._v_shape = (tree.n_v,)
        self._joint_shape = (tree.joint_count,)
        self._joint_offset_q = tree.n_q - tree.joint_count
        if self.solver == "qp":
            self._hessian = np.zeros((tree.n_v, tree.n_v))
            self._gradient = np.zeros(tree.n_v)
            self._bounds = np.zeros((2, tree.n_v))

    def refresh(self) -> None:
        """Take every task's current target and feed-forward (after ``set_target``)."""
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
                first (Python per such task).

        Raises:
            InvalidInputError: A vector of the wrong size or not numbers, ``dt`` not > 0.
            NumericalError: v is not finite (no command is returned), or the QP found no
                solution.
        """
        if not is_kernel_array(q, self._q_shape):
            q = as_kernel_array(f"{self.stack.tree.name}: q", q, self._q_shape)
        if previous_velocity is None:
            previous_velocity = self._zeros
        elif not is_kernel_array(previous_velocity, self._v_shape):
            previous_velocity = as_kernel_array(
                "previous_velocity", previous_velocity, self._v_shape
            )
        if box_position is None:
            box_position = q[self._joint_offset_q :]
        elif not is_kernel_array(box_position, self._joint_shape):
            box_position = as_kernel_array("box_position", box_position, self._joint_shape)
        if not dt > 0.0:
            self._refuse_period(dt)
        if time is not None:
            self.packed.update(time)
        velocity = np.empty(self._v_shape[0])
        packed = self.packed
        if self._daqp is not None:
            self._qp_step(self._daqp, q, previous_velocity, box_position, dt, velocity)
            return velocity
        if not self._kernels.sns_step(
            packed.ints,
            packed.floats,
            packed.work,
            q,
            previous_velocity,
            box_position,
            dt,
            velocity,
            self._outputs,
            self._saturated_by,
        ):
            raise NumericalError(
                f"{self.stack.tree.name}: the compiled stack step gave a non-finite joint "
                f"velocity at q = {q.tolist()}"
            )
        return velocity

    def _qp_step(
        self,
        daqp: ModuleType,
        q: FloatArray,
        previous_velocity: FloatArray,
        box_position: FloatArray,
        dt: float,
        velocity: FloatArray,
    ) -> None:
        """:meth:`step` by the compiled assembly and daqp."""
        packed = self.packed
        lower, upper = self._bounds[0], self._bounds[1]
        self._kernels.qp_terms(
            packed.ints,
            packed.floats,
            packed.work,
            q,
            previous_velocity,
            box_position,
            dt,
            self._hessian,
            self._gradient,
            lower,
            upper,
            self._outputs,
        )
        solution, _, exit_flag, _ = daqp.solve(
            self._hessian,
            self._gradient,
            np.zeros((0, velocity.shape[0])),
            np.clip(upper, -INFINITY, INFINITY),
            np.clip(lower, -INFINITY, INFINITY),
        )
        if exit_flag != 1:
            raise NumericalError(
                f"{self.stack.tree.name}: daqp found no optimal solution (exit flag "
                f"{exit_flag}, expected 1)"
            )
        velocity[:] = np.clip(solution, lower, upper)
        jacobian, targets = packed.weighted_rows()
        misfit = jacobian @ velocity - targets
        ends = packed.level_ends
        starts = (0, *ends[:-1])
        self._outputs[packed.outputs.residuals] = [
            np.linalg.norm(misfit[a:b]) for a, b in zip(starts, ends, strict=True)
        ]
        at_bound = (np.abs(velocity - lower) <= SATURATION_TOLERANCE) | (
            np.abs(velocity - upper) <= SATURATION_TOLERANCE
        )
        self._saturated_by[:] = np.where(at_bound, 0, -1)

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
        scales = tuple(float(s) for s in outputs[layout.scales][:levels])
        return CompiledStepDiagnostics(
            task_errors=task_errors,
            level_scales=scales if self._daqp is None else (),
            dropped_levels=tuple(k for k, s in enumerate(scales) if s == 0.0)
            if self._daqp is None
            else (),
            level_damping_sq=tuple(float(d) for d in outputs[layout.damping][:levels])
            if self._daqp is None
            else (),
            level_residuals=tuple(float(r) for r in outputs[layout.residuals]),
            saturated=tuple(int(j) for j in np.flatnonzero(self._saturated_by >= 0)),
        )


def _daqp() -> ModuleType:
    """daqp, or raise naming the extra that installs it."""
    try:
        import daqp
    except ImportError as exc:
        raise MissingDependencyError(
            "compiled stack solver 'qp': needs daqp, which is not installed; install the "
            "extra with `pip install pyclik[qp]`"
        ) from exc
    module: ModuleType = daqp
    return module
