"""Claim 3's sensitivity: Set 2 over β multiples and the unknown l3/l4 split, batched."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pyclik.control.objectives import JointLimitAvoidance
from pyclik.control.solvers import SolverKind, null_space_projector
from pyclik.paper import parameters
from pyclik.paper.humanoid import HumanoidDimensions
from pyclik.paper.runs import ExperimentSettings, Progress, RunSpec, right_arm
from pyclik.robot.kinematics import jacobian, thin_svd
from pyclik.sim.batch import simulate_batch


@dataclass(frozen=True)
class SweepRow:
    """One run of the claim-3 sensitivity sweep (Set 2, DLS, θ1 ∈ [0, 0.05] rad).

    Attributes:
        l3: Forearm length [m]; l4 = 0.386 − l3.
        gains: ``"K_p1"`` or ``"K_p2"``.
        beta_factor: Multiple of the rule's β (0: no avoidance).
        beta: β used.
        theta1_min: Smallest θ1 [rad] (NaN if diverged).
        theta1_max: Largest θ1 [rad] (NaN if diverged).
        violation_samples: Samples outside the range (−1 if diverged).
        position_error_max: Max normalised position error [m] (NaN if diverged).
        max_joint_speed: Largest |θ̇| [rad/s] (NaN if diverged).
    """

    l3: float
    gains: str
    beta_factor: float
    beta: float
    theta1_min: float
    theta1_max: float
    violation_samples: int
    position_error_max: float
    max_joint_speed: float

    @property
    def diverged(self) -> bool:
        """Whether the run blew up (non-finite joint velocity)."""
        return self.violation_samples < 0


def claim3_sweep(
    settings: ExperimentSettings, beta: float, progress: Progress | None = None
) -> list[SweepRow]:
    """Set 2 over the l3/l4 split × β multiples × {K_p1, K_p2}, β factor 0 meaning none."""
    report = progress or (lambda _: None)
    trajectory = parameters.ellipse_trajectory(settings.duration, settings.timing)
    total_length = settings.dimensions.l3 + settings.dimensions.l4
    grid = [
        (l3, gain_name, gains, factor)
        for l3 in settings.sweep_l3
        for gain_name, gains in (("K_p1", parameters.GAINS_KP1), ("K_p2", parameters.GAINS_KP2))
        for factor in (0.0, *settings.sweep_beta_factors)
    ]
    arms = {
        l3: right_arm(
            replace(settings.dimensions, l3=l3, l4=total_length - l3), theta1_limited=True
        )
        for l3 in settings.sweep_l3
    }
    controllers = []
    for l3, _, gains, factor in grid:
        arm = arms[l3]
        objectives = (JointLimitAvoidance.from_chain(arm, factor * beta),) if factor else ()
        spec = RunSpec("sweep", "sweep", arm, SolverKind.DAMPED_LEAST_SQUARES, gains, objectives)
        controllers.append(spec.controller())
    report(f"sweep: {len(grid)} runs over l3 × gains × β, batched")
    batch = simulate_batch(controllers, trajectory, rate_hz=settings.rate_hz, record=True)
    rows = []
    for index, (l3, gain_name, _, factor) in enumerate(grid):
        if batch.metrics.diverged_at[index] >= 0:
            nan = float("nan")
            rows.append(SweepRow(l3, gain_name, factor, factor * beta, nan, nan, -1, nan, nan))
            continue
        run = batch.run(index)
        metrics = run.metrics()
        theta = run.joint_positions[:, 0]
        rows.append(
            SweepRow(
                l3,
                gain_name,
                factor,
                factor * beta,
                float(theta.min()),
                float(theta.max()),
                metrics.limit_violation_samples,
                metrics.position_error_max,
                metrics.max_joint_speed,
            )
        )
    return rows


def theta1_null_space_share(dimensions: HumanoidDimensions) -> float:
    """``N₁₁`` of the right arm at q = 0: how much self-motion can move θ1 there."""
    arm = right_arm(dimensions, theta1_limited=False)
    return float(null_space_projector(thin_svd(jacobian(arm, np.zeros(arm.dof))))[0, 0])
