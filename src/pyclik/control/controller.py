"""The CLIK step at velocity level (Section IV, eq. 6–7), as a stack of one tool task.

``θ̇ = J#(θ) (V_d + K_p (X_d − X)) + N(J) θ̇₀`` with ``J#`` the pseudoinverse or the
damped least-squares inverse, ``N = I − J⁺J`` and ``θ̇₀ = Σ sense·β·∇f`` over the
secondary objectives.

The hard solvers solve the same task velocity ``v = V_d + K_p (X_d − X)`` inside the box of
:func:`pyclik.control.bounds.velocity_box` (the chain's position and velocity limits, an
optional acceleration limit): ``"sns"`` as a stack of tasks with strict priorities, θ̇₀ the
last level (:func:`pyclik.control.sns.sns_solve`), ``"qp"`` as one weighted least-squares
cost (:func:`pyclik.control.qp.weighted_qp_matrices`, daqp, without θ̇₀). A joint without a
limit has an infinite box on that side.

:class:`ClikController` is a :class:`~pyclik.stack.Stack` on the chain's one-branch tree
(:meth:`~pyclik.robot.tree.KinematicTree.from_chains`): one
:class:`~pyclik.tasks.frame.FrameTask` on the tool per priority level, fed the trajectory's
sample and twist each step, the :class:`~pyclik.limits.box.JointBox` for the hard solvers
and the objectives as the stack's; :meth:`ClikController.step` is :meth:`Stack.solve`. The
kinematics are the chain's kernels (:func:`~pyclik.robot.kinematics.forward_kinematics_kernel`,
which the tree's agree with to 1e-16), so that the paper's numbers stay the same to the
last bit. The soft solvers take one 6-D level whatever the priorities, the paper's eq. (6)–(7).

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
paper's eq. (6)–(7) unchanged and take no compensation. The stack computes it
(:meth:`pyclik.stack.Stack.curvature_remainder`), for any frame-like task.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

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
from pyclik.control.objectives import Objective
from pyclik.control.sns import DEFAULT_THRESHOLD
from pyclik.control.solvers import DEFAULT_DAMPING_SQ, HARD_SOLVERS, SolverKind
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.geometry.rotations import rotation_error
from pyclik.limits.box import JointBox
from pyclik.robot.chain import SerialChain
from pyclik.robot.configuration import Configuration
from pyclik.robot.kinematics import (
    forward_kinematics_kernel,
    manipulability_from_singular_values,
    thin_svd,
)
from pyclik.robot.tree import KinematicTree
from pyclik.stack.stack import Stack, StackResult
from pyclik.tasks.frame import (
    FIRST_ROW,
    ROW_COUNT,
    ROW_NAMES,
    FrameRows,
    FrameTask,
    pose_error,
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


class ChainConfiguration(Configuration):
    """A chain's one-branch tree at ``q``, its forward pass by the chain's own kernels.

    The tree's pass (:class:`~pyclik.robot.configuration.Configuration`) agrees with the
    chain's :func:`~pyclik.robot.kinematics.forward_kinematics_kernel` to 1e-16, not to the
    last bit; this one takes the chain's, so that the single arm's stack computes today's
    numbers exactly (the tree's Jacobian kernel on these poses is the chain's Jacobian bit
    for bit).

    Args:
        tree: ``KinematicTree.from_chains([chain])``: the base, one frame per joint, the tool.
        chain: The chain.
        q: Joint positions [rad], (n,), float64 (unchecked: the controller checked it).
    """

    def __init__(self, tree: KinematicTree, chain: SerialChain, q: FloatArray) -> None:
        self.tree = tree
        self.chain = chain
        self.q = q
        frames, tool_pose = forward_kinematics_kernel(
            chain.placements, chain.kernel_axes, chain.tool, q
        )
        n = chain.dof
        self.joint_poses = np.empty((n + 1, 4, 4))
        self.joint_poses[:n] = frames
        self.joint_poses[n] = np.eye(4)
        # from_chains' frames: the base, one per joint (at the joint), then the tool.
        self.frame_poses = np.empty((n + 2, 4, 4))
        self.frame_poses[0] = np.eye(4)
        self.frame_poses[1 : n + 1] = frames
        self.frame_poses[n + 1] = tool_pose

    @property
    def tool_pose(self) -> FloatArray:
        """The chain's tool pose, (4, 4) [m]."""
        pose: FloatArray = self.frame_poses[-1]
        return pose

    def integrate(self, displacement: FloatArray) -> ChainConfiguration:
        """The configuration at ``q + displacement`` (:meth:`Configuration.integrate`)."""
        return ChainConfiguration(self.tree, self.chain, self.q + displacement)


