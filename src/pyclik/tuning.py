"""Automatic tuning of K_p, λ² and β, where the paper tuned "by trial and error".

A candidate is *feasible* when its run does not diverge, no joint passes a position limit
and no joint is faster than a speed bound; among the feasible ones the search minimises the
max or RMS position error, or, in a multi-objective study, finds the Pareto front of the
position error against the angle error or the joint speed.

Two searches, both evaluating candidates as batches of
:func:`~pyclik.sim.batch.simulate_batch`:

- without a :class:`StudyOptions`, a random search in log space over a box, refined around
  the best candidate in later rounds, which needs nothing beyond pyclik;
- with one, an Optuna study (the ``tune`` extra) through its ask-and-tell interface: a batch
  of trials is asked of TPE, CMA-ES or NSGA-II, run as one compiled batch and told back, with
  feasibility as Optuna constraints so the sampler learns where the feasible region lies. A
  study may live in a database (``sqlite:///tune.db``), told after every batch, so a crash
  loses at most the batch in flight and ``resume`` goes on from there.

K_p is searched as two numbers, one for the three position rows and one for the three
orientation rows: the paper's per-axis orientation gains have no stated reason.
"""

from __future__ import annotations

import contextlib
import csv
import importlib
import json
import math
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from pyclik._validation import as_choice, as_positive
from pyclik.cluster import Executor, LocalExecutor
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability, Objective
from pyclik.control.qp import MissingDependencyError
from pyclik.errors import InvalidInputError, StudyError
from pyclik.sim.batch import BatchMetrics, simulate_batch
from pyclik.sim.plants import Plant
from pyclik.trajectory.pose import PoseTrajectory
from pyclik.typing import FloatArray

ControllerFactory = Callable[[FloatArray, float, float], ClikController]
"""``(K_p [1/s] (6,), λ², β) -> controller``: how a candidate becomes a controller."""

Progress = Callable[[int, int], None]
"""Called with ``(runs done, runs in all)`` after each chunk of runs."""


class Criterion(StrEnum):
    """What the search minimises."""

    MAX = "max"
    """Max normalised position error [m]."""
    RMS = "rms"
    """RMS normalised position error [m]."""


class Goal(StrEnum):
    """An objective of a study, minimised: an error (max or RMS by the criterion) or a speed."""

    POSITION = "position"
    """Normalised position error [m]."""
    ANGLE = "angle"
    """Geodesic angle error [rad]."""
    JOINT_SPEED = "joint_speed"
    """Largest |θ̇| [rad/s]."""


class Sampler(StrEnum):
    """Optuna's sampler of a study."""

    TPE = "tpe"
    """Tree-structured Parzen estimator, multivariate; single or multi-objective. A third of
    the trials at random first (:data:`TPE_STARTUP_SHARE`), then batches of at most
    :data:`TPE_BATCH`."""
    CMAES = "cmaes"
    """CMA-ES, one generation per batch; single objective only."""
    NSGA2 = "nsga2"
    """NSGA-II, one generation per batch; meant for multi-objective studies."""


OPTUNA_EXTRA = "pip install 'pyclik[tune]'"
"""What brings Optuna and CMA-ES, named by the error when they are missing."""

INFEASIBLE_VALUE = 1e3
"""Added to an infeasible trial's told values, so CMA-ES (which takes no constraints) ranks
it behind every feasible one; the constrained samplers rank infeasible trials by their
constraints and never read it."""

TPE_STARTUP_SHARE = 1 / 3
"""Share of a study's trials TPE draws at random before it models, as many as the random
search's first round: a narrow feasible basin (a high K_p held under the speed bound by a
large λ² only) is then likely to be seen at all before the model settles on a wide basin
found first, which Optuna's 10 random trials seldom allow."""

TPE_BATCH = 20
"""Most trials TPE is asked before it is told, once past its random startup. Each trial asked
and not yet told counts as a bad one where it was drawn (Optuna's constant liar), so a batch
much larger than TPE's set of good trials (at most 25) buries the best region under pending
trials and pushes the rest of the batch away from it; batches of 20 refit the model every 20
trials and refine the best region, still 20 runs to a compiled batch."""

