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

With ``physics``, the SNS run goes once more on the physics twin
(:class:`~pyclik.sim.mujoco_tree.FloatingTreePlant`: the base free, the soles boxes on a
floor, the servos on every joint, ``simulation.plant: mujoco``): :class:`WholeBodyTwin`
says whether Talos stood (:class:`~pyclik.sim.twin.StanceReport`), and a fall is a
failure of the scenario; ``wholebody_twin.png`` draws the CoM's margin, the feet's forces,
their drift and the hand's error on the twin against the ideal plant.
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

from pyclik.config import TreeSimulationSetup, build_tree_simulation, load_tree_simulation
from pyclik.errors import ConfigError, InvalidInputError
from pyclik.files import Section, read_yaml
from pyclik.limits import SupportPolygon
from pyclik.robot.configuration import Configuration
from pyclik.sim.mujoco_tree import FloatingTreePlant
from pyclik.sim.plants import IdealPlant
from pyclik.sim.stack_run import StackRun, runs_compiled
from pyclik.sim.twin import StackPhysicsRun, StanceReport, simulate_stack_physics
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
"""Largest drift of a sole from its contact's target [m] (the issue's goal): with
``target: current``, where it stood at the start."""

FOOT_TURN = 1e-5
"""Largest rotation of a sole from its contact's target [rad] (the issue's goal)."""

HOLD_GAIN = 10.0
"""K_p of the arm-alone run's hold of every other joint at its start [1/s]."""

TWIN_SOLVER = "sns"
"""The solver of the run on the physics twin: once the robot tips, the QP's constraints
(the contacts, the polygon) have no solution and it stops, where SNS runs on."""

SATURATED = 0.999
"""A servo is at its torque limit from this fraction of it on (its torque is clipped there)."""

TWIN_FIGURE = "wholebody_twin.png"
"""The figure of the run on the physics twin."""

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
        return worst_sole(self.run, quantity)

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


def worst_sole(run: StackRun, quantity: str) -> FloatArray:
    """The worst contact's ``position`` [m] or ``angle`` [rad] error at each sample, (K,)."""
    contacts = run.layout.stack.constraints
    worst: FloatArray = np.max([run.error(task.name, quantity) for task in contacts], axis=0)
    return worst


