"""The paper as one user of the library: its humanoid, its numbers, its experiments.

:mod:`~pyclik.paper.humanoid` builds Table I's two arms, :mod:`~pyclik.paper.parameters`
holds Table II's numbers with the project's readings (``docs/paper.md``). The experiments
(the two simulation sets, the claims, the β sweep, the θ1 floor and the report) load on
first use from their own modules, so ``import pyclik.paper`` stays light.
"""

from pyclik.paper.humanoid import SIDES, HumanoidDimensions, Side, humanoid_arm, humanoid_upper_body
from pyclik.paper.parameters import (
    DAMPING_SQ,
    DURATION,
    ELLIPSE_CENTER,
    ELLIPSE_FIRST_AXIS,
    ELLIPSE_SEMI_AXES,
    GAINS_KP1,
    GAINS_KP2,
    P_INITIAL,
    R_FINAL_PRINTED,
    R_INITIAL,
    RATE_HZ,
    THETA1_LIMITS,
    ellipse_trajectory,
    for_side,
    motion_path_defaults,
)

__all__ = [
    "DAMPING_SQ",
    "DURATION",
    "ELLIPSE_CENTER",
    "ELLIPSE_FIRST_AXIS",
    "ELLIPSE_SEMI_AXES",
    "GAINS_KP1",
    "GAINS_KP2",
    "P_INITIAL",
    "RATE_HZ",
    "R_FINAL_PRINTED",
    "R_INITIAL",
    "SIDES",
    "THETA1_LIMITS",
    "HumanoidDimensions",
    "Side",
    "ellipse_trajectory",
    "for_side",
    "humanoid_arm",
    "humanoid_upper_body",
    "motion_path_defaults",
]