TPE_EI_CANDIDATES = 100
"""Candidates TPE draws from its model of the good trials at each ask, keeping the likeliest
to be good: more than Optuna's 24, for an ask costs far less than the run it picks, and the
finer choice brings the next trials closer to the best, also when the best lies on a bound of
the box (a K_p at its highest)."""

CONSTRAINTS = ("diverged", "limit_violation_samples", "joint_speed_excess")
"""Names of a trial's Optuna constraints, each > 0 when broken: 1 for a divergence, the
samples past a position limit, and the excess of the largest |θ̇| over its bound [rad/s]."""


@dataclass(frozen=True)
class SearchSpace:
    """Bounds of the search, each sampled log-uniformly.

    Attributes:
        position_gain: K_p of the position rows [1/s].
        orientation_gain: K_p of the orientation rows [1/s].
        damping_sq: λ² of DLS.
        beta: β of the secondary objective.
    """

    position_gain: tuple[float, float] = (0.1, 80.0)
    orientation_gain: tuple[float, float] = (0.01, 80.0)
    damping_sq: tuple[float, float] = (1e-5, 1e-1)
    beta: tuple[float, float] = (1e-3, 1e2)

    def __post_init__(self) -> None:
        for name, (low, high) in self.bounds().items():
            as_positive(f"SearchSpace.{name} lower bound", low)
            if not high >= low:
                raise InvalidInputError(
                    f"SearchSpace.{name}: expected upper >= lower, got ({low}, {high})"
                )

    def bounds(self) -> dict[str, tuple[float, float]]:
        """The bounds by parameter name, in the order of a candidate's parameters."""
        return {
            "position_gain": self.position_gain,
            "orientation_gain": self.orientation_gain,
            "damping_sq": self.damping_sq,
            "beta": self.beta,
        }


@dataclass(frozen=True)
class Candidate:
    """One evaluated parameter set.

    Attributes:
        label: ``"search"`` or the name of a baseline (e.g. ``"K_p2"``).
        gains: K_p [1/s], 6 values, position first.
        damping_sq: λ².
        beta: β of the secondary objective.
        position_error_max: Max normalised position error [m] (NaN if diverged).
        position_error_rms: RMS normalised position error [m] (NaN if diverged).
        angle_error_max: Max geodesic angle error [rad] (NaN if diverged).
        angle_error_rms: RMS geodesic angle error [rad] (NaN if diverged).
        limit_violation_samples: Samples past a position limit (−1 if diverged).
        worst_limit_excess: Largest excess over a position limit [rad].
        max_joint_speed: Largest |θ̇| [rad/s].
        diverged: The run diverged (:mod:`pyclik.sim.verdict`).
        feasible: Not diverged, within the limits and the speed bound.
        trial: Number of the study's trial, −1 outside a study.
    """

    label: str
    gains: tuple[float, ...]
    damping_sq: float
    beta: float
    position_error_max: float
    position_error_rms: float
    angle_error_max: float
    angle_error_rms: float
    limit_violation_samples: int
    worst_limit_excess: float
    max_joint_speed: float
    diverged: bool
    feasible: bool
    trial: int = -1

    def score(self, criterion: Criterion) -> float:
        """The minimised error [m]; inf for an infeasible candidate."""
        if not self.feasible:
            return math.inf
        return self.objective(Goal.POSITION, criterion)

    def objective(self, goal: Goal, criterion: Criterion) -> float:
        """The value of ``goal``: its error by ``criterion`` [m or rad], or the speed [rad/s]."""
        if goal is Goal.JOINT_SPEED:
            return self.max_joint_speed
        if goal is Goal.ANGLE:
            return self.angle_error_max if criterion is Criterion.MAX else self.angle_error_rms
        return self.position_error_max if criterion is Criterion.MAX else self.position_error_rms

    def constraints(self, max_joint_speed: float) -> tuple[float, float, float]:
        """The :data:`CONSTRAINTS`: all ≤ 0 exactly when the candidate is feasible.

        A diverged run breaks the first; its counts and speed, meaningless, are read as 1.
        """
        if self.diverged:
            return (1.0, 1.0, 1.0)
        return (
            0.0,
            float(self.limit_violation_samples),
            self.max_joint_speed - max_joint_speed,
        )


