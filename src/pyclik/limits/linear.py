"""LinearLimit: fixed rows ``G v ≤ h``, given as matrices rather than computed from the state.

The QP takes the rows as they are. SNS saturates joints against a box, and a general row is
not a joint: it holds a row its solution would break as an equality of its first level and
solves again (:func:`pyclik.stack.solvers.solve_sns`; compiled,
:func:`pyclik.stack.kernels.finish_sns`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pyclik._jit import inline_jit
from pyclik._validation import as_array
from pyclik.errors import InvalidInputError
from pyclik.limits.base import Inequalities, Limit, register_limit
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray, IntArray


class LinearLimit(Limit):
    """Rows ``G v ≤ h`` on the joint velocity ``v``.

    Args:
        matrix: G, (m, n_v), in the units of ``h`` per unit of ``v``.
        bound: h, (m,).
        name: The limit's name in messages.

    Raises:
        InvalidInputError: G not 2-D, h not one value per row of G, or values not finite.
    """

    kind = "linear"

    def __init__(self, matrix: object, bound: object, *, name: str = "linear limit") -> None:
        super().__init__(name)
        self.matrix = as_array(f"{name}: G", matrix, (None, None))
        self.bound = as_array(f"{name}: h", bound, (self.matrix.shape[0],))

    def check(self, tree: KinematicTree) -> None:
        """Raise if the limit does not fit ``tree`` (:meth:`Limit.check`)."""
        if self.matrix.shape[1] != tree.n_v:
            raise InvalidInputError(
                f"{self.name}: G has {self.matrix.shape[1]} columns, expected n_v = "
                f"{tree.n_v} of tree {tree.name!r}"
            )

    def inequalities(self, configuration: Configuration, dt: float) -> Inequalities:
        """``(G, h)``, the same at every step (:meth:`Limit.inequalities`)."""
        del configuration, dt
        return self.matrix, self.bound

    @property
    def rows(self) -> int:
        """m, the rows of G (:attr:`Limit.rows`)."""
        return int(self.matrix.shape[0])

    def kernel_floats(self) -> FloatArray:
        """G row by row, then h (:meth:`Limit.kernel_floats`): a new G or h is taken on refresh."""
        return np.concatenate([self.matrix.ravel(), self.bound])

    def kernel_frames(self, tree: KinematicTree) -> tuple[int, ...]:
        """No frame: the rows are constant (:meth:`Limit.kernel_frames`)."""
        return ()


@inline_jit
def fill_rows(
    kinematics: Any,
    ints: IntArray,
    floats: FloatArray,
    dt: float,
    matrix: FloatArray,
    bound: FloatArray,
) -> None:
    """The limit's rows of ``G`` and ``h`` (:mod:`pyclik.limits.base`): its floats copied."""
    rows, columns = matrix.shape
    for i in range(rows):
        for c in range(columns):
            matrix[i, c] = floats[i * columns + c]
        bound[i] = floats[rows * columns + i]


register_limit(LinearLimit.kind, __name__)
