"""The closed loop on the physics twin: the compiled CLIK step driving a :class:`MujocoPlant`.

:func:`~pyclik.sim.simulation.simulate` takes any plant, this one included, through the
reference controller. :func:`simulate_physics` runs the same loop as the ROS outer loop
(:mod:`pyclik.ros.loop`) does on hardware: the compiled step, and for a hard solver the
joint-velocity box taken at the commanded reference, which the arm lags behind, so that
``q_ref + θ̇ dt`` stays inside the limits. It also records what only physics has: the
joint velocities and torques, and the extremes of every joint over every physics step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pyclik.control.compiled import DIAGNOSTICS_SIZE, CompiledController
from pyclik.control.controller import ClikController
from pyclik.sim.batch import recorded_result
from pyclik.sim.checks import check_run
from pyclik.sim.mujoco_plant import MujocoPlant, overshoot
from pyclik.sim.simulation import DEFAULT_RATE_HZ, SimulationResult, named_scales, scaled_levels
from pyclik.sim.verdict import lowest_scales
from pyclik.trajectory.pose import PoseTrajectory, TrajectorySample
from pyclik.trajectory.sampling import check_reachable, sample_times, series_bytes
from pyclik.typing import FloatArray

MARGIN_HEADROOM = 1.5
"""Factor on the measured overshoot in :attr:`PhysicsRun.suggested_limit_margin`.