@dataclass(frozen=True, eq=False)
class TuneResult:
    """All candidates of a search, best first among the feasible.

    Attributes:
        criterion: What was minimised.
        max_joint_speed: The speed bound [rad/s].
        candidates: Every searched candidate, in evaluation order.
        baselines: The baselines, evaluated alongside.
        best: The feasible searched candidate of least :meth:`Candidate.score`, None if none
            was feasible.
        goals: The objectives: position alone, or those of a multi-objective study.
    """

    criterion: Criterion
    max_joint_speed: float
    candidates: list[Candidate]
    baselines: list[Candidate]
    best: Candidate | None = field(default=None)
    goals: tuple[Goal, ...] = (Goal.POSITION,)

    def ranked(self) -> list[Candidate]:
        """Feasible candidates, best first."""
        feasible = [c for c in self.candidates if c.feasible]
        return sorted(feasible, key=lambda c: c.score(self.criterion))

    def pareto(self) -> list[Candidate]:
        """The feasible candidates no other feasible one beats in every goal, by the first goal.

        A candidate is beaten when another is at least as good in every goal and better in
        one; with one goal, the front is the best candidate (and its ties).
        """
        feasible = [c for c in self.candidates if c.feasible]
        if not feasible:
            return []
        values = np.array([[c.objective(g, self.criterion) for g in self.goals] for c in feasible])
        front = []
        for i, row in enumerate(values):
            beaten = np.all(values <= row, axis=1) & np.any(values < row, axis=1)
            if not beaten.any():
                front.append(i)
        return sorted(
            (feasible[i] for i in front),
            key=lambda c: tuple(c.objective(g, self.criterion) for g in self.goals),
        )

    def write_csv(self, path: Path) -> None:
        """Every candidate and baseline, one row each."""
        _write_rows(path, [*self.baselines, *self.candidates])

    def write_pareto_csv(self, path: Path) -> None:
        """The :meth:`pareto` front, one row per candidate, best in the first goal first."""
        _write_rows(path, self.pareto())


def _write_rows(path: Path, candidates: Sequence[Candidate]) -> None:
    fields = list(Candidate.__dataclass_fields__)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        for candidate in candidates:
            row = asdict(candidate)
            row["gains"] = " ".join(f"{g:.6g}" for g in row["gains"])
            writer.writerow(row)


def _with_gain(objective: Objective, beta: float) -> Objective:
    if isinstance(objective, Manipulability | JointLimitAvoidance):
        return replace(objective, gain=beta)
    raise InvalidInputError(
        f"tune: expected Manipulability or JointLimitAvoidance objectives, got {objective.name}"
    )


@dataclass(frozen=True, eq=False)
class TemplateFactory:
    """Candidates as ``template`` with K_p, λ² and every objective's β replaced.

    A class rather than a closure so that it pickles: a batch and its factory can be sent to
    another process.

    Attributes:
        template: The controller whose other settings every candidate keeps.
    """

    template: ClikController

    def __call__(self, gains: FloatArray, damping_sq: float, beta: float) -> ClikController:
        """The candidate's controller."""
        template = self.template
        return ClikController(
            template.chain,
            solver=template.solver,
            gains=gains,
            damping_sq=damping_sq,
            objectives=[_with_gain(objective, beta) for objective in template.objectives],
            orientation_feedback=template.orientation_feedback,
            priorities=template.priorities,
            task_weights=template.task_weights,
            acceleration_limit=template.acceleration_limit,
            damping_threshold=template.damping_threshold,
            curvature_compensation=template.curvature_compensation,
        )


def factory_from(template: ClikController) -> ControllerFactory:
    """Candidates as ``template`` with K_p, λ² and every objective's β replaced (picklable)."""
    return TemplateFactory(template)


def _gains(position_gain: float, orientation_gain: float) -> FloatArray:
    return np.array([position_gain] * 3 + [orientation_gain] * 3)


