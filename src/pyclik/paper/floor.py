"""The θ1 floor: the smallest θ1 that still gives the desired pose, where Set 2 leaves range."""

from __future__ import annotations

import numpy as np

from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance
from pyclik.paper import parameters
from pyclik.paper.runs import ExperimentSettings, right_arm
from pyclik.sim.batch import simulate_batch
from pyclik.sim.simulation import SimulationResult
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import LinearTimeScaling

FLOOR_TIMES = (5.0, 5.5, 6.0, 6.5, 7.0)
"""Times [s] at which the report gives :func:`theta1_floor`: where K_p2 leaves the range."""


def theta1_floor(
    settings: ExperimentSettings, run: SimulationResult, times: tuple[float, ...]
) -> list[tuple[float, float]]:
    """Smallest θ1 [rad] that still gives the desired pose exactly, at each of ``times`` [s].

    From ``run``'s configuration at that time, a pseudoinverse CLIK holds the desired pose
    (K_p = 20 1/s) while the null space walks θ1 down (a joint-limit cost centred at
    θ1 = −1 rad) for 60 s, to the local minimum of θ1 over the self-motion. A floor above
    0.05 rad means no controller can keep θ1 in range there and track the pose exactly.

    Returns:
        ``(t, θ1_min)`` pairs.
    """
    arm = right_arm(settings.dimensions, theta1_limited=False)
    trajectory = parameters.ellipse_trajectory(settings.duration, settings.timing)
    lower = np.full(arm.dof, -np.inf)
    upper = np.full(arm.dof, np.inf)
    lower[0], upper[0] = -2.0, 0.0
    walk_down = ClikController(
        arm, solver="pinv", gains=20.0, objectives=[JointLimitAvoidance(lower, upper, 1.0)]
    )
    holds = []
    starts = []
    for t in times:
        desired = trajectory.sample(t)
        holds.append(
            PoseTrajectory(
                LinePath(desired.position, desired.position),
                GeodesicRotation(desired.rotation, desired.rotation),
                LinearTimeScaling(60.0),
            )
        )
        starts.append(run.joint_positions[int(np.argmin(np.abs(run.time - t)))])
    # Each start is where the soft run was, past θ1's limit on purpose: no warning for it.
    batch = simulate_batch(
        [walk_down] * len(times), holds, np.array(starts), record=True, checks=False
    )
    return [(t, float(batch.run(i).joint_positions[-1, 0])) for i, t in enumerate(times)]
