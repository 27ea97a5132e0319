"""The paper's two simulation sets (Section V), its claims checked, and the report.

β is not printed for either objective. pyclik picks it by one rule for both, computed,
not tuned: the unprojected secondary velocity ``β·‖∇f(q0)‖`` at the initial configuration
equals :attr:`ExperimentSettings.secondary_speed` (0.1 rad/s, about 40 % of the primary
task's peak joint speed on this trajectory). A sweep over multiples of that β and over
the unknown l3/l4 split shows how much claim 3 depends on both; it is reported, never used
to pick the headline numbers.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from pyclik import paper
from pyclik._validation import as_positive
from pyclik.batch import simulate_batch
from pyclik.controller import ClikController, OrientationFeedback
from pyclik.errors import NumericalError
from pyclik.humanoid import HumanoidDimensions, humanoid_arm
from pyclik.kinematics import jacobian, thin_svd
from pyclik.model import SerialChain
from pyclik.objectives import JointLimitAvoidance, Manipulability, Objective
from pyclik.plotting import plot_limit_comparison, plot_solver_comparison, plot_tuning
from pyclik.simulation import LIMIT_TOLERANCE, SimulationResult
from pyclik.solvers import SolverKind, null_space_projector
from pyclik.trajectories import GeodesicRotation, LinearTimeScaling, LinePath, PoseTrajectory
from pyclik.tuning import Candidate, TuneResult, factory_from, tune
from pyclik.tuning import Progress as TuneProgress
from pyclik.typing import FloatArray

Progress = Callable[[str], None]


@dataclass(frozen=True)
class ExperimentSettings:
    """Everything the paper leaves open, with READING.md's defaults.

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
    duration: float = paper.DURATION
    rate_hz: float = paper.RATE_HZ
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
        paper.time_scaling(self.timing, self.duration)


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims (READING.md) and whether this reproduction supports it.

    Attributes:
        key: Short identifier, e.g. ``"1a"``.
        statement: The claim in words.
        holds: Whether the numbers support it.
        evidence: The numbers, in words.
    """

    key: str
    statement: str
    holds: bool
    evidence: str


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


@dataclass(frozen=True, eq=False)
class Reproduction:
    """All runs and conclusions of a reproduction.

    Attributes:
        settings: The settings used.
        betas: β of each objective, by objective name.
        runs: Each run by key (``set1_pinv``, ``set1_dls``, ``set2_kp1_without`` …).
        claims: The paper's claims, checked.
        sweep: The claim-3 sensitivity sweep.
        tuning: K_p, λ² and β searched on Set 2, None if skipped.
        theta1_floor: :func:`theta1_floor` of the K_p2 run at :data:`FLOOR_TIMES`, which
            explains the tuning's verdict; empty if the tuning was skipped.
        wall_time: Time to compute everything [s].
    """

    settings: ExperimentSettings
    betas: dict[str, float]
    runs: dict[str, SimulationResult]
    claims: list[Claim]
    sweep: list[SweepRow]
    tuning: TuneResult | None
    theta1_floor: list[tuple[float, float]]
    wall_time: float


def right_arm(dimensions: HumanoidDimensions, *, theta1_limited: bool) -> SerialChain:
    """The paper's right arm; with ``theta1_limited``, θ1 ∈ [0, 0.05] rad (Section VII)."""
    arm = humanoid_arm("right", dimensions)
    if not theta1_limited:
        return arm
    lower = arm.lower.copy()
    upper = arm.upper.copy()
    lower[0], upper[0] = paper.THETA1_LIMITS
    return arm.with_limits(lower=lower, upper=upper)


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
    """

    key: str
    label: str
    chain: SerialChain
    solver: SolverKind
    gains: FloatArray
    objectives: tuple[Objective, ...] = ()
    orientation_feedback: OrientationFeedback = OrientationFeedback.LOG

    def controller(self) -> ClikController:
        """The run's controller, with the paper's λ²."""
        return ClikController(
            self.chain,
            solver=self.solver,
            gains=self.gains,
            damping_sq=paper.DAMPING_SQ,
            objectives=self.objectives,
            orientation_feedback=self.orientation_feedback,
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
        RunSpec("set1_pinv", "pinv", free_arm, pinv, paper.GAINS_KP1, manipulability),
        RunSpec("set1_dls", "DLS", free_arm, dls, paper.GAINS_KP1, manipulability),
        RunSpec(
            "set1_pinv_euler_feedback",
            "pinv, Euler feedback",
            free_arm,
            pinv,
            paper.GAINS_KP1,
            manipulability,
            OrientationFeedback.EULER,
        ),
    ]
    for name, gains in (("kp1", paper.GAINS_KP1), ("kp2", paper.GAINS_KP2)):
        specs.append(RunSpec(f"set2_{name}_without", "without avoidance", limited_arm, dls, gains))
        specs.append(
            RunSpec(f"set2_{name}_with", "with avoidance", limited_arm, dls, gains, avoidance)
        )
    return specs


def _span(values: FloatArray) -> str:
    """``[min, max]`` with significant digits, so −4e-19 does not print as −0.0000."""
    return f"[{np.min(values):.4g}, {np.max(values):.4g}]"


def _fmt(value: float, unit: str) -> str:
    return f"{value:.3g} {unit}"


def check_claims(runs: dict[str, SimulationResult]) -> list[Claim]:
    """Check READING.md's claims 1–3 against the runs of :func:`paper_runs`.

    Criteria, fixed before looking at the numbers:

    - 1a: pinv has lower max and RMS position error *and* geodesic orientation error.
    - 1b: for both solvers, w reaches its minimum strictly inside the run, at least 1 %
      below w(0), and recovers at least half of that drop by the end.
    - 1c: ``w_DLS ≥ w_pinv`` at every sample, up to rounding (1e-12 relative).
    - 2: K_p2 has lower max and RMS position error than K_p1, with and without avoidance.
    - 3: for K_p1 and K_p2, no sample outside [0, 0.05] rad with avoidance, and some without.
    """
    pinv, dls = runs["set1_pinv"].metrics(), runs["set1_dls"].metrics()
    claims = [
        Claim(
            "1a",
            "Set 1: with K_p1 and manipulability in the null space, the pseudoinverse tracks "
            "better than DLS.",
            pinv.position_error_max < dls.position_error_max
            and pinv.position_error_rms < dls.position_error_rms
            and pinv.angle_error_max < dls.angle_error_max
            and pinv.angle_error_rms < dls.angle_error_rms,
            f"position error max/RMS: pinv {_fmt(pinv.position_error_max, 'm')} / "
            f"{_fmt(pinv.position_error_rms, 'm')}, DLS {_fmt(dls.position_error_max, 'm')} / "
            f"{_fmt(dls.position_error_rms, 'm')}; geodesic angle max: pinv "
            f"{_fmt(pinv.angle_error_max, 'rad')}, DLS {_fmt(dls.angle_error_max, 'rad')}",
        )
    ]
    shapes = []
    recovers = True
    for key in ("set1_pinv", "set1_dls"):
        run = runs[key]
        w = run.manipulability
        k = int(np.argmin(w))
        drop = w[0] - w[k]
        recovered = (w[-1] - w[k]) / drop if drop > 0 else 0.0
        recovers &= 0 < k < len(w) - 1 and drop > 0.01 * w[0] and recovered >= 0.5
        shapes.append(
            f"{run.label}: w(0) = {w[0]:.4g}, min {w[k]:.4g} at t = {run.time[k]:.2f} s, "
            f"w(T) = {w[-1]:.4g} ({100 * recovered:.0f} % of the drop recovered)"
        )
    claims.append(
        Claim(
            "1b",
            "Set 1: manipulability first falls as the arm stretches, then recovers.",
            bool(recovers),
            "; ".join(shapes),
        )
    )
    w_pinv, w_dls = runs["set1_pinv"].manipulability, runs["set1_dls"].manipulability
    higher = w_dls >= w_pinv * (1.0 - 1e-12)
    claims.append(
        Claim(
            "1c",
            "Set 1: DLS keeps the manipulability higher than the pseudoinverse.",
            bool(np.all(higher)),
            f"w_DLS ≥ w_pinv at {100 * np.mean(higher):.1f} % of samples; mean w: DLS "
            f"{np.mean(w_dls):.4g}, pinv {np.mean(w_pinv):.4g}; min w: DLS {np.min(w_dls):.4g}, "
            f"pinv {np.min(w_pinv):.4g}",
        )
    )
    better = True
    parts = []
    for variant in ("without", "with"):
        low, high = runs[f"set2_kp1_{variant}"].metrics(), runs[f"set2_kp2_{variant}"].metrics()
        better &= (
            high.position_error_max < low.position_error_max
            and high.position_error_rms < low.position_error_rms
        )
        parts.append(
            f"{variant} avoidance, max/RMS: K_p1 {_fmt(low.position_error_max, 'm')} / "
            f"{_fmt(low.position_error_rms, 'm')}, K_p2 {_fmt(high.position_error_max, 'm')} / "
            f"{_fmt(high.position_error_rms, 'm')}"
        )
    claims.append(
        Claim(
            "2",
            "Set 2: DLS with K_p2 tracks better than with K_p1.",
            bool(better),
            "; ".join(parts),
        )
    )
    inside = True
    parts = []
    for name, label in (("kp1", "K_p1"), ("kp2", "K_p2")):
        for variant in ("without", "with"):
            run = runs[f"set2_{name}_{variant}"]
            theta = run.joint_positions[:, 0]
            violations = run.metrics().limit_violation_samples
            inside &= (violations == 0) if variant == "with" else (violations > 0)
            parts.append(
                f"{label} {variant}: θ1 ∈ {_span(theta)} rad, "
                f"{violations} of {len(theta)} samples outside"
            )
    claims.append(
        Claim(
            "3",
            "Set 2: with joint-limit avoidance θ1 stays inside [0, 0.05] rad; without it, "
            "it leaves.",
            bool(inside),
            "; ".join(parts),
        )
    )
    return claims


def claim3_sweep(
    settings: ExperimentSettings, beta: float, progress: Progress | None = None
) -> list[SweepRow]:
    """Set 2 over the l3/l4 split × β multiples × {K_p1, K_p2}, β factor 0 meaning none."""
    report = progress or (lambda _: None)
    trajectory = paper.ellipse_trajectory(settings.duration, settings.timing)
    total_length = settings.dimensions.l3 + settings.dimensions.l4
    grid = [
        (l3, gain_name, gains, factor)
        for l3 in settings.sweep_l3
        for gain_name, gains in (("K_p1", paper.GAINS_KP1), ("K_p2", paper.GAINS_KP2))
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
        paper.ellipse_trajectory(settings.duration, settings.timing),
        rate_hz=settings.rate_hz,
        samples=settings.tune_samples,
        rounds=settings.tune_rounds,
        max_joint_speed=settings.tune_max_joint_speed,
        baselines={
            "K_p1": (paper.GAINS_KP1, paper.DAMPING_SQ, beta),
            "K_p2": (paper.GAINS_KP2, paper.DAMPING_SQ, beta),
        },
        criterion=criterion,
        seed=seed,
        progress=progress,
    )


def reproduce(
    out_dir: Path,
    settings: ExperimentSettings | None = None,
    progress: Progress | None = None,
    *,
    sweep: bool = True,
    tuning: bool = True,
) -> Reproduction:
    """Run both sets, check the claims, and write figures, ``metrics.json`` and ``report.md``.

    Files written to ``out_dir``: ``fig4_set1.png``, ``fig5_set2_kp1.png``,
    ``fig6_set2_kp2.png``, ``metrics.json``, ``report.md`` and one CSV time series per run
    under ``runs/``.

    Args:
        out_dir: Output folder, created if missing.
        settings: Default :class:`ExperimentSettings`.
        progress: Called with a line of text before each batch of runs.
        sweep: Also run the claim-3 sensitivity sweep.
        tuning: Also tune K_p, λ² and β on Set 2 (:func:`set2_tuning`); writes ``tune.png``
            and ``tune.csv``.
    """
    settings = settings or ExperimentSettings()
    report = progress or (lambda _: None)
    started = time.perf_counter()
    trajectory = paper.ellipse_trajectory(settings.duration, settings.timing)
    betas = paper_betas(settings)
    specs = paper_runs(settings, betas)
    report(f"Set 1 and Set 2: {len(specs)} runs, batched")
    batch = simulate_batch(
        [spec.controller() for spec in specs],
        trajectory,
        rate_hz=settings.rate_hz,
        record=True,
        labels=[spec.label for spec in specs],
    )
    runs = {spec.key: batch.run(index) for index, spec in enumerate(specs)}
    claims = check_claims(runs)
    rows = claim3_sweep(settings, betas["joint_limits"], progress) if sweep else []
    tuned = None
    floor: list[tuple[float, float]] = []
    if tuning:
        report(f"tuning Set 2: {settings.tune_samples * settings.tune_rounds} candidates")
        tuned = set2_tuning(settings, betas["joint_limits"])
        floor = theta1_floor(settings, runs["set2_kp2_with"], FLOOR_TIMES)
    wall_time = time.perf_counter() - started
    result = Reproduction(settings, betas, runs, claims, rows, tuned, floor, wall_time)
    write_outputs(result, out_dir)
    return result


def write_outputs(result: Reproduction, out_dir: Path) -> None:
    """Write the figures, ``metrics.json``, ``report.md`` and the per-run CSV files."""
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = result.runs
    plot_solver_comparison(
        runs["set1_pinv"],
        runs["set1_dls"],
        out_dir / "fig4_set1.png",
        "Fig. 4 — Set 1: pinv vs DLS, K_p1, manipulability in the null space",
    )
    for figure, name, label in (("fig5", "kp1", "K_p1"), ("fig6", "kp2", "K_p2")):
        plot_limit_comparison(
            runs[f"set2_{name}_without"],
            runs[f"set2_{name}_with"],
            out_dir / f"{figure}_set2_{name}.png",
            f"Fig. {figure[-1]} — Set 2: DLS, {label}, without vs with joint-limit avoidance",
        )
    if result.tuning is not None:
        plot_tuning(result.tuning, out_dir / "tune.png", "Set 2 tuning (pyclik tune)")
        result.tuning.write_csv(out_dir / "tune.csv")
    (out_dir / "runs").mkdir(exist_ok=True)
    for key, run in runs.items():
        run.write_csv(out_dir / "runs" / f"{key}.csv")
    settings = asdict(result.settings)
    payload = {
        "settings": settings,
        "betas": result.betas,
        "runs": {key: run.metrics().to_dict() for key, run in runs.items()},
        "claims": [asdict(claim) for claim in result.claims],
        "claim3_sweep": [_json_row(row) for row in result.sweep],
        "set2_tuning": _tuning_json(result.tuning, result.theta1_floor),
        "wall_time_s": result.wall_time,
    }
    (out_dir / "metrics.json").write_text(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    (out_dir / "report.md").write_text(render_report(result))


def _theta1_null_space_share(dimensions: HumanoidDimensions) -> float:
    """``N₁₁`` of the right arm at q = 0: how much self-motion can move θ1 there."""
    arm = right_arm(dimensions, theta1_limited=False)
    return float(null_space_projector(thin_svd(jacobian(arm, np.zeros(arm.dof))))[0, 0])


def _null_space_note(share: float) -> str:
    if abs(share) < 1e-9:
        return (
            f"At q0 = 0 the null-space projector's entry for θ1 is N₁₁ = {share:.1e}, zero to "
            "rounding: the self-motion cannot move θ1 at the start at all, whatever β."
        )
    return (
        f"At q0 = 0 the null-space projector's entry for θ1 is N₁₁ = {share:.3g}: the "
        "self-motion moves θ1 by that fraction of the gradient step."
    )


def _json_row(row: SweepRow | Candidate) -> dict[str, object]:
    """A sweep or tuning row for JSON: NaN (a diverged run) becomes null, as JSON has no NaN."""
    return {
        key: None if isinstance(value, float) and np.isnan(value) else value
        for key, value in asdict(row).items()
    }


def _tuning_json(
    tuning: TuneResult | None, floor: list[tuple[float, float]]
) -> dict[str, object] | None:
    if tuning is None:
        return None
    rows = [*tuning.baselines, *([tuning.best] if tuning.best else [])]
    return {
        "candidates": len(tuning.candidates),
        "feasible": sum(c.feasible for c in tuning.candidates),
        "max_joint_speed": tuning.max_joint_speed,
        "rows": [_json_row(row) for row in rows],
        "theta1_floor": [{"time_s": t, "theta1_min_rad": value} for t, value in floor],
    }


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
    trajectory = paper.ellipse_trajectory(settings.duration, settings.timing)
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
    batch = simulate_batch([walk_down] * len(times), holds, np.array(starts), record=True)
    return [(t, float(batch.run(i).joint_positions[-1, 0])) for i, t in enumerate(times)]


def tuning_section(
    tuning: TuneResult, kp2_run: SimulationResult, floor: list[tuple[float, float]]
) -> list[str]:
    """The report's lines on the Set 2 tuning, with the verdict against K_p2.

    Args:
        tuning: The search.
        kp2_run: Set 2 with K_p2 and avoidance, to say where θ1 leaves its range.
        floor: :func:`theta1_floor` along the path.
    """
    baselines = {c.label: c for c in tuning.baselines}
    kp2 = baselines["K_p2"]
    best = tuning.best
    feasible = [c for c in tuning.candidates if c.feasible]
    lines = [
        "## Set 2 tuned by `pyclik tune`",
        "",
        f"{len(tuning.candidates)} candidates (random search in log space, refined around the "
        f"best), minimising the {tuning.criterion.value} position error subject to no sample "
        f"with θ1 outside [0, 0.05] rad, no divergence and |θ̇| ≤ {tuning.max_joint_speed:g} "
        f"rad/s; {len(feasible)} were feasible. K_p is searched as one position and one "
        "orientation gain.",
        "",
        "| gains | K_p position [1/s] | K_p orientation [1/s] | λ² | β | pos. max [m] | "
        "pos. RMS [m] | samples outside | max ǀθ̇ǀ [rad/s] | feasible |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in [*tuning.baselines, *([best] if best else [])]:
        name = "tuned" if row is best else row.label
        orientation = ", ".join(f"{g:.3g}" for g in row.gains[3:])
        lines.append(
            f"| {name} | {row.gains[0]:.3g} | {orientation} | {row.damping_sq:.3g} | "
            f"{row.beta:.3g} | {row.position_error_max:.3e} | {row.position_error_rms:.3e} | "
            f"{row.limit_violation_samples} | {row.max_joint_speed:.3f} | "
            f"{'yes' if row.feasible else 'no'} |"
        )
    lines.append("")
    if best is not None and best.position_error_max < kp2.position_error_max:
        lines.append(
            f"The tuned gains beat K_p2's max error ({kp2.position_error_max:.3e} m) with θ1 "
            f"inside [0, 0.05] rad: {best.position_error_max:.3e} m."
        )
    else:
        fastest = max((c.gains[0] for c in feasible), default=float("nan"))
        shown = f"{best.position_error_max:.3e} m" if best else "none"
        theta = kp2_run.joint_positions[:, 0]
        outside = np.nonzero(kp2_run.limit_excess[:, 0] > LIMIT_TOLERANCE)[0]
        where = (
            f"between t = {kp2_run.time[outside[0]]:.2f} s and {kp2_run.time[outside[-1]]:.2f} s"
            if outside.size
            else "nowhere"
        )
        side = "upper" if theta.max() > paper.THETA1_LIMITS[1] else "lower"
        lines.append(
            f"No candidate beats K_p2's max error ({kp2.position_error_max:.3e} m, with "
            f"{kp2.limit_violation_samples} samples outside) while keeping θ1 inside: the best "
            f"feasible max error is {shown}. With K_p2, θ1 leaves through the {side} limit "
            f"{where} (θ1 up to {theta.max():.4f} rad). There the desired pose itself needs θ1 "
            "past the limit: the smallest θ1 that still gives the pose exactly, walking the "
            "self-motion down from that run to a local minimum, is "
            + ", ".join(f"{value:.4f} rad at t = {t:g} s" for t, value in floor)
            + ". So every candidate that keeps θ1 inside must miss the pose in mid-path; "
            f"the feasible ones do it by tracking loosely: none has a position gain above "
            f"{fastest:.3g} 1/s, against 2.56 1/s for K_p2. Keeping θ1 in range at K_p2's "
            "accuracy is a job for a hard joint-limit method, not for other gains."
        )
    lines += ["", "![Set 2 tuning](tune.png)", ""]
    return lines


def render_report(result: Reproduction) -> str:
    """The reproduction report in Markdown."""
    s = result.settings
    d = s.dimensions
    lines = [
        "# Reproduction of *Constraint-Aware CLIK of a Humanoid Upper Body*",
        "",
        f"Computed by pyclik in {result.wall_time:.1f} s. Right arm, ideal plant, q(0) = 0, "
        f"T = {s.duration:g} s, {s.rate_hz:g} Hz, {s.timing} time scaling, λ² = "
        f"{paper.DAMPING_SQ:g}, K_p1 and K_p2 of Table II. Link lengths l1 = {d.l1} m, "
        f"l2 = {d.l2} m, l3 = {d.l3} m, l4 = {d.l4} m.",
        "",
        "## Claims",
        "",
        "| # | claim | verdict | numbers |",
        "|---|---|---|---|",
    ]
    for claim in result.claims:
        verdict = "**holds**" if claim.holds else "**does not hold**"
        lines.append(f"| {claim.key} | {claim.statement} | {verdict} | {claim.evidence} |")
    lines += [
        "",
        "## How β was chosen",
        "",
        "The paper prints no β. One rule for both objectives, computed rather than tuned: "
        f"β·‖∇f(q0)‖ = {s.secondary_speed:g} rad/s at q0 = 0, about 40 % of the primary "
        "task's peak joint speed on this trajectory. That gives "
        f"β = {result.betas['manipulability']:.4g} for manipulability (maximised, +β∇w) and "
        f"β = {result.betas['joint_limits']:.4g} for joint-limit avoidance (minimised, −β∇W; "
        "eq. 11 prints +β, READING.md).",
        "",
        "## Runs",
        "",
        "Normalised errors as in Section V-A. The Euler error uses ZYX angles, which are "
        "gimbal-locked along this whole trajectory (R_i is a +90° turn about y), so it jumps "
        "by up to ~π for rotations a fraction of a milliradian apart; the geodesic angle "
        "‖log(R_dᵀR)‖ is the meaningful orientation error.",
        "",
        "| run | pos. max [m] | pos. RMS [m] | Euler max [rad] | geodesic max [rad] | "
        "geodesic RMS [rad] | min w | θ1 range [rad] | limit violations | max ǀθ̇ǀ [rad/s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, run in result.runs.items():
        m = run.metrics()
        theta = run.joint_positions[:, 0]
        lines.append(
            f"| {key} | {m.position_error_max:.3e} | {m.position_error_rms:.3e} | "
            f"{m.euler_error_max:.3f} | {m.angle_error_max:.3e} | {m.angle_error_rms:.3e} | "
            f"{m.manipulability_min:.4f} | {_span(theta)} | "
            f"{m.limit_violation_samples} | {m.max_joint_speed:.3f} |"
        )
    lines += [
        "",
        "`set1_pinv_euler_feedback` repeats `set1_pinv` with the paper's literal Euler-angle "
        "difference as orientation feedback instead of the log map.",
        "",
        "## Figures",
        "",
        "![Fig. 4](fig4_set1.png)",
        "",
        "![Fig. 5](fig5_set2_kp1.png)",
        "",
        "![Fig. 6](fig6_set2_kp2.png)",
        "",
    ]
    if result.sweep:
        lines += [
            "## Claim 3: sensitivity to β and to the l3/l4 split",
            "",
            "Gradient projection is a soft method: whether θ1 stays in range depends on β and "
            "on the unknown split of l3 + l4 = 0.386 m. This sweep is reported, not used to pick "
            "the numbers above. β × 0 is the run without avoidance.",
            "",
            _null_space_note(_theta1_null_space_share(s.dimensions)),
            "",
            "| l3 [m] | gains | β × | β | θ1 range [rad] | samples outside | pos. max [m] | "
            "max ǀθ̇ǀ [rad/s] |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for row in result.sweep:
            if row.diverged:
                lines.append(
                    f"| {row.l3} | {row.gains} | {row.beta_factor:g} | {row.beta:.3g} | "
                    "diverged | – | – | – |"
                )
                continue
            lines.append(
                f"| {row.l3} | {row.gains} | {row.beta_factor:g} | {row.beta:.3g} | "
                f"{_span(np.array([row.theta1_min, row.theta1_max]))} | {row.violation_samples} | "
                f"{row.position_error_max:.3e} | {row.max_joint_speed:.3f} |"
            )
        lines.append("")
    if result.tuning is not None:
        lines += tuning_section(result.tuning, result.runs["set2_kp2_with"], result.theta1_floor)
    lines += [
        "## Readings of the paper used here (READING.md)",
        "",
        "- l1 = 0.325 m, l2 = 0.244 m, l3 + l4 = 0.386 m from P_i; the l3/l4 split is a default.",
        "- Ellipse centre h = −0.405 m (printed +0.405), so that s = 0 gives P_i.",
        "- Rotation path R_i exp(s log(R_iᵀR_f)) of Section III (Table II prints the reverse); "
        "R_f projected onto SO(3).",
        "- Joint-limit cost minimised: θ̇₀ = −β∂W/∂θ (eq. 11 prints +β).",
        "- Orientation fed back through log(R_d Rᵀ), not Euler differences (gimbal lock).",
        "- T = 10 s, 100 Hz: not printed.",
        "",
        "A failed claim is a finding, not a bug to tune away: guaranteeing limits is a job for "
        "a hard-limit method, not for a bigger β.",
        "",
    ]
    return "\n".join(lines)
