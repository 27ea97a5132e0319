"""Whole body: Talos stands on both feet while its right hand follows the paper's ellipse.

The scenario is the simulation file ``pyclik/data/talos_wholebody.yaml``: Talos (example-
robot-data) on a floating base, half-sitting, both soles flat contacts held as hard
equalities above every level, its centre of mass inside the soles' support polygon shrunk
by a margin, every joint's limits hard; the right hand follows Table II's ellipse with its
rotation where the arm alone cannot follow it; the left hand held, then the posture, the
lower levels.

:func:`wholebody_report` runs it with SNS and with the QP, and once more with the arm
alone: every joint but the right arm's held at its start by a level above the hand's (the
contacts pin the floating base, so only the arm's seven joints move). The whole-body runs
pass when the hand tracks within :data:`HAND_TOLERANCE`, the feet drift at most
:data:`FOOT_DRIFT` and :data:`FOOT_TURN`, the centre of mass never leaves the shrunk
polygon and no joint passes a position or speed limit; the arm alone must miss the ellipse
by at least :data:`ARM_ALONE_MISS`, else the scenario does not show what it claims.
:func:`write_wholebody` writes ``report.md``, ``metrics.json``, ``wholebody.png`` and each
run's ``*.csv``.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pyclik.config import TreeSimulationSetup, load_tree_simulation
from pyclik.errors import ConfigError
from pyclik.limits import SupportPolygon
from pyclik.robot.configuration import Configuration
from pyclik.sim.stack_run import StackRun, runs_compiled, simulate_stack_to_csv
from pyclik.sim.verdict import PASSING
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.tasks import ContactTask, JointTask
from pyclik.typing import FloatArray

SCENARIO = Path(__file__).resolve().parent.parent / "data" / "talos_wholebody.yaml"
"""The shipped scenario's simulation file."""

HAND_TASK = "right hand"
"""Name of the task that moves the right hand along the ellipse."""

ARM_PREFIX = "arm_right_"
"""The joints of the arm alone: Talos's right arm, ``arm_right_1_joint`` to ``_7``."""

SOLVERS = ("sns", "qp")
"""The whole-body runs' solvers."""

HAND_TOLERANCE = 1e-3
"""Largest distance of the hand from the ellipse a whole-body run may have [m]."""

ARM_ALONE_MISS = 0.05
"""Least the arm alone must miss the ellipse by [m]: that the legs and torso are needed."""

FOOT_DRIFT = 1e-6
"""Largest drift of a sole from where it stood [m] (the issue's goal)."""

FOOT_TURN = 1e-5
"""Largest rotation of a sole from how it stood [rad] (the issue's goal)."""

HOLD_GAIN = 10.0
"""K_p of the arm-alone run's hold of every other joint at its start [1/s]."""

TIMED_STEPS = 200
"""Steps timed again after each run for the step time's median (evenly over the run)."""

Progress = Callable[[str], Callable[[int, int], None] | None]
"""Given a run's label, what to call with (steps done, steps in all) as it runs."""


