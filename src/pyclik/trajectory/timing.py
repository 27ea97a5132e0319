"""Time scalings ``s(t)`` (Section III: "s is taken as time"): how fast a path is run.

Each maps time ``t`` [s] to the path parameter ``s ∈ [0, 1]`` and its rate ``ṡ`` [1/s].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from pyclik._validation import as_choice, as_positive
from pyclik.typing import FloatArray


class TimeScaling(Protocol):
    """Maps time ``t`` [s] to the path parameter ``s ∈ [0, 1]`` and its rate ``ṡ`` [1/s]."""

    @property
    def duration(self) -> float:
        """Time to go from s = 0 to s = 1 [s]."""
        ...

    def __call__(self, t: float) -> tuple[float, float]:
        """Return ``(s, ṡ)`` at time ``t`` [s]; constant ``(0, 0)`` before 0, ``(1, 0)`` after."""
        ...

    def arrays(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(s, ṡ)`` at each of the times ``t`` [s], as ``__call__`` gives one, (K,) each."""
        ...


@dataclass(frozen=True)
class _FixedDuration:
    """A time scaling over ``[0, T]``, ``T > 0``.

    Attributes:
        duration: T [s].
    """

    duration: float

    def __post_init__(self) -> None:
        as_positive("duration [s]", self.duration)


@dataclass(frozen=True)
class LinearTimeScaling(_FixedDuration):
    """The paper's ``s = t / T``: constant rate, so the motion starts and stops abruptly."""

    def __call__(self, t: float) -> tuple[float, float]:
        """Return ``(s, ṡ)`` at time ``t`` [s]; ``ṡ = 1/T`` on the closed interval [0, T]."""
        if t < 0.0:
            return 0.0, 0.0
        if t > self.duration:
            return 1.0, 0.0
        return t / self.duration, 1.0 / self.duration

    def arrays(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(s, ṡ)`` at each of the times ``t`` [s], (K,) each."""
        inside = (t >= 0.0) & (t <= self.duration)
        s = np.where(t < 0.0, 0.0, np.where(t > self.duration, 1.0, t / self.duration))
        return s, np.where(inside, 1.0 / self.duration, 0.0)


@dataclass(frozen=True)
class QuinticTimeScaling(_FixedDuration):
    """``s = 10τ³ − 15τ⁴ + 6τ⁵`` with ``τ = t / T``: zero rate and acceleration at both ends.

    Lynch & Park, *Modern Robotics*, eq. 9.11.
    """

    def __call__(self, t: float) -> tuple[float, float]:
        """Return ``(s, ṡ)`` at time ``t`` [s]."""
        return self._at(min(max(t / self.duration, 0.0), 1.0))

    def arrays(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(s, ṡ)`` at each of the times ``t`` [s], (K,) each."""
        return self._at(np.clip(t / self.duration, 0.0, 1.0))

    def _at(self, tau: Any) -> tuple[Any, Any]:
        """``(s, ṡ)`` at ``τ = t/T`` in [0, 1], a number or an array."""
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
        rate = 30.0 * tau * tau * (1.0 - tau) ** 2 / self.duration
        return s, rate


TIMINGS = ("linear", "quintic")
"""The names :func:`time_scaling` takes, as in files and on the command line."""


def time_scaling(kind: str, duration: float) -> TimeScaling:
    """Return the ``"linear"`` (the paper's s = t/T) or ``"quintic"`` time scaling.

    Args:
        kind: ``"linear"`` or ``"quintic"``.
        duration: T [s].
    """
    if as_choice("timing", kind, TIMINGS) == "linear":
        return LinearTimeScaling(duration)
    return QuinticTimeScaling(duration)