def evaluate_batch(
    make_controller: ControllerFactory,
    trajectory: PoseTrajectory,
    q0: FloatArray | None,
    plant: Plant | None,
    rate_hz: float,
    parameters: Sequence[tuple[FloatArray, float, float]],
    max_joint_speed: float,
    label: str = "search",
) -> list[Candidate]:
    """Run ``parameters`` (each ``(K_p [1/s] (6,), λ², β)``) as one compiled batch.

    A top-level function of picklable inputs (with a picklable factory such as
    :func:`factory_from`'s), so a batch can run in another process; the same inputs give the
    same candidates.

    Args:
        make_controller: Builds the controller of a candidate.
        trajectory: The task.
        q0: Start configuration [rad], None for zeros.
        plant: None for the ideal plant.
        rate_hz: Control rate [Hz].
        parameters: The candidates' K_p, λ² and β.
        max_joint_speed: Bound on every |θ̇| of a feasible candidate [rad/s].
        label: Every candidate's label.
    """
    controllers = [make_controller(*p) for p in parameters]
    # The search tries gains too high for the rate on purpose: no warning for them.
    metrics = simulate_batch(
        controllers, trajectory, q0, plants=plant, rate_hz=rate_hz, checks=False
    ).metrics
    return _candidates(label, parameters, metrics, max_joint_speed)


def _candidates(
    label: str,
    parameters: Sequence[tuple[FloatArray, float, float]],
    metrics: BatchMetrics,
    max_joint_speed: float,
) -> list[Candidate]:
    result = []
    for i, (gains, damping_sq, beta) in enumerate(parameters):
        diverged = bool(metrics.diverged_at[i] >= 0)
        violations = int(metrics.limit_violation_samples[i])
        speed = float(metrics.max_joint_speed[i])
        result.append(
            Candidate(
                label=label,
                gains=tuple(float(g) for g in gains),
                damping_sq=float(damping_sq),
                beta=float(beta),
                position_error_max=float(metrics.position_error_max[i]),
                position_error_rms=float(metrics.position_error_rms[i]),
                angle_error_max=float(metrics.angle_error_max[i]),
                angle_error_rms=float(metrics.angle_error_rms[i]),
                limit_violation_samples=violations,
                worst_limit_excess=float(metrics.worst_limit_excess[i]),
                max_joint_speed=speed,
                diverged=diverged,
                feasible=not diverged and violations == 0 and speed <= max_joint_speed,
            )
        )
    return result


def _box(space: SearchSpace, centre: Candidate | None, shrink: float) -> list[tuple[float, float]]:
    """Log-space bounds: the whole space, or a box ``shrink`` times as wide around ``centre``."""
    full = [(math.log(low), math.log(high)) for low, high in space.bounds().values()]
    if centre is None:
        return full
    values = (centre.gains[0], centre.gains[3], centre.damping_sq, centre.beta)
    box = []
    for (low, high), value in zip(full, values, strict=True):
        half = 0.5 * (high - low) * shrink
        middle = math.log(value)
        box.append((max(low, middle - half), min(high, middle + half)))
    return box


@dataclass(frozen=True)
class StudyOptions:
    """How :func:`tune` runs an Optuna study (needs ``pip install 'pyclik[tune]'``).

    Attributes:
        sampler: TPE, CMA-ES or NSGA-II.
        trials: Trials the study reaches, those of a resumed run included; TPE draws the
            first third of them at random.
        batch: Trials asked, run as one compiled batch and told back at a time; a crash
            loses at most one batch. CMA-ES and NSGA-II make it their population size; TPE
            asks its random startup in batches of this many and then at most
            :data:`TPE_BATCH`, to learn from its trials more often.
        goals: The objectives; two or three make a multi-objective study.
        storage: Database URL (``sqlite:///tune.db``), None for a study in memory.
        name: The study's name in ``storage``.
        resume: Go on with the stored study ``name`` instead of starting it.
        task: What is tuned (e.g. ``"Set 2"``): stored, and compared on ``resume``.
    """

    sampler: Sampler | str = Sampler.TPE
    trials: int = 3000
    batch: int = 100
    goals: tuple[Goal | str, ...] = (Goal.POSITION,)
    storage: str | None = None
    name: str | None = None
    resume: bool = False
    task: str = ""