@dataclass(frozen=True, eq=False)
class WholeBodyRun:
    """One run of the scenario and what the report reads of it.

    Attributes:
        label: The run's name (``sns``, ``qp``, ``arm alone``).
        solver: ``"sns"`` or ``"qp"``.
        run: The run (every sample kept).
        com: The centre of mass's ground point at each sample, (K, 2) [m].
        clearance: Its signed distance to the shrunk polygon at each sample, (K,) [m].
        step_time_median: Median wall time of one step of the run's engine [s].
    """

    label: str
    solver: str
    run: StackRun
    com: FloatArray
    clearance: FloatArray
    step_time_median: float

    def hand(self, quantity: str) -> FloatArray:
        """The hand's ``position`` [m] or ``angle`` [rad] error at each sample, (K,)."""
        return self.run.error(HAND_TASK, quantity)

    def feet(self, quantity: str) -> FloatArray:
        """The worst sole's ``position`` [m] or ``angle`` [rad] drift at each sample, (K,)."""
        contacts = self.run.layout.stack.constraints
        worst: FloatArray = np.max([self.run.error(t.name, quantity) for t in contacts], axis=0)
        return worst

    def record(self) -> dict[str, Any]:
        """The run's numbers for ``metrics.json``."""
        summary = self.run.summary
        return {
            "solver": self.solver,
            "verdict": self.run.verdict.to_dict(),
            "hand_position_error_max_m": float(np.max(self.hand("position"))),
            "hand_position_error_final_m": float(self.hand("position")[-1]),
            "hand_angle_error_max_rad": float(np.max(self.hand("angle"))),
            "hand_angle_error_final_rad": float(self.hand("angle")[-1]),
            "feet_drift_max_m": float(np.max(self.feet("position"))),
            "feet_turn_max_rad": float(np.max(self.feet("angle"))),
            "com_clearance_min_m": float(np.min(self.clearance)),
            "limit_violation_samples": summary.limit_violation_samples,
            "worst_limit_excess": summary.worst_limit_excess,
            "velocity_violation_samples": summary.velocity_violation_samples,
            "max_joint_speed": summary.max_joint_speed,
            "step_time_median_s": self.step_time_median,
        }


@dataclass(frozen=True, eq=False)
class WholeBodyReport:
    """The scenario's runs and what they show.

    Attributes:
        setup: The scenario as its file states it.
        polygon: Its support polygon.
        runs: The whole-body runs, one per solver, then the arm alone's.
        wall_time: Wall time of every run [s].
    """

    setup: TreeSimulationSetup
    polygon: SupportPolygon
    runs: tuple[WholeBodyRun, ...]
    wall_time: float

    @property
    def whole_body(self) -> tuple[WholeBodyRun, ...]:
        """The whole-body runs."""
        return self.runs[:-1]

    @property
    def arm_alone(self) -> WholeBodyRun:
        """The run of the arm alone."""
        return self.runs[-1]

    def failures(self) -> list[str]:
        """Why the scenario does not hold, one sentence each; empty when it does."""
        reasons = []
        for entry in self.whole_body:
            name = f"whole body ({entry.label})"
            verdict = entry.run.verdict
            if verdict.verdict not in PASSING:
                reasons.append(f"{name}: {verdict.verdict}: {'; '.join(verdict.reasons)}")
            numbers = entry.record()
            checks = (
                ("hand_position_error_max_m", HAND_TOLERANCE, "the hand's distance", "m"),
                ("feet_drift_max_m", FOOT_DRIFT, "a sole's drift", "m"),
                ("feet_turn_max_rad", FOOT_TURN, "a sole's rotation", "rad"),
            )
            for key, bound, what, unit in checks:
                if numbers[key] > bound:
                    reasons.append(
                        f"{name}: {what} reached {numbers[key]:.3g} {unit} (> {bound:g})"
                    )
            if numbers["com_clearance_min_m"] < 0.0:
                reasons.append(
                    f"{name}: the centre of mass left the shrunk polygon by "
                    f"{-numbers['com_clearance_min_m']:.3g} m"
                )
            for key in ("limit_violation_samples", "velocity_violation_samples"):
                if numbers[key]:
                    reasons.append(f"{name}: {numbers[key]} samples past a limit ({key})")
        miss = float(np.max(self.arm_alone.hand("position")))
        if miss < ARM_ALONE_MISS:
            reasons.append(
                f"the arm alone follows the ellipse within {miss:.3g} m (< {ARM_ALONE_MISS:g} m): "
                "the scenario does not need the whole body"
            )
        return reasons