@dataclass(frozen=True, eq=False)
class WholeBodyTwin:
    """The scenario's SNS run on the physics twin, beside the same run on the ideal plant.

    Attributes:
        physics: The run on the twin (its stance included).
        ideal: The same solver's run on the ideal plant.
        wall_time: Wall time of the twin's run [s].
    """

    physics: StackPhysicsRun
    ideal: WholeBodyRun
    wall_time: float

    @property
    def stance(self) -> StanceReport:
        """Whether Talos stood on the twin, and how."""
        stance = self.physics.stance
        if stance is None:
            raise TypeError("WholeBodyTwin: the run was not on a standing twin")
        return stance

    def hand(self) -> FloatArray:
        """The hand's position error on the twin at each sample [m], (K,)."""
        return self.physics.run.error(HAND_TASK, "position")

    def first_loss(self) -> tuple[str, float] | None:
        """The foot that lost contact first and when [s], or None if none did."""
        lost = self.stance.contact_lost
        if not lost:
            return None
        foot = min(lost, key=lost.__getitem__)
        return foot, lost[foot]

    def runaway(self, until: float) -> tuple[str, float]:
        """The joint whose reference ran farthest from its measured position up to ``until``.

        Returns:
            The joint's name and the distance [rad or m].
        """
        series = self.physics.run.series
        tree = self.physics.run.layout.stack.tree
        offset = tree.n_q - tree.joint_count
        kept = series.time <= until
        gaps = np.abs(series.references[kept, offset:] - series.positions[kept, offset:])
        joint = int(np.argmax(np.max(gaps, axis=0)))
        return tree.joint_names[joint], float(np.max(gaps[:, joint]))

    def saturated(self, until: float) -> dict[str, float]:
        """The joints whose servo gave its whole torque limit at a sample up to ``until``.

        Returns:
            Each such joint's first time at its limit [s] (the torque of the last physics
            step before a sample).
        """
        physics = self.physics
        time = physics.run.series.time
        limits = physics.physics.torque_limits
        at_limit = (np.abs(physics.efforts) >= SATURATED * limits) & (time <= until)[:, None]
        names = physics.physics.joint_names
        return {
            names[j]: float(time[np.argmax(at_limit[:, j])])
            for j in np.flatnonzero(at_limit.any(axis=0))
        }

    def margin_at(self, time: float) -> float:
        """The CoM's margin in the polygon of the loaded soles at physics time ``time`` [m]."""
        stance = self.stance
        step = min(int(np.searchsorted(stance.time, time)), stance.time.shape[0] - 1)
        return float(stance.margin[step])

    def record(self) -> dict[str, Any]:
        """The twin's numbers for ``metrics.json``."""
        stance = self.stance
        record: dict[str, Any] = {
            "solver": self.ideal.solver,
            "verdict": self.physics.verdict.to_dict(),
            "stance": stance.record(),
            "normal_force_range_n": [
                float(np.min(stance.normal_forces)),
                float(np.max(stance.normal_forces)),
            ],
            "carried_range_n": [float(np.min(stance.carried)), float(np.max(stance.carried))],
            "hand_position_error_max_m": float(np.max(self.hand())),
            "ideal_hand_position_error_max_m": float(np.max(self.ideal.hand("position"))),
            "wall_time_s": self.wall_time,
        }
        loss = self.first_loss()
        if loss is not None:
            joint, gap = self.runaway(loss[1])
            record["first_contact_lost"] = {
                "foot": loss[0],
                "time_s": loss[1],
                "com_margin_m": self.margin_at(loss[1] - 1e-9),
                "farthest_reference": {"joint": joint, "from_measured": gap},
                "torque_limited_s": self.saturated(loss[1]),
            }
        return record

    def words(self) -> list[str]:
        """What the run on the twin shows, in sentences."""
        stance = self.stance
        end = float(self.physics.run.series.time[-1])
        lines = [
            f"On the physics twin ({TWIN_SOLVER}, {end:g} s) Talos "
            + ("stood." if stance.stood else "did NOT stand."),
            "",
            f"- {stance.summary()}.",
            f"- The hand's largest error: {np.max(self.hand()) * 1e3:.3g} mm on the twin, "
            f"{np.max(self.ideal.hand('position')) * 1e3:.3g} mm on the ideal plant.",
        ]
        loss = self.first_loss()
        if loss is not None:
            foot, time_lost = loss
            before = stance.time < time_lost
            forces, carried = stance.normal_forces[before], stance.carried[before]
            lines.append(
                f"- Until then, standing (t < {time_lost:.3f} s): CoM margin down to "
                f"{np.min(stance.margin[before]) * 1e3:.3g} mm; normal forces "
                f"{np.min(forces):.4g} to {np.max(forces):.4g} N a foot, {np.min(carried):.4g} "
                f"to {np.max(carried):.4g} N in all."
            )
            margin = self.margin_at(time_lost - 1e-9)
            side = "inside" if margin >= 0 else "outside"
            gaps = []
            for until in time_lost * np.array([1 / 3, 2 / 3, 1]):
                joint, gap = self.runaway(until)
                gaps.append(f"{gap:.3g} ({joint}) by t = {until:.2f} s")
            growth = ", ".join(gaps)
            lines.append(
                f"- Why: foot {foot!r} lost contact first, at t = {time_lost:.3f} s, with the "
                f"CoM {abs(margin) * 1e3:.3g} mm {side} the soles' polygon. The joints' "
                f"references ran away from the measured joints: the largest gap grew to "
                f"{growth} [rad or m]."
            )
            if stance.tipping:
                lines.append(
                    "- The centres of pressure reached their soles' edges (the feet tipping "
                    "about them): "
                    + ", ".join(f"{foot} at t = {at:.3f} s" for foot, at in stance.tipping.items())
                    + "."
                )
            limited = self.saturated(time_lost)
            if limited:
                limits = dict(
                    zip(
                        self.physics.physics.joint_names,
                        self.physics.physics.torque_limits,
                        strict=True,
                    )
                )
                lines.append(
                    "- At their torque limit before then: "
                    + ", ".join(
                        f"{joint} ({limits[joint]:.4g} N·m, from t = {time:.2f} s)"
                        for joint, time in limited.items()
                    )
                    + "."
                )
        lines += [f"- {reason}" for reason in stance.reasons()]
        return lines


