"""Plants: what turns joint references into measured joint positions.

The CLIK outer loop integrates its joint velocity into a joint reference; a plant then
moves the joints towards it. :class:`IdealPlant` is the pure kinematic simulation of
Section V; :class:`FirstOrderServoPlant` stands in for the cascaded inner position loop of
Section VI.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from pyclik._validation import as_positive
from pyclik.typing import FloatArray


class Plant(Protocol):
    """Joint-level behaviour of the robot under position references."""

    def reset(self, q0: FloatArray) -> FloatArray:
        """Place the joints at ``q0`` [rad] at rest and return the measurement."""
        ...

    def step(self, reference: FloatArray, dt: float) -> FloatArray:
        """Hold ``reference`` [rad] for ``dt`` [s] and return the measured joint positions."""
        ...


class IdealPlant:
    """Joints follow the reference exactly: ``q(t + dt) = q_ref``.

    With the reference integrated as ``q_ref += θ̇ dt`` this is the explicit Euler
    integration of the commanded velocity.
    """

    def reset(self, q0: FloatArray) -> FloatArray:
        """Return ``q0``."""
        return np.array(q0, dtype=np.float64)

    def step(self, reference: FloatArray, dt: float) -> FloatArray:
        """Return the reference."""
        return np.array(reference, dtype=np.float64)


class FirstOrderServoPlant:
    """Each joint is a first-order lag ``q̇ = ω_b (q_ref − q)`` behind its reference.

    Integrated exactly for a reference held over the period:
    ``q ← q_ref + (q − q_ref) exp(−ω_b dt)``.

    Args:
        bandwidth: ω_b, the closed-loop bandwidth of the inner position loop [rad/s].
    """

    def __init__(self, bandwidth: float) -> None:
        self.bandwidth = as_positive("bandwidth [rad/s]", bandwidth)
        self._q = np.zeros(0)
        self._reference = np.zeros(0)

    def reset(self, q0: FloatArray) -> FloatArray:
        """Place the joints at ``q0`` [rad], their reference there too."""
        self._q = np.array(q0, dtype=np.float64)
        self._reference = self._q.copy()
        return self._q.copy()

    def command(self, reference: FloatArray, period: float) -> None:
        """Take a new reference [rad], held from now on; ``period`` [s] is not needed.

        The command half of :meth:`step`, as :meth:`MujocoPlant.command
        <pyclik.sim.mujoco_plant.MujocoPlant.command>`, for a caller (the simulated
        hardware) whose commands and steps come apart.
        """
        self._reference = np.array(reference, dtype=np.float64)

    def advance(self, dt: float) -> FloatArray:
        """Advance the lag by ``dt`` [s] towards the last reference; return the positions."""
        decay = math.exp(-self.bandwidth * dt)
        self._q = self._reference + (self._q - self._reference) * decay
        return self._q.copy()

    def step(self, reference: FloatArray, dt: float) -> FloatArray:
        """Advance the lag by ``dt`` [s] towards ``reference`` [rad]."""
        self.command(reference, dt)
        return self.advance(dt)