def arm_alone_stack(stack: Stack, q0: FloatArray) -> Stack:
    """``stack`` with every joint but the right arm's held at ``q0`` above its levels.

    The contacts stay, and pin the floating base once the legs are held; the limits stay.
    """
    tree = stack.tree
    offset = tree.n_q - tree.joint_count
    held = [joint for joint in tree.joint_names if not joint.startswith(ARM_PREFIX)]
    hold = JointTask(
        held,
        [q0[offset + tree.joint_index(joint)] for joint in held],
        gain=HOLD_GAIN,
        name="legs, torso, head and left arm held",
    )
    first = 1 if stack.constrained else 0
    return Stack(
        tree,
        [[hold], *stack.levels[first:]],
        constraints=stack.constraints,
        limits=stack.limits,
        threshold=stack.threshold,
        damping_sq=stack.damping_sq,
        curvature_compensation=stack.curvature_compensation,
    )


def wholebody_report(
    config: Path = SCENARIO,
    solvers: Sequence[str] = SOLVERS,
    out: Path | None = None,
    progress: Progress | None = None,
) -> WholeBodyReport:
    """Run the scenario of ``config`` with each of ``solvers``, then the arm alone (SNS).

    Args:
        config: A whole-body simulation file (the shipped one by default): constraints
            and a support polygon among its limits, a task named :data:`HAND_TASK`.
        solvers: The whole-body runs' solvers, among :data:`SOLVERS`.
        out: A folder to write each run's CSV into (``sns.csv``, ``qp.csv``,
            ``arm_alone.csv``); None writes them to a temporary folder.
        progress: Called with each run's label; what it returns gets the run's progress.

    Raises:
        ConfigError: A bad file, or one without contacts, a polygon or the hand's task.
        InvalidInputError: What a run refuses before its first step.
    """
    started = time.perf_counter()
    setup = load_tree_simulation(config)
    polygon = _polygon_of(setup, config)
    plans = [(solver, solver, setup.stack) for solver in solvers]
    plans.append(("arm alone", "sns", arm_alone_stack(setup.stack, setup.q0)))
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch) if out is None else out
        runs = tuple(
            _run(setup, polygon, label, solver, stack, folder, progress)
            for label, solver, stack in plans
        )
    return WholeBodyReport(setup, polygon, runs, time.perf_counter() - started)


def _polygon_of(setup: TreeSimulationSetup, config: Path) -> SupportPolygon:
    """The scenario's support polygon; a one-line error if it is not a whole-body file."""
    stack = setup.stack
    polygons = [limit for limit in stack.limits if isinstance(limit, SupportPolygon)]
    contacts = [task for task in stack.constraints if isinstance(task, ContactTask)]
    hands = [task for task in stack.tasks if task.name == HAND_TASK]
    if not polygons or not contacts or not hands:
        raise ConfigError(
            f"{config}: expected a whole-body file: contacts in constraints, "
            f"limits.support_polygon and a task named {HAND_TASK!r}"
        )
    return polygons[0]


def _run(
    setup: TreeSimulationSetup,
    polygon: SupportPolygon,
    label: str,
    solver: str,
    stack: Stack,
    folder: Path,
    progress: Progress | None,
) -> WholeBodyRun:
    """One run of ``stack``, its CSV into ``folder``, and what the report reads of it."""
    run = simulate_stack_to_csv(
        stack,
        folder / f"{label.replace(' ', '_')}.csv",
        setup.q0,
        solver=solver,
        plant=setup.plant,
        rate_hz=setup.rate_hz,
        duration=setup.time,
        engine=setup.engine,
        label=label,
        progress=None if progress is None else progress(label),
        judge_by=setup.judged_tree,
    )
    tree = stack.tree
    com = np.array([tree.center_of_mass(q)[:2] for q in run.series.positions])
    clearance = np.array([polygon.clearance(point) for point in com])
    median = _step_time_median(setup, stack, solver, run)
    return WholeBodyRun(label, solver, run, com, clearance, median)