def tune(
    make_controller: ControllerFactory,
    trajectory: PoseTrajectory,
    q0: FloatArray | None = None,
    *,
    plant: Plant | None = None,
    rate_hz: float = 100.0,
    space: SearchSpace | None = None,
    samples: int = 2000,
    rounds: int = 3,
    criterion: str = Criterion.MAX,
    max_joint_speed: float = 1.0,
    baselines: dict[str, tuple[FloatArray, float, float]] | None = None,
    seed: int = 0,
    chunk: int = 500,
    progress: Progress | None = None,
    study: StudyOptions | None = None,
    executor: Executor | None = None,
) -> TuneResult:
    """Search K_p, λ² and β for ``trajectory``; see the module docstring.

    Args:
        make_controller: Builds the controller of a candidate (picklable from
            :func:`factory_from`).
        trajectory: The task.
        q0: Start configuration [rad], default zeros.
        plant: Default the ideal plant.
        rate_hz: Control rate [Hz].
        space: Default :class:`SearchSpace`.
        samples: Candidates per round of the random search.
        rounds: Rounds of the random search; each after the first samples a box around the
            best so far, 0.35 times as wide as the last one.
        criterion: ``"max"`` or ``"rms"`` error.
        max_joint_speed: Bound on every |θ̇| [rad/s].
        baselines: ``name -> (K_p, λ², β)`` evaluated alongside, e.g. the paper's gains.
        seed: Seed of the search: the same seed gives the same candidates.
        chunk: Runs per compiled batch (:func:`evaluate_batch`): a round of the random
            search, or a study's batch of trials, is cut into chunks of this many runs,
            the unit of progress and of the work ``executor`` spreads.
        progress: Called after each chunk.
        study: Run an Optuna study instead of the random search (``samples`` and
            ``rounds`` then do not apply).
        executor: Where the chunks run (:mod:`pyclik.cluster`, e.g. over Ray); default
            this process. The candidates are the same wherever they run.

    Raises:
        InvalidInputError: On a non-positive count or speed bound, an unknown criterion,
            goal or sampler, or CMA-ES with several goals.
        MissingDependencyError: ``study`` without Optuna installed.
        StudyError: The storage does not open or is locked, ``resume`` of a study it does
            not hold, a new study of a name it holds, or a stored study of another search
            space, goals, criterion, speed bound or task.
    """
    criterion = Criterion(as_choice("criterion", criterion, tuple(Criterion)))
    for name, count in (("samples", samples), ("rounds", rounds), ("chunk", chunk)):
        _check_count(name, count)
    speed_bound = as_positive("max_joint_speed [rad/s]", max_joint_speed)
    space = space or SearchSpace()
    baseline_parameters = list((baselines or {}).items())

    runner = executor or LocalExecutor()

    def evaluate(
        parameters: Sequence[tuple[FloatArray, float, float]],
        on_chunk: Callable[[int, int], None] | None = None,
    ) -> list[Candidate]:
        inputs = (make_controller, trajectory, q0, plant, rate_hz)
        chunks = [
            (*inputs, parameters[start : start + chunk], speed_bound)
            for start in range(0, len(parameters), chunk)
        ]
        parts = runner.map(evaluate_batch, chunks, progress=on_chunk)
        return [candidate for part in parts for candidate in part]

    if study is not None:
        return _run_study(study, evaluate, space, criterion, speed_bound, baselines, seed, progress)
    total = samples * rounds + len(baseline_parameters)
    done = 0

    def evaluate_chunks(parameters: list[tuple[FloatArray, float, float]]) -> list[Candidate]:
        nonlocal done
        before = done

        def on_chunk(finished: int, chunks: int) -> None:
            if progress:
                progress(before + min(finished * chunk, len(parameters)), total)

        result = evaluate(parameters, on_chunk)
        done = before + len(parameters)
        return result

    evaluated_baselines = [
        replace(candidate, label=name)
        for name, baseline in baseline_parameters
        for candidate in evaluate_chunks([baseline])
    ]
    rng = np.random.default_rng(seed)
    candidates: list[Candidate] = []
    best: Candidate | None = None
    for round_index in range(rounds):
        box = _box(space, best, 0.35**round_index)
        draws = np.exp(rng.uniform([b[0] for b in box], [b[1] for b in box], (samples, 4)))
        parameters = [(_gains(kp, ko), float(lam), float(beta)) for kp, ko, lam, beta in draws]
        candidates += evaluate_chunks(parameters)
        feasible = [c for c in candidates if c.feasible]
        if feasible:
            best = min(feasible, key=lambda c: c.score(criterion))
    return TuneResult(criterion, speed_bound, candidates, evaluated_baselines, best)


