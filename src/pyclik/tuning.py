"""Automatic tuning of K_p, λ² and β, where the paper tuned "by trial and error".

A random search in log space over a box, refined around the best candidate in later rounds,
each round one :func:`~pyclik.sim.batch.simulate_batch`. A candidate is *feasible* when its run
does not diverge, no joint passes a position limit and no joint is faster than a speed
bound; among the feasible ones the search minimises the max or RMS position error.

K_p is searched as two numbers, one for the three position rows and one for the three
orientation rows: the paper's per-axis orientation gains have no stated reason.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from enum import StrEnum
from pathlib import Path

import numpy as np

from pyclik._validation import as_choice, as_positive
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability, Objective
from pyclik.errors import InvalidInputError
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
        limit_violation_samples: Samples past a position limit (−1 if diverged).
        worst_limit_excess: Largest excess over a position limit [rad].
        max_joint_speed: Largest |θ̇| [rad/s].
        feasible: Finite, within the limits and the speed bound.
    """

    label: str
    gains: tuple[float, ...]
    damping_sq: float
    beta: float
    position_error_max: float
    position_error_rms: float
    limit_violation_samples: int
    worst_limit_excess: float
    max_joint_speed: float
    feasible: bool

    def score(self, criterion: Criterion) -> float:
        """The minimised error [m]; inf for an infeasible candidate."""
        if not self.feasible:
            return math.inf
        return self.position_error_max if criterion is Criterion.MAX else self.position_error_rms


@dataclass(frozen=True, eq=False)
class TuneResult:
    """All candidates of a search, best first among the feasible.

    Attributes:
        criterion: What was minimised.
        max_joint_speed: The speed bound [rad/s].
        candidates: Every searched candidate, in evaluation order.
        baselines: The baselines, evaluated alongside.
        best: The best feasible searched candidate, None if none was feasible.
    """

    criterion: Criterion
    max_joint_speed: float
    candidates: list[Candidate]
    baselines: list[Candidate]
    best: Candidate | None = field(default=None)

    def ranked(self) -> list[Candidate]:
        """Feasible candidates, best first."""
        feasible = [c for c in self.candidates if c.feasible]
        return sorted(feasible, key=lambda c: c.score(self.criterion))

    def write_csv(self, path: Path) -> None:
        """Every candidate and baseline, one row each."""
        rows = [asdict(c) for c in (*self.baselines, *self.candidates)]
        with path.open("w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            for row in rows:
                row["gains"] = " ".join(f"{g:.6g}" for g in row["gains"])
                writer.writerow(row)


def _with_gain(objective: Objective, beta: float) -> Objective:
    if isinstance(objective, Manipulability | JointLimitAvoidance):
        return replace(objective, gain=beta)
    raise InvalidInputError(
        f"tune: expected Manipulability or JointLimitAvoidance objectives, got {objective.name}"
    )


def factory_from(template: ClikController) -> ControllerFactory:
    """Candidates as ``template`` with K_p, λ² and every objective's β replaced."""

    def make(gains: FloatArray, damping_sq: float, beta: float) -> ClikController:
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

    return make


def _gains(position_gain: float, orientation_gain: float) -> FloatArray:
    return np.array([position_gain] * 3 + [orientation_gain] * 3)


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
                damping_sq=damping_sq,
                beta=beta,
                position_error_max=float(metrics.position_error_max[i]),
                position_error_rms=float(metrics.position_error_rms[i]),
                limit_violation_samples=violations,
                worst_limit_excess=float(metrics.worst_limit_excess[i]),
                max_joint_speed=speed,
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
) -> TuneResult:
    """Search K_p, λ² and β for ``trajectory``; see the module docstring.

    Args:
        make_controller: Builds the controller of a candidate.
        trajectory: The task.
        q0: Start configuration [rad], default zeros.
        plant: Default the ideal plant.
        rate_hz: Control rate [Hz].
        space: Default :class:`SearchSpace`.
        samples: Candidates per round.
        rounds: Rounds; each after the first samples a box around the best so far, 0.35
            times as wide as the last one.
        criterion: ``"max"`` or ``"rms"`` position error.
        max_joint_speed: Bound on every |θ̇| [rad/s].
        baselines: ``name -> (K_p, λ², β)`` evaluated alongside, e.g. the paper's gains.
        seed: Seed of the random search.
        chunk: Runs per batch (the progress granularity).
        progress: Called after each chunk.

    Raises:
        InvalidInputError: On a non-positive count or speed bound, or an unknown criterion.
    """
    criterion = Criterion(as_choice("criterion", criterion, tuple(Criterion)))
    for name, count in (("samples", samples), ("rounds", rounds), ("chunk", chunk)):
        if not isinstance(count, int) or count < 1:
            raise InvalidInputError(f"tune: expected {name} >= 1, got {count!r}")
    speed_bound = as_positive("max_joint_speed [rad/s]", max_joint_speed)
    space = space or SearchSpace()
    rng = np.random.default_rng(seed)
    baseline_parameters = list((baselines or {}).items())
    total = samples * rounds + len(baseline_parameters)
    done = 0

    def evaluate(parameters: list[tuple[FloatArray, float, float]]) -> BatchMetrics:
        nonlocal done
        parts = []
        for start in range(0, len(parameters), chunk):
            part = parameters[start : start + chunk]
            controllers = [make_controller(*p) for p in part]
            # The search tries gains too high for the rate on purpose: no warning for them.
            batch = simulate_batch(
                controllers, trajectory, q0, plants=plant, rate_hz=rate_hz, checks=False
            )
            parts.append(batch.metrics)
            done += len(part)
            if progress:
                progress(done, total)
        return BatchMetrics(
            *(
                np.concatenate([getattr(p, name) for p in parts])
                for name in BatchMetrics.__dataclass_fields__
            )
        )

    evaluated_baselines: list[Candidate] = []
    for name, baseline in baseline_parameters:
        evaluated_baselines += _candidates(name, [baseline], evaluate([baseline]), speed_bound)
    candidates: list[Candidate] = []
    best: Candidate | None = None
    for round_index in range(rounds):
        box = _box(space, best, 0.35**round_index)
        draws = np.exp(rng.uniform([b[0] for b in box], [b[1] for b in box], (samples, 4)))
        parameters = [(_gains(kp, ko), float(lam), float(beta)) for kp, ko, lam, beta in draws]
        candidates += _candidates("search", parameters, evaluate(parameters), speed_bound)
        feasible = [c for c in candidates if c.feasible]
        if feasible:
            best = min(feasible, key=lambda c: c.score(criterion))
    return TuneResult(criterion, speed_bound, candidates, evaluated_baselines, best)
