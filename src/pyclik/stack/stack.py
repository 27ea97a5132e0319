"""Stack: priority levels of tasks, hard limits over all of them, and one solve.

A :class:`Stack` holds, for one :class:`~pyclik.robot.tree.KinematicTree`,

- optionally **constraints**: tasks held as hard equalities above every level (the feet's
  contacts, :class:`~pyclik.tasks.contact.ContactTask`), the stack's level 0;
- levels of tasks in decreasing priority (:mod:`pyclik.tasks`), the tasks of a level
  weighted against each other (SNS: each weight relative to the level's heaviest, so that
  a weight trades a task against its level's others and never moves the level against
  SNS's damping threshold; the QP: the weights as given, one cost over every level);
- limits (:mod:`pyclik.limits`): at most one box, any number of linear rows ``G v ≤ h``;
- optionally the paper's secondary objectives (:mod:`pyclik.control.objectives`), kept as a
  null-space gradient ``θ̇₀ = Σ sense·β·∇f``, SNS's last level, so that eq. (6)–(7) stay
  exactly the paper's.

**Curvature compensation** (on by default for the hard solvers, as the single arm's
:class:`~pyclik.control.controller.ClikController`). A step holds v for one period, over
which a frame-like task's quantity (a frame's pose, a relative pose, the centre of mass)
moves by ``Δx = J v dt + ρ(q, v dt)``, ρ the remainder of the first-order expansion of the
kinematics. Left alone ρ/dt acts as a disturbance on the task velocity and leaves a steady
error ``ρ/(K_p dt²)``; asking ``J v = v_d − ρ(q, v_prev dt)/dt`` instead, with ρ predicted
from the last period's velocity (:meth:`Stack.curvature_remainder`), makes the step's motion
exact to the order of that prediction. It costs a second forward pass per step; without
``previous_velocity`` there is nothing to predict with, and no compensation.

Everything that can be wrong with the stack is checked when it is built (:meth:`Stack.__init__`),
before the first step, with a one-line error naming the task, frame or limit; what depends on
where the robot starts (constraints that over-constrain it there, a centre of mass outside
its support polygon) by :meth:`Stack.check_start`, which every runner calls at its start.

:meth:`Stack.solve` is the numpy reference: each task computes its error and Jacobian from
one :class:`~pyclik.robot.configuration.Configuration`, the levels are stacked into
``(J_k, v_k, w_k)`` with ``v = feed_forward + K_p e`` (:meth:`Stack.stacked_rows`) and a
solver of :mod:`pyclik.stack.solvers`, which knows no task kind, solves them.
:class:`pyclik.stack.compiled.CompiledStack` runs the same step in one compiled call.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from pyclik._validation import as_choice, as_non_negative, as_positive, as_vector
from pyclik.control.objectives import Objective
from pyclik.control.sns import DEFAULT_MAX_DAMPING_SQ, DEFAULT_THRESHOLD
from pyclik.control.solvers import SolverKind
from pyclik.errors import InvalidInputError
from pyclik.limits.base import Box, Inequalities, Limit
from pyclik.limits.box import JointBox
from pyclik.robot.configuration import Configuration
from pyclik.robot.kinematics import Svd, thin_svd
from pyclik.robot.tree import KinematicTree
from pyclik.stack import solvers
from pyclik.stack.hold import HOLD_TOLERANCE, MAX_RESOLVES, hold_constraints
from pyclik.tasks.base import Task
from pyclik.typing import FloatArray


@dataclass(frozen=True, eq=False)
class StackedRows:
    """The levels of a stack at one configuration, as every solver takes them.

    Attributes:
        jacobian: Every task's J stacked, level by level, (M, n_v).
        velocity: Their task velocities ``feed_forward + K_p e``, (M,).
        weights: The weight of each row's task, (M,).
        error: Their errors e, (M,).
        level_ends: The row after each level, (L,).
        task_ends: The row after each task, (T,).
    """

    jacobian: FloatArray
    velocity: FloatArray
    weights: FloatArray
    error: FloatArray
    level_ends: tuple[int, ...]
    task_ends: tuple[int, ...]

    def levels(self) -> list[tuple[FloatArray, FloatArray, FloatArray]]:
        """``(J_k, v_k, w_k)`` of each level, views of the stacked arrays."""
        starts = (0, *self.level_ends[:-1])
        return [
            (self.jacobian[a:b], self.velocity[a:b], self.weights[a:b])
            for a, b in zip(starts, self.level_ends, strict=True)
        ]

    def weighed_within_levels(self) -> StackedRows:
        """These rows with each weight divided by the heaviest of its level: SNS's weights.

        A task's weight says how it trades against the other tasks of its level; a level's
        scale would move its singular values against SNS's ε, which decides its damping (a
        lone posture weighted 1e-4 has them at 0.01 × its own, ε itself). A level whose
        heaviest weight is 1 keeps its weights to the last bit (``w / 1 = w``).
        """
        weights = self.weights.copy()
        starts = (0, *self.level_ends[:-1])
        for a, b in zip(starts, self.level_ends, strict=True):
            if b > a:
                weights[a:b] = weights[a:b] / np.max(weights[a:b])
        return replace(self, weights=weights)


@dataclass(frozen=True, eq=False)
class StackResult:
    """The joint velocity of one step of a stack, and what the step could not do.

    Attributes:
        joint_velocity: v [rad/s, m/s], (n_v,).
        task_errors: Each task's error e at the step's configuration, in stack order.
        level_scales: SNS: the scale of each level in [0, 1], below 1 where the limits
            allowed only part of it; empty for the other solvers.
        dropped_levels: SNS: the levels with scale 0.
        level_damping_sq: SNS: the λ² its adaptive damping applied to each level, 0 where
            the level was inverted undamped.
        level_residuals: ``‖diag(sqrt(w)) (J_k v − v_k)‖`` of each level, w as the solver
            weighs the rows (SNS: relative to the level's heaviest weight,
            :meth:`StackedRows.weighed_within_levels`): 0 where the level is met, every
            solver.
        saturated: Columns of the solve's ``v`` at a bound of the box, in index order (the
            solve's, before a constrained stack's hold at the period's end,
            :mod:`pyclik.stack.hold`, moves it by the curvature of a period).
        active_inequalities: Rows of the stacked ``G v ≤ h`` that hold with equality
            (:data:`~pyclik.control.sns.SATURATION_TOLERANCE`) at the solve's ``v``.
        objective_values: The value of each secondary objective.
        null_space_velocity: The soft solvers: ``N θ̇₀``, the objectives' part of v
            (n_v,); zeros for the hard solvers, where θ̇₀ is SNS's last level, saturated
            with the others, and without objectives.
    """

    joint_velocity: FloatArray
    task_errors: tuple[FloatArray, ...]
    level_scales: tuple[float, ...]
    dropped_levels: tuple[int, ...]
    level_damping_sq: tuple[float, ...]
    level_residuals: tuple[float, ...]
    saturated: tuple[int, ...]
    active_inequalities: tuple[int, ...]
    objective_values: tuple[float, ...]
    null_space_velocity: FloatArray


class Stack:
    """Tasks in priority levels and hard limits on one tree, checked once.

    Args:
        tree: The robot.
        levels: The priority levels, highest first; each a sequence of tasks (weighted
            within the level; SNS relative to its heaviest task) or a single task.
        constraints: Tasks held as hard equalities ``J v = feed_forward + K_p e`` above every
            level (contacts): with any, :attr:`levels` starts with theirs, level 0, which
            SNS solves first and the QP takes as equality constraints, not as a cost.
        limits: Hard limits over every level: at most one box
            (:class:`~pyclik.limits.box.JointBox`), any number of linear rows.
        objectives: The paper's secondary objectives, as a null-space gradient after the
            last level (:mod:`pyclik.control.objectives`), evaluated with the first level's
            Jacobian; for a fixed base only.
        threshold: ε of SNS's adaptive damping [units of J].
        damping_sq: λ²: SNS's λ²_max, the DLS inverse's λ², the QP's weight δ of ``‖v‖²``.
        objective_tasks: The tasks whose stacked Jacobian the objectives are evaluated
            with (the manipulability of what), default the first level's: a single arm
            whose levels split its tool's rows gives a pose task on the tool, whose J the
            manipulability's Hessian reads, linear rows first.
        allow_overdetermined: Accept a level with more rows than the joint velocities that
            move its tasks, of which only the least-squares solution exists (the single
            arm's pose task on a chain of fewer than six joints); default False: refused.
        curvature_compensation: Subtract each frame-like task's predicted curvature
            ``ρ(q, v_prev dt)/dt`` from its task velocity (module docstring). None
            (default): on for the hard solvers ``"sns"`` and ``"qp"``, off for the soft
            ones, which keep the paper's eq. (6)–(7) and refuse True.

    Raises:
        InvalidInputError: No level, an empty level, a task twice, constraints with more
            rows than the joint velocities that move them (they over-constrain the robot),
            a task on a frame or joint the tree lacks, a relative task between frames no
            joint connects, a level with more rows than the joints that move its tasks, two
            boxes, a limit that does not fit the tree, objectives on a floating base or for
            another number of joints, objective tasks that are not tasks of the tree, a
            ``curvature_compensation`` that is not a bool or None, or damping settings out
            of range.
    """

    def __init__(
        self,
        tree: KinematicTree,
        levels: Sequence[Sequence[Task] | Task],
        *,
        constraints: Sequence[Task] = (),
        limits: Sequence[Limit] = (),
        objectives: Sequence[Objective] = (),
        threshold: float = DEFAULT_THRESHOLD,
        damping_sq: float = DEFAULT_MAX_DAMPING_SQ,
        objective_tasks: Sequence[Task] | None = None,
        allow_overdetermined: bool = False,
        curvature_compensation: bool | None = None,
    ) -> None:
        self.tree = tree
        self.constraints: tuple[Task, ...] = tuple(constraints)
        """The tasks held as hard equalities: level 0 of :attr:`levels` where there are any."""
        if not levels:
            raise InvalidInputError(f"stack on {self.tree.name!r}: expected at least one level")
        self.levels: tuple[tuple[Task, ...], ...] = ((self.constraints,) if constraints else ()) + (
            tuple((level,) if isinstance(level, Task) else tuple(level) for level in levels)
        )
        """Every priority level, highest first: the constraints' first, then the tasks'."""
        self.limits = tuple(limits)
        self.objectives = tuple(objectives)
        self.threshold = as_positive("threshold (ε)", threshold)
        self.damping_sq = as_non_negative("damping_sq (λ²)", damping_sq)
        self.allow_overdetermined = allow_overdetermined
        self._check_levels()
        self._check_limits()
        self._check_objectives()
        self.objective_tasks: tuple[Task, ...] | None = None
        """The tasks of the objectives' Jacobian; None: the first level's."""
        if objective_tasks is not None:
            self.objective_tasks = tuple(objective_tasks)
            for task in self.objective_tasks:
                if not isinstance(task, Task):
                    raise InvalidInputError(
                        f"stack on {self.tree.name!r}: objective_tasks: expected tasks, got "
                        f"{type(task).__name__}"
                    )
                task.check(self.tree)
        if curvature_compensation is not None and not isinstance(curvature_compensation, bool):
            raise InvalidInputError(
                f"stack on {self.tree.name!r}: curvature_compensation: expected True, False "
                f"or None, got {curvature_compensation!r}"
            )
        self.curvature_compensation = curvature_compensation

    @property
    def tasks(self) -> tuple[Task, ...]:
        """Every task, level by level: the order of :attr:`StackResult.task_errors`."""
        return tuple(task for level in self.levels for task in level)

    @property
    def constrained(self) -> bool:
        """Whether level 0 holds :attr:`constraints` (hard equalities, not a task level)."""
        return bool(self.constraints)

    @property
    def holds_at_end(self) -> bool:
        """Whether a hard step holds its constraints and state limits at the period's end.

        Where it has constraints or a limit that keeps a function of the state
        (:attr:`~pyclik.limits.base.Limit.keeps_state`): :mod:`pyclik.stack.hold`.
        """
        return self.constrained or any(limit.keeps_state for limit in self.limits)

    @property
    def rows(self) -> int:
        """M, the rows of every level together."""
        return sum(task.rows for task in self.tasks)

    @property
    def box(self) -> Limit | None:
        """The limit that gives the box, if any."""
        boxes = [limit for limit in self.limits if limit.gives_box]
        return boxes[0] if boxes else None

    def _check_levels(self) -> None:
        if not self.levels:
            raise InvalidInputError(f"stack on {self.tree.name!r}: expected at least one level")
        seen: set[int] = set()
        for k, level in enumerate(self.levels):
            if not level:
                raise InvalidInputError(f"stack on {self.tree.name!r}: level {k} has no task")
            columns: set[int] = set()
            for task in level:
                if not isinstance(task, Task):
                    raise InvalidInputError(
                        f"stack on {self.tree.name!r}: level {k}: expected tasks, got "
                        f"{type(task).__name__}"
                    )
                if id(task) in seen:
                    raise InvalidInputError(f"task {task.name!r} is in the stack twice")
                seen.add(id(task))
                task.check(self.tree)
                columns.update(int(c) for c in task.columns(self.tree))
            rows = sum(task.rows for task in level)
            if k == 0 and self.constrained and rows > len(columns):
                raise InvalidInputError(
                    f"constraints ({', '.join(repr(task.name) for task in level)}): {rows} "
                    f"equality rows, but only {len(columns)} joint velocities move them: they "
                    "over-constrain the robot"
                )
            if rows > len(columns) and not self.allow_overdetermined:
                raise InvalidInputError(
                    f"level {k} ({', '.join(repr(task.name) for task in level)}): {rows} "
                    f"equality rows, but only {len(columns)} joint velocities move its tasks; "
                    "move some tasks to a level below"
                )

    def _check_limits(self) -> None:
        boxes = 0
        for limit in self.limits:
            if not isinstance(limit, Limit):
                raise InvalidInputError(
                    f"stack on {self.tree.name!r}: expected limits, got {type(limit).__name__}"
                )
            limit.check(self.tree)
            boxes += 1 if limit.gives_box else 0
        if boxes > 1:
            raise InvalidInputError(
                f"stack on {self.tree.name!r}: expected at most one box limit, got {boxes}"
            )

    def _check_objectives(self) -> None:
        if not self.objectives:
            return
        if self.tree.floating_base:
            raise InvalidInputError(
                f"objectives: the paper's objectives are defined on a fixed base; tree "
                f"{self.tree.name!r} floats"
            )
        for objective in self.objectives:
            if objective.dof is not None and objective.dof != self.tree.joint_count:
                raise InvalidInputError(
                    f"objectives: {objective.name} is defined for {objective.dof} joints, but "
                    f"{self.tree.name!r} has {self.tree.joint_count}"
                )

    def check_start(self, configuration: Configuration) -> None:
        """Raise if the stack cannot start from ``configuration``; the message names why.

        The constraints' rows must be independent there (else they over-constrain the
        robot: two contacts on one body, a contact no joint can hold), and every limit must
        hold (:meth:`~pyclik.limits.base.Limit.check_start`).

        Raises:
            InvalidInputError: Dependent constraint rows, or a limit the start breaks.
        """
        if self.constrained:
            jacobian = np.vstack([task.jacobian(configuration) for task in self.constraints])
            rank = int(np.linalg.matrix_rank(jacobian))
            if rank < jacobian.shape[0]:
                raise InvalidInputError(
                    f"constraints ({', '.join(repr(task.name) for task in self.constraints)}): "
                    f"{jacobian.shape[0]} equality rows of rank {rank} at the start: they "
                    "over-constrain the robot"
                )
        for limit in self.limits:
            limit.check_start(configuration)

    def update(self, time: float) -> None:
        """Move every task that follows a trajectory to time ``time`` [s]."""
        for task in self.tasks:
            task.update(time)

    def stacked_rows(self, configuration: Configuration) -> StackedRows:
        """Each task's J, ``v = feed_forward + K_p e`` and weight, stacked level by level."""
        tasks = self.tasks
        errors = [task.error(configuration) for task in tasks]
        return StackedRows(
            jacobian=np.vstack([task.jacobian(configuration) for task in tasks]),
            velocity=np.concatenate(
                [task.feed_forward + task.gain * e for task, e in zip(tasks, errors, strict=True)]
            ),
            weights=np.concatenate([np.full(task.rows, task.weight) for task in tasks]),
            error=np.concatenate(errors),
            level_ends=tuple(
                int(end) for end in np.cumsum([sum(t.rows for t in level) for level in self.levels])
            ),
            task_ends=tuple(int(end) for end in np.cumsum([task.rows for task in tasks])),
        )

    def curvature_remainder(
        self, configuration: Configuration, rows: StackedRows, velocity: FloatArray, dt: float
    ) -> FloatArray:
        """``ρ(q, v dt)/dt`` of every row, (M,): how far a period at v moves a task beyond J v.

        ``ρ = Δx − J v dt`` with ``Δx`` the task's :meth:`~pyclik.tasks.base.Task.displacement`
        from ``configuration`` to ``configuration ⊕ v dt``; 0 on the rows of a task that has
        none (its quantity is linear in ``q``).

        Args:
            configuration: The measured state.
            rows: The stacked rows at ``configuration`` (:meth:`stacked_rows`).
            velocity: v held for the period [rad/s, m/s], (n_v,).
            dt: The period [s].
        """
        after = configuration.integrate(velocity * dt)
        remainder = np.zeros(rows.velocity.shape[0])
        first = 0
        for task, end in zip(self.tasks, rows.task_ends, strict=True):
            moved = task.displacement(configuration, after)
            if moved is not None:
                remainder[first:end] = moved / dt - rows.jacobian[first:end] @ velocity
            first = end
        return remainder

    def secondary_velocity(
        self, configuration: Configuration, rows: StackedRows, svd: Svd | None = None
    ) -> tuple[FloatArray | None, tuple[float, ...]]:
        """θ̇₀ = Σ sense·β·∇f of the objectives (None without any), and their values.

        Each objective is evaluated as the single-arm controller evaluates it, with the
        stacked Jacobian of :attr:`objective_tasks` (the first task level's rows by default) and
        its SVD (``svd`` where the caller has it already).
        """
        if not self.objectives:
            return None, ()
        first = 1 if self.constrained else 0
        start = rows.level_ends[0] if self.constrained else 0
        jacobian = (
            rows.jacobian[start : rows.level_ends[first]]
            if self.objective_tasks is None
            else np.vstack([task.jacobian(configuration) for task in self.objective_tasks])
        )
        if svd is None:
            svd = thin_svd(jacobian)
        q = configuration.joint_positions
        secondary = np.zeros(self.tree.n_v)
        values = []
        for objective in self.objectives:
            value, gradient = objective.evaluate(q, jacobian, svd)
            values.append(value)
            secondary += (int(objective.sense) * objective.gain) * gradient
        return secondary, tuple(values)

    def limits_at(
        self,
        configuration: Configuration,
        dt: float,
        previous_velocity: FloatArray,
        box_position: FloatArray,
    ) -> tuple[Box, Inequalities]:
        """The box (infinite without one) and the stacked rows ``G v ≤ h`` of the limits."""
        n_v = self.tree.n_v
        box: Box = (np.full(n_v, -np.inf), np.full(n_v, np.inf))
        matrices = [np.zeros((0, n_v))]
        bounds = [np.zeros(0)]
        for limit in self.limits:
            given = limit.box(configuration, dt, previous_velocity, box_position)
            if given is not None:
                box = given
            rows = limit.inequalities(configuration, dt)
            if rows is not None:
                matrices.append(rows[0])
                bounds.append(rows[1])
        return box, (np.vstack(matrices), np.concatenate(bounds))

    def solve(
        self,
        configuration: Configuration,
        dt: float | None = None,
        *,
        solver: str = SolverKind.SNS,
        previous_velocity: object = None,
        box_position: object = None,
        time: float | None = None,
    ) -> StackResult:
        """One step: the joint velocity that best meets the levels inside the limits.

        The numpy reference of :class:`pyclik.stack.compiled.CompiledStack`.

        Args:
            configuration: The measured state.
            dt: Control period [s], > 0; the limits need it.
            solver: ``"sns"`` (strict priorities inside the box), ``"qp"`` (one weighted
                cost inside the box and the linear rows, daqp), or the paper's soft
                ``"dls"`` / ``"pinv"`` (eq. 6–7 with priorities; they take no limits).
            previous_velocity: v of the last period (n_v,) [rad/s]: the acceleration limit
                needs it (default zeros), the curvature compensation predicts with it
                (None: no compensation).
            box_position: Joint positions (n,) the box's position bounds are taken at,
                default the configuration's.
            time: If given, the trajectories' time [s]: tasks that follow one move there
                first (:meth:`update`), and limits that follow the world's time
                (:meth:`~pyclik.limits.base.Limit.update`, with ``dt``).

        Raises:
            InvalidInputError: An unknown solver; a hard solver without a positive ``dt``;
                a soft solver with limits, constraints or curvature compensation;
                vectors of the wrong size.
            MissingDependencyError: ``"qp"`` without daqp.
            NumericalError: The QP found no solution.
        """
        kind = SolverKind(as_choice("solver", solver, tuple(SolverKind)))
        if time is not None:
            self.update(time)
        rows = self.stacked_rows(configuration)
        soft = kind in (SolverKind.PSEUDOINVERSE, SolverKind.DAMPED_LEAST_SQUARES)
        shared = self._shared_svd(rows) if soft else None
        secondary, values = self.secondary_velocity(configuration, rows, shared)
        errors = _split(rows.error, [task.rows for task in self.tasks])
        if soft:
            self._check_soft(kind)
            damping = self.damping_sq if kind is SolverKind.DAMPED_LEAST_SQUARES else None
            velocity, null_space_velocity = solvers.solve_soft(rows, secondary, damping, shared)
            return _result(velocity, rows, errors, values, null_space=null_space_velocity)
        period = as_positive(f"solver {str(kind)!r}: dt [s]", dt)
        tree = self.tree
        previous = (
            np.zeros(tree.n_v)
            if previous_velocity is None
            else tree.check_velocity(previous_velocity, "previous_velocity")
        )
        at = (
            configuration.joint_positions
            if box_position is None
            else _joint_vector(tree, box_position, "box_position")
        )
        if time is not None:
            for limit in self.limits:
                limit.update(time, period)
        box, inequalities = self.limits_at(configuration, period, previous, at)
        if kind is SolverKind.QP and secondary is not None:
            raise InvalidInputError(
                "solver 'qp': the weighted QP takes no secondary objectives; use 'sns'"
            )
        compensated = self.curvature_compensation is not False
        prediction = previous if previous_velocity is not None and compensated else None
        for _ in range(MAX_RESOLVES + 1):
            solved = rows
            if prediction is not None:
                remainder = self.curvature_remainder(configuration, rows, prediction, period)
                solved = replace(rows, velocity=rows.velocity - remainder)
            left = [0.0]

            def hold(velocity: FloatArray, met: bool, left: list[float] = left) -> FloatArray:
                if not self.holds_at_end or not met:
                    return velocity
                held, left[0] = self._hold(configuration, rows, velocity, period, box, inequalities)
                return held

            result = self._hard_solve(
                kind, solved, box, inequalities, secondary, errors, values, hold
            )
            if left[0] <= HOLD_TOLERANCE or not self.resolves_to_hold:
                break
            prediction = result.joint_velocity
        return result

    @property
    def resolves_to_hold(self) -> bool:
        """Whether a step the hold cannot correct is solved again, predicting from its v.

        The hold (:mod:`pyclik.stack.hold`) corrects v by the constraints' rows alone; where
        the joints they need are at their bounds, only the levels can give way: the step is
        solved again, its curvature predicted from the held v (as from the last period's),
        up to :data:`~pyclik.stack.hold.MAX_RESOLVES` times. Not without the curvature
        compensation, which the prediction is for, nor with an acceleration limit, whose
        box the last velocity centres, and which keeps v's change, and so the
        prediction's error, small.
        """
        box = self.box
        accelerating = isinstance(box, JointBox) and box.acceleration_limit is not None
        compensated = self.curvature_compensation is not False
        return self.holds_at_end and compensated and not accelerating

    def _hold(
        self,
        configuration: Configuration,
        rows: StackedRows,
        velocity: FloatArray,
        dt: float,
        box: Box,
        inequalities: Inequalities,
    ) -> tuple[FloatArray, float]:
        """The joint velocity held to the constraints and state limits at the period's end.

        With the error it leaves (:func:`~pyclik.stack.hold.hold_constraints`); ``rows``
        are the step's, their task velocities before the curvature's prediction.
        """
        constrained = rows.level_ends[0] if self.constrained else 0
        matrix, bound = inequalities
        on_v = np.concatenate(
            [
                np.full(limit.rows, not limit.keeps_state)
                for limit in self.limits
                if not limit.gives_box
            ]
            + [np.zeros(0, dtype=bool)]
        )
        return hold_constraints(
            configuration,
            self.constraints,
            rows.velocity[:constrained],
            [limit for limit in self.limits if limit.keeps_state],
            (matrix[on_v], bound[on_v]),
            velocity,
            dt,
            box,
        )

    def _hard_solve(
        self,
        kind: SolverKind,
        rows: StackedRows,
        box: Box,
        inequalities: Inequalities,
        secondary: FloatArray | None,
        errors: tuple[FloatArray, ...],
        values: tuple[float, ...],
        hold: Callable[[FloatArray, bool], FloatArray],
    ) -> StackResult:
        """SNS or the QP over ``rows`` (their task velocities final) inside the limits.

        ``hold`` corrects the solve's v at the period's end (:meth:`_hold`), before the
        result's diagnostics are taken of it, where the solve left the constraints
        unscaled (its second argument).
        """
        if kind is SolverKind.SNS:
            rows = rows.weighed_within_levels()
            sns, _ = solvers.solve_sns(
                rows,
                box,
                secondary,
                self.threshold,
                self.damping_sq,
                inequalities,
                self.constrained,
            )
            return _result(
                sns.joint_velocity,
                rows,
                errors,
                values,
                held=hold(sns.joint_velocity, not self.constrained or sns.task_scales[0] >= 1.0),
                box=box,
                inequalities=inequalities,
                scales=tuple(float(s) for s in sns.task_scales[: len(self.levels)]),
                damping=tuple(float(d) for d in sns.damping_sq[: len(self.levels)]),
            )
        velocity = solvers.solve_qp(
            rows,
            box,
            inequalities,
            max(self.damping_sq, solvers.MIN_QP_DAMPING),
            self.constrained,
        )
        return _result(
            velocity,
            rows,
            errors,
            values,
            held=hold(velocity, True),
            box=box,
            inequalities=inequalities,
        )

    def _shared_svd(self, rows: StackedRows) -> Svd | None:
        """The SVD of the first level that both the objectives and a soft solve invert.

        They share it where the objectives see the first level's rows and those rows are
        unweighted (all w = 1, so that the solve's ``sqrt(w) J`` is J to the last bit);
        None otherwise, each then factorises its own matrix.
        """
        end = rows.level_ends[0]
        if not self.objectives or self.objective_tasks is not None:
            return None
        if not np.all(rows.weights[:end] == 1.0):
            return None
        return thin_svd(rows.jacobian[:end])

    def _check_soft(self, kind: SolverKind) -> None:
        """Raise if the stack asks a soft solver for what only the hard ones do."""
        if self.limits or self.constrained:
            held = [limit.name for limit in self.limits] + [task.name for task in self.constraints]
            raise InvalidInputError(
                f"solver {str(kind)!r}: the paper's soft solvers take no limits or constraints; "
                f"this stack has {held} (use 'sns' or 'qp')"
            )
        if self.curvature_compensation:
            raise InvalidInputError(
                f"solver {str(kind)!r}: curvature_compensation is for the hard solvers "
                "('sns', 'qp'); the soft ones keep the paper's eq. (6)-(7)"
            )


