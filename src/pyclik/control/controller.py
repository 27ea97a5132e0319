"""The CLIK step at velocity level (Section IV, eq. 6–7).

``θ̇ = J#(θ) (V_d + K_p (X_d − X)) + N(J) θ̇₀`` with ``J#`` the pseudoinverse or the
damped least-squares inverse, ``N = I − J⁺J`` and ``θ̇₀ = Σ sense·β·∇f`` over the
secondary objectives.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from pyclik._validation import as_choice, as_gain_vector, as_non_negative
from pyclik.control.objectives import Objective
from pyclik.control.solvers import (
    DEFAULT_DAMPING_SQ,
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
        null_space_velocity: ``N θ̇₀`` [rad/s], (n,).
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


class ClikController:
    """Closed-loop inverse kinematics at velocity level for one serial chain.

    Args:
        chain: The arm.
        solver: ``"pinv"`` (eq. 6) or ``"dls"`` (eq. 7).
        gains: K_p, the diagonal of the gain matrix [1/s]: 6 values, position first, or one
            value for all.
        damping_sq: λ² of the DLS inverse (ignored by ``"pinv"``); default
            :data:`~pyclik.control.solvers.DEFAULT_DAMPING_SQ`.
        objectives: Secondary objectives projected onto the null space; empty for none.
        orientation_feedback: ``"log"`` (default) or the paper's ``"euler"``.

    Raises:
        InvalidInputError: On an unknown solver or feedback name, gains of the wrong size or
            sign, a negative λ², or an objective built for another number of joints.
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

    def step(self, q: FloatArray, desired: TrajectorySample) -> StepResult:
        """Compute the joint velocity at measured joint positions ``q`` [rad].

        ``q`` is trusted to be a finite vector of the chain's size (check user input with
        :meth:`SerialChain.check_configuration`); this is the per-cycle hot path.

        Args:
            q: Measured joint positions [rad], (n,).
            desired: Desired pose and twist from the trajectory.

        Returns:
            The joint velocity and the step's diagnostics.

        Raises:
            NumericalError: The joint velocity is not finite; no command is returned.
        """
        frames, tool_pose = forward_kinematics_kernel(
            self.chain.placements, self.chain.axes, self.chain.tool, q
        )
        jacobian = jacobian_kernel(frames, self.chain.axes, tool_pose)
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

        if self.solver is SolverKind.PSEUDOINVERSE:
            inverse = pseudoinverse(svd)
        else:
            inverse = damped_least_squares(svd, self.damping_sq)
        joint_velocity = inverse @ (desired.twist + self.gains * pose_error)

        values = []
        secondary = np.zeros(self.chain.dof)
        for objective in self.objectives:
            value, gradient = objective.evaluate(q, jacobian, svd)
            values.append(value)
            secondary += (int(objective.sense) * objective.gain) * gradient
        null_space_velocity = (
            null_space_projector(svd) @ secondary if self.objectives else np.zeros_like(q)
        )
        joint_velocity = joint_velocity + null_space_velocity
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
        )
