"""The one place that configures numba for pyclik's compiled kernels.

The machine code is cached next to the sources (or in ``NUMBA_CACHE_DIR``, or the user's
cache folder), so only the first process on a machine pays the compilation. No state of
the cache stops a kernel (:class:`KernelCache`): a damaged file is compiled again and
rewritten; a cache that cannot be written is read where it can be, and what it lacks is
compiled for the one process; a process warns once. ``error_model="numpy"`` makes a
division by zero give inf/NaN instead of raising, as numpy does: the kernels check their
outputs for finiteness themselves. ``fastmath`` stays off so that results are bitwise
reproducible and NaN checks are not optimised away.

A kernel compiles once per signature, and numba types a constant (``0``, ``False``) as a
literal: a call with ``0`` compiles the callee apart from a call with an ``int``, and a
counter that starts at ``0`` and grows in a loop compiles its callee twice, once for the
literal numba sees first. Arguments that are not meant to specialise a callee therefore
start as :data:`TYPED_ZERO`, :data:`TYPED_FALSE` or :data:`TYPED_TRUE`: one compilation,
the same code.
"""

from __future__ import annotations

import contextlib
import inspect
import os
import sys
import warnings
from collections.abc import Callable
from types import ModuleType
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numba.core import cgutils, types
from numba.core.caching import (
    CompileResultCacheImpl,
    FunctionCache,
    InTreeCacheLocator,
    NullCache,
)
from numba.core.dispatcher import Dispatcher
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

Function = TypeVar("Function", bound=Callable[..., Any])

# numpy scalars, which numba types as int64 and bool where it types 0 and False as literals.
TYPED_ZERO: int = cast(int, np.int64(0))
"""``0`` for a kernel to pass as an ordinary int (module docstring)."""
TYPED_FALSE: bool = cast(bool, np.bool_(False))
"""``False`` for a kernel to pass as an ordinary bool (module docstring)."""
TYPED_TRUE: bool = cast(bool, np.bool_(True))
"""``True`` for a kernel to pass as an ordinary bool (module docstring)."""

_warned = False
"""Whether this process has warned of a cache problem: one warning, not one per kernel."""


def _warn_once(problem: str) -> None:
    global _warned
    if not _warned:
        _warned = True
        warnings.warn(problem, RuntimeWarning, stacklevel=2)


class _ReadOnlyInTreeLocator(InTreeCacheLocator):
    """The cache beside the sources even where it cannot be written: a read-only install.

    numba's locators each want a folder they can write; where none is (a read-only install
    and a read-only home) this one still loads the kernels cached there when the package
    was installed, and what it lacks is compiled for the one process.
    """

    @classmethod
    def from_function(cls, py_func: Callable[..., Any], py_file: str) -> Any:
        """The locator of ``py_func``, if it has a source file (``None`` for ``exec``'d code)."""
        return cls(py_func, py_file) if os.path.isfile(py_file) else None


class _KernelCacheImpl(CompileResultCacheImpl):
    """numba's cache of compiled functions, falling back on the read-only one beside the sources."""

    # numba's attribute (a list), read by the base class's __init__.
    _locator_classes = [  # noqa: RUF012
        *CompileResultCacheImpl._locator_classes,
        _ReadOnlyInTreeLocator,
    ]


_KERNEL_FREE_PACKAGES = frozenset({"numba", "numpy", "llvmlite", *sys.stdlib_module_names})
"""Top-level packages whose modules :func:`_callee_files` does not follow."""


def _may_hold_kernels(module: ModuleType) -> bool:
    return module.__name__.partition(".")[0] not in _KERNEL_FREE_PACKAGES