def _check_count(name: str, count: object) -> None:
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise InvalidInputError(f"tune: expected {name} >= 1, got {count!r}")


def optuna_available() -> bool:
    """Whether Optuna and cmaes, and so :class:`StudyOptions`, are installed (``tune`` extra)."""
    try:
        _optuna()
    except MissingDependencyError:
        return False
    return True


def _optuna() -> ModuleType:
    try:
        optuna = importlib.import_module("optuna")
        importlib.import_module("cmaes")
    except ImportError as exc:
        raise MissingDependencyError(
            f"Optuna's samplers and studies need optuna and cmaes, which are not installed "
            f"({exc}): {OPTUNA_EXTRA}"
        ) from exc
    return optuna


@contextlib.contextmanager
def _quiet(optuna: ModuleType) -> Iterator[None]:
    """Optuna without its line per trial and its experimental-feature warnings."""
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            # CMA-ES learns feasibility from INFEASIBLE_VALUE; the constraints are kept for
            # the table, the dashboard and a later study of another sampler.
            warnings.filterwarnings("ignore", "Constraints have been set, but CmaEsSampler")
            yield
    finally:
        optuna.logging.set_verbosity(verbosity)


def _tpe_startup(trials: int) -> int:
    """Trials TPE draws at random before it models: :data:`TPE_STARTUP_SHARE` of ``trials``."""
    return math.ceil(TPE_STARTUP_SHARE * trials)


def _sampler(optuna: ModuleType, kind: Sampler, seed: int, batch: int, trials: int) -> Any:
    samplers = optuna.samplers
    if kind is Sampler.CMAES:
        return samplers.CmaEsSampler(seed=seed, popsize=batch, warn_independent_sampling=False)
    if kind is Sampler.NSGA2:
        return samplers.NSGAIISampler(seed=seed, population_size=batch)
    return samplers.TPESampler(
        seed=seed,
        multivariate=True,
        n_startup_trials=_tpe_startup(trials),
        n_ei_candidates=TPE_EI_CANDIDATES,
    )


def _batch_size(kind: Sampler, options: StudyOptions, done: int) -> int:
    """Trials of the next batch, ``done`` told so far.

    CMA-ES and NSGA-II take whole generations of ``batch``. TPE's random startup is asked in
    batches of ``batch`` too, the last cut where the startup ends so that no trial after it
    is drawn at random; then at most :data:`TPE_BATCH` a batch.
    """
    left = options.trials - done
    if kind is not Sampler.TPE:
        return min(options.batch, left)
    startup = _tpe_startup(options.trials)
    if done < startup:
        return min(options.batch, startup - done, left)
    return min(options.batch, TPE_BATCH, left)


def _study_attrs(
    options: StudyOptions, space: SearchSpace, criterion: Criterion, speed_bound: float
) -> dict[str, Any]:
    """What defines a study, in the JSON its storage keeps: compared on resume."""
    return {
        "space": {name: list(bounds) for name, bounds in space.bounds().items()},
        "goals": [str(goal) for goal in options.goals],
        "criterion": str(criterion),
        "max_joint_speed": speed_bound,
        "task": options.task,
    }


def _open_storage(optuna: ModuleType, url: str) -> Any:
    try:
        return optuna.storages.RDBStorage(url)
    except Exception as exc:  # SQLAlchemy's, a driver's or Optuna's: each names the cause
        raise StudyError(f"storage {url}: cannot open it: {_first_line(exc)}") from exc


