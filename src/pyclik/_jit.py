"""The one place that configures numba for pyclik's compiled kernels.

``cache=True`` writes the machine code next to the sources (or to ``NUMBA_CACHE_DIR``), so
only the first process on a machine pays the compilation. ``error_model="numpy"`` makes a
division by zero give inf/NaN instead of raising, as numpy does: the kernels check their
outputs for finiteness themselves. ``fastmath`` stays off so that results are bitwise
reproducible and NaN checks are not optimised away.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

Function = TypeVar("Function", bound=Callable[..., Any])


def jit(function: Function) -> Function:
    """Compile ``function`` with numba (nopython, cached, numpy error model)."""
    return cast(Function, numba.njit(cache=True, nogil=True, error_model="numpy")(function))


def parallel_jit(function: Function) -> Function:
    """As :func:`jit`, with ``prange`` loops spread over the CPU cores."""
    return cast(
        Function,
        numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)(function),
    )


def inline_jit(function: Function) -> Function:
    """As :func:`jit`, inlined into its callers at numba's IR level.

    For the helpers that give a long kernel its named steps: inlined, they cost nothing
    over one long function (a called helper measured 8 % slower on the CLIK step).
    """
    return cast(
        Function,
        numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")(function),
    )


def no_allocation_jit(function: Function) -> Function:
    """As :func:`jit`, without numba's reference counting, for helpers that allocate nothing.

    numba counts the references to every array a compiled function receives or slices, with
    an atomic increment and decrement each: in the SNS kernel's small helpers these took
    half the time (measured with ``perf``: ``NRT_incref``/``NRT_decref`` the hottest
    instructions). Without the runtime (``_nrt=False``) a function cannot create an array
    (``np.empty`` fails to compile) and a view it makes must not outlive the call; it may
    read and write the arrays it is given, and its callers keep counting as usual.
    """
    # A private option of numba's, absent from its type stubs.
    without_runtime: dict[str, Any] = {"_nrt": False}
    return cast(
        Function,
        numba.njit(cache=True, nogil=True, error_model="numpy", **without_runtime)(function),
    )
