"""Checks before a run: settings that will not do what they look like, with their numbers.

Each check returns warnings (:class:`~pyclik.errors.PreflightWarning` and its subclasses,
one sentence each); none stops a run by itself (the verdict afterwards says what
happened). :func:`preflight` runs them all, and :func:`check_run` issues what it found
through :func:`warnings.warn`, or raises :class:`~pyclik.errors.PreflightError` under
``strict=True``. Every entry point that runs the loop calls :func:`check_run`:
:func:`~pyclik.sim.simulation.simulate`, :func:`~pyclik.sim.batch.simulate_batch`,
:func:`~pyclik.sim.stream.simulate_to_csv` (``pyclik simulate``) and
:func:`~pyclik.sim.twin.simulate_physics` (the physics twin). The checks:

- **Gain against rate** (:class:`~pyclik.errors.GainWarning`): the error of the discrete
  loop ``e ← (1 − K_p·dt)·e`` shrinks without overshoot for ``K_p·dt < 1``, oscillates for
  ``1 ≤ K_p·dt < 2`` and grows for ``K_p·dt ≥ 2``. A gain with ``K_p·dt ≥``
  :data:`GAIN_RATE_BOUND` is reported.
- **Start outside a limit** (:class:`~pyclik.errors.StartOutsideLimitsWarning`): a joint of
  q0 past its position limit.
- **Start away from the trajectory** (:class:`~pyclik.errors.FarStartWarning`): the tool
  at q0 farther than :data:`~pyclik.sim.verdict.TRACKED_DISTANCE` from the trajectory's
  first position, or turned more than :data:`~pyclik.sim.verdict.TRACKED_ANGLE` from its
  first rotation (``start: current`` moves the trajectory to the tool).
- **No velocity limit behind servos** (:class:`~pyclik.errors.NoVelocityLimitWarning`): a
  hard solver (``sns``, ``qp``) with joints of unlimited speed on a plant other than the
  ideal one (a servo lag, the physics twin). Where a position limit binds, the box hands
  the motion to the other joints at whatever speed it takes, and the servos chase it.

Warnings filter by category as any other: ``warnings.simplefilter("error",
pyclik.errors.PyclikWarning)`` turns them all into exceptions, ``"ignore"`` silences them.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from pyclik.control.controller import ClikController
from pyclik.errors import (
    FarStartWarning,
    GainWarning,
    NoVelocityLimitWarning,
    PreflightError,
    PreflightWarning,
    StartOutsideLimitsWarning,
)
from pyclik.geometry.rotations import so3_log
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.plants import DelayedPlant, IdealPlant, Plant
from pyclik.sim.verdict import TRACKED_ANGLE, TRACKED_DISTANCE
from pyclik.trajectory.motion import MotionTrajectory
from pyclik.trajectory.pose import PoseTrajectory
from pyclik.typing import FloatArray

GAIN_RATE_BOUND = 1.0
"""``K_p·dt`` from which the discrete loop overshoots (and from 2, diverges)."""


def gain_warnings(controller: ClikController, rate_hz: float) -> list[PreflightWarning]:
    """Gains too high for the control rate [Hz]."""
    dt = 1.0 / rate_hz
    worst = float(np.max(controller.gains)) * dt
    if worst < GAIN_RATE_BOUND:
        return []
    effect = "diverges" if worst >= 2.0 else "overshoots and oscillates"
    return [
        GainWarning(
            f"K_p·dt = {float(np.max(controller.gains)):g} 1/s × {dt:g} s = {worst:.3g} ≥ "
            f"{GAIN_RATE_BOUND:g}: the discrete loop {effect} (lower K_p below "
            f"{GAIN_RATE_BOUND * rate_hz:g} 1/s or raise the rate)"
        )
    ]


def limit_warnings(controller: ClikController, q0: FloatArray) -> list[PreflightWarning]:
    """Joints of q0 [rad] past their position limits."""
    chain = controller.chain
    return [
        StartOutsideLimitsWarning(
            f"q0: {name} = {q:.4g} rad is outside its limit [{low:.4g}, {high:.4g}] rad"
        )
        for name, q, low, high in zip(chain.joint_names, q0, chain.lower, chain.upper, strict=True)
        if not low <= q <= high
    ]


def start_warnings(
    controller: ClikController, trajectory: PoseTrajectory | MotionTrajectory, q0: FloatArray
) -> list[PreflightWarning]:
    """The tool at q0 [rad] away from where the trajectory starts."""
    pose = forward_kinematics(controller.chain, q0)
    first = trajectory.sample(0.0)
    distance = float(np.linalg.norm(first.position - pose.position))
    angle = float(np.linalg.norm(so3_log(first.rotation @ pose.rotation.T)))
    if distance <= TRACKED_DISTANCE and angle <= TRACKED_ANGLE:
        return []
    return [
        FarStartWarning(
            f"the trajectory starts {distance:.3g} m and {angle:.3g} rad from the tool at q0 "
            "(start it at the tool with start: current, or pyclik.trajectory.pose.start_at)"
        )
    ]


def _lags(plant: Plant | None) -> bool:
    """Whether ``plant``'s joints trail their references (anything but the ideal plant)."""
    while isinstance(plant, DelayedPlant):
        plant = plant.plant
    return plant is not None and not isinstance(plant, IdealPlant)


