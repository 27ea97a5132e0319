"""The runs of the paper's two simulation sets (Section V) and how β is chosen for them.

β is not printed for either objective. pyclik picks it by one rule for both, computed,
not tuned: the unprojected secondary velocity ``β·‖∇f(q0)‖`` at the initial configuration
equals :attr:`ExperimentSettings.secondary_speed` (0.1 rad/s, about 40 % of the primary
task's peak joint speed on this trajectory). A sweep over multiples of that β and over
the unknown l3/l4 split (:mod:`pyclik.paper.sweep`) shows how much claim 3 depends on both;
it is reported, never used to pick the headline numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from pyclik._validation import as_positive
from pyclik.control.controller import ClikController, OrientationFeedback
from pyclik.control.objectives import JointLimitAvoidance, Manipulability, Objective
from pyclik.control.qp import daqp_available
from pyclik.control.solvers import SolverKind
from pyclik.errors import NumericalError
from pyclik.paper import parameters
from pyclik.paper.humanoid import HumanoidDimensions, humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import jacobian, thin_svd
from pyclik.sim.batch import simulate_batch
from pyclik.sim.simulation import SimulationResult, simulate
from pyclik.trajectory.pose import PoseTrajectory
from pyclik.trajectory.timing import time_scaling
from pyclik.typing import FloatArray

Progress = Callable[[str], None]


@dataclass(frozen=True)
class ExperimentSettings:
    """Everything the paper leaves open, with docs/paper.md's defaults.

    Attributes:
        dimensions: Link lengths [m].
        duration: T [s].
        rate_hz: Control rate [Hz].
        timing: ``"linear"`` (the paper's s = t/T) or ``"quintic"``.
        secondary_speed: Speed of the β rule [rad/s] (see the module docstring).
        sweep_l3: Forearm lengths l3 [m] of the sensitivity sweep (l4 = l3 + l4 − l3).
        sweep_beta_factors: Multiples of the rule's β in the sweep.
        tune_samples: Candidates per round of the Set 2 tuning.
        tune_rounds: Rounds of the Set 2 tuning.
        tune_max_joint_speed: Speed bound of the Set 2 tuning [rad/s].
    """

    dimensions: HumanoidDimensions = field(default_factory=HumanoidDimensions)
    duration: float = parameters.DURATION
    rate_hz: float = parameters.RATE_HZ
    timing: str = "linear"
    secondary_speed: float = 0.1
    sweep_l3: tuple[float, ...] = (0.186, 0.236, 0.286)
    sweep_beta_factors: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0)
    tune_samples: int = 1000
    tune_rounds: int = 3
    tune_max_joint_speed: float = 1.0

    def __post_init__(self) -> None:
        as_positive("duration [s]", self.duration)
        as_positive("rate_hz [Hz]", self.rate_hz)
        as_positive("secondary_speed [rad/s]", self.secondary_speed)
        time_scaling(self.timing, self.duration)


def right_arm(dimensions: HumanoidDimensions, *, theta1_limited: bool) -> SerialChain:
    """The paper's right arm; with ``theta1_limited``, θ1 ∈ [0, 0.05] rad (Section VII)."""
    arm = humanoid_arm("right", dimensions)
    if not theta1_limited:
        return arm
    lower = arm.lower.copy()
    upper = arm.upper.copy()
    lower[0], upper[0] = parameters.THETA1_LIMITS
    return arm.with_limits(lower=lower, upper=upper)


def hard_arm(dimensions: HumanoidDimensions) -> SerialChain:
    """The right arm of the hard-limit runs: θ1 ∈ [0, 0.05] rad, every |θ̇| ≤ 1 rad/s.

    The speed bound is :data:`~pyclik.paper.parameters.HARD_VELOCITY_LIMIT`.
    """
    arm = right_arm(dimensions, theta1_limited=True)
    return arm.with_limits(velocity_limits=np.full(arm.dof, parameters.HARD_VELOCITY_LIMIT))


def rule_beta(objective: Objective, chain: SerialChain, q0: FloatArray, speed: float) -> float:
    """β such that ``β·‖∇f(q0)‖ = speed`` [rad/s]: the rule of this module's docstring.

    Raises:
        NumericalError: The gradient vanishes at ``q0``, so the rule gives no β.
    """
    matrix = jacobian(chain, q0)
    _, gradient = objective.evaluate(q0, matrix, thin_svd(matrix))
    norm = float(np.linalg.norm(gradient))
    if norm == 0.0:
        raise NumericalError(f"rule_beta: ∇{objective.name} is zero at q0 = {q0.tolist()}")
    return speed / norm


@dataclass(frozen=True, eq=False)
class RunSpec:
    """One simulation of a reproduction.

    Attributes:
        key: Identifier in ``metrics.json``.
        label: Legend label.
        chain: Arm to drive.
        solver: Generalised inverse.
        gains: K_p [1/s], (6,).
        objectives: Secondary objectives.
        orientation_feedback: How the orientation error is fed back.
        priorities: Task levels of the hard solvers (``ClikController``'s ``priorities``).
        task_weights: Weight of each level for ``"qp"``; None for all 1.
    """

    key: str
    label: str
    chain: SerialChain
    solver: SolverKind
    gains: FloatArray
    objectives: tuple[Objective, ...] = ()
    orientation_feedback: OrientationFeedback = OrientationFeedback.LOG
    priorities: tuple[str, ...] = ("pose",)
    task_weights: tuple[float, ...] | None = None

    def controller(self) -> ClikController:
        """The run's controller, with the paper's λ² (λ²_max for ``"sns"``, δ for ``"qp"``)."""
        return ClikController(
            self.chain,
            solver=self.solver,
            gains=self.gains,
            damping_sq=parameters.DAMPING_SQ,
            objectives=self.objectives,
            orientation_feedback=self.orientation_feedback,
            priorities=self.priorities,
            task_weights=self.task_weights,
        )


def paper_betas(settings: ExperimentSettings) -> dict[str, float]:
    """β of the manipulability and joint-limit objectives by the module's rule, at q = 0."""
    free_arm = right_arm(settings.dimensions, theta1_limited=False)
    limited_arm = right_arm(settings.dimensions, theta1_limited=True)
    q0 = np.zeros(free_arm.dof)
    speed = settings.secondary_speed
    return {
        "manipulability": rule_beta(Manipulability(1.0), free_arm, q0, speed),
        "joint_limits": rule_beta(
            JointLimitAvoidance.from_chain(limited_arm, 1.0), limited_arm, q0, speed
        ),
    }


def paper_runs(settings: ExperimentSettings, betas: dict[str, float]) -> list[RunSpec]:
    """The runs of a reproduction, Set 1 then Set 2.

    Set 1: pinv vs DLS with manipulability, K_p1, plus the pinv run with the paper's
    Euler-angle feedback. Set 2: DLS without and with joint-limit avoidance on
    θ1 ∈ [0, 0.05] rad, for K_p1 and K_p2.
    """
    free_arm = right_arm(settings.dimensions, theta1_limited=False)
    limited_arm = right_arm(settings.dimensions, theta1_limited=True)
    manipulability = (Manipulability(betas["manipulability"]),)
    avoidance = (JointLimitAvoidance.from_chain(limited_arm, betas["joint_limits"]),)
    pinv, dls = SolverKind.PSEUDOINVERSE, SolverKind.DAMPED_LEAST_SQUARES
    specs = [
        RunSpec("set1_pinv", "pinv", free_arm, pinv, parameters.GAINS_KP1, manipulability),
        RunSpec("set1_dls", "DLS", free_arm, dls, parameters.GAINS_KP1, manipulability),
        RunSpec(
            "set1_pinv_euler_feedback",
            "pinv, Euler feedback",
            free_arm,
            pinv,
            parameters.GAINS_KP1,
            manipulability,
            OrientationFeedback.EULER,
        ),
    ]
    for name, gains in (("kp1", parameters.GAINS_KP1), ("kp2", parameters.GAINS_KP2)):
        specs.append(RunSpec(f"set2_{name}_without", "without avoidance", limited_arm, dls, gains))
        specs.append(
            RunSpec(f"set2_{name}_with", "with avoidance", limited_arm, dls, gains, avoidance)
        )
    return specs


HARD_POSITION_FIRST = "set2_kp2_hard_position_first"
"""Key of the hard-limit run with position before orientation (SNS, two levels)."""

HARD_WEIGHTED = "set2_kp2_hard_weighted"
"""Key of the hard-limit run with one weighted 6-D task (the QP)."""

HARD_POSE = "set2_kp2_hard_pose"
"""Key of the hard-limit run with one unweighted 6-D level (SNS, ``("pose",)``)."""

HARD_KEYS = (HARD_POSITION_FIRST, HARD_WEIGHTED, HARD_POSE)
"""The hard-limit runs' keys, in the order of the report."""


def hard_runs(settings: ExperimentSettings) -> list[RunSpec]:
    """Claim 3 redone with hard limits: Set 2, K_p2, on :func:`hard_arm`.

    Position before orientation with SNS; one weighted 6-D task with the QP, position
    weighted :data:`~pyclik.paper.parameters.HARD_POSITION_WEIGHT` over orientation (only
    where daqp is installed: the ``qp`` extra); and one unweighted 6-D SNS level, where
    1 m of position error weighs as 1 rad of orientation error. SNS's single level has no
    weight, so the QP is the weighted mode: only it can be placed against the floor at a
    chosen weight. No secondary objective: the box, not a gradient, keeps θ1 inside.
    """
    arm = hard_arm(settings.dimensions)
    gains = parameters.GAINS_KP2
    specs = [
        RunSpec(
            HARD_POSITION_FIRST,
            "hard: SNS, position before orientation",
            arm,
            SolverKind.SNS,
            gains,
            priorities=("position", "orientation"),
        ),
        RunSpec(HARD_POSE, "hard: SNS, one 6-D level", arm, SolverKind.SNS, gains),
    ]
    if daqp_available():
        specs.insert(
            1,
            RunSpec(
                HARD_WEIGHTED,
                f"hard: QP, position weighted {parameters.HARD_POSITION_WEIGHT:.0e}",
                arm,
                SolverKind.QP,
                gains,
                priorities=("position", "orientation"),
                task_weights=(parameters.HARD_POSITION_WEIGHT, 1.0),
            ),
        )
    return specs


def simulate_specs(
    specs: Sequence[RunSpec], trajectory: PoseTrajectory, rate_hz: float
) -> dict[str, SimulationResult]:
    """Every run of ``specs`` by key, in order: the others in one batch, ``"qp"`` alone.

    ``simulate_batch`` runs pinv, DLS and SNS; the QP runs through ``simulate``, whose
    daqp solve is the oracle the compiled QP kernel is held to (to 1e-12 here), so that the
    report's QP numbers are daqp's. A run's result does not depend on its batch.
    """
    compiled = [spec for spec in specs if spec.solver is not SolverKind.QP]
    batch = simulate_batch(
        [spec.controller() for spec in compiled],
        trajectory,
        rate_hz=rate_hz,
        record=True,
        labels=[spec.label for spec in compiled],
    )
    done = {spec.key: batch.run(index) for index, spec in enumerate(compiled)}
    return {
        spec.key: done[spec.key]
        if spec.key in done
        else simulate(spec.controller(), trajectory, rate_hz=rate_hz, label=spec.label)
        for spec in specs
    }