def _first_line(exc: BaseException) -> str:
    text = str(getattr(exc, "orig", None) or exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


@contextlib.contextmanager
def _storage_errors(url: str | None) -> Iterator[None]:
    """A database error (locked, gone, read-only) as a :class:`StudyError` naming the URL."""
    from sqlalchemy.exc import SQLAlchemyError

    try:
        yield
    except SQLAlchemyError as exc:
        raise StudyError(f"storage {url}: {_first_line(exc)}") from exc


def _run_study(
    options: StudyOptions,
    evaluate: Callable[[Sequence[tuple[FloatArray, float, float]]], list[Candidate]],
    space: SearchSpace,
    criterion: Criterion,
    speed_bound: float,
    baselines: dict[str, tuple[FloatArray, float, float]] | None,
    seed: int,
    progress: Progress | None,
) -> TuneResult:
    sampler = Sampler(as_choice("sampler", str(options.sampler), tuple(Sampler)))
    goals = tuple(Goal(as_choice("goal", str(g), tuple(Goal))) for g in options.goals)
    if not goals or len(set(goals)) != len(goals):
        raise InvalidInputError(f"tune: expected distinct goals, got {list(options.goals)}")
    if sampler is Sampler.CMAES and len(goals) > 1:
        raise InvalidInputError(
            f"tune: CMA-ES is single-objective, got goals {[str(g) for g in goals]}: "
            "use tpe or nsga2"
        )
    _check_count("trials", options.trials)
    _check_count("batch", options.batch)
    if options.storage is not None and not options.name:
        raise InvalidInputError(f"tune: storage {options.storage} needs a study name")
    if options.resume and options.storage is None:
        raise InvalidInputError("tune: resume needs the storage of the study")
    if sampler is Sampler.NSGA2 and options.batch < 2:
        raise InvalidInputError(f"tune: NSGA-II needs batch >= 2, got {options.batch}")
    options = replace(options, goals=goals)
    optuna = _optuna()
    with _quiet(optuna), _storage_errors(options.storage):
        attrs = _study_attrs(options, space, criterion, speed_bound)
        # The samplers work on a study in memory, fast to ask of; a database gets each
        # batch's finished trials, so it never holds a trial half done.
        study = optuna.create_study(directions=["minimize"] * len(goals))
        if options.storage is None:
            kept = study
            for key, value in attrs.items():
                study.set_user_attr(key, value)
        else:
            kept = _open_study(optuna, options.storage, options, attrs)
            complete = optuna.trial.TrialState.COMPLETE
            study.add_trials(kept.get_trials(deepcopy=False, states=(complete,)))
        if not options.resume:
            evaluated = [
                replace(candidate, label=name)
                for name, baseline in (baselines or {}).items()
                for candidate in evaluate([baseline])
            ]
            kept.set_user_attr("baselines", [_stored(c) for c in evaluated])
        distributions = {
            name: optuna.distributions.FloatDistribution(low, high, log=True)
            for name, (low, high) in space.bounds().items()
        }
        done = len(study.trials)
        while done < options.trials:
            count = _batch_size(sampler, options, done)
            # Seeded by the trials told so far: a resumed study draws what an unbroken one
            # would have, the batch lost in flight never having reached the database.
            study.sampler = _sampler(optuna, sampler, seed + done, options.batch, options.trials)
            trials = [study.ask(distributions) for _ in range(count)]
            candidates = evaluate([_trial_parameters(t.params) for t in trials])
            for trial, candidate in zip(trials, candidates, strict=True):
                constraints = candidate.constraints(speed_bound)
                trial.set_user_attr("candidate", _stored(candidate))
                for name, value in zip(CONSTRAINTS, constraints, strict=True):
                    trial.set_constraint(name, value)
                if candidate.feasible:
                    values = [candidate.objective(goal, criterion) for goal in goals]
                else:
                    broken = sum(max(value, 0.0) for value in constraints)
                    values = [INFEASIBLE_VALUE + broken] * len(goals)
                study.tell(trial, values)
            if kept is not study:
                kept.add_trials(study.get_trials(deepcopy=False)[-count:])
            done += count
            if progress:
                progress(done, options.trials)
        return _result(optuna, kept)


def _trial_parameters(params: dict[str, float]) -> tuple[FloatArray, float, float]:
    return (
        _gains(params["position_gain"], params["orientation_gain"]),
        params["damping_sq"],
        params["beta"],
    )


def _stored(candidate: Candidate) -> dict[str, Any]:
    """A candidate as the JSON of a trial's user attribute (NaN and inf as text)."""
    row = asdict(candidate)
    for key, value in row.items():
        if isinstance(value, float) and not math.isfinite(value):
            row[key] = str(value)
    return row


def _restored(row: dict[str, Any], trial: int = -1) -> Candidate:
    """The candidate :func:`_stored` wrote, numbered ``trial`` (a baseline keeps its −1)."""
    values: dict[str, Any] = {
        key: float(value) if isinstance(value, str) and key != "label" else value
        for key, value in row.items()
    }
    values["gains"] = tuple(row["gains"])
    values["trial"] = trial if trial >= 0 else row.get("trial", -1)
    return Candidate(**values)


def _open_study(optuna: ModuleType, url: str, options: StudyOptions, attrs: dict[str, Any]) -> Any:
    """The study ``options.name`` of the database ``url``, created, or loaded and compared."""
    storage = _open_storage(optuna, url)
    names = optuna.get_all_study_names(storage)
    if options.resume and options.name not in names:
        raise StudyError(
            f"storage {options.storage}: no study {options.name!r} to resume "
            f"(it holds {', '.join(names) or 'none'})"
        )
    if not options.resume and options.name in names:
        raise StudyError(
            f"storage {options.storage}: study {options.name!r} exists: resume it "
            "(--resume) or name another (--study)"
        )
    study = optuna.create_study(
        storage=storage,
        study_name=options.name,
        directions=["minimize"] * len(options.goals),
        load_if_exists=options.resume,
    )
    if options.resume:
        stored = {key: study.user_attrs.get(key) for key in attrs}
        for key, value in attrs.items():
            if json.dumps(stored[key]) != json.dumps(value):
                raise StudyError(
                    f"study {options.name!r} in {options.storage} was run with {key} "
                    f"{stored[key]}, not {value}: name a new study (--study)"
                )
    else:
        for key, value in attrs.items():
            study.set_user_attr(key, value)
    return study


def _result(optuna: ModuleType, study: Any) -> TuneResult:
    attrs = study.user_attrs
    criterion = Criterion(attrs["criterion"])
    trials = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    candidates = [_restored(t.user_attrs["candidate"], t.number) for t in trials]
    feasible = [c for c in candidates if c.feasible]
    best = min(feasible, key=lambda c: c.score(criterion)) if feasible else None
    return TuneResult(
        criterion,
        float(attrs["max_joint_speed"]),
        candidates,
        [_restored(row) for row in attrs.get("baselines", [])],
        best,
        tuple(Goal(goal) for goal in attrs["goals"]),
    )


@dataclass(frozen=True, eq=False)
class StoredStudy:
    """A study read back from its storage by :func:`load_study`.

    Attributes:
        result: Its complete trials as candidates, with the baselines.
        task: What was tuned.
        trials: Trials in every state (complete, failed, running) [count].
    """

    result: TuneResult
    task: str
    trials: int


def load_study(storage: str, name: str) -> StoredStudy:
    """Read the study ``name`` of ``storage`` (a database URL) without running anything.

    Raises:
        MissingDependencyError: Optuna is not installed.
        StudyError: The storage does not open, holds no study ``name``, or ``name`` was not
            written by :func:`tune`.
    """
    optuna = _optuna()
    with _quiet(optuna), _storage_errors(storage):
        opened = _open_storage(optuna, storage)
        names = optuna.get_all_study_names(opened)
        if name not in names:
            raise StudyError(
                f"storage {storage}: no study {name!r} (it holds {', '.join(names) or 'none'})"
            )
        study = optuna.load_study(study_name=name, storage=opened)
        if "criterion" not in study.user_attrs:
            raise StudyError(f"storage {storage}: study {name!r} was not written by pyclik tune")
        return StoredStudy(_result(optuna, study), str(study.user_attrs["task"]), len(study.trials))
