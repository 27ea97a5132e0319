"""Compiled rotation kernels shared by the single-arm step, the tasks and the stack's step.

They sit in the geometry layer so that every compiled step above it, the single arm's
(:mod:`pyclik.control.compiled`) and the stack's tasks (:mod:`pyclik.tasks.frame`), uses
the one log map, mirroring :func:`pyclik.geometry.rotations.so3_log` and its thresholds.
"""

from __future__ import annotations

import math

from pyclik._jit import inline_jit, no_allocation_jit
from pyclik.geometry.rotations import _NEAR_PI, _SMALL_ANGLE
from pyclik.typing import FloatArray


@no_allocation_jit
def so3_log_of_product(desired: FloatArray, actual: FloatArray, out: FloatArray) -> None:
    """``log(R_d Rᵀ)`` [rad] into ``out``, as :func:`pyclik.geometry.rotations.rotation_error`.

    The product is held in scalars: the compiled stack's steps run without numba's runtime
    and this kernel, which each frame task's fill calls, allocates nothing.
    """
    r00, r01, r02 = _row_times_transposed(desired, actual, 0)
    r10, r11, r12 = _row_times_transposed(desired, actual, 1)
    r20, r21, r22 = _row_times_transposed(desired, actual, 2)
    s0 = 0.5 * (r21 - r12)
    s1 = 0.5 * (r02 - r20)
    s2 = 0.5 * (r10 - r01)
    sin_theta = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    cos_theta = 0.5 * (r00 + r11 + r22 - 1.0)
    theta = math.atan2(sin_theta, cos_theta)
    if theta < _SMALL_ANGLE:
        factor = 1.0 + theta * theta / 6.0
    elif math.pi - theta > _NEAR_PI:
        factor = theta / sin_theta
    else:
        # Near π the axis comes from the symmetric part, as in so3_log: the column of
        # (R + Rᵀ)/2 − cos θ I at the largest diagonal entry (the first of equals).
        if r00 >= r11 and r00 >= r22:
            c0, c1, c2 = r00 - cos_theta, 0.5 * (r10 + r01), 0.5 * (r20 + r02)
        elif r11 >= r22:
            c0, c1, c2 = 0.5 * (r01 + r10), r11 - cos_theta, 0.5 * (r21 + r12)
        else:
            c0, c1, c2 = 0.5 * (r02 + r20), 0.5 * (r12 + r21), r22 - cos_theta
        norm = math.sqrt(c0**2 + c1**2 + c2**2)
        sign = 1.0 if c0 * s0 + c1 * s1 + c2 * s2 >= 0.0 else -1.0
        out[0] = sign * theta * c0 / norm
        out[1] = sign * theta * c1 / norm
        out[2] = sign * theta * c2 / norm
        return
    out[0], out[1], out[2] = s0 * factor, s1 * factor, s2 * factor


@inline_jit
def _row_times_transposed(
    desired: FloatArray, actual: FloatArray, a: int
) -> tuple[float, float, float]:
    """Row ``a`` of ``R_d Rᵀ``."""
    return (
        desired[a, 0] * actual[0, 0] + desired[a, 1] * actual[0, 1] + desired[a, 2] * actual[0, 2],
        desired[a, 0] * actual[1, 0] + desired[a, 1] * actual[1, 1] + desired[a, 2] * actual[1, 2],
        desired[a, 0] * actual[2, 0] + desired[a, 1] * actual[2, 1] + desired[a, 2] * actual[2, 2],
    )