Planning inside a margin moves the arm a little differently near the limits, and a real
command stream's timing differs from a simulated one: both change the overshoot by up to
a tenth on the paper's ellipse (docs/design/measured-choices.md), and half as much again
covers both.
"""


@dataclass(frozen=True, eq=False)
class PhysicsRun:
    """One run on the physics twin.

    Attributes:
        result: The run's series at the control rate; ``joint_positions`` are the physics
            state at each sample.
        joint_velocities: Measured q̇ at each sample [rad/s], (K, n).
        efforts: Servo torques of the last physics step before each sample [N·m], (K, n).
        peak_efforts: Largest |τ| of each joint over every physics step [N·m], (n,).
        lowest: Lowest position of each joint over every physics step [rad], (n,).
        highest: Highest position of each joint over every physics step [rad], (n,).
        torque_limits: The servos' torque limits [N·m], (n,).
        reference_lowest: Lowest reference of each joint [rad], (n,).
        reference_highest: Highest reference of each joint [rad], (n,).
    """

    result: SimulationResult
    joint_velocities: FloatArray
    efforts: FloatArray
    peak_efforts: FloatArray
    lowest: FloatArray
    highest: FloatArray
    torque_limits: FloatArray
    reference_lowest: FloatArray
    reference_highest: FloatArray

    @property
    def limit_margin(self) -> float:
        """Smallest distance of any joint inside its limits over every physics step [rad].

        Negative when a joint went past a limit; +inf for a chain without limits.
        """
        result = self.result
        margins = np.minimum(self.lowest - result.lower, result.upper - self.highest)
        return float(np.min(margins))

    @property
    def overshoot(self) -> FloatArray:
        """How far each joint went past the range of its references [rad], (n,), ≥ 0."""
        return overshoot(self.lowest, self.highest, self.reference_lowest, self.reference_highest)

    @property
    def limited_overshoot(self) -> float:
        """How far the physics passed its references where that matters for a limit [rad].

        The largest overshoot past a side of the references' range that lies nearer its
        limit than the overshoot itself (a side that kept farther away needs no margin, and
        one the references reached does: the state passes it by the overshoot). 0 when no
        joint came near a limit.
        """
        result = self.result
        below = self.reference_lowest - self.lowest
        above = self.highest - self.reference_highest
        near_low = self.reference_lowest - result.lower < below
        near_high = result.upper - self.reference_highest < above
        return float(
            max(np.max(below[near_low], initial=0.0), np.max(above[near_high], initial=0.0))
        )

    @property
    def suggested_limit_margin(self) -> float:
        """The ``limit_margin`` [rad] this run calibrates: overshoot × headroom.

        :attr:`limited_overshoot` times :data:`MARGIN_HEADROOM`. The physics passed the
        references by up to :attr:`limited_overshoot` near a limit; a hard solver planning
        this far inside the limits (a model's ``limit_margin``, :mod:`pyclik.config`), from
        a start as far inside, keeps the physics state inside them on the same motion and
        servos.
        """
        return MARGIN_HEADROOM * self.limited_overshoot


def simulate_physics(
    controller: ClikController,
    trajectory: PoseTrajectory,
    plant: MujocoPlant,
    q0: object = None,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    label: str = "run",
    strict: bool = False,
) -> PhysicsRun:
    """Run the compiled CLIK step at ``rate_hz`` on ``plant``.

    Each period: sample ``X_d, V_d``, compute θ̇ at the measured θ (the box of a hard
    solver at the reference), integrate ``q_ref += θ̇ dt`` and let the physics run for ``dt``.

    Args:
        controller: The controller, any solver.
        trajectory: Desired pose and twist over time.
        plant: The physics twin, built for ``controller.chain``.
        q0: Initial joint positions [rad], default zeros.
        rate_hz: Control rate [Hz], default 100.
        duration: Simulated time [s], default the trajectory's duration.
        label: Name of the run.
        strict: Refuse a run that the checks before it warn of (:mod:`pyclik.sim.checks`).

    Warns:
        PreflightWarning: For each thing the checks before the run found.

    Raises:
        InvalidInputError: A bad ``q0``, rate or duration.
        PreflightError: ``strict`` and a check found something; nothing ran.
        UnreachableError: A desired position lies beyond the chain's reach.
        NumericalError: θ̇ or the physics became non-finite.
    """
    chain = controller.chain
    compiled = CompiledController(controller)
    q = chain.check_configuration(np.zeros(chain.dof) if q0 is None else q0, "q0")
    # Five joint arrays, the diagnostics and the desired samples, then the result's series.
    held = 4 * series_bytes(chain.dof, len(controller.objectives))
    time = sample_times(trajectory.duration if duration is None else duration, rate_hz, held, label)
    check_run(controller, trajectory, q, rate_hz, plant, label=label, strict=strict)
    dt = 1.0 / rate_hz
    desired = trajectory.sample_many(time)
    check_reachable(chain, time, desired.positions)
    steps, n = time.shape[0], chain.dof
    positions, references, commands = (np.empty((steps, n)) for _ in range(3))
    velocities, efforts = np.empty((steps, n)), np.empty((steps, n))
    diagnostics = np.empty((steps, DIAGNOSTICS_SIZE))
    q = plant.reset(q)
    reference, previous = q.copy(), np.zeros(n)
    hard = controller.hard
    levels = scaled_levels(controller)
    task_scales = dict.fromkeys(levels, 1.0)
    for k in range(steps):
        positions[k], references[k] = q, reference
        velocities[k], efforts[k] = plant.velocities, plant.efforts
        box = reference.copy() if hard else None
        sample = TrajectorySample(
            float(time[k]),
            desired.positions[k],
            desired.rotations[k],
            desired.eulers[k],
            desired.twists[k],
        )
        previous = compiled.step(q, sample, reference, dt, previous, box_position=box)
        commands[k] = previous
        diagnostics[k] = compiled.diagnostics
        if levels:
            scales = named_scales(levels, compiled.last.task_scales)
            task_scales = lowest_scales(task_scales, scales)
        q = plant.step(reference, dt)
    result = recorded_result(
        controller,
        label,
        time,
        positions,
        references,
        commands,
        diagnostics,
        desired.positions,
        desired.rotations,
        task_scales,
    )
    lowest, highest = plant.position_extremes
    return PhysicsRun(
        result,
        velocities,
        efforts,
        plant.peak_efforts,
        lowest,
        highest,
        plant.torque_limits,
        *plant.reference_extremes,
    )
