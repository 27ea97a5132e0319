"""Array type aliases shared across pyclik."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
"""A float64 numpy array; shapes are given in each docstring."""

BoolArray = npt.NDArray[np.bool_]
"""A boolean numpy array; shapes are given in each docstring."""

IntArray = npt.NDArray[np.int64]
"""An int64 numpy array (indices); shapes are given in each docstring."""
