"""Compiled rotation kernels shared by the single-arm step, the tasks and the stack's step.

They sit in the geometry layer so that every compiled step above it, the single arm's
(:mod:`pyclik.control.compiled`) and the stack's tasks (:mod:`pyclik.tasks.frame`), uses
the one log map, mirroring :func:`pyclik.geometry.rotations.so3_log` and its thresholds.
"""

from __future__ import annotations

import math

import numpy as np

from pyclik._jit import jit
from pyclik.geometry.rotations import _NEAR_PI, _SMALL_ANGLE
from pyclik.typing import FloatArray


@jit
def so3_log_of_product(desired: FloatArray, actual: FloatArray, out: FloatArray) -> None:
    """``log(R_d Rᵀ)`` [rad] into ``out``, as :func:`pyclik.geometry.rotations.rotation_error`."""
    r = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            r[a, b] = (
                desired[a, 0] * actual[b, 0]
                + desired[a, 1] * actual[b, 1]
                + desired[a, 2] * actual[b, 2]
            )
    s0 = 0.5 * (r[2, 1] - r[1, 2])
    s1 = 0.5 * (r[0, 2] - r[2, 0])
    s2 = 0.5 * (r[1, 0] - r[0, 1])
    sin_theta = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    cos_theta = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    theta = math.atan2(sin_theta, cos_theta)
    if theta < _SMALL_ANGLE:
        factor = 1.0 + theta * theta / 6.0
    elif math.pi - theta > _NEAR_PI:
        factor = theta / sin_theta
    else:
        # Near π the axis comes from the symmetric part, as in so3_log.
        best = 0
        for a in range(1, 3):
            if r[a, a] > r[best, best]:
                best = a
        column = np.empty(3)
        for a in range(3):
            column[a] = 0.5 * (r[a, best] + r[best, a]) - (cos_theta if a == best else 0.0)
        norm = math.sqrt(column[0] ** 2 + column[1] ** 2 + column[2] ** 2)
        sign = 1.0 if column[0] * s0 + column[1] * s1 + column[2] * s2 >= 0.0 else -1.0
        for a in range(3):
            out[a] = sign * theta * column[a] / norm
        return
    out[0], out[1], out[2] = s0 * factor, s1 * factor, s2 * factor
