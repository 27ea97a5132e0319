"""The verdict on a closed-loop run: tracked, limited, held, degraded, diverged or stalled.

A run that ends without an exception is not necessarily a success: gains too high for the
rate make θ̇ grow without bound long before it overflows, and at a singularity the
pseudoinverse and DLS can hold the arm still while the target moves away. Under hard
limits a run may also do exactly what it should and still not track everything: when the
limits leave no way to meet every task, SNS keeps the limits and the higher priority
levels and lets the lower ones give way. :func:`judge` decides from a few numbers of the
run (:class:`Evidence`), by these rules, in this order:

1. **diverged** if θ̇ became non-finite; or some joint's |θ̇| exceeded its divergence
   speed (:data:`SPEED_LIMIT_FACTOR` × its velocity limit, or :data:`SPEED_BOUND` for a
   joint without one); or the position distance grew: its max over the last tenth of the
   samples exceeds :data:`ERROR_GROWTH` × max(its max over the first tenth,
   :data:`TRACKED_DISTANCE`).
2. **stalled** (at a singularity) if the position distance or the angle error missed its
   tolerance (rule 5) and, at the sample of the largest position distance, the Jacobian's
   σ_min is below :data:`SINGULAR_SIGMA` (the arm has all but lost a direction of motion).
3. **degraded** if a joint went past a position limit or above its velocity limit; or an
   error missed its tolerance (rule 5) that no lower priority level's giving way to the
   limits accounts for: a soft solver's, the highest level's, or a level's that the
   limits never scaled.
4. **limited** if SNS scaled a priority level below 1 at some sample (it gave way to the
   limits, :attr:`Evidence.task_scales`), every error that missed its tolerance belongs to
   such a level below the highest, and no limit was crossed: the highest level met its
   tolerance and every limit held. The verdict names each level that gave way with its
   smallest scale (:attr:`RunVerdict.gave_way`). A ``position`` level's error is the
   position distance, an ``orientation`` level's the angle error, a ``pose`` level's both.
5. **tracked** if the position distance ``‖p_d − p‖`` stayed within
   :data:`TRACKED_DISTANCE` and the geodesic angle error within :data:`TRACKED_ANGLE`,
   no task was scaled and no limit violated.

A run of a stack of tasks on a tree (:meth:`pyclik.sim.stack_run.StackSummary.verdict`)
may also be **held** by a limit of rows ``G v ≤ h``: a task's error grew, or missed its
tolerance, where some limit's rows bound (two links at their collision margin), which is
that limit doing its job rather than divergence; the verdict names the limit.

``pyclik simulate`` exits 0 for tracked, limited and held runs and 1 for the others (unless
``--keep-going``). The distance is ``‖p_d − p‖``, √3 times the paper's normalised error
``‖p_d − p‖/√3``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from pyclik.typing import FloatArray

TRACKED_DISTANCE = 0.01
"""Largest position distance ‖p_d − p‖ [m] of a tracked run."""

TRACKED_ANGLE = 0.05
"""Largest geodesic angle error [rad] of a tracked run."""

SPEED_BOUND = 100.0
"""|θ̇| [rad/s] beyond which a joint without a velocity limit is diverging (no actuator of
a robot arm turns 16 times a second)."""

SPEED_LIMIT_FACTOR = 10.0
"""A joint whose |θ̇| exceeds this multiple of its velocity limit is diverging."""

ERROR_GROWTH = 10.0
"""Growth of the position distance from the first to the last tenth of a run that counts
as divergence (against at least :data:`TRACKED_DISTANCE`)."""

SINGULAR_SIGMA = 1e-3
"""σ_min of J [m/rad] below which a configuration counts as singular. An absolute bound,
for arms of 0.1–2 m: the paper's arm keeps σ_min ≥ 0.09 on its ellipse and has
σ_min ≈ 1e-17 stretched out (θ4 = π/2)."""


class Verdict(StrEnum):
    """What a run did."""

    TRACKED = "tracked"
    LIMITED = "limited"
    HELD = "held"
    DEGRADED = "degraded"
    DIVERGED = "diverged"
    STALLED = "stalled"


PASSING = frozenset({Verdict.TRACKED, Verdict.LIMITED, Verdict.HELD})
"""The verdicts of a run that did what its controller should: ``pyclik simulate`` exits 0."""


@dataclass(frozen=True)
class Evidence:
    """The numbers of a run that :func:`judge` decides from.

    Attributes:
        finite: Whether every θ̇ was finite.
        distance_max: Largest ‖p_d − p‖ [m].
        early_distance: Largest ‖p_d − p‖ over the first tenth of the samples [m].
        late_distance: Largest ‖p_d − p‖ over the last tenth of the samples [m].
        angle_max: Largest geodesic angle error [rad].
        speed_ratio_max: Largest |θ̇_j| / divergence speed of joint j (see
            :func:`divergence_speeds`); above 1 is divergence.
        singular_value: σ_min of J at the sample of the largest distance [m/rad].
        limit_violation_samples: Samples with a joint past a position limit.
        velocity_violation_samples: Samples with |θ̇| above a velocity limit.
        task_scales: The smallest scale SNS gave each priority level, by level name
            (``position``, ``orientation``, ``pose``) in priority order; empty for the
            solvers without priority levels.
    """

    finite: bool
    distance_max: float
    early_distance: float
    late_distance: float
    angle_max: float
    speed_ratio_max: float
    singular_value: float
    limit_violation_samples: int
    velocity_violation_samples: int
    task_scales: Mapping[str, float] = field(default_factory=dict)

    @property
    def task_scale_min(self) -> float:
        """The smallest scale of any level, 1 without levels."""
        return min(self.task_scales.values(), default=1.0)


@dataclass(frozen=True)
class RunVerdict:
    """A :class:`Verdict` and the reasons for it, each with its numbers.

    Attributes:
        verdict: What the run did.
        reasons: Why, one sentence each (empty for a tracked run).
        gave_way: The priority levels that gave way to the limits, with their smallest
            scale, by level name (a limited run's; empty for the others).
    """

    verdict: Verdict
    reasons: tuple[str, ...]
    gave_way: Mapping[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """Plain dictionary for JSON."""
        return {
            "verdict": str(self.verdict),
            "reasons": list(self.reasons),
            "gave_way": dict(self.gave_way),
        }


def divergence_speeds(velocity_limits: FloatArray) -> FloatArray:
    """|θ̇| [rad/s] beyond which each joint is diverging, (n,).

    :data:`SPEED_LIMIT_FACTOR` × the velocity limit, or :data:`SPEED_BOUND` without one.
    """
    limits = np.asarray(velocity_limits, dtype=np.float64)
    finite = np.isfinite(limits)
    # A limit within the factor of the largest float gives the largest float, not inf.
    largest = np.finfo(np.float64).max / SPEED_LIMIT_FACTOR
    result: FloatArray = np.full(limits.shape, SPEED_BOUND, dtype=np.float64)
    result[finite] = SPEED_LIMIT_FACTOR * np.minimum(limits[finite], largest)
    return result


def tenth(samples: int) -> int:
    """Samples in the first (and in the last) tenth of a run, at least 1."""
    return max(1, samples // 10)


def lowest_scales(*runs: Mapping[str, float]) -> dict[str, float]:
    """The smallest scale of each level over the pieces ``runs`` of one run."""
    lowest: dict[str, float] = {}
    for scales in runs:
        for name, scale in scales.items():
            lowest[name] = min(lowest.get(name, scale), scale)
    return lowest


LEVEL_ERRORS = {"position": ("position",), "orientation": ("angle",), "pose": ("position", "angle")}
"""The errors of each kind of priority level (:class:`~pyclik.control.controller.TaskName`)."""


def _missed(e: Evidence) -> dict[str, str]:
    """The errors that missed their tolerance, ``position`` or ``angle``, with their reason."""
    missed = {}
    if e.distance_max > TRACKED_DISTANCE:
        missed["position"] = (
            f"position distance up to {e.distance_max:.3g} m (tracked: ≤ {TRACKED_DISTANCE:g} m)"
        )
    if e.angle_max > TRACKED_ANGLE:
        missed["angle"] = (
            f"angle error up to {e.angle_max:.3g} rad (tracked: ≤ {TRACKED_ANGLE:g} rad)"
        )
    return missed


def _diverged(e: Evidence) -> list[str]:
    """Why the run diverged (rule 1 but non-finite θ̇), or nothing."""
    reasons = []
    if e.speed_ratio_max > 1.0:
        reasons.append(
            f"|θ̇| reached {e.speed_ratio_max:.3g} × the divergence speed "
            f"({SPEED_LIMIT_FACTOR:g} × the velocity limit, or {SPEED_BOUND:g} rad/s without one)"
        )
    growth_floor = ERROR_GROWTH * max(e.early_distance, TRACKED_DISTANCE)
    if e.late_distance > growth_floor:
        reasons.append(
            f"the position distance grew from {e.early_distance:.3g} m (first tenth) to "
            f"{e.late_distance:.3g} m (last tenth)"
        )
    return reasons


def _crossed(e: Evidence) -> list[str]:
    """The limits the run crossed."""
    crossed = []
    if e.limit_violation_samples > 0:
        crossed.append(f"{e.limit_violation_samples} samples past a position limit")
    if e.velocity_violation_samples > 0:
        crossed.append(f"{e.velocity_violation_samples} samples above a velocity limit")
    return crossed


def judge(evidence: Evidence) -> RunVerdict:
    """The verdict on a run by the rules of this module's docstring."""
    e = evidence
    if not e.finite:
        return RunVerdict(Verdict.DIVERGED, ("θ̇ became non-finite",))
    diverged = _diverged(e)
    if diverged:
        return RunVerdict(Verdict.DIVERGED, tuple(diverged))
    missed = _missed(e)
    if missed and e.singular_value < SINGULAR_SIGMA:
        stall = f"σ_min of J is {e.singular_value:.2g} at the largest error (singular)"
        return RunVerdict(Verdict.STALLED, (stall, *missed.values()))
    levels = list(e.task_scales.items())
    scaled = {name: scale for name, scale in levels if scale < 1.0}
    # The errors a lower level that gave way to the limits accounts for: the highest level
    # has no higher one to give way to.
    excused = {error for name, _ in levels[1:] if name in scaled for error in LEVEL_ERRORS[name]}
    crossed = _crossed(e)
    unexcused = [reason for error, reason in missed.items() if error not in excused]
    gave_way = [
        f"{name} (level {k + 1} of {len(levels)}) gave way to the limits: scaled down to "
        f"{scale:.3g} by the joint box"
        for k, (name, scale) in enumerate(levels)
        if scale < 1.0
    ]
    if crossed or unexcused:
        return RunVerdict(Verdict.DEGRADED, (*crossed, *missed.values(), *gave_way))
    if scaled:
        met = [name for name, _ in levels if not set(LEVEL_ERRORS[name]) & set(missed)]
        held = f"{', '.join(met)} within tolerance; every limit held"
        return RunVerdict(Verdict.LIMITED, (*gave_way, *missed.values(), held), scaled)
    return RunVerdict(Verdict.TRACKED, ())