def _callee_files(function: Callable[..., Any]) -> list[str]:
    """The source files of the kernels ``function`` can call, its own file left out.

    numba resolves a kernel's callees through its module's globals when it compiles, and
    builds them (inlined or not) into its machine code; so every compiled function in those
    globals, and in theirs in turn, is followed, and so are the modules there (a kernel
    may call ``kernels.frame_jacobian``), but for numba's, NumPy's and the standard
    library's, which hold no kernel of a user's. Only numba's own stamp (the kernel's file)
    would keep a kernel whose callee in another module changed: its stale code ran.
    """
    own = function.__code__.co_filename
    files: set[str] = set()
    pending = [function.__globals__]
    visited: set[int] = set()
    while pending:
        namespace = pending.pop()
        if id(namespace) in visited:
            continue
        visited.add(id(namespace))
        for value in list(namespace.values()):
            if isinstance(value, Dispatcher):
                files.add(value.py_func.__code__.co_filename)
                pending.append(value.py_func.__globals__)
            elif isinstance(value, ModuleType) and _may_hold_kernels(value):
                pending.append(vars(value))
    files.discard(own)
    return sorted(file for file in files if os.path.isfile(file))


class KernelCache(FunctionCache):
    """numba's cache of one kernel, which no damaged or unwritable file can stop.

    A file that cannot be read (empty, truncated, overwritten: unpickling it can raise
    nearly any exception) is a miss: the kernel is compiled again and the file rewritten.
    A cache that cannot be written leaves the kernel compiled for this process only. The
    cache is stale when the kernel's file or the file of any kernel it calls has changed
    (:func:`_callee_files`), numba's own stamp covering the first only.
    """

    _impl_class = _KernelCacheImpl
    _callees_stamped = False

    def _stamp_callees(self) -> None:
        """Add the callees' files (modification time, size) to the cache's stamp, once.

        At the first load or save, not at decoration: by then every module the kernel's
        module imports has defined its kernels.
        """
        if self._callees_stamped:
            return
        self._callees_stamped = True
        # Paths relative to the kernel's folder, so that a moved tree keeps its cache.
        folder = os.path.dirname(self._py_func.__code__.co_filename)
        callees = []
        for file in _callee_files(self._py_func):
            status = os.stat(file)
            callees.append((os.path.relpath(file, folder), status.st_mtime, status.st_size))
        cache_file = self._cache_file
        cache_file._source_stamp = (cache_file._source_stamp, tuple(callees))

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        """The cached compilation of ``sig``, or ``None`` to compile it (also if unreadable)."""
        self._stamp_callees()
        try:
            return super().load_overload(sig, target_context)  # type: ignore[no-untyped-call]
        # Whatever unpickling a damaged file raises.
        except Exception as exc:
            _warn_once(
                f"numba's cache of {self._py_func.__name__} in {self.cache_path} cannot be "
                f"read ({type(exc).__name__}: {exc}); compiling it again"
            )
            # An empty index, so that saving the new compilation does not read the damaged
            # one again; the other signatures it held are compiled again as they are used.
            # Where the index cannot be written, saving fails too and says so.
            with contextlib.suppress(OSError):
                self.flush()  # type: ignore[no-untyped-call]
            return None

    def save_overload(self, sig: Any, data: Any) -> None:
        """Cache the compilation of ``sig`` where the cache can be written."""
        self._stamp_callees()
        try:
            super().save_overload(sig, data)  # type: ignore[no-untyped-call]
        # An unwritable folder, or a damaged index that could not be rewritten.
        except Exception as exc:
            _warn_once(
                f"cannot write numba's cache in {self.cache_path} ({type(exc).__name__}: "
                f"{exc}): the kernels are compiled for this run only (set NUMBA_CACHE_DIR "
                "to a writable folder to keep them)"
            )


def _compile(function: Function, **options: Any) -> Function:
    """``function`` compiled by numba as pyclik's kernels are, cached by :class:`KernelCache`."""
    dispatcher = numba.njit(nogil=True, error_model="numpy", **options)(function)
    cache: KernelCache | NullCache
    try:
        cache = KernelCache(function)  # type: ignore[no-untyped-call]
    except RuntimeError:  # numba's "no locator available": no folder to read or write
        _warn_once(
            f"no folder to cache numba's compiled code for {function.__name__} (from "
            f"{inspect.getfile(function)}); it is compiled in every run"
        )
        cache = NullCache()
    # What numba's own ``enable_caching`` does, with this cache in place of numba's.
    dispatcher._cache = cache
    return cast(Function, dispatcher)


