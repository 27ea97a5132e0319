"""Generalised inverses of the Jacobian and the null-space projector (Section IV-A).

All three come from one thin SVD ``J = U S Vᵀ`` so that a control step factorises the
Jacobian once:

- pseudoinverse ``J⁺ = Jᵀ(J Jᵀ)⁻¹ = V S⁻¹ Uᵀ`` (eq. 2),
- damped least squares ``J* = (JᵀJ + λ²I)⁻¹Jᵀ = V diag(σ/(σ² + λ²)) Uᵀ`` (eq. 3),
- null-space projector ``N = I − J⁺J = I − V_r V_rᵀ`` (eq. 4–5), over the ``r`` singular
  directions that are numerically non-zero.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from pyclik.robot.kinematics import Svd, numerical_rank
from pyclik.typing import FloatArray


class SolverKind(StrEnum):
    """Which generalised inverse solves the primary task."""

    PSEUDOINVERSE = "pinv"
    """Moore–Penrose pseudoinverse, eq. (2) and (6)."""
    DAMPED_LEAST_SQUARES = "dls"
    """Damped least squares (singularity-robust inverse), eq. (3) and (7)."""
    SNS = "sns"
    """Prioritised tasks under the hard joint-velocity box (:mod:`pyclik.control.sns`)."""
    QP = "qp"
    """One weighted QP under the same box, through daqp (:mod:`pyclik.control.qp`)."""


HARD_SOLVERS = frozenset({SolverKind.SNS, SolverKind.QP})
"""The solvers whose θ̇ lies in the box of :mod:`pyclik.control.bounds` by construction."""


DEFAULT_DAMPING_SQ = 1e-3
"""Default λ² of the DLS inverse: small against J Jᵀ's eigenvalues for arms of about a metre
(σ² ≈ 0.01–1), so it damps only near a singularity. Chosen for the library, not taken from
the paper; the paper's λ² (:data:`pyclik.paper.DAMPING_SQ`) happens to be the same value."""


def pseudoinverse(svd: Svd) -> FloatArray:
    """Moore–Penrose pseudoinverse ``J⁺`` (eq. 2), (n, m)."""
    u, sigma, vt = svd
    r = numerical_rank(sigma)
    result: FloatArray = (vt[:r].T / sigma[:r]) @ u[:, :r].T
    return result


def damped_least_squares(svd: Svd, damping_sq: float) -> FloatArray:
    """Damped least-squares inverse ``J* = (JᵀJ + λ²I)⁻¹Jᵀ`` (eq. 3), (n, m).

    Args:
        svd: Thin SVD of J.
        damping_sq: λ² [dimensionless for this paper's mixed units]; 0 gives J⁺ away
            from singularities.
    """
    u, sigma, vt = svd
    result: FloatArray = (vt.T * (sigma / (sigma * sigma + damping_sq))) @ u.T
    return result


def null_space_projector(svd: Svd) -> FloatArray:
    """Orthogonal projector onto the null space of J, ``N = I − J⁺J`` (eq. 4–5), (n, n).

    The paper uses this projector with both inverses, DLS included.
    """
    _, sigma, vt = svd
    r = numerical_rank(sigma)
    n = vt.shape[1]
    row_space = vt[:r]
    result: FloatArray = np.eye(n) - row_space.T @ row_space
    return result
