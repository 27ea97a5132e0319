"""Set 2 tuned by :func:`pyclik.tuning.tune`, with the paper's K_p1 and K_p2 as baselines."""

from __future__ import annotations

import numpy as np

from pyclik.cluster import Executor
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance
from pyclik.control.solvers import SolverKind
from pyclik.paper import parameters
from pyclik.paper.runs import ExperimentSettings, right_arm
from pyclik.sim.batch import simulate_batch
from pyclik.sim.simulation import SimulationResult
from pyclik.tuning import Candidate, StudyOptions, TuneResult, factory_from, tune
from pyclik.tuning import Progress as TuneProgress


def _template(settings: ExperimentSettings, beta: float) -> ClikController:
    """Set 2's controller (DLS, joint-limit avoidance at ``beta``, θ1 ∈ [0, 0.05] rad)."""
    arm = right_arm(settings.dimensions, theta1_limited=True)
    return ClikController(
        arm,
        solver=SolverKind.DAMPED_LEAST_SQUARES,
        objectives=[JointLimitAvoidance.from_chain(arm, beta)],
    )


def set2_tuning(
    settings: ExperimentSettings,
    beta: float,
    progress: TuneProgress | None = None,
    *,
    criterion: str = "max",
    seed: int = 0,
    study: StudyOptions | None = None,
    executor: Executor | None = None,
    chunk: int = 500,
) -> TuneResult:
    """Search K_p, λ² and β for Set 2 (DLS, joint-limit avoidance, θ1 ∈ [0, 0.05] rad).

    The paper's K_p1 and K_p2, with its λ² and the rule's ``beta``, are the baselines;
    ``criterion``, ``seed``, ``study`` (an Optuna study instead of the random search),
    ``executor`` (where the batches run) and ``chunk`` (runs per batch) are passed to
    :func:`~pyclik.tuning.tune`.
    """
    return tune(
        factory_from(_template(settings, beta)),
        parameters.ellipse_trajectory(settings.duration, settings.timing),
        rate_hz=settings.rate_hz,
        samples=settings.tune_samples,
        rounds=settings.tune_rounds,
        max_joint_speed=settings.tune_max_joint_speed,
        baselines={
            "K_p1": (parameters.GAINS_KP1, parameters.DAMPING_SQ, beta),
            "K_p2": (parameters.GAINS_KP2, parameters.DAMPING_SQ, beta),
        },
        criterion=criterion,
        seed=seed,
        progress=progress,
        study=study,
        executor=executor,
        chunk=chunk,
    )


def tuned_run(settings: ExperimentSettings, candidate: Candidate) -> SimulationResult:
    """Set 2 run with a candidate's K_p, λ² and β, recorded (the tuning keeps only metrics)."""
    controller = factory_from(_template(settings, candidate.beta))(
        np.array(candidate.gains), candidate.damping_sq, candidate.beta
    )
    trajectory = parameters.ellipse_trajectory(settings.duration, settings.timing)
    batch = simulate_batch(
        [controller], trajectory, rate_hz=settings.rate_hz, record=True, labels=["tuned"]
    )
    return batch.run(0)
