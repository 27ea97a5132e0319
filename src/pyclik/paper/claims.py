"""The paper's claims (``docs/paper.md``), checked against the runs by fixed criteria."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pyclik.paper.runs import HARD_KEYS, HARD_POSE, HARD_POSITION_FIRST, HARD_WEIGHTED
from pyclik.paper.tradeoff import TradeoffFloor
from pyclik.sim.simulation import SimulationResult
from pyclik.typing import FloatArray


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims (docs/paper.md) and whether this reproduction supports it.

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


def span(values: FloatArray) -> str:
    """``[min, max]`` with significant digits, so −4e-19 does not print as −0.0000."""
    return f"[{np.min(values):.4g}, {np.max(values):.4g}]"


def _fmt(value: float, unit: str) -> str:
    return f"{value:.3g} {unit}"


def check_claims(runs: dict[str, SimulationResult]) -> list[Claim]:
    """Check docs/paper.md's claims 1–3 against the runs of :func:`paper_runs`.

    Criteria, fixed before looking at the numbers:

    - 1a: pinv has lower max and RMS position error *and* geodesic orientation error.
    - 1b: for both solvers, w reaches its minimum strictly inside the run, at least 1 %
      below w(0), and recovers at least half of that drop by the end.
    - 1c: ``w_DLS ≥ w_pinv`` at every sample, up to rounding (1e-12 relative).
    - 2: K_p2 has lower max and RMS position error than K_p1, with and without avoidance.
    - 3: for K_p1 and K_p2, no sample outside [0, 0.05] rad with avoidance, and some without.
    - 3-hard: every hard-limit run of :func:`~pyclik.paper.runs.hard_runs` has no sample
      outside [0, 0.05] rad and none above its speed limit, and the two modes of claim 3
      (position first; weighted, where daqp ran it) have a lower max position error than
      the soft K_p2 run with avoidance.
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
                f"{label} {variant}: θ1 ∈ {span(theta)} rad, "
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
    claims.append(_hard_claim(runs))
    return claims


def _hard_claim(runs: dict[str, SimulationResult]) -> Claim:
    """Claim 3-hard of :func:`check_claims`."""
    soft = runs["set2_kp2_with"].metrics()
    held = True
    parts = []
    for key in HARD_KEYS:
        if key not in runs:
            parts.append(f"{key} not run: the QP needs daqp (pip install 'pyclik[qp]')")
            continue
        run = runs[key]
        m = run.metrics()
        held &= m.limit_violation_samples == 0 and m.velocity_violation_samples == 0
        if key != HARD_POSE:
            held &= m.position_error_max < soft.position_error_max
        parts.append(
            f"{run.label}: θ1 ∈ {span(run.joint_positions[:, 0])} rad, "
            f"{m.limit_violation_samples} samples outside, max ǀθ̇ǀ {m.max_joint_speed:.3g} "
            f"rad/s, position error max {_fmt(m.position_error_max, 'm')}, angle max "
            f"{_fmt(m.angle_error_max, 'rad')}"
        )
    parts.append(
        f"soft K_p2 with avoidance: position error max {_fmt(soft.position_error_max, 'm')}"
    )
    return Claim(
        "3-hard",
        "Set 2 with hard limits (K_p2, θ1 ∈ [0, 0.05] rad, ǀθ̇ǀ ≤ 1 rad/s): θ1 stays inside, "
        "position first and with one weighted task, tracking better than the soft K_p2 run.",
        bool(held),
        "; ".join(parts),
    )


POSITION_FIRST_GOAL = 5e-5
"""Goal of the position-first hard run: max normalised position error [m]."""

FLOOR_ANGLE_MARGIN = 0.10
"""Position first: max angle error within this fraction above the floor for exact position."""

WEIGHTED_FLOOR_MARGIN = 0.05
"""Weighted: the run's :meth:`TradeoffFloor.factor` within this fraction above 1."""


@dataclass(frozen=True)
class Goal:
    """One of the accuracy goals for a hard-limit run, with the measured value.

    Attributes:
        run: Key of the run.
        statement: The goal in words.
        measured: The run's value [the unit of ``unit``].
        target: The largest value that meets the goal.
        unit: Unit of both, for the report (``"m"``, ``"rad"``, ``"× floor"``).
    """

    run: str
    statement: str
    measured: float
    target: float
    unit: str

    @property
    def met(self) -> bool:
        """Whether the measured value is at most the target."""
        return self.measured <= self.target

    @property
    def excess(self) -> float:
        """How far above the target the value is, as a fraction of it (≤ 0 when met)."""
        return self.measured / self.target - 1.0


def hard_goals(runs: dict[str, SimulationResult], floor: TradeoffFloor) -> list[Goal]:
    """The goals for the hard-limit runs, fixed before looking at the numbers.

    - Position first: max position error ≤ :data:`POSITION_FIRST_GOAL`, and max angle
      error ≤ (1 + :data:`FLOOR_ANGLE_MARGIN`) × the floor's angle error for exact
      position (its largest weight).
    - Weighted (where the QP ran): ``floor.factor`` ≤ 1 + :data:`WEIGHTED_FLOOR_MARGIN`.
    """
    first = runs[HARD_POSITION_FIRST].metrics()
    exact_position = float(floor.angle_error_max[-1])
    goals = [
        Goal(
            HARD_POSITION_FIRST,
            "position first: max position error",
            first.position_error_max,
            POSITION_FIRST_GOAL,
            "m",
        ),
        Goal(
            HARD_POSITION_FIRST,
            f"position first: max angle error, within {FLOOR_ANGLE_MARGIN:.0%} of the floor "
            f"for exact position ({exact_position:.3e} rad)",
            first.angle_error_max,
            (1.0 + FLOOR_ANGLE_MARGIN) * exact_position,
            "rad",
        ),
    ]
    if HARD_WEIGHTED in runs:
        weighted = runs[HARD_WEIGHTED].metrics()
        goals.append(
            Goal(
                HARD_WEIGHTED,
                f"weighted: distance to the floor, within {WEIGHTED_FLOOR_MARGIN:.0%}",
                floor.factor(weighted.position_error_max, weighted.angle_error_max),
                1.0 + WEIGHTED_FLOOR_MARGIN,
                "× floor",
            )
        )
    return goals
