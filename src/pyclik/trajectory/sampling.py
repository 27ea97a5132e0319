"""A trajectory sampled at the control rate, and the check that it stays within reach."""

from __future__ import annotations

import math

import numpy as np

from pyclik._validation import as_positive
from pyclik.errors import UnreachableError
from pyclik.robot.chain import SerialChain
from pyclik.typing import FloatArray


def sample_times(duration: float, rate_hz: float) -> FloatArray:
    """Control instants ``t_k = k / rate`` [s] for every ``t_k ≤ duration``.

    Raises:
        InvalidInputError: ``duration`` [s] or ``rate_hz`` [Hz] is not positive.
    """
    rate_hz = as_positive("rate_hz [Hz]", rate_hz)
    total = as_positive("duration [s]", duration)
    # The 1e-9 absorbs rounding in total·rate (10 s · 100 Hz must give 1001 samples).
    steps = math.floor(total * rate_hz + 1e-9) + 1
    result: FloatArray = np.arange(steps, dtype=np.float64) / rate_hz
    return result


def check_reachable(chain: SerialChain, times: FloatArray, positions: FloatArray) -> None:
    """Refuse a trajectory with a point beyond the chain's reach, before any command.

    Args:
        chain: The arm.
        times: t [s], (K,).
        positions: Desired positions at those times [m], (K, 3).
    """
    distances = np.linalg.norm(positions - chain.first_joint_position, axis=1)
    beyond = np.flatnonzero(distances > chain.reach + 1e-9)
    if beyond.size:
        k = beyond[0]
        raise UnreachableError(
            f"trajectory: the desired position {np.round(positions[k], 4).tolist()} m at "
            f"t = {times[k]:g} s is {distances[k]:.4f} m from the first joint of "
            f"{chain.name}, beyond its reach of {chain.reach:.4f} m"
        )
