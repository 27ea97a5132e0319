"""Set 2 tuned by :func:`pyclik.tuning.tune`, with the paper's K_p1 and K_p2 as baselines."""

from __future__ import annotations

from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance
from pyclik.control.solvers import SolverKind
from pyclik.paper import parameters
from pyclik.paper.runs import ExperimentSettings, right_arm
from pyclik.tuning import Progress as TuneProgress
from pyclik.tuning import TuneResult, factory_from, tune


def set2_tuning(
    settings: ExperimentSettings,
    beta: float,
    progress: TuneProgress | None = None,
    *,
    criterion: str = "max",
    seed: int = 0,
) -> TuneResult:
    """Search K_p, λ² and β for Set 2 (DLS, joint-limit avoidance, θ1 ∈ [0, 0.05] rad).

    The paper's K_p1 and K_p2, with its λ² and the rule's ``beta``, are the baselines;
    ``criterion`` and ``seed`` are passed to :func:`~pyclik.tuning.tune`.
    """
    arm = right_arm(settings.dimensions, theta1_limited=True)
    template = ClikController(
        arm,
        solver=SolverKind.DAMPED_LEAST_SQUARES,
        objectives=[JointLimitAvoidance.from_chain(arm, beta)],
    )
    return tune(
        factory_from(template),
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
    )