def jit(function: Function) -> Function:
    """Compile ``function`` with numba (nopython, cached, numpy error model).

    With numba's runtime always: a function that numba first compiles while it compiles a
    caller inherits the caller's setting where its own is not given, and a
    :func:`no_allocation_jit` caller would leave it unable to make an array (the SNS
    kernel, which the compiled stack's SNS step calls, makes its scratch).
    """
    # A private option of numba's, absent from its type stubs.
    with_runtime: dict[str, Any] = {"_nrt": True}
    return _compile(function, **with_runtime)


def parallel_jit(function: Function) -> Function:
    """As :func:`jit`, with ``prange`` loops spread over the CPU cores."""
    return _compile(function, parallel=True)


def inline_jit(function: Function) -> Function:
    """As :func:`jit`, inlined into its callers at numba's IR level.

    For the helpers that give a long kernel its named steps: inlined, they cost nothing
    over one long function (a called helper measured 8 % slower on the CLIK step).
    """
    return _compile(function, inline="always")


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
    return _compile(function, **without_runtime)


@intrinsic
def _contiguous_view(typing_context: Any, flat: Any, start: Any, shape: Any) -> Any:
    """The C-contiguous array of ``shape`` over ``flat`` from entry ``start`` (typing and code).

    The strides are the row-major ones of ``shape``; the view borrows ``flat``'s memory (its
    reference counted as a slice's is, where the runtime counts).
    """
    dim_types: Any = shape  # numba's tuple type, iterable over its items' types
    if not (
        isinstance(flat, types.Array)
        and flat.ndim == 1
        and flat.layout == "C"
        and isinstance(start, types.Integer)
        and isinstance(shape, types.BaseTuple)
        and all(isinstance(dim, types.Integer) for dim in dim_types)
    ):
        return None
    view_type = flat.copy(ndim=len(shape), layout="C")

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        intp = types.intp
        source = make_array(flat)(context, builder, args[0])  # type: ignore[no-untyped-call]
        first = context.cast(builder, args[1], start, intp)
        given = cgutils.unpack_tuple(builder, args[2])  # type: ignore[no-untyped-call]
        dims = [
            context.cast(builder, dim, dim_type, intp)
            for dim, dim_type in zip(given, dim_types, strict=True)
        ]
        strides: list[Any] = []
        stride = source.itemsize
        for dim in reversed(dims):
            strides.insert(0, stride)
            stride = builder.mul(stride, dim)
        view = make_array(view_type)(context, builder)  # type: ignore[no-untyped-call]
        populate_array(  # type: ignore[no-untyped-call]
            view,
            data=builder.gep(source.data, [first]),
            shape=dims,
            strides=strides,
            itemsize=source.itemsize,
            meminfo=source.meminfo,
        )
        return impl_ret_borrowed(  # type: ignore[no-untyped-call]
            context, builder, view_type, view._getvalue()
        )

    return view_type(flat, start, shape), codegen


@inline_jit
def packed_view(flat: Any, start: int, shape: tuple[int, ...]) -> Any:
    """``flat[start : start + prod(shape)].reshape(shape)``, made without numba's reshape.

    numba's ``reshape`` calls a C helper to check that the view needs no copy (some 18 ns);
    this view of a C-contiguous 1-D array is the array header alone (about 1 ns), which
    counts where a kernel carves dozens of views per call (the collision limit's packed
    floats, :mod:`pyclik.limits.collision`). Nothing is checked: the caller's layout must
    put the view inside ``flat``, as the packed buffers' sizes do.

    Args:
        flat: A C-contiguous 1-D array.
        start: The view's first entry in ``flat``.
        shape: The view's shape, a tuple of integers.

    Returns:
        The view, C-contiguous, sharing ``flat``'s memory.
    """
    # numba passes the typing context itself.
    return _contiguous_view(flat, start, shape)  # type: ignore[call-arg]
