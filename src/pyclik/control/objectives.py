"""Secondary objectives projected onto the null space (Section IV-B, gradient projection).

Each objective returns its value and gradient at the current configuration and knows
whether it is maximised or minimised; its gain β [rad/s per unit gradient] sets the speed
of the optimisation. The controller adds ``N · Σ sense·β·∇f`` to the joint velocity, so a
list of objectives is a weighted sum and an empty list is "no secondary objective".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import Protocol

import numpy as np

from pyclik._validation import as_non_negative
from pyclik.errors import InvalidInputError
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import Svd, manipulability_kernel
from pyclik.typing import FloatArray


class Sense(IntEnum):
    """Direction of the gradient step: ``θ̇₀ = sense · β · ∇f``."""

    MAXIMISE = 1
    MINIMISE = -1


class Objective(Protocol):
    """A scalar function of the configuration with an analytic gradient."""

    @property
    def name(self) -> str:
        """Short name used in diagnostics and reports."""
        ...

    @property
    def sense(self) -> Sense:
        """Whether the objective is maximised or minimised."""
        ...

    @property
    def gain(self) -> float:
        """β ≥ 0, the step size of the gradient projection [rad/s per unit gradient]."""
        ...

    @property
    def dof(self) -> int | None:
        """Number of joints the objective is defined for, or None for any chain."""
        ...

    def evaluate(self, q: FloatArray, jacobian: FloatArray, svd: Svd) -> tuple[float, FloatArray]:
        """Return ``(f(q), ∇f(q))``.

        Args:
            q: Configuration [rad], (n,).
            jacobian: Its geometric Jacobian, (6, n).
            svd: The Jacobian's thin SVD, computed once per step by the controller.
        """
        ...


@dataclass(frozen=True)
class Manipulability:
    """Maximise Yoshikawa's manipulability ``w = sqrt(det(J Jᵀ))``: ``θ̇₀ = +β ∂w/∂θ`` (eq. 8–9).

    Attributes:
        gain: β ≥ 0.
    """

    gain: float
    name: str = "manipulability"
    sense: Sense = Sense.MAXIMISE

    def __post_init__(self) -> None:
        as_non_negative("Manipulability.gain (β)", self.gain)

    @property
    def dof(self) -> None:
        """Defined for any chain."""
        return None

    def evaluate(self, q: FloatArray, jacobian: FloatArray, svd: Svd) -> tuple[float, FloatArray]:
        """Return ``(w, ∂w/∂q)``; the gradient is analytic (kinematic Hessian)."""
        return manipulability_kernel(jacobian, svd)


@dataclass(frozen=True, eq=False)
class JointLimitAvoidance:
    """Minimise ``W = Σ ((θ − θ_mean)/(θ_max − θ_min))²`` over limited joints (eq. 10).

    The cost is minimised, so ``θ̇₀ = −β ∂W/∂θ``: eq. (11) prints ``+β``, which would drive
    the joints *towards* their limits (docs/paper.md). Joints whose limits are infinite do not
    contribute.

    Attributes:
        lower: θ_min per joint [rad], (n,), ``-inf`` for none.
        upper: θ_max per joint [rad], (n,), ``+inf`` for none.
        gain: β ≥ 0.
    """

    lower: FloatArray
    upper: FloatArray
    gain: float
    name: str = "joint_limits"
    sense: Sense = Sense.MINIMISE
    _mean: FloatArray = field(init=False, repr=False)
    _inverse_span: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        as_non_negative("JointLimitAvoidance.gain (β)", self.gain)
        lower = np.array(self.lower, dtype=np.float64)
        upper = np.array(self.upper, dtype=np.float64)
        if lower.ndim != 1 or lower.shape != upper.shape:
            raise InvalidInputError(
                f"JointLimitAvoidance: expected lower and upper of equal length, got shapes "
                f"{lower.shape} and {upper.shape}"
            )
        if np.any(np.isnan(lower)) or np.any(np.isnan(upper)):
            raise InvalidInputError(
                f"JointLimitAvoidance: expected numbers or ±inf as limits, got NaN in "
                f"lower = {lower.tolist()}, upper = {upper.tolist()}"
            )
        limited = np.isfinite(lower) & np.isfinite(upper)
        if not np.any(limited):
            raise InvalidInputError(
                "JointLimitAvoidance: expected at least one joint with finite lower and upper "
                f"limits, got lower = {lower.tolist()}, upper = {upper.tolist()}"
            )
        if np.any(upper[limited] <= lower[limited]):
            raise InvalidInputError(
                f"JointLimitAvoidance: expected upper > lower, got lower = {lower.tolist()}, "
                f"upper = {upper.tolist()}"
            )
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        safe_lower = np.where(limited, lower, 0.0)
        safe_upper = np.where(limited, upper, 0.0)
        object.__setattr__(self, "_mean", 0.5 * (safe_lower + safe_upper))
        span = np.where(limited, safe_upper - safe_lower, 1.0)
        object.__setattr__(self, "_inverse_span", np.where(limited, 1.0 / span, 0.0))

    @property
    def dof(self) -> int:
        """Number of joints the limits are given for."""
        return int(self.lower.shape[0])

    @property
    def normalisation(self) -> tuple[FloatArray, FloatArray]:
        """``(θ_mean, 1/(θ_max − θ_min))`` per joint [rad, 1/rad], 0 where unlimited."""
        return self._mean, self._inverse_span

    @classmethod
    def from_chain(cls, chain: SerialChain, gain: float) -> JointLimitAvoidance:
        """Use the chain's finite position limits."""
        return cls(chain.lower, chain.upper, gain)

    def evaluate(self, q: FloatArray, jacobian: FloatArray, svd: Svd) -> tuple[float, FloatArray]:
        """Return ``(W, ∂W/∂θ)`` with ``∂W/∂θ_i = 2(θ_i − θ_mean,i)/(θ_max,i − θ_min,i)²``."""
        scaled = (q - self._mean) * self._inverse_span
        return float(scaled @ scaled), 2.0 * scaled * self._inverse_span
