"""Plants: what turns joint references into measured joint positions.

The CLIK outer loop integrates its joint velocity into a joint reference; a plant then
moves the joints towards it. :class:`IdealPlant` is the pure kinematic simulation of
Section V; :class:`FirstOrderServoPlant` stands in for the cascaded inner position loop of
Section VI, and :class:`DelayedPlant` puts a transport delay in front of either.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol

import numpy as np

from pyclik._validation import as_positive
from pyclik.errors import InvalidInputError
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


class DelayedPlant:
    """Another plant behind a transport delay of whole control periods.

    The reference commanded at period k reaches ``plant`` at period ``k + delay_steps``
    (the bus and the drive's own cycle of a real arm); until then it holds the start. A
    controller that planned its limits at the measured joints would see them late: the
    hard solvers keep the limits on the reference itself, which no lag reaches.

    Args:
        plant: The plant that the delayed references drive.
        delay_steps: The delay [control periods], ≥ 0 (0: ``plant`` as it is).

    Raises:
        InvalidInputError: A negative or non-integer ``delay_steps``.
    """

    def __init__(self, plant: Plant, delay_steps: int) -> None:
        if isinstance(delay_steps, bool) or not isinstance(delay_steps, int | np.integer):
            raise InvalidInputError(
                f"delay_steps [periods]: expected a whole number, got {delay_steps!r}"
            )
        if delay_steps < 0:
            raise InvalidInputError(f"delay_steps [periods]: expected >= 0, got {delay_steps}")
        self.plant = plant
        self.delay_steps = int(delay_steps)
        self._pending: deque[FloatArray] = deque()

    def reset(self, q0: FloatArray) -> FloatArray:
        """Reset ``plant`` at ``q0`` [rad]; the references in flight hold ``q0``."""
        measured = self.plant.reset(q0)
        self._pending = deque(np.array(q0, dtype=np.float64) for _ in range(self.delay_steps))
        return measured

    def step(self, reference: FloatArray, dt: float) -> FloatArray:
        """Send ``reference`` [rad]; ``plant`` moves for ``dt`` [s] towards the delayed one."""
        self._pending.append(np.array(reference, dtype=np.float64))
        return self.plant.step(self._pending.popleft(), dt)
