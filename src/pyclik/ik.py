"""Positional inverse kinematics: :mod:`pyclik.control.ik` under a short name.

``from pyclik.ik import solve_ik`` is ``from pyclik.control.ik import solve_ik``.
"""

from pyclik.control.ik import (
    DEFAULT_ANGLE_TOLERANCE,
    DEFAULT_MAX_ITERATIONS,
    DEFAULT_POSITION_TOLERANCE,
    DEFAULT_RESTARTS,
    IkBatchResult,
    IkResult,
    IkSolver,
    solve_ik,
    solve_ik_batch,
)

__all__ = [
    "DEFAULT_ANGLE_TOLERANCE",
    "DEFAULT_MAX_ITERATIONS",
    "DEFAULT_POSITION_TOLERANCE",
    "DEFAULT_RESTARTS",
    "IkBatchResult",
    "IkResult",
    "IkSolver",
    "solve_ik",
    "solve_ik_batch",
]
