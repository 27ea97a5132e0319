"""The verdict on a closed-loop run: tracked, degraded, diverged or stalled at a singularity.

A run that ends without an exception is not necessarily a success: gains too high for the
rate make θ̇ grow without bound long before it overflows, and at a singularity the
pseudoinverse and DLS can hold the arm still while the target moves away. :func:`judge`
decides from a few numbers of the run (:class:`Evidence`), by these rules, in this order:

1. **diverged** if θ̇ became non-finite; or some joint's |θ̇| exceeded its divergence
   speed (:data:`SPEED_LIMIT_FACTOR` × its velocity limit, or :data:`SPEED_BOUND` for a
   joint without one); or the position distance grew: its max over the last tenth of the
   samples exceeds :data:`ERROR_GROWTH` × max(its max over the first tenth,
   :data:`TRACKED_DISTANCE`).
2. **stalled** (at a singularity) if the run is not tracked (rule 4) and, at the sample of
   the largest position distance, the Jacobian's σ_min is below :data:`SINGULAR_SIGMA`
   (the arm has all but lost a direction of motion).
3. **degraded** if not tracked, or if a joint went past a position limit or above its
   velocity limit, or a hard solver scaled a task below 1 (``task_scale_min``).
4. **tracked** if the position distance ``‖p_d − p‖`` stayed within
   :data:`TRACKED_DISTANCE` and the geodesic angle error within :data:`TRACKED_ANGLE`,
   with no limit violated.

The distance is ``‖p_d − p‖``, √3 times the paper's normalised error ``‖p_d − p‖/√3``.
"""

from __future__ import annotations

from dataclasses import dataclass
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
    DEGRADED = "degraded"
    DIVERGED = "diverged"
    STALLED = "stalled"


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
        task_scale_min: Smallest task scale of a hard solver (1 for the others).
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
    task_scale_min: float = 1.0


@dataclass(frozen=True)
class RunVerdict:
    """A :class:`Verdict` and the reasons for it, each with its numbers.

    Attributes:
        verdict: What the run did.
        reasons: Why, one sentence each (empty for a tracked run).
    """

    verdict: Verdict
    reasons: tuple[str, ...]

    def to_dict(self) -> dict[str, object]:
        """Plain dictionary for JSON."""
        return {"verdict": str(self.verdict), "reasons": list(self.reasons)}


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


def judge(evidence: Evidence) -> RunVerdict:
    """The verdict on a run by the rules of this module's docstring."""
    e = evidence
    if not e.finite:
        return RunVerdict(Verdict.DIVERGED, ("θ̇ became non-finite",))
    diverged = []
    if e.speed_ratio_max > 1.0:
        diverged.append(
            f"|θ̇| reached {e.speed_ratio_max:.3g} × the divergence speed "
            f"({SPEED_LIMIT_FACTOR:g} × the velocity limit, or {SPEED_BOUND:g} rad/s without one)"
        )
    growth_floor = ERROR_GROWTH * max(e.early_distance, TRACKED_DISTANCE)
    if e.late_distance > growth_floor:
        diverged.append(
            f"the position distance grew from {e.early_distance:.3g} m (first tenth) to "
            f"{e.late_distance:.3g} m (last tenth)"
        )
    if diverged:
        return RunVerdict(Verdict.DIVERGED, tuple(diverged))
    missed = []
    if e.distance_max > TRACKED_DISTANCE:
        missed.append(
            f"position distance up to {e.distance_max:.3g} m (tracked: ≤ {TRACKED_DISTANCE:g} m)"
        )
    if e.angle_max > TRACKED_ANGLE:
        missed.append(f"angle error up to {e.angle_max:.3g} rad (tracked: ≤ {TRACKED_ANGLE:g} rad)")
    if missed and e.singular_value < SINGULAR_SIGMA:
        stall = f"σ_min of J is {e.singular_value:.2g} at the largest error (singular)"
        return RunVerdict(Verdict.STALLED, (stall, *missed))
    if e.limit_violation_samples > 0:
        missed.append(f"{e.limit_violation_samples} samples past a position limit")
    if e.velocity_violation_samples > 0:
        missed.append(f"{e.velocity_violation_samples} samples above a velocity limit")
    if e.task_scale_min < 1.0:
        missed.append(f"a task was scaled down to {e.task_scale_min:.3g} by the joint box")
    if missed:
        return RunVerdict(Verdict.DEGRADED, tuple(missed))
    return RunVerdict(Verdict.TRACKED, ())
