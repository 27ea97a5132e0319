"""Checks on the arrays of :mod:`pyclik.control`, run at its Python boundary only.

Limits may be infinite (a joint without a limit), which :func:`pyclik._validation.as_array`
rightly refuses for everything else; NaN is refused everywhere.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pyclik.errors import InvalidInputError
from pyclik.typing import FloatArray


def as_limit_vector(name: str, value: Any, size: int) -> FloatArray:
    """Convert ``value`` to a float vector of ``size`` entries that may be ±inf but not NaN.

    A scalar is broadcast to all entries.

    Raises:
        InvalidInputError: Non-numeric, wrong size or NaN entries.
    """
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"{name}: expected {size} numbers (±inf allowed), got {type(value).__name__} {value!r}"
        ) from exc
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.shape != (size,):
        raise InvalidInputError(f"{name}: expected shape ({size},), got shape {array.shape}")
    if np.any(np.isnan(array)):
        raise InvalidInputError(
            f"{name}: expected numbers or ±inf, got NaN at index {int(np.argmax(np.isnan(array)))}"
        )
    return array


def as_positive_limits(name: str, value: Any, size: int) -> FloatArray:
    """As :func:`as_limit_vector`, every entry > 0 (+inf for no limit).

    Raises:
        InvalidInputError: As :func:`as_limit_vector`, or an entry <= 0.
    """
    array = as_limit_vector(name, value, size)
    if np.any(array <= 0.0):
        bad = int(np.argmax(array <= 0.0))
        raise InvalidInputError(
            f"{name}: expected positive limits (+inf for none), got {array[bad]} at index {bad}"
        )
    return array


def as_interval(
    lower_name: str, lower: Any, upper_name: str, upper: Any, size: int
) -> tuple[FloatArray, FloatArray]:
    """Two limit vectors with ``lower <= upper`` entry by entry.

    Raises:
        InvalidInputError: As :func:`as_limit_vector`, or an entry of ``lower`` above
            ``upper``.
    """
    low = as_limit_vector(lower_name, lower, size)
    high = as_limit_vector(upper_name, upper, size)
    if np.any(low > high):
        bad = int(np.argmax(low > high))
        raise InvalidInputError(
            f"{lower_name}, {upper_name}: expected {lower_name} <= {upper_name}, got "
            f"{low[bad]} > {high[bad]} at index {bad}"
        )
    return low, high
