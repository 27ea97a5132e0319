"""The feasible joint-velocity box of the next control period.

From position limits ``[q_min, q_max]`` [rad], velocity limits ``v_max`` [rad/s] and an
optional acceleration limit ``a_max`` [rad/s²], the box ``lower <= θ̇ <= upper`` that a
velocity held for one period ``dt`` may take (Flacco, De Luca & Khatib, IJRR 2015, the
joint-space bounds ``Q̇_min = max{(Q_min − q)/T, −V_max, −sqrt(2 A_max (q − Q_min))}`` and the
mirror for ``Q̇_max``, with ``θ̇_prev ± A_max T`` for the acceleration):

- position: ``(q_min − q)/dt <= θ̇ <= (q_max − q)/dt`` keeps the next sample inside;
- velocity: ``|θ̇| <= v_max``;
- braking: ``θ̇ <= B(q_max − q)`` and ``θ̇ >= −B(q − q_min)``, so that the arm can still stop
  before the limit decelerating at ``a_max``. ``B(d)`` is the discrete-time form of the
  paper's ``sqrt(2 a d)`` (it tends to it as ``dt → 0``): the largest v whose stopping
  distance ``dt Σ_{j>=0} max(v − j h, 0)`` with ``h = a dt`` is at most d, which is
  ``B(d) = d/(dt (K + 1)) + h K/2`` with ``K = floor((sqrt(1 + 8 d/(h dt)) − 1)/2)``. As the
  stopping distance from ``v − h`` is that from v less ``v dt``, a box that honours it stays
  consistent step after step (the test of braking checks that acceleration never yields);
- acceleration: ``θ̇_prev − a_max dt <= θ̇ <= θ̇_prev + a_max dt``.

**When they conflict**, the rule is a strict order, position > velocity > braking >
acceleration: each later interval narrows the box where the two overlap, and where they do
not, the box collapses onto its end nearest that interval (the later one yields). So the box
is never empty. Inside the limits position and velocity always overlap (both contain 0). A
start outside a limit, say ``q < q_min``, gets ``lower = min((q_min − q)/dt, v_max) > 0``:
it moves back inside, never outward, at most at ``v_max``. Where braking or acceleration
yield, the next sample still respects the position and velocity limits but the step's
acceleration exceeds ``a_max``: this only happens from a state the box could not have
produced (a start outside the limits or moving too fast towards one).

What holds for a start outside, precisely: the joints outside move back, never further out,
at up to ``v_max``, and may exceed ``a_max`` until, and at, the first step computed with
every joint inside its limits (that step may have to brake a joint arriving fast). From
the step after it, ``a_max`` holds at every step, as it does from the first step of a start
inside at rest: ``pyclik.stress`` checks exactly this on every run.

Limits may be infinite: ``q_min = −inf``, ``v_max = +inf`` or ``a_max = +inf`` (or
``a_max=None``) switch that bound off.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pyclik._jit import no_allocation_jit
from pyclik._validation import as_array, as_positive
from pyclik.control._checks import as_interval, as_positive_limits
from pyclik.errors import InvalidInputError
from pyclik.typing import FloatArray

Box = tuple[FloatArray, FloatArray]
"""``(lower, upper)`` joint-velocity bounds [rad/s], each (n,)."""


def velocity_box(
    q: Any,
    q_min: Any,
    q_max: Any,
    v_max: Any,
    dt: float,
    *,
    previous_velocity: Any = None,
    a_max: Any = None,
) -> Box:
    """The feasible joint-velocity box of the next period (numpy reference).

    Args:
        q: Joint positions [rad], (n,).
        q_min: Lower position limits [rad], (n,) or a scalar; −inf for none.
        q_max: Upper position limits [rad], (n,) or a scalar; +inf for none.
        v_max: Velocity limits [rad/s], (n,) or a scalar, > 0; +inf for none.
        dt: Control period [s].
        previous_velocity: θ̇ of the last period [rad/s], (n,); needed with ``a_max``.
        a_max: Acceleration limits [rad/s²], (n,) or a scalar, > 0; None or +inf for none.

    Returns:
        ``(lower, upper)`` [rad/s], with ``lower <= upper`` everywhere.

    Raises:
        InvalidInputError: Wrong shapes, NaN, ``q_min > q_max``, an infinite ``q_min`` of
            +inf (or ``q_max`` of −inf), non-positive ``v_max``, ``a_max`` or ``dt``, or
            ``a_max`` without ``previous_velocity``.
    """
    args = checked_box_inputs(q, q_min, q_max, v_max, dt, previous_velocity, a_max)
    return velocity_box_numpy(*args)


def compiled_velocity_box(
    q: Any,
    q_min: Any,
    q_max: Any,
    v_max: Any,
    dt: float,
    *,
    previous_velocity: Any = None,
    a_max: Any = None,
) -> Box:
    """:func:`velocity_box` through the compiled kernel :func:`velocity_box_kernel`."""
    args = checked_box_inputs(q, q_min, q_max, v_max, dt, previous_velocity, a_max)
    lower = np.empty(args[0].shape[0])
    upper = np.empty(args[0].shape[0])
    velocity_box_kernel(*args, lower, upper)
    return lower, upper


def checked_box_inputs(
    q: Any,
    q_min: Any,
    q_max: Any,
    v_max: Any,
    dt: float,
    previous_velocity: Any,
    a_max: Any,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """Validate the box's inputs; ``a_max=None`` becomes +inf, a missing θ̇_prev zeros.

    Returns:
        ``(q, q_min, q_max, v_max, a_max, previous_velocity, dt)`` as the kernels take them.

    Raises:
        InvalidInputError: As :func:`velocity_box`.
    """
    position = as_array("q [rad]", q, (None,))
    n = position.shape[0]
    low, high = as_interval("q_min [rad]", q_min, "q_max [rad]", q_max, n)
    if np.any(low == np.inf) or np.any(high == -np.inf):
        raise InvalidInputError(
            f"q_min, q_max [rad]: expected q_min < +inf and q_max > −inf, got "
            f"q_min = {low.tolist()}, q_max = {high.tolist()}"
        )
    speed = as_positive_limits("v_max [rad/s]", v_max, n)
    period = as_positive("dt [s]", dt)
    if a_max is None:
        acceleration = np.full(n, np.inf)
    else:
        acceleration = as_positive_limits("a_max [rad/s²]", a_max, n)
    if previous_velocity is None:
        if np.any(np.isfinite(acceleration)):
            raise InvalidInputError(
                "previous_velocity [rad/s]: expected the last period's θ̇ (n,) with a finite "
                "a_max, got None"
            )
        previous = np.zeros(n)
    else:
        previous = as_array("previous_velocity [rad/s]", previous_velocity, (n,))
    return position, low, high, speed, acceleration, previous, period


def braking_speed(distance: FloatArray, a_max: FloatArray, dt: float) -> FloatArray:
    """``B(d)`` [rad/s] of the module docstring: 0 for ``d <= 0``, +inf for ``a_max`` = inf.

    The largest velocity held for one period from which decelerating at ``a_max`` stops
    within ``distance`` [rad].
    """
    step = np.where(np.isfinite(a_max), a_max, 1.0) * dt
    reach = np.maximum(distance, 0.0)
    with np.errstate(invalid="ignore"):
        steps = np.floor((np.sqrt(1.0 + 8.0 * reach / (step * dt)) - 1.0) / 2.0)
        speed = reach / (dt * (steps + 1.0)) + 0.5 * step * steps
    result: FloatArray = np.where(np.isfinite(a_max) & np.isfinite(reach), speed, np.inf)
    return result


def _narrow_or_yield(
    lower: FloatArray, upper: FloatArray, low: FloatArray, high: FloatArray
) -> Box:
    """The box narrowed by ``[low, high]`` where they overlap, else its nearest end.

    Clipping both ends of the later interval into the box does exactly that.
    """
    return np.clip(low, lower, upper), np.clip(high, lower, upper)


def velocity_box_numpy(
    q: FloatArray,
    q_min: FloatArray,
    q_max: FloatArray,
    v_max: FloatArray,
    a_max: FloatArray,
    previous_velocity: FloatArray,
    dt: float,
) -> Box:
    """The box from checked inputs (:func:`checked_box_inputs`), readable numpy."""
    # Position then velocity; outside a limit, ramp back in at v_max (never outward).
    lower = np.minimum(np.maximum((q_min - q) / dt, -v_max), v_max)
    upper = np.maximum(np.minimum((q_max - q) / dt, v_max), -v_max)
    lower, upper = _narrow_or_yield(
        lower, upper, -braking_speed(q - q_min, a_max, dt), braking_speed(q_max - q, a_max, dt)
    )
    step = a_max * dt
    return _narrow_or_yield(lower, upper, previous_velocity - step, previous_velocity + step)


@no_allocation_jit
def _braking_speed(distance: float, a_max: float, dt: float) -> float:
    """:func:`braking_speed` for one joint."""
    reach = max(distance, 0.0)
    if not (math.isfinite(a_max) and math.isfinite(reach)):
        return math.inf
    step = a_max * dt
    steps = math.floor((math.sqrt(1.0 + 8.0 * reach / (step * dt)) - 1.0) / 2.0)
    return reach / (dt * (steps + 1.0)) + 0.5 * step * steps


@no_allocation_jit
def _clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


@no_allocation_jit
def velocity_box_kernel(
    q: FloatArray,
    q_min: FloatArray,
    q_max: FloatArray,
    v_max: FloatArray,
    a_max: FloatArray,
    previous_velocity: FloatArray,
    dt: float,
    lower: FloatArray,
    upper: FloatArray,
) -> None:
    """:func:`velocity_box_numpy` compiled, into ``lower`` and ``upper`` [rad/s]."""
    for j in range(q.shape[0]):
        low = min(max((q_min[j] - q[j]) / dt, -v_max[j]), v_max[j])
        high = max(min((q_max[j] - q[j]) / dt, v_max[j]), -v_max[j])
        brake_low = -_braking_speed(q[j] - q_min[j], a_max[j], dt)
        brake_high = _braking_speed(q_max[j] - q[j], a_max[j], dt)
        low, high = _clip(brake_low, low, high), _clip(brake_high, low, high)
        step = a_max[j] * dt
        lower[j] = _clip(previous_velocity[j] - step, low, high)
        upper[j] = _clip(previous_velocity[j] + step, low, high)