def _step_time_median(
    setup: TreeSimulationSetup, stack: Stack, solver: str, run: StackRun
) -> float:
    """Median wall time of one step [s], timed again at :data:`TIMED_STEPS` of the run's states.

    Each timed step is the run's own (its engine, its configuration, its previous
    velocity), so that the median is of the work a step of this run does.
    """
    series, dt = run.series, 1.0 / setup.rate_hz
    tree = stack.tree
    offset = tree.n_q - tree.joint_count
    picks = np.unique(np.linspace(1, series.time.shape[0] - 1, TIMED_STEPS).astype(int))
    compiled = CompiledStack(stack, solver) if runs_compiled(stack, solver, setup.engine) else None
    times = []
    for k in picks:
        q, previous, t = series.positions[k], series.velocities[k - 1], float(series.time[k])
        box = series.references[k, offset:]
        begin = time.perf_counter()
        if compiled is None:
            stack.solve(
                Configuration(tree, q),
                dt,
                solver=solver,
                previous_velocity=previous,
                box_position=box,
                time=t,
            )
        else:
            compiled.step(q, dt, previous, box_position=box, time=t)
        times.append(time.perf_counter() - begin)
    return float(np.median(times))


def shrunk_polygon(polygon: SupportPolygon) -> FloatArray:
    """The corners of ``polygon`` shrunk by its margin, counter-clockwise, (k, 2) [m].

    Each corner is where two neighbouring edges' lines, moved inward by the margin, cross
    (the margin the polygon accepts leaves every edge).
    """
    normals, offsets = polygon.normals, polygon.offsets + polygon.margin
    corners = [
        np.linalg.solve(np.array([normals[i - 1], normals[i]]), [offsets[i - 1], offsets[i]])
        for i in range(normals.shape[0])
    ]
    return np.array(corners)


def write_wholebody(report: WholeBodyReport, out: Path) -> dict[str, Any]:
    """Write ``metrics.json``, ``report.md`` and ``wholebody.png`` into ``out`` (which exists).

    Returns:
        The record written to ``metrics.json``.
    """
    failures = report.failures()
    record = {
        "scenario": str(SCENARIO.name),
        "robot": report.setup.stack.tree.name,
        "velocity_dof": report.setup.stack.tree.n_v,
        "levels": len(report.setup.stack.levels),
        "engine": report.setup.engine,
        "support_polygon": {
            "vertices_m": report.polygon.vertices.tolist(),
            "margin_m": report.polygon.margin,
        },
        "goals": {
            "hand_position_error_max_m": HAND_TOLERANCE,
            "feet_drift_max_m": FOOT_DRIFT,
            "feet_turn_max_rad": FOOT_TURN,
            "arm_alone_miss_min_m": ARM_ALONE_MISS,
        },
        "runs": {entry.label: entry.record() for entry in report.runs},
        "arm_alone_miss_m": float(np.max(report.arm_alone.hand("position"))),
        "holds": not failures,
        "failures": failures,
        "wall_time_s": report.wall_time,
    }
    (out / "metrics.json").write_text(json.dumps(record, indent=2, allow_nan=False) + "\n")
    (out / "report.md").write_text(_markdown(report, record))
    _figure(report, out / "wholebody.png")
    return record