def velocity_limit_warnings(
    controller: ClikController, plant: Plant | None
) -> list[PreflightWarning]:
    """A hard solver with joints of unlimited speed on a plant whose joints lag."""
    chain = controller.chain
    unlimited = [
        name
        for name, limit in zip(chain.joint_names, chain.velocity_limits, strict=True)
        if not np.isfinite(limit)
    ]
    if not controller.hard or not unlimited or not _lags(plant):
        return []
    joints = ", ".join(unlimited) if len(unlimited) < chain.dof else "any joint"
    return [
        NoVelocityLimitWarning(
            f"{controller.solver.value} has no velocity limit on {joints} and drives "
            f"{type(plant).__name__}, whose joints lag their references: where a position "
            "limit binds, the other joints may take over the motion at any speed (set "
            "velocity_limits [rad/s] in the model, or --velocity-limit)"
        )
    ]


def preflight(
    controller: ClikController,
    trajectory: PoseTrajectory | MotionTrajectory,
    q0: FloatArray,
    rate_hz: float,
    plant: Plant | None = None,
) -> list[PreflightWarning]:
    """Every check of this module, in order.

    Args:
        controller: The controller of the run.
        trajectory: Its trajectory.
        q0: Its start [rad], (n,), already checked.
        rate_hz: Its control rate [Hz], already checked.
        plant: Its plant; ``None`` is the ideal plant.
    """
    return [
        *gain_warnings(controller, rate_hz),
        *limit_warnings(controller, q0),
        *start_warnings(controller, trajectory, q0),
        *velocity_limit_warnings(controller, plant),
    ]


def issue(found: Sequence[PreflightWarning], where: str, *, strict: bool, stacklevel: int) -> None:
    """Warn of each of ``found``, or with ``strict`` refuse the run with all of them.

    Args:
        found: What :func:`preflight` found.
        where: The run's name, for the error.
        strict: Raise instead of warning.
        stacklevel: Frames above the caller of this function that the warning names.

    Raises:
        PreflightError: ``strict`` and something was found.
    """
    if strict and found:
        raise PreflightError(f"{where}: refused by strict=True: {'; '.join(str(w) for w in found)}")
    for warning in found:
        warnings.warn(warning, stacklevel=stacklevel + 2)


def check_run(
    controller: ClikController,
    trajectory: PoseTrajectory | MotionTrajectory,
    q0: FloatArray,
    rate_hz: float,
    plant: Plant | None = None,
    *,
    label: str = "run",
    strict: bool = False,
    stacklevel: int = 1,
) -> None:
    """:func:`preflight` on one run, then :func:`issue` what it found.

    Args:
        controller: The controller of the run.
        trajectory: Its trajectory.
        q0: Its start [rad], (n,), already checked.
        rate_hz: Its control rate [Hz], already checked.
        plant: Its plant; ``None`` is the ideal plant.
        label: The run's name, for the error.
        strict: Raise instead of warning.
        stacklevel: Frames above the caller of this function that a warning names (1: the
            caller's caller, the user's call of ``simulate``).

    Raises:
        PreflightError: ``strict`` and a check found something.
    """
    found = preflight(controller, trajectory, q0, rate_hz, plant)
    issue(found, label, strict=strict, stacklevel=stacklevel + 1)


def merge_runs(found: Sequence[tuple[str, Sequence[PreflightWarning]]]) -> list[PreflightWarning]:
    """The warnings of several runs, each once, prefixed with the runs it concerns.

    Args:
        found: Per run, its label and what :func:`preflight` found.
    """
    runs: dict[tuple[type[PreflightWarning], str], list[str]] = {}
    for label, warnings_of_run in found:
        for warning in warnings_of_run:
            runs.setdefault((type(warning), str(warning)), []).append(label)
    merged = []
    for (category, message), labels in runs.items():
        named = ", ".join(labels) if len(labels) <= 3 else f"{labels[0]} … {labels[-1]}"
        count = f"{len(labels)} runs, " if len(labels) > 1 else ""
        merged.append(category(f"{count}{named}: {message}"))
    return merged
