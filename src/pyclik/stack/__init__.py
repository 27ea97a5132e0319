"""A stack of tasks and limits on a kinematic tree, and its solvers: numpy and compiled.

:mod:`~pyclik.stack.stack` holds :class:`Stack` (levels of tasks, limits, the checks, the
numpy reference :meth:`Stack.solve`), :mod:`~pyclik.stack.solvers` the solvers over stacked
rows, :mod:`~pyclik.stack.packing` the stack as flat arrays, :mod:`~pyclik.stack.kernels`
the compiled step's pieces, :mod:`~pyclik.stack.dispatch` how the step reaches each task's
kernel and :mod:`~pyclik.stack.compiled` :class:`CompiledStack`, the step in one call.
"""

from pyclik.stack.stack import Stack, StackedRows, StackResult

__all__ = ["Stack", "StackResult", "StackedRows"]
