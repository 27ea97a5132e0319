"""The CLIK step at velocity level (Section IV, eq. 6–7).

``θ̇ = J#(θ) (V_d + K_p (X_d − X)) + N(J) θ̇₀`` with ``J#`` the pseudoinverse or the
damped least-squares inverse, ``N = I − J⁺J`` and ``θ̇₀ = Σ sense·β·∇f`` over the
secondary objectives.

The hard solvers solve the same task velocity ``v = V_d + K_p (X_d − X)`` inside the box of
:func:`pyclik.control.bounds.velocity_box` (the chain's position and velocity limits, an
optional acceleration limit): ``"sns"`` as a stack of tasks with strict priorities, θ̇₀ the
last level (:func:`pyclik.control.sns.sns_solve`), ``"qp"`` as one weighted least-squares
cost (:func:`pyclik.control.qp.qp_solve`, without θ̇₀). A joint without a limit has an
infinite box on that side.

**Curvature compensation** (hard solvers, on by default). The loop holds θ̇ for one period,
so the task moves by ``x(q + θ̇ dt) − x(q) = J θ̇ dt + ρ(q, θ̇ dt)``, where ρ is the remainder
of the first-order Taylor expansion of the forward kinematics, ``½ θ̇ᵀ ∇²x θ̇ dt² + O(dt³)``
(for the orientation rows, ``log(R(q + θ̇ dt) R(q)ᵀ) − J_ω θ̇ dt``). Eq. (6) asks only
``J θ̇ = v``; over a sampled loop ρ acts as a disturbance ``ρ/dt`` on the task velocity and
leaves a steady error ``ρ/(K_p dt²)``: at the paper's K_p2 (2.56 s⁻¹) and 100 Hz, with the
null-space motion that the box forces at up to 1 rad/s, about 4e-5 m. Asking instead
``J θ̇ = v − ρ(q, θ̇ dt)/dt`` makes the step's displacement exact to the order of the
remainder; θ̇ is unknown until solved, so ρ is predicted with the last period's θ̇ (one
fixed-point step from the previous command: the error of the prediction is
``O(|θ̇| |θ̇ − θ̇_prev| dt²)``, small wherever θ̇ varies little from period to period). It
costs one forward kinematics per step, needs no state beyond ``previous_velocity`` (zero
without it, then no compensation), and bounded θ̇ keeps it bounded. Soft solvers keep the
paper's eq. (6)–(7) unchanged and take no compensation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from pyclik._validation import (
    as_choice,
    as_gain_vector,
    as_kernel_array,
    as_non_negative,
    as_positive,
    is_kernel_array,
)
from pyclik.control._checks import as_positive_limits
from pyclik.control.bounds import velocity_box
from pyclik.control.objectives import Objective
from pyclik.control.qp import qp_solve
from pyclik.control.sns import DEFAULT_THRESHOLD, SATURATION_TOLERANCE, sns_solve
from pyclik.control.solvers import (
    DEFAULT_DAMPING_SQ,
    HARD_SOLVERS,
    SolverKind,
    damped_least_squares,
    null_space_projector,
    pseudoinverse,
)
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.geometry.rotations import euler_zyx, rotation_error, wrap_angle
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import (
    forward_kinematics_kernel,
    jacobian_kernel,
    manipulability_from_singular_values,
    thin_svd,
)
from pyclik.trajectory.pose import TrajectorySample
from pyclik.typing import FloatArray


class TaskName(StrEnum):
    """The rows of the 6-D task a priority level takes."""

    POSITION = "position"
    """Rows 0–2: the tool position [m/s]."""
    ORIENTATION = "orientation"
    """Rows 3–5: the tool orientation [rad/s]."""
    POSE = "pose"
    """All six rows as one level."""


TASK_ROWS = {
    TaskName.POSITION: (0, 1, 2),
    TaskName.ORIENTATION: (3, 4, 5),
    TaskName.POSE: (0, 1, 2, 3, 4, 5),
}
"""Rows of J and of the task velocity for each task name."""


def check_priorities(priorities: Sequence[str]) -> tuple[TaskName, ...]:
    """Task names in decreasing priority, no row twice.

    Raises:
        InvalidInputError: Not a non-empty sequence of names, an unknown name, or two
            levels that share a row (``("pose", "position")``).
    """
    if isinstance(priorities, str) or not isinstance(priorities, Sequence) or not priorities:
        raise InvalidInputError(
            f"priorities: expected a non-empty sequence of task names "
            f"({', '.join(TaskName)}), got {priorities!r}"
        )
    names = tuple(
        TaskName(as_choice(f"priorities[{k}]", name, tuple(TaskName)))
        for k, name in enumerate(priorities)
    )
    rows = [row for name in names for row in TASK_ROWS[name]]
    if len(rows) != len(set(rows)):
        raise InvalidInputError(
            f"priorities: expected levels that share no row of the 6-D task, got "
            f"{[str(name) for name in names]}"
        )
    return names


class OrientationFeedback(StrEnum):
    """How the orientation part of ``X_d − X`` is formed."""

    LOG = "log"
    """``log(R_d Rᵀ)`` in the base frame: no singularity anywhere (default)."""
    EULER = "euler"
    """The paper's ZYX Euler-angle difference, wrapped to (−π, π]. Ill-defined at gimbal
    lock, which the paper's trajectory sits on (docs/paper.md); offered for comparison only."""


