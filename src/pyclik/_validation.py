"""Checks on user input that turn wrong shapes and values into :class:`InvalidInputError`.

These run at API boundaries (constructors, public functions), never inside the per-step
kernels, which take arrays already checked.
"""

from __future__ import annotations

import math
from typing import Any, cast

import numpy as np

from pyclik.errors import InvalidInputError, NotARotationError
from pyclik.geometry.rotations import project_to_so3
from pyclik.typing import FloatArray

ROTATION_TOLERANCE = 1e-2
"""Largest accepted ``max|RᵀR − I|`` of a matrix given as a rotation.

Loose enough for rotations printed to three decimals (the paper's R_f deviates by ~5e-4),
tight enough to reject anything that is not meant to be a rotation.
"""


def _describe(value: Any) -> str:
    try:
        array = np.asarray(value) if not isinstance(value, str) else None
    except ValueError:  # nested sequences of unequal lengths
        array = None
    if array is not None and array.dtype != object:
        return f"an array of shape {array.shape} and dtype {array.dtype}"
    return f"{type(value).__name__} {value!r}"


def as_array(name: str, value: Any, shape: tuple[int | None, ...]) -> FloatArray:
    """Convert ``value`` to a finite float array of the given shape.

    Args:
        name: Argument name used in the error message.
        value: Anything array-like.
        shape: Expected shape; ``None`` entries accept any length.

    Returns:
        A new float64 array.

    Raises:
        InvalidInputError: Wrong shape, non-numeric, complex or non-finite entries.
    """
    array = _real_array(name, value, shape)
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise InvalidInputError(
            f"{name}: expected finite values, got {array[tuple(bad)]} at index {tuple(bad)}"
        )
    return array


def _real_array(name: str, value: Any, shape: tuple[int | None, ...]) -> FloatArray:
    """``value`` as a new float64 array of ``shape``; complex or non-numeric is refused.

    numpy would cast a complex value to its real part with no more than a warning: a
    silent wrong answer here, so it is an error.
    """
    try:
        given = np.asarray(value)
        if given.dtype.kind == "c":
            raise InvalidInputError(
                f"{name}: expected real numbers of shape {_shape_text(shape)}, got "
                f"{_describe(value)}"
            )
        array = np.array(given, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(
            f"{name}: expected numbers of shape {_shape_text(shape)}, got {_describe(value)}"
        ) from exc
    if array.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(array.shape, shape, strict=True)
    ):
        raise InvalidInputError(
            f"{name}: expected shape {_shape_text(shape)}, got shape {array.shape}"
        )
    return array


_FLOAT64 = np.dtype(np.float64)


def is_kernel_array(value: object, shape: tuple[int, ...]) -> bool:
    """Whether ``value`` is already what a compiled kernel may be handed as it is.

    A float64 ndarray of exactly ``shape``, C-contiguous, aligned and writable
    (``flags.carray``): the kernels index their arrays unchecked, and numba would compile
    (or refuse) another specialisation for any other layout. The check costs about 0.1 µs,
    ``is`` on numpy's float64 descriptor first, a fraction of ``dtype == np.float64``.
    """
    return (
        isinstance(value, np.ndarray)
        and value.shape == shape
        and (value.dtype is _FLOAT64 or value.dtype == _FLOAT64)
        and value.flags.carray
    )


def as_kernel_array(name: str, value: object, shape: tuple[int | None, ...]) -> FloatArray:
    """``value`` as a compiled kernel takes it: a C-contiguous, writable float64 array.

    ``value`` itself where :func:`is_kernel_array` holds, else a converted copy (a
    read-only, strided or float32 array, a list). Values are not checked: the kernels
    report what is not finite.

    Args:
        name: Argument name used in the error message.
        value: Anything array-like.
        shape: Expected shape; ``None`` entries accept any length.

    Raises:
        InvalidInputError: Wrong shape, complex or non-numeric entries.
    """
    if None not in shape and is_kernel_array(value, cast(tuple[int, ...], shape)):
        return cast(FloatArray, value)
    return _real_array(name, value, shape)


def precision_of(value: object) -> float:
    """The machine epsilon of ``value``'s float type (float64's for anything else)."""
    dtype = getattr(value, "dtype", None)
    if isinstance(dtype, np.dtype) and dtype.kind == "f":
        return float(np.finfo(dtype).eps)
    return float(np.finfo(np.float64).eps)


def as_vector(name: str, value: Any, size: int | None = None) -> FloatArray:
    """Convert ``value`` to a finite 1-D float array, of ``size`` entries when given."""
    return as_array(name, value, (size,))


def as_gain_vector(name: str, value: Any, size: int) -> FloatArray:
    """Accept a scalar (broadcast) or a vector of ``size`` non-negative finite gains."""
    if np.ndim(value) == 0:
        value = np.full(size, as_scalar(name, value))
    array = as_vector(name, value, size)
    if np.any(array < 0.0):
        raise InvalidInputError(f"{name}: expected non-negative gains, got {array.tolist()}")
    return array


def as_scalar(name: str, value: Any) -> float:
    """Convert ``value`` to a finite float."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InvalidInputError(f"{name}: expected a real number, got {_describe(value)}")
    number = float(value)
    if not math.isfinite(number):
        raise InvalidInputError(f"{name}: expected a finite number, got {number}")
    return number


def as_positive(name: str, value: Any) -> float:
    """Convert ``value`` to a finite float strictly greater than zero."""
    number = as_scalar(name, value)
    if number <= 0.0:
        raise InvalidInputError(f"{name}: expected a positive number, got {number}")
    return number


def as_non_negative(name: str, value: Any) -> float:
    """Convert ``value`` to a finite float greater than or equal to zero."""
    number = as_scalar(name, value)
    if number < 0.0:
        raise InvalidInputError(f"{name}: expected a number >= 0, got {number}")
    return number


def as_rotation(name: str, value: Any, tolerance: float = ROTATION_TOLERANCE) -> FloatArray:
    """Check that ``value`` is (nearly) a rotation matrix and return its projection onto SO(3).

    Args:
        name: Argument name used in the error message.
        value: A 3×3 array.
        tolerance: Largest accepted ``max|RᵀR − I|``.

    Returns:
        The nearest rotation matrix (Frobenius norm), exactly orthonormal with det +1.

    Raises:
        InvalidInputError: Wrong shape or non-finite entries.
        NotARotationError: Not orthonormal within ``tolerance``, or a reflection.
    """
    matrix = as_array(name, value, (3, 3))
    deviation = float(np.max(np.abs(matrix.T @ matrix - np.eye(3))))
    determinant = float(np.linalg.det(matrix))
    if deviation > tolerance or determinant <= 0.0:
        raise NotARotationError(
            f"{name}: expected a rotation matrix (max|RᵀR − I| <= {tolerance:g}, det = +1), "
            f"got max|RᵀR − I| = {deviation:.3g}, det = {determinant:.3g}"
        )
    return project_to_so3(matrix)


def as_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    """Check that ``value`` is one of the allowed names."""
    if not isinstance(value, str) or value not in choices:
        raise InvalidInputError(f"{name}: expected one of {', '.join(choices)}; got {value!r}")
    return value


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return (
        "("
        + ", ".join("any" if s is None else str(s) for s in shape)
        + ("," if len(shape) == 1 else "")
        + ")"
    )