def _joint_vector(tree: KinematicTree, value: object, name: str) -> FloatArray:
    """``value`` as one finite entry per joint of ``tree``, or raise naming ``name``."""
    return as_vector(
        f"{name} (joints of {tree.name}, n = {tree.joint_count})", value, tree.joint_count
    )


def _split(values: FloatArray, sizes: Sequence[int]) -> tuple[FloatArray, ...]:
    """``values`` cut into consecutive pieces of ``sizes``."""
    ends = np.cumsum(sizes)
    return tuple(values[end - size : end].copy() for end, size in zip(ends, sizes, strict=True))


def _result(
    velocity: FloatArray,
    rows: StackedRows,
    errors: tuple[FloatArray, ...],
    values: tuple[float, ...],
    *,
    held: FloatArray | None = None,
    box: Box | None = None,
    inequalities: Inequalities | None = None,
    scales: tuple[float, ...] = (),
    damping: tuple[float, ...] = (),
    null_space: FloatArray | None = None,
) -> StackResult:
    """The step's result with the diagnostics every solver shares.

    ``velocity`` is the solve's, ``held`` (default: it) what the hold at the period's end
    made of it: the result's v, whose residuals it reports.
    """
    final = velocity if held is None else held
    residuals = tuple(
        float(np.linalg.norm(np.sqrt(w) * (jacobian @ final - v)))
        for jacobian, v, w in rows.levels()
    )
    saturated: tuple[int, ...] = ()
    if box is not None:
        saturated = solvers.saturated_columns(velocity, box)
    active: tuple[int, ...] = ()
    if inequalities is not None:
        active = solvers.active_rows(velocity, inequalities)
    return StackResult(
        joint_velocity=final,
        task_errors=errors,
        level_scales=scales,
        dropped_levels=tuple(k for k, s in enumerate(scales) if s == 0.0),
        level_damping_sq=damping,
        level_residuals=residuals,
        saturated=saturated,
        active_inequalities=active,
        objective_values=values,
        null_space_velocity=np.zeros_like(velocity) if null_space is None else null_space,
    )