@dataclass(frozen=True, eq=False)
class WholeBodyReport:
    """The scenario's runs and what they show.

    Attributes:
        setup: The scenario as its file states it.
        polygon: Its support polygon.
        runs: The whole-body runs, one per solver, then the arm alone's.
        wall_time: Wall time of every run [s].
        twin: The SNS run on the physics twin, None without ``physics``.
    """

    setup: TreeSimulationSetup
    polygon: SupportPolygon
    runs: tuple[WholeBodyRun, ...]
    wall_time: float
    twin: WholeBodyTwin | None = None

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
        if self.twin is not None and not self.twin.stance.stood:
            reasons += [f"on the physics twin: {reason}" for reason in self.twin.stance.reasons()]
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
    *,
    physics: bool = False,
) -> WholeBodyReport:
    """Run the scenario of ``config`` with each of ``solvers``, then the arm alone (SNS).

    Args:
        config: A whole-body simulation file (the shipped one by default): constraints
            and a support polygon among its limits, a task named :data:`HAND_TASK`.
        solvers: The whole-body runs' solvers, among :data:`SOLVERS`.
        out: A folder to write each run's CSV into (``sns.csv``, ``qp.csv``,
            ``arm_alone.csv``); None writes them to a temporary folder.
        progress: Called with each run's label; what it returns gets the run's progress.
        physics: Also run :data:`TWIN_SOLVER` on the physics twin (:class:`WholeBodyTwin`;
            it needs pyclik[physics]).

    Raises:
        ConfigError: A bad file, or one without contacts, a polygon or the hand's task.
        InvalidInputError: What a run refuses before its first step.
        NumericalError: The twin's physics went unstable.
    """
    if physics and TWIN_SOLVER not in solvers:
        raise InvalidInputError(
            f"physics: the twin's run is compared with the ideal plant's {TWIN_SOLVER} run, "
            f"and the solvers {', '.join(solvers)} leave it out"
        )
    started = time.perf_counter()
    setup = load_tree_simulation(config)
    polygon = _polygon_of(setup, config)
    if physics and not isinstance(setup.plant, IdealPlant):
        raise ConfigError(
            f"{config}: simulation.plant: the physics twin's run is set beside the ideal "
            "plant's, and the file's runs are on another plant; expected plant: ideal"
        )
    plans = [(solver, solver, setup.stack) for solver in solvers]
    plans.append(("arm alone", "sns", arm_alone_stack(setup.stack, setup.q0)))
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch) if out is None else out
        runs = tuple(
            _run(setup, polygon, label, solver, stack, folder, progress)
            for label, solver, stack in plans
        )
    twin = None
    if physics:
        if progress is not None:
            progress(f"{TWIN_SOLVER} on the twin")
        twin = _twin_run(config, next(run for run in runs if run.label == TWIN_SOLVER))
    return WholeBodyReport(setup, polygon, runs, time.perf_counter() - started, twin)


