"""Checks before a run: settings that will not do what they look like, with their numbers.

Each check returns warnings, one sentence each; none stops a run (the verdict afterwards
says what happened). :func:`preflight` runs them all:

- **Gain against rate**: the error of the discrete loop ``e ← (1 − K_p·dt)·e`` shrinks
  without overshoot for ``K_p·dt < 1``, oscillates for ``1 ≤ K_p·dt < 2`` and grows for
  ``K_p·dt ≥ 2``. A gain with ``K_p·dt ≥`` :data:`GAIN_RATE_BOUND` is reported.
- **Start outside a limit**: a joint of q0 past its position limit.
- **Start away from the trajectory**: the tool at q0 farther than
  :data:`~pyclik.sim.verdict.TRACKED_DISTANCE` from the trajectory's first position, or
  turned more than :data:`~pyclik.sim.verdict.TRACKED_ANGLE` from its first rotation
  (``start: current`` moves the trajectory to the tool).
"""

from __future__ import annotations

import numpy as np

from pyclik.control.controller import ClikController
from pyclik.geometry.rotations import so3_log
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.verdict import TRACKED_ANGLE, TRACKED_DISTANCE
from pyclik.trajectory.pose import PoseTrajectory
from pyclik.typing import FloatArray

GAIN_RATE_BOUND = 1.0
"""``K_p·dt`` from which the discrete loop overshoots (and from 2, diverges)."""


def gain_warnings(controller: ClikController, rate_hz: float) -> list[str]:
    """Gains too high for the control rate [Hz]."""
    dt = 1.0 / rate_hz
    worst = float(np.max(controller.gains)) * dt
    if worst < GAIN_RATE_BOUND:
        return []
    effect = "diverges" if worst >= 2.0 else "overshoots and oscillates"
    return [
        f"K_p·dt = {float(np.max(controller.gains)):g} 1/s × {dt:g} s = {worst:.3g} ≥ "
        f"{GAIN_RATE_BOUND:g}: the discrete loop {effect} (lower K_p below "
        f"{GAIN_RATE_BOUND * rate_hz:g} 1/s or raise the rate)"
    ]


def limit_warnings(controller: ClikController, q0: FloatArray) -> list[str]:
    """Joints of q0 [rad] past their position limits."""
    chain = controller.chain
    return [
        f"q0: {name} = {q:.4g} rad is outside its limit [{low:.4g}, {high:.4g}] rad"
        for name, q, low, high in zip(chain.joint_names, q0, chain.lower, chain.upper, strict=True)
        if not low <= q <= high
    ]


def start_warnings(
    controller: ClikController, trajectory: PoseTrajectory, q0: FloatArray
) -> list[str]:
    """The tool at q0 [rad] away from where the trajectory starts."""
    pose = forward_kinematics(controller.chain, q0)
    first = trajectory.sample(0.0)
    distance = float(np.linalg.norm(first.position - pose.position))
    angle = float(np.linalg.norm(so3_log(first.rotation @ pose.rotation.T)))
    if distance <= TRACKED_DISTANCE and angle <= TRACKED_ANGLE:
        return []
    return [
        f"the trajectory starts {distance:.3g} m and {angle:.3g} rad from the tool at q0 "
        "(start it at the tool with start: current)"
    ]


def preflight(
    controller: ClikController, trajectory: PoseTrajectory, q0: FloatArray, rate_hz: float
) -> list[str]:
    """Every check of this module, in order."""
    return [
        *gain_warnings(controller, rate_hz),
        *limit_warnings(controller, q0),
        *start_warnings(controller, trajectory, q0),
    ]