def chain_tree(chain: SerialChain) -> KinematicTree:
    """The one-branch tree of ``chain`` whose tool frame is its last frame.

    The base frame is named ``base`` and the tool ``tool``, each with underscores added
    where a joint of the chain has that name already.
    """
    taken = set(chain.joint_names)

    def free(name: str) -> str:
        while name in taken:
            name += "_"
        return name

    return KinematicTree.from_chains(
        [chain], name=chain.name, base=free("base"), tool_frames=[free("tool")]
    )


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
        self.tree = chain_tree(chain)
        """The chain as a one-branch tree: the stack's robot."""
        self.tool_tasks = self._tool_tasks()
        """The stack's tasks: the tool, one per priority level (one 6-D level if soft)."""
        self.stack = self._stack()
        """The stack whose :meth:`~pyclik.stack.Stack.solve` is :meth:`step`."""

    def _tool_tasks(self) -> tuple[FrameTask, ...]:
        """One FrameTask on the tool per level: the priorities (hard), one pose (soft)."""
        tool = self.tree.frame_names[-1]
        names = self.priorities if self.hard else (TaskName.POSE,)
        tasks = []
        for k, name in enumerate(names):
            first = FIRST_ROW[ROW_NAMES[name]]
            gains = self.gains[first : first + ROW_COUNT[ROW_NAMES[name]]]
            tasks.append(
                FrameTask(
                    tool,
                    rows=str(name),
                    gain=gains,
                    # Only the QP weighs its terms; SNS would scale a level's rows by sqrt(w).
                    weight=float(self.task_weights[k]) if self.solver is SolverKind.QP else 1.0,
                    name=f"{self.chain.name} tool {name}",
                    orientation_feedback=str(self.orientation_feedback),
                )
            )
        return tuple(tasks)

    def _stack(self) -> Stack:
        whole = len(self.tool_tasks) == 1 and self.tool_tasks[0].rows == 6
        pose = () if whole else (FrameTask(self.tree.frame_names[-1], name="tool pose"),)
        limits = (JointBox(self.acceleration_limit, name=f"{self.chain.name} joint box"),)
        return Stack(
            self.tree,
            [[task] for task in self.tool_tasks],
            limits=limits if self.hard else (),
            objectives=self.objectives,
            threshold=self.damping_threshold,
            damping_sq=self.damping_sq,
            # The manipulability's Hessian reads the tool's whole J, linear rows first.
            objective_tasks=None if len(pose) == 0 else pose,
            # A chain of fewer than six joints gets the least squares of its pose, as eq. (6).
            allow_overdetermined=True,
            curvature_compensation=self.curvature_compensation,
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
        configuration = ChainConfiguration(self.tree, self.chain, q)
        for task in self.tool_tasks:
            task.follow(desired)
        result = self._solve(configuration, dt, previous_velocity, box_position)
        joint_velocity = result.joint_velocity
        if not np.all(np.isfinite(joint_velocity)):
            raise NumericalError(
                f"{self.chain.name}: the CLIK step gave a non-finite joint velocity at "
                f"t = {desired.time:g} s, q = {q.tolist()} (gains, β or λ² too large for the "
                "control period, or a singular configuration with the pseudoinverse)"
            )
        tool_pose = configuration.tool_pose
        sigma = thin_svd(configuration.frame_jacobian(self.tree.frame_names[-1]))[1]
        position_error, orientation_error = self._pose_errors(result, desired, tool_pose)
        return StepResult(
            joint_velocity=joint_velocity,
            position=tool_pose[:3, 3].copy(),
            rotation=tool_pose[:3, :3].copy(),
            position_error=position_error,
            orientation_error=orientation_error,
            manipulability=manipulability_from_singular_values(sigma, 6),
            min_singular_value=float(sigma[-1]),
            objective_values=result.objective_values,
            null_space_velocity=result.null_space_velocity,
            saturated=result.saturated,
            task_scales=result.level_scales,
            dropped_levels=result.dropped_levels,
            task_damping_sq=max(result.level_damping_sq, default=0.0),
        )

    def _pose_errors(
        self, result: StackResult, desired: TrajectorySample, tool_pose: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``p_d − p`` and ``log(R_d Rᵀ)``: the tool tasks' own errors where they have them."""
        position_error: FloatArray | None = None
        orientation_error: FloatArray | None = None
        for task, error in zip(self.tool_tasks, result.task_errors, strict=True):
            if task.mode is not FrameRows.ORIENTATION:
                position_error = error[:3]
            if task.mode is not FrameRows.POSITION and not task.euler_feedback:
                orientation_error = error[-3:]
        if position_error is None:
            position_error = desired.position - tool_pose[:3, 3]
        if orientation_error is None:
            orientation_error = rotation_error(desired.rotation, tool_pose[:3, :3])
        return position_error, orientation_error

    def _solve(
        self,
        configuration: ChainConfiguration,
        dt: float | None,
        previous_velocity: FloatArray | None,
        box_position: FloatArray | None,
    ) -> StackResult:
        """The stack's step; the hard solvers' period, last velocity and box position."""
        if not self.hard:
            return self.stack.solve(configuration, solver=self.solver)
        if dt is None:
            raise InvalidInputError(
                f"{self.chain.name}: solver {str(self.solver)!r} needs the control period "
                "dt [s] for its joint-velocity box, got None"
            )
        if self.acceleration_limit is not None and previous_velocity is None:
            raise InvalidInputError(
                f"{self.chain.name}: previous_velocity [rad/s]: expected the last period's θ̇ "
                "(n,) with an acceleration limit, got None"
            )
        # θ̇_prev is read only by the acceleration limit and the compensation, as documented.
        wanted = self.acceleration_limit is not None or self.curvature_compensation
        return self.stack.solve(
            configuration,
            dt,
            solver=self.solver,
            previous_velocity=previous_velocity if wanted else None,
            box_position=box_position,
        )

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
        first-order Taylor expansion of the forward kinematics (module docstring), which
        the stack subtracts in :meth:`step` (:meth:`pyclik.stack.Stack.curvature_remainder`).

        Args:
            q: Joint positions [rad], (n,).
            tool_pose: The tool pose at ``q``, (4, 4).
            jacobian: J at ``q``, (6, n).
            velocity: θ̇ held for the period [rad/s], (n,).
            dt: The period [s].
        """
        moved = ChainConfiguration(self.tree, self.chain, q + velocity * dt).tool_pose
        result: FloatArray = pose_error(moved, tool_pose, FrameRows.POSE) / dt - jacobian @ velocity
        return result