def _markdown(report: WholeBodyReport, record: dict[str, Any]) -> str:
    setup = report.setup
    tree = setup.stack.tree
    lines = [
        "# Whole body: Talos standing, its right hand on the paper's ellipse",
        "",
        f"{tree.name}, {tree.n_v} velocity DOF on a floating base, {len(setup.stack.levels)} "
        f"levels (the contacts first), {setup.rate_hz:g} Hz, engine {setup.engine}. Both "
        "soles are flat contacts held as hard equalities; the centre of mass stays inside "
        f"the soles' polygon shrunk by {report.polygon.margin:g} m; every joint's position and "
        "speed limits are hard. The arm alone holds every joint but the right arm's at its "
        "start (SNS).",
        "",
        "| run | verdict | hand max [mm] | hand final [mm] | hand angle max [mrad] | "
        "feet drift max [m] | feet turn max [rad] | CoM clearance min [mm] | "
        "limit / speed violations | step median [µs] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, run in record["runs"].items():
        lines.append(
            f"| {label} | {run['verdict']['verdict']} | "
            f"{run['hand_position_error_max_m'] * 1e3:.4g} | "
            f"{run['hand_position_error_final_m'] * 1e3:.4g} | "
            f"{run['hand_angle_error_max_rad'] * 1e3:.4g} | {run['feet_drift_max_m']:.2e} | "
            f"{run['feet_turn_max_rad']:.2e} | {run['com_clearance_min_m'] * 1e3:.4g} | "
            f"{run['limit_violation_samples']} / {run['velocity_violation_samples']} | "
            f"{run['step_time_median_s'] * 1e6:.0f} |"
        )
    lines += [
        "",
        f"The arm alone misses the ellipse by up to {record['arm_alone_miss_m'] * 1e3:.1f} mm "
        f"(it must miss by at least {ARM_ALONE_MISS * 1e3:g} mm for the scenario to need the "
        "whole body).",
        "",
        "Verdict: " + ("the scenario holds." if record["holds"] else "the scenario DOES NOT HOLD:"),
        *[f"- {reason}" for reason in record["failures"]],
        "",
        "![hand errors, centre of mass, clearance, feet drift](wholebody.png)",
        "",
        f"Wall time {report.wall_time:.1f} s.",
        "",
    ]
    return "\n".join(lines)


def _figure(report: WholeBodyReport, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")  # files only, as pyclik.plotting
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 3, figsize=(15, 8), layout="constrained")
    position, angle, ground, clearance, drift, turn = axes.ravel()
    floor = 1e-12  # a log axis draws no zero
    for entry in report.runs:
        t = entry.run.series.time
        position.semilogy(t, np.maximum(entry.hand("position"), floor), label=entry.label)
        angle.semilogy(t, np.maximum(entry.hand("angle"), floor), label=entry.label)
        ground.plot(entry.com[:, 0], entry.com[:, 1], label=entry.label)
        clearance.plot(t, entry.clearance * 1e3, label=entry.label)
        drift.semilogy(t, np.maximum(entry.feet("position"), floor), label=entry.label)
        turn.semilogy(t, np.maximum(entry.feet("angle"), floor), label=entry.label)
    position.axhline(HAND_TOLERANCE, color="k", lw=0.8, ls=":")
    drift.axhline(FOOT_DRIFT, color="k", lw=0.8, ls=":")
    turn.axhline(FOOT_TURN, color="k", lw=0.8, ls=":")
    clearance.axhline(0.0, color="k", lw=0.8, ls=":")
    for corners, style, name in (
        (report.polygon.vertices, "k-", "support polygon"),
        (shrunk_polygon(report.polygon), "k--", f"shrunk by {report.polygon.margin:g} m"),
    ):
        closed = np.vstack([corners, corners[:1]])
        ground.plot(closed[:, 0], closed[:, 1], style, lw=0.9, label=name)
    ground.set_aspect("equal", adjustable="datalim")
    for axis, title, xlabel, ylabel in (
        (position, "(a) hand position error, goal dotted", "t [s]", "‖p_d − p‖ [m]"),
        (angle, "(b) hand rotation error", "t [s]", "angle [rad]"),
        (ground, "(c) centre of mass on the ground", "x [m]", "y [m]"),
        (clearance, "(d) clearance to the shrunk polygon", "t [s]", "clearance [mm]"),
        (drift, "(e) feet drift (worst sole), goal dotted", "t [s]", "position [m]"),
        (turn, "(f) feet rotation (worst sole), goal dotted", "t [s]", "angle [rad]"),
    ):
        axis.set_title(title)
        axis.set_xlabel(xlabel)
        axis.set_ylabel(ylabel)
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=7)
    figure.suptitle(f"{report.setup.stack.tree.name}: whole body against the arm alone")
    figure.savefig(path, dpi=110)
    plt.close(figure)