def _twin_run(config: Path, ideal: WholeBodyRun) -> WholeBodyTwin:
    """The scenario of ``config`` with :data:`TWIN_SOLVER` on its twin (``plant: mujoco``)."""
    # The file was read once already (load_tree_simulation): a mapping of sections.
    data = Section(read_yaml(config), str(config), "").data
    simulation = Section(data.get("simulation"), str(config), "simulation").data
    data["simulation"] = {**simulation, "plant": "mujoco"}
    setup = build_tree_simulation(data, str(config))
    if not isinstance(setup.plant, FloatingTreePlant):
        raise ConfigError(
            f"{config}: the physics twin stands a floating base on its soles: expected "
            "robot.floating_base: true"
        )
    started = time.perf_counter()
    run = simulate_stack_physics(
        setup.stack,
        setup.plant,
        setup.q0,
        solver=TWIN_SOLVER,
        rate_hz=setup.rate_hz,
        duration=setup.time,
        engine=setup.engine,
        label=f"{TWIN_SOLVER} on the twin",
        judge_by=setup.judged_tree,
    )
    return WholeBodyTwin(run, ideal, time.perf_counter() - started)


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
    run = setup.run_to_csv(
        folder / f"{label.replace(' ', '_')}.csv",
        stack=stack,
        solver=solver,
        label=label,
        progress=None if progress is None else progress(label),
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
    if report.twin is not None:
        record["twin"] = report.twin.record()
    (out / "metrics.json").write_text(json.dumps(_finite(record), indent=2, allow_nan=False) + "\n")
    (out / "report.md").write_text(_markdown(report, record))
    _figure(report, out / "wholebody.png")
    if report.twin is not None:
        _twin_figure(report.twin, out / TWIN_FIGURE)
    return record


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float as None: JSON has no infinity.

    A stance's CoM margin is -inf while no foot touches the floor.
    """
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(item) for item in value]
    return value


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
    ]
    if report.twin is not None:
        lines += [
            "## On the physics twin",
            "",
            *report.twin.words(),
            "",
            f"![CoM margin, normal forces, feet drift, hand error on the twin]({TWIN_FIGURE})",
            "",
        ]
    lines += [f"Wall time {report.wall_time:.1f} s.", ""]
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


def _twin_figure(twin: WholeBodyTwin, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")  # files only, as pyclik.plotting
    import matplotlib.pyplot as plt

    stance = twin.stance
    figure, axes = plt.subplots(2, 2, figsize=(12, 8), layout="constrained")
    margin, forces, drift, hand = axes.ravel()
    floor = 1e-12  # a log axis draws no zero
    touching = np.isfinite(stance.margin)
    margin.plot(stance.time[touching], stance.margin[touching] * 1e3, lw=0.9)
    margin.axhline(0.0, color="k", lw=0.8, ls=":")
    for f, foot in enumerate(stance.feet):
        forces.plot(stance.time, stance.normal_forces[:, f], lw=0.8, label=foot)
    forces.plot(stance.time, stance.carried, "k", lw=0.9, label="sum")
    forces.axhline(stance.weight, color="k", lw=0.8, ls=":", label="m g")
    t_twin = twin.physics.run.series.time
    t_ideal = twin.ideal.run.series.time
    drift.semilogy(
        t_twin, np.maximum(worst_sole(twin.physics.run, "position"), floor), label="twin"
    )
    drift.semilogy(t_ideal, np.maximum(twin.ideal.feet("position"), floor), label="ideal plant")
    hand.semilogy(t_twin, np.maximum(twin.hand(), floor), label="twin")
    hand.semilogy(t_ideal, np.maximum(twin.ideal.hand("position"), floor), label="ideal plant")
    hand.axhline(HAND_TOLERANCE, color="k", lw=0.8, ls=":")
    for lost in stance.contact_lost.values():
        for axis in axes.ravel():
            axis.axvline(lost, color="r", lw=0.7, ls="--")
    for axis, title, ylabel in (
        (margin, "(a) CoM margin in the loaded soles' polygon, a foot lost: red", "margin [mm]"),
        (forces, "(b) floor's normal force on each foot, m g dotted", "force [N]"),
        (drift, "(c) feet drift (worst sole)", "position [m]"),
        (hand, "(d) hand position error, goal dotted", "‖p_d − p‖ [m]"),
    ):
        axis.set_title(title)
        axis.set_xlabel("t [s]")
        axis.set_ylabel(ylabel)
        axis.grid(True, alpha=0.3)
        if axis is not margin:
            axis.legend(fontsize=7)
    verdict = "stood" if stance.stood else "did not stand"
    figure.suptitle(f"{twin.ideal.label} on the physics twin: Talos {verdict}")
    figure.savefig(path, dpi=110)
    plt.close(figure)
