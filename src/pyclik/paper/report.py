"""A reproduction's outputs: figures, ``metrics.json``, per-run CSVs and ``report.md``."""

from __future__ import annotations

import json
from dataclasses import asdict
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pyclik import __version__
from pyclik.paper import parameters
from pyclik.paper.claims import Goal, hard_goals, span
from pyclik.paper.dual_arm import GRIP_GAIN, HELD_ANGLE, HELD_DISTANCE, plot_carried_box
from pyclik.paper.runs import HARD_KEYS, HARD_POSE, HARD_WEIGHTED
from pyclik.paper.sweep import SweepRow, theta1_null_space_share
from pyclik.paper.tradeoff import (
    STEP_TOLERANCE,
    TRADEOFF_RUNS,
    TRADEOFF_SEED,
    TUNED_LABEL,
    ZERO_ERROR,
    MethodDistance,
    TradeoffFloor,
    method_distances,
)
from pyclik.plotting import (
    plot_limit_comparison,
    plot_solver_comparison,
    plot_tradeoff,
    plot_tuning,
)
from pyclik.sim.simulation import LIMIT_TOLERANCE, SimulationResult
from pyclik.tuning import Candidate, TuneResult

if TYPE_CHECKING:
    from pyclik.paper.reproduce import Reproduction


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
    if result.tradeoff is not None:
        plot_tradeoff(
            result.tradeoff,
            method_distances(result.tradeoff, result.tradeoff_methods),
            out_dir / "tradeoff.png",
            "Set 2: trade-off floor inside θ1 ∈ [0, 0.05] rad, and each method",
        )
    (out_dir / "runs").mkdir(exist_ok=True)
    for key, run in runs.items():
        run.write_csv(out_dir / "runs" / f"{key}.csv")
    settings = asdict(result.settings)
    payload = {
        # What the folder alone needs to reproduce the result: version, time and settings.
        "pyclik_version": __version__,
        "written_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "settings": settings,
        "betas": result.betas,
        "runs": {key: run.metrics().to_dict() for key, run in runs.items()},
        "claims": [asdict(claim) for claim in result.claims],
        "claim3_sweep": [_json_row(row) for row in result.sweep],
        "set2_tuning": _tuning_json(result.tuning, result.theta1_floor),
        "tradeoff_floor": _tradeoff_json(result),
        "claim3_hard": _hard_json(result),
        "wall_time_s": result.wall_time,
    }
    if result.dual_arm is not None:
        payload["dual_arm_box"] = _dual_arm_json(result)
        plot_carried_box(result.dual_arm, runs[HARD_POSE], out_dir / "dual_arm_box.png")
    (out_dir / "metrics.json").write_text(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    (out_dir / "report.md").write_text(render_report(result))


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


def _tradeoff_json(result: Reproduction) -> dict[str, object] | None:
    floor = result.tradeoff
    if floor is None:
        return None
    return {
        "seed_run": TRADEOFF_SEED,
        "samples": int(floor.time.size),
        "bound_samples": int(np.count_nonzero(floor.bound_samples)),
        "binds": floor.binds,
        "step_tolerance_rad": STEP_TOLERANCE,
        "exact_orientation_position_error_m": float(floor.position_error_max[0]),
        "exact_position_angle_error_rad": float(floor.angle_error_max[-1]),
        "curve": [
            {
                "position_weight": float(w),
                "weight_ratio": float(w / (1.0 - w)),
                "position_error_max_m": float(p),
                "angle_error_max_rad": float(a),
                "worst_time_s": float(t),
                "iterations": int(n),
            }
            for w, p, a, t, n in zip(
                floor.weights,
                floor.position_error_max,
                floor.angle_error_max,
                floor.worst_time,
                floor.iterations,
                strict=True,
            )
        ],
        "methods": [
            {
                "label": m.label,
                "position_error_max_m": m.position_error_max,
                "angle_error_max_rad": m.angle_error_max,
                "floor_factor": m.factor if np.isfinite(m.factor) else None,
                "limit_violation_samples": m.limit_violation_samples,
            }
            for m in method_distances(floor, result.tradeoff_methods)
        ],
        "wall_time_s": floor.wall_time,
    }


SOFT_BESIDE_HARD = ("set2_kp2_without", "set2_kp2_with")
"""The soft runs the hard-limit section compares with, before the tuned one."""


def _hard_rows(result: Reproduction) -> list[tuple[str, str, SimulationResult]]:
    """``(key, label, run)`` of the soft K_p2 runs, the tuned run and the hard runs that ran."""
    keys = [key for key in (*SOFT_BESIDE_HARD, *HARD_KEYS) if key in result.runs]
    rows = [(key, TRADEOFF_RUNS[key], result.runs[key]) for key in keys]
    tuned = dict(result.tradeoff_methods).get(TUNED_LABEL)
    if tuned is not None:
        rows.insert(len(SOFT_BESIDE_HARD), ("set2_tuned", TUNED_LABEL, tuned))
    return rows


def _factor(floor: TradeoffFloor | None, run: SimulationResult) -> float | None:
    """``floor.factor`` of the run's max errors; None without a floor or where it is zero."""
    if floor is None:
        return None
    m = run.metrics()
    factor = floor.factor(m.position_error_max, m.angle_error_max)
    return factor if np.isfinite(factor) else None


def _goals(result: Reproduction) -> list[Goal]:
    """:func:`hard_goals` against the floor; none where the floor was skipped or is zero."""
    floor = result.tradeoff
    return hard_goals(result.runs, floor) if floor is not None and floor.binds else []


def _hard_json(result: Reproduction) -> dict[str, object]:
    rows = []
    for key, label, run in _hard_rows(result):
        m = run.metrics()
        rows.append(
            {
                "key": key,
                "label": label,
                "limit_violation_samples": m.limit_violation_samples,
                "velocity_violation_samples": m.velocity_violation_samples,
                "max_joint_speed_rad_s": m.max_joint_speed,
                "position_error_max_m": m.position_error_max,
                "angle_error_max_rad": m.angle_error_max,
                "floor_factor": _factor(result.tradeoff, run),
                "verdict": run.verdict().to_dict(),
            }
        )
    return {
        "velocity_limit_rad_s": parameters.HARD_VELOCITY_LIMIT,
        "position_weight": parameters.HARD_POSITION_WEIGHT,
        "rows": rows,
        "goals": [
            {**asdict(goal), "met": goal.met, "excess": goal.excess} for goal in _goals(result)
        ],
    }


def _dual_arm_json(result: Reproduction) -> dict[str, object]:
    """The dual-arm run's numbers beside the single arm's on the same ellipse."""
    carried = result.dual_arm
    assert carried is not None  # only called with the dual-arm run
    one_arm = result.runs[HARD_POSE].metrics()
    return {
        "grip_distance_max_m": carried.grip_distance_max,
        "grip_angle_max_rad": carried.grip_angle_max,
        "grip_held": carried.grip_held,
        "box_distance_max_m": carried.box_distance_max,
        "box_angle_max_rad": carried.box_angle_max,
        "one_arm_run": HARD_POSE,
        "one_arm_distance_max_m": one_arm.position_distance_max,
        "one_arm_angle_max_rad": one_arm.angle_error_max,
        "run": carried.run.metrics(),
    }


def dual_arm_section(result: Reproduction) -> list[str]:
    """The report's section on the dual-arm task, with both numbers."""
    carried = result.dual_arm
    if carried is None:
        return []
    one_arm = result.runs[HARD_POSE].metrics()
    summary = carried.run.summary
    verdict = carried.run.verdict
    held = "held" if carried.grip_held else "**not held**"
    return [
        "## Dual-arm: carrying a box",
        "",
        "The paper runs dual-arm tasks on its humanoid (Section VI) but prints none; this "
        "is pyclik's. The humanoid carries a box with both hands: the box's frame, held at "
        "the right hand's tool point, follows the paper's ellipse with its rotation (Table "
        "II, as above), and the left hand holds its pose relative to the box as at q = 0 "
        "(0.65 m apart). Both tasks in one SNS level (12 rows on 14 joints, one compiled "
        f"solve), K_p2 on the box and K_p = {GRIP_GAIN:g} 1/s on the grip, inside the hard "
        "box of the single-arm hard runs on both arms (θ1 ∈ [0, 0.05] rad, every ǀθ̇ǀ ≤ "
        "1 rad/s). `pyclik simulate --config` runs the same task from "
        "`pyclik/data/dual_arm_box.yaml`; `examples/dual_arm_box.py` prints these numbers.",
        "",
        "| | distance max [m] | angle max [rad] |",
        "|---|---|---|",
        f"| hands' relative pose (goal ≤ {HELD_DISTANCE:g} m, {HELD_ANGLE:g} rad: {held}) | "
        f"{carried.grip_distance_max:.3e} | {carried.grip_angle_max:.3e} |",
        f"| box on the ellipse | {carried.box_distance_max:.3e} | {carried.box_angle_max:.3e} |",
        f"| one arm on the same ellipse (`{HARD_POSE}`) | "
        f"{one_arm.position_distance_max:.3e} | {one_arm.angle_error_max:.3e} |",
        "",
        f"Limit violations: {summary.limit_violation_samples} samples; max ǀθ̇ǀ "
        f"{summary.max_joint_speed:.3f} rad/s; verdict: {verdict.verdict}"
        + "".join(f"; {reason}" for reason in verdict.reasons)
        + ".",
        "",
        "![Dual-arm: carrying a box](dual_arm_box.png)",
        "",
    ]


def _verdict_cell(run: SimulationResult) -> str:
    """A run's verdict for a table cell, with the levels that gave way and their scales."""
    verdict = run.verdict()
    gave_way = ", ".join(f"{name} at {scale:.3g}" for name, scale in verdict.gave_way.items())
    return f"{verdict.verdict} ({gave_way})" if gave_way else str(verdict.verdict)


def hard_section(result: Reproduction) -> list[str]:
    """The report's lines on claim 3 redone with hard limits, beside the soft runs."""
    lines = [
        "## Claim 3 with hard limits",
        "",
        "Set 2 at K_p2 with θ1 ∈ [0, 0.05] rad and every ǀθ̇ǀ ≤ "
        f"{parameters.HARD_VELOCITY_LIMIT:g} rad/s, kept by construction: each command lies "
        "in the joint-velocity box of the next period. Position before orientation by SNS "
        f"(λ²_max = {parameters.DAMPING_SQ:g}), one 6-D task weighted "
        f"{parameters.HARD_POSITION_WEIGHT:.0e} to 1 by the QP (daqp, δ = "
        f"{parameters.DAMPING_SQ:g}) and, for comparison, one unweighted 6-D SNS level. "
        "The hard runs subtract the forward kinematics' curvature over one period, "
        "predicted with the last command, from the task velocity (the hard solvers' "
        "default, `curvature_compensation`); the soft runs have no speed limit and keep "
        "the paper's eq. (6)-(7); their numbers are those above.",
        "",
        "| run | samples outside | θ1 range [rad] | max ǀθ̇ǀ [rad/s] | pos. max [m] | "
        "geodesic max [rad] | × floor | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for _, label, run in _hard_rows(result):
        m = run.metrics()
        factor = _factor(result.tradeoff, run)
        lines.append(
            f"| {label} | {m.limit_violation_samples} | {span(run.joint_positions[:, 0])} | "
            f"{m.max_joint_speed:.3f} | {m.position_error_max:.3e} | {m.angle_error_max:.3e} | "
            f"{'–' if factor is None else f'{factor:.3g}'} | {_verdict_cell(run)} |"
        )
    lines += [
        "",
        "The verdicts are pyclik.sim.verdict's: *limited* where the limits made a lower "
        "priority level give way (its smallest scale given) while the higher levels and "
        "every limit held, as a hard-limit method should; *degraded* where a task was "
        "missed that the limits did not account for, or a limit was crossed.",
        "",
    ]
    if HARD_WEIGHTED not in result.runs:
        lines += [
            "The weighted QP did not run: daqp is not installed (`pip install pyclik[qp]`).",
            "",
        ]
    goals = _goals(result)
    if goals:
        lines += ["The hard-limit method's goals:", ""]
        for goal in goals:
            verdict = "met" if goal.met else f"missed by {goal.excess:.0%}"
            lines.append(
                f"- {goal.statement}: {goal.measured:.3e} {goal.unit}, goal ≤ "
                f"{goal.target:.3e} {goal.unit}: **{verdict}**."
            )
        lines.append("")
    return lines


def tradeoff_section(floor: TradeoffFloor, methods: list[MethodDistance]) -> list[str]:
    """The report's lines on the trade-off floor and each method's distance to it."""
    lines = [
        "## Trade-off floor: what the joint limits allow",
        "",
        f"At every sample of Set 2 ({floor.time.size}) and for each position weight w, the best "
        "pose inside the limits: min over q of w·‖p_d − p(q)‖² + (1 − w)·‖log(R_d R(q)ᵀ)‖², "
        "q inside [q_min, q_max] (θ1 ∈ [0, 0.05] rad), solved by projected "
        f"Levenberg–Marquardt, seeded from the run `{TRADEOFF_SEED}` and continued from "
        f"weight to weight, to steps below {STEP_TOLERANCE:g} rad; "
        f"{floor.weights.size} weights with w/(1 − w) from "
        f"{floor.weights[0] / (1 - floor.weights[0]):.0e} to "
        f"{floor.weights[-1] / (1 - floor.weights[-1]):.0e}, in {floor.wall_time:.2f} s. "
        "The curve is, per weight, the max over t of the normalised position error and of "
        "the geodesic angle error. Joint velocity limits are not part of it: each sample is "
        "solved on its own, so a controller bound by |θ̇| limits can only be further away.",
        "",
    ]
    if not floor.binds:
        return [
            *lines,
            f"Every desired pose is reachable inside the limits (no error above {ZERO_ERROR:g} "
            "at any sample and weight): the floor is zero, and any error is the controller's.",
            "",
        ]
    bound = floor.time[floor.bound_samples]
    lines += [
        f"The limits cost some error at {bound.size} samples, t = {bound[0]:.2f}–"
        f"{bound[-1]:.2f} s. For exact position (largest w) the floor's angle error is "
        f"{floor.angle_error_max[-1]:.3e} rad; for exact orientation (smallest w) its "
        f"position error is {floor.position_error_max[0]:.3e} m. The worst sample is at "
        f"t = {floor.worst_time.min():.2f}–{floor.worst_time.max():.2f} s for every weight.",
        "",
        "| w/(1 − w) | pos. max [m] | geodesic max [rad] | worst t [s] |",
        "|---|---|---|---|",
    ]
    for w, p, a, t in zip(
        floor.weights,
        floor.position_error_max,
        floor.angle_error_max,
        floor.worst_time,
        strict=True,
    ):
        lines.append(f"| {w / (1 - w):.2g} | {p:.3e} | {a:.3e} | {t:.2f} |")
    lines += [
        "",
        "Distance of each method: the factor by which both its max errors must shrink, "
        "together, to meet the floor (a diagonal on the figure's log axes; log10 of it is "
        "the distance in decades). 1 is on the floor, 2 twice what the limits allow at that "
        "ratio of position to angle error; below 1 only a run that leaves the limits can be.",
        "",
        "| method | pos. max [m] | geodesic max [rad] | × floor | samples outside |",
        "|---|---|---|---|---|",
    ]
    for m in methods:
        lines.append(
            f"| {m.label} | {m.position_error_max:.3e} | {m.angle_error_max:.3e} | "
            f"{m.factor:.3g} | {m.limit_violation_samples} |"
        )
    lines += ["", "![Trade-off floor](tradeoff.png)", ""]
    return lines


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
        side = "upper" if theta.max() > parameters.THETA1_LIMITS[1] else "lower"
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
        f"{parameters.DAMPING_SQ:g}, K_p1 and K_p2 of Table II. Link lengths l1 = {d.l1} m, "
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
        "eq. 11 prints +β, docs/paper.md).",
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
            f"{m.manipulability_min:.4f} | {span(theta)} | "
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
            _null_space_note(theta1_null_space_share(s.dimensions)),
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
                f"{span(np.array([row.theta1_min, row.theta1_max]))} | {row.violation_samples} | "
                f"{row.position_error_max:.3e} | {row.max_joint_speed:.3f} |"
            )
        lines.append("")
    if result.tuning is not None:
        lines += tuning_section(result.tuning, result.runs["set2_kp2_with"], result.theta1_floor)
    if result.tradeoff is not None:
        lines += tradeoff_section(
            result.tradeoff, method_distances(result.tradeoff, result.tradeoff_methods)
        )
    lines += hard_section(result)
    lines += dual_arm_section(result)
    lines += [
        "## Readings of the paper used here (docs/paper.md)",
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