@dataclass(frozen=True, eq=False)
class StepResult:
    """Output of one CLIK step.

    Attributes:
        joint_velocity: θ̇ [rad/s], (n,).
        position: Actual tool position [m], (3,).
        rotation: Actual tool rotation, (3, 3).
        position_error: ``p_d − p`` [m], (3,).
        orientation_error: ``log(R_d Rᵀ)`` [rad], (3,), whatever the feedback mode.
        manipulability: ``sqrt(det(J Jᵀ))`` at the measured configuration.
        min_singular_value: Smallest singular value of J.
        objective_values: Value of each secondary objective, in order.
        null_space_velocity: ``N θ̇₀`` [rad/s], (n,); zeros for the hard solvers, where θ̇₀
            is SNS's last level, saturated with the others.
        saturated: Joints held at a bound of the box (hard solvers), in index order.
        task_scales: Scale of each priority level in [0, 1] (``"sns"``): 1 where the task
            is met, below 1 where the box scaled it; empty for the other solvers.
        dropped_levels: Priority levels with scale 0 (``"sns"``).
        task_damping_sq: Largest λ² ``"sns"``'s adaptive damping applied to a task level
            (:attr:`pyclik.control.sns.SnsResult.damping_sq`), 0 where none was damped:
            a level at scale 1 is then met exactly. 0 for the other solvers.
    """

    joint_velocity: FloatArray
    position: FloatArray
    rotation: FloatArray
    position_error: FloatArray
    orientation_error: FloatArray
    manipulability: float
    min_singular_value: float
    objective_values: tuple[float, ...]
    null_space_velocity: FloatArray
    saturated: tuple[int, ...] = ()
    task_scales: tuple[float, ...] = ()
    dropped_levels: tuple[int, ...] = ()
    task_damping_sq: float = 0.0


class ClikController:
    """Closed-loop inverse kinematics at velocity level for one serial chain.

    Args:
        chain: The arm.
        solver: ``"pinv"`` (eq. 6), ``"dls"`` (eq. 7), or a hard solver: ``"sns"``
            (prioritised, :mod:`pyclik.control.sns`) or ``"qp"`` (weighted, daqp,
            :mod:`pyclik.control.qp`).
        gains: K_p, the diagonal of the gain matrix [1/s]: 6 values, position first, or one
            value for all.
        damping_sq: λ² of the DLS inverse (ignored by ``"pinv"``); for ``"sns"`` λ²_max
            of the adaptive damping, for ``"qp"`` the weight δ of ``‖θ̇‖²``; default
            :data:`~pyclik.control.solvers.DEFAULT_DAMPING_SQ`.
        objectives: Secondary objectives projected onto the null space; empty for none.
            ``"qp"`` takes none.
        orientation_feedback: ``"log"`` (default) or the paper's ``"euler"``.
        priorities: Task names (:class:`TaskName`) in decreasing priority, for ``"sns"``
            levels and for ``"qp"`` the weighted terms: ``("position", "orientation")`` or
            ``("pose",)`` (default).
        task_weights: ``"qp"``: a weight > 0 per entry of ``priorities``; default all 1.
        acceleration_limit: a_max [rad/s²] of the box, one value or one per joint; None
            (default) for none. Then :meth:`step` needs ``previous_velocity``.
        damping_threshold: ε [units of J] of ``"sns"``'s adaptive damping: σ_min below it
            is damped (Chiaverini et al. 1994).
        curvature_compensation: Hard solvers: subtract the predicted curvature of the
            forward kinematics over one period, ``ρ(q, θ̇_prev dt)/dt``, from the task
            velocity (module docstring). None (default): on for the hard solvers, off for
            the soft ones, which do not take it.

    Raises:
        InvalidInputError: On an unknown solver, feedback or task name, gains of the wrong
            size or sign, a negative λ², an objective built for another number of joints,
            objectives with ``"qp"``, weights of the wrong size or sign, a non-positive
            acceleration limit or ε, or curvature compensation asked of a soft solver.
    """

    def __init__(
        self,
        chain: SerialChain,
        *,
        solver: str = SolverKind.DAMPED_LEAST_SQUARES,
        gains: Sequence[float] | FloatArray | float = 1.0,
        damping_sq: float = DEFAULT_DAMPING_SQ,
        objectives: Sequence[Objective] = (),
        orientation_feedback: str = OrientationFeedback.LOG,
        priorities: Sequence[str] = (TaskName.POSE,),
        task_weights: Sequence[float] | FloatArray | None = None,
        acceleration_limit: Sequence[float] | FloatArray | float | None = None,
        damping_threshold: float = DEFAULT_THRESHOLD,
        curvature_compensation: bool | None = None,
    ) -> None:
        self.chain = chain
        self.solver = SolverKind(as_choice("solver", solver, tuple(SolverKind)))
        self.gains = as_gain_vector("gains (K_p) [1/s]", gains, 6)
        self.damping_sq = as_non_negative("damping_sq (λ²)", damping_sq)
        self.orientation_feedback = OrientationFeedback(
            as_choice("orientation_feedback", orientation_feedback, tuple(OrientationFeedback))
        )
        for objective in objectives:
            if objective.dof is not None and objective.dof != chain.dof:
                raise InvalidInputError(
                    f"objectives: {objective.name} is defined for {objective.dof} joints, "
                    f"but {chain.name} has {chain.dof}"
                )
        self.objectives = tuple(objectives)
        self.priorities = check_priorities(priorities)
        if self.solver is SolverKind.QP and self.objectives:
            raise InvalidInputError(
                f"objectives: the weighted QP takes no secondary objectives, got "
                f"{[o.name for o in self.objectives]}; use solver='sns'"
            )
        levels = len(self.priorities)
        self.task_weights = (
            np.ones(levels)
            if task_weights is None
            else as_positive_limits("task_weights", task_weights, levels)
        )
        if not np.all(np.isfinite(self.task_weights)):
            raise InvalidInputError(
                f"task_weights: expected finite weights, got {self.task_weights.tolist()}"
            )
        self.acceleration_limit = (
            None
            if acceleration_limit is None
            else as_positive_limits("acceleration_limit [rad/s²]", acceleration_limit, chain.dof)
        )
        self.damping_threshold = as_positive("damping_threshold (ε)", damping_threshold)
        if curvature_compensation is not None and not isinstance(curvature_compensation, bool):
            raise InvalidInputError(
                f"curvature_compensation: expected True, False or None, got "
                f"{curvature_compensation!r}"
            )
        if curvature_compensation and not self.hard:
            raise InvalidInputError(
                f"curvature_compensation: only the hard solvers ('sns', 'qp') take it; "
                f"solver {str(self.solver)!r} keeps the paper's eq. (6)-(7)"
            )
        self.curvature_compensation = (
            self.hard if curvature_compensation is None else curvature_compensation
        )

    @property
    def hard(self) -> bool:
        """Whether the solver keeps θ̇ in the box by construction (``"sns"``, ``"qp"``)."""
        return self.solver in HARD_SOLVERS

    def step(
        self,
        q: FloatArray,
        desired: TrajectorySample,
        dt: float | None = None,
        previous_velocity: FloatArray | None = None,
        *,
        box_position: FloatArray | None = None,
    ) -> StepResult:
        """Compute the joint velocity at measured joint positions ``q`` [rad].

        The per-cycle hot path: ``q`` goes to the compiled kinematics, so it is checked to
        be a float64 vector of the chain's size (converted where it is not; its values are
        not checked: :meth:`SerialChain.check_configuration` does for user input), and
        ``desired`` to be a :class:`TrajectorySample`, which checks its own arrays.

        Args:
            q: Measured joint positions [rad], (n,).
            desired: Desired pose and twist from the trajectory.
            dt: Control period [s]; the hard solvers need it for the box, the others
                ignore it.
            previous_velocity: θ̇ of the last period [rad/s], (n,); needed with an
                acceleration limit; with curvature compensation, the prediction of θ̇
                (None: no compensation); ignored otherwise.
            box_position: Hard solvers: the joint positions [rad], (n,), the box's position
                and braking bounds are taken at; default ``q``. A loop that integrates a
                reference the arm lags behind (a servo, a delay) passes that reference, so
                that ``reference + θ̇ dt`` stays inside the limits whatever the lag.

        Returns:
            The joint velocity and the step's diagnostics.

        Raises:
            InvalidInputError: ``desired`` not a :class:`TrajectorySample`, a ``q`` of the
                wrong size or not real numbers; a hard solver without ``dt``, or with an
                acceleration limit and no ``previous_velocity``.
            NumericalError: The joint velocity is not finite; no command is returned.
        """
        if not isinstance(desired, TrajectorySample):
            raise InvalidInputError(
                f"{self.chain.name}: desired: expected a TrajectorySample, got "
                f"{type(desired).__name__}"
            )
        shape = (self.chain.dof,)
        if not is_kernel_array(q, shape):
            q = as_kernel_array(f"{self.chain.name}: q [rad]", q, shape)
        frames, tool_pose = forward_kinematics_kernel(
            self.chain.placements, self.chain.kernel_axes, self.chain.tool, q
        )
        jacobian = jacobian_kernel(frames, self.chain.kernel_axes, tool_pose)
        svd = thin_svd(jacobian)
        position = tool_pose[:3, 3]
        rotation = tool_pose[:3, :3]

        position_error = desired.position - position
        orientation_error = rotation_error(desired.rotation, rotation)
        pose_error = np.empty(6)
        pose_error[:3] = position_error
        if self.orientation_feedback is OrientationFeedback.LOG:
            pose_error[3:] = orientation_error
        else:
            pose_error[3:] = wrap_angle(desired.euler - euler_zyx(rotation))

        task = desired.twist + self.gains * pose_error
        values = []
        secondary = np.zeros(self.chain.dof)
        for objective in self.objectives:
            value, gradient = objective.evaluate(q, jacobian, svd)
            values.append(value)
            secondary += (int(objective.sense) * objective.gain) * gradient
        hard: dict[str, Any] = {}
        if self.hard:
            joint_velocity, hard = self._hard_solve(
                q,
                tool_pose,
                jacobian,
                task,
                secondary,
                dt,
                previous_velocity,
                q if box_position is None else box_position,
            )
            null_space_velocity = np.zeros_like(q)
        else:
            if self.solver is SolverKind.PSEUDOINVERSE:
                inverse = pseudoinverse(svd)
            else:
                inverse = damped_least_squares(svd, self.damping_sq)
            null_space_velocity = (
                null_space_projector(svd) @ secondary if self.objectives else np.zeros_like(q)
            )
            joint_velocity = inverse @ task + null_space_velocity
        if not np.all(np.isfinite(joint_velocity)):
            raise NumericalError(
                f"{self.chain.name}: the CLIK step gave a non-finite joint velocity at "
                f"t = {desired.time:g} s, q = {q.tolist()} (gains, β or λ² too large for the "
                "control period, or a singular configuration with the pseudoinverse)"
            )
        sigma = svd[1]
        return StepResult(
            joint_velocity=joint_velocity,
            position=position.copy(),
            rotation=rotation.copy(),
            position_error=position_error,
            orientation_error=orientation_error,
            manipulability=manipulability_from_singular_values(sigma, 6),
            min_singular_value=float(sigma[-1]),
            objective_values=tuple(values),
            null_space_velocity=null_space_velocity,
            **hard,
        )

    def _hard_solve(
        self,
        q: FloatArray,
        tool_pose: FloatArray,
        jacobian: FloatArray,
        task: FloatArray,
        secondary: FloatArray,
        dt: float | None,
        previous_velocity: FloatArray | None,
        box_position: FloatArray,
    ) -> tuple[FloatArray, dict[str, Any]]:
        """θ̇ of ``"sns"`` or ``"qp"`` inside the box, and the step's hard-limit diagnostics."""
        if dt is None:
            raise InvalidInputError(
                f"{self.chain.name}: solver {str(self.solver)!r} needs the control period "
                "dt [s] for its joint-velocity box, got None"
            )
        lower, upper = velocity_box(
            box_position,
            self.chain.lower,
            self.chain.upper,
            self.chain.velocity_limits,
            dt,
            previous_velocity=previous_velocity if self.acceleration_limit is not None else None,
            a_max=self.acceleration_limit,
        )
        if self.curvature_compensation and previous_velocity is not None:
            task = task - self.curvature_remainder(q, tool_pose, jacobian, previous_velocity, dt)
        tasks = [
            (jacobian[list(TASK_ROWS[name])], task[list(TASK_ROWS[name])])
            for name in self.priorities
        ]
        if self.solver is SolverKind.QP:
            solution = qp_solve(
                tasks, lower, upper, weights=self.task_weights, damping=self.damping_sq
            ).joint_velocity
            scales: tuple[float, ...] = ()
            dropped: tuple[int, ...] = ()
            damping_sq = 0.0
        else:
            result = sns_solve(
                tasks,
                lower,
                upper,
                secondary=secondary if self.objectives else None,
                threshold=self.damping_threshold,
                max_damping_sq=self.damping_sq,
            )
            solution = result.joint_velocity
            scales = tuple(float(s) for s in result.task_scales)
            dropped = result.dropped_levels
            damping_sq = float(np.max(result.damping_sq[: len(tasks)]))
        at_bound = (np.abs(solution - lower) <= SATURATION_TOLERANCE) | (
            np.abs(solution - upper) <= SATURATION_TOLERANCE
        )
        saturated = tuple(int(j) for j in np.flatnonzero(at_bound))
        return solution, {
            "saturated": saturated,
            "task_scales": scales,
            "dropped_levels": dropped,
            "task_damping_sq": damping_sq,
        }

    def curvature_remainder(
        self,
        q: FloatArray,
        tool_pose: FloatArray,
        jacobian: FloatArray,
        velocity: FloatArray,
        dt: float,
    ) -> FloatArray:
        """``ρ(q, θ̇ dt)/dt`` [m/s, rad/s], (6,): what one period at θ̇ moves the tool beyond ``J θ̇``.

        ``ρ = [p(q + θ̇ dt) − p(q), log(R(q + θ̇ dt) R(q)ᵀ)] − J θ̇ dt``, the remainder of the
        first-order Taylor expansion of the forward kinematics (module docstring).

        Args:
            q: Joint positions [rad], (n,).
            tool_pose: The tool pose at ``q``, (4, 4).
            jacobian: J at ``q``, (6, n).
            velocity: θ̇ held for the period [rad/s], (n,).
            dt: The period [s].
        """
        _, moved = forward_kinematics_kernel(
            self.chain.placements, self.chain.kernel_axes, self.chain.tool, q + velocity * dt
        )
        remainder = np.empty(6)
        remainder[:3] = moved[:3, 3] - tool_pose[:3, 3]
        remainder[3:] = rotation_error(moved[:3, :3], tool_pose[:3, :3])
        result: FloatArray = remainder / dt - jacobian @ velocity
        return result
