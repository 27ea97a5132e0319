"""Crossing hands: the humanoid's two hands swap sides in front of its torso.

The scenario is the simulation file ``pyclik/data/crossing.yaml``: the paper's humanoid
(:func:`~pyclik.paper.humanoid.humanoid_tree`, 14 joints) with its collision shapes
(:func:`~pyclik.paper.humanoid.humanoid_shapes`: a capsule per arm link, a torso box), each
hand on a straight line to a point past the body's mid-plane on the other side, the two
points at the same height and depth, so that the lines cross and the hands meet; the
posture the level below; the joints' limits hard; the file's ``collision.limit`` a
:class:`~pyclik.limits.collision.CollisionLimit`, which keeps every checked pair of
shapes ``margin`` apart.

:func:`crossing_report` runs it with each solver twice: without the collision limit, where
the arms must pass through each other (a pair's signed distance below zero, else the
scenario shows nothing), and with it, where every pair's distance must stay at least the
margin, to :func:`distance_tolerance`. Every sample is measured (not only those kept for
the figure): each pair's distance, the hands' errors, the joints against their limits. It
also starts the scenario in the free run's deepest penetration, which the file's
``simulation.q0`` check must refuse, naming the pair and the distance.
:func:`write_crossing` writes ``report.md``, ``metrics.json``, ``crossing.png`` and each
run's ``*.csv``.
"""

from __future__ import annotations

import copy
import json
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pyclik.config import TreeSimulationSetup, build_tree_simulation, load_tree_simulation
from pyclik.errors import ConfigError
from pyclik.files import Section, read_yaml
from pyclik.limits import CollisionLimit
from pyclik.robot.configuration import Configuration
from pyclik.sim.stack_run import StackRun, StackSeries
from pyclik.sim.verdict import Verdict
from pyclik.stack import Stack
from pyclik.stack.hold import HOLD_TOLERANCE
from pyclik.typing import FloatArray

SCENARIO = Path(__file__).resolve().parent.parent / "data" / "crossing.yaml"
"""The shipped scenario's simulation file."""

HAND_TASKS = ("right hand", "left hand")
"""Names of the tasks that move the hands across."""

SOLVERS = ("sns", "qp")
"""The scenario's solvers."""


def distance_tolerance(limit: CollisionLimit, dt: float) -> float:
    """How far below the margin a pair may come with ``limit`` at period ``dt`` [s], in [m].

    The stack's hold (:mod:`pyclik.stack.hold`) lets a period end up to ``HOLD_TOLERANCE``
    below where the rows leave a pair to first order; once a pair is that little below
    the margin, its damper row asks it back at the rate ξ, so the gap ``s = d − d_s`` obeys
    ``s⁺ ≥ s (1 − ξ dt) − HOLD_TOLERANCE``, whose floor is ``−HOLD_TOLERANCE / (ξ dt)``:
    1e-8 m at ξ = 10 1/s and 100 Hz, ``HOLD_TOLERANCE`` itself for one period's rows
    (ξ = 1/dt). As a contact's drift, ``HOLD_TOLERANCE / (K_p dt)``.

    Args:
        limit: The collision limit, whose rate ξ is :meth:`CollisionLimit.rate`.
        dt: Control period [s].
    """
    return HOLD_TOLERANCE / (limit.rate(dt) * dt)


FREE_HAND_TOLERANCE = 1e-3
"""Largest error of a hand without the limit [m]: the lines are within reach, so that what
the limit costs the hands is the limit's alone."""

FAILING_VERDICTS = frozenset({Verdict.DIVERGED, Verdict.STALLED})
"""Verdicts that fail a run. With the limit the hands' errors grow from zero where they
meet at the margin, which the verdict reads as ``held`` by the limit (its rows bind there),
not as diverging."""

Progress = Callable[[str], Callable[[int, int], None] | None]
"""Given a run's label, what to call with (steps done, steps in all) as it runs."""


@dataclass(frozen=True, eq=False)
class CrossingRun:
    """One run of the scenario and what the report reads of it, at every sample.

    Attributes:
        label: The run's name (``sns``, ``qp without limit``, …).
        solver: ``"sns"`` or ``"qp"``.
        limited: Whether the collision limit was in the stack.
        run: The run (its summary over every sample, its kept samples).
        time: Every sample's time, (K,) [s].
        positions: Every sample's configuration, (K, n_q).
        distances: Every checked pair's signed distance at every sample, (K, m) [m].
        hands: Each hand's position error at every sample, (K,) [m], by task name.
    """

    label: str
    solver: str
    limited: bool
    run: StackRun
    time: FloatArray
    positions: FloatArray
    distances: FloatArray
    hands: dict[str, FloatArray]

    def closest(self) -> tuple[float, int, int]:
        """The least distance of any pair [m], that pair's row and the sample's index."""
        k, pair = np.unravel_index(int(np.argmin(self.distances)), self.distances.shape)
        return float(self.distances[k, pair]), int(pair), int(k)

    def record(self, links: Sequence[tuple[str, str]]) -> dict[str, Any]:
        """The run's numbers for ``metrics.json``; ``links`` names each pair's row."""
        closest, pair, k = self.closest()
        summary = self.run.summary
        record: dict[str, Any] = {
            "solver": self.solver,
            "collision_limit": self.limited,
            "verdict": self.run.verdict.to_dict(),
            "closest_distance_m": closest,
            "closest_pair": list(links[pair]),
            "closest_time_s": float(self.time[k]),
            "pair_closest_m": {
                " - ".join(names): float(least)
                for names, least in zip(links, np.min(self.distances, axis=0), strict=True)
            },
        }
        for task, error in self.hands.items():
            key = task.replace(" ", "_")
            record[f"{key}_error_max_m"] = float(np.max(error))
            record[f"{key}_error_final_m"] = float(error[-1])
        record.update(
            limit_violation_samples=summary.limit_violation_samples,
            worst_limit_excess=summary.worst_limit_excess,
            velocity_violation_samples=summary.velocity_violation_samples,
            max_joint_speed=summary.max_joint_speed,
        )
        return record


@dataclass(frozen=True)
class StartRefusal:
    """The scenario started where the arms interpenetrate, and what the file's check said.

    Attributes:
        source: The run and time whose configuration was the start.
        pair: The pair deepest in collision there.
        distance: Its signed distance there [m].
        message: The refusal's one line; empty if the start was taken.
    """

    source: str
    pair: tuple[str, str]
    distance: float
    message: str

    @property
    def names_the_pair(self) -> bool:
        """Whether the start was refused with the pair and its distance."""
        first, second = self.pair
        words = f"links {first!r} and {second!r} start {self.distance:.4g} m apart"
        return "simulation.q0" in self.message and words in self.message

    def record(self) -> dict[str, Any]:
        """The check's numbers for ``metrics.json``."""
        return {
            "start_from": self.source,
            "pair": list(self.pair),
            "distance_m": self.distance,
            "refused": bool(self.message),
            "names_the_pair": self.names_the_pair,
            "message": self.message,
        }


@dataclass(frozen=True, eq=False)
class CrossingReport:
    """The scenario's runs and what they show.

    Attributes:
        setup: The scenario as its file states it.
        limit: Its collision limit.
        runs: Per solver, the run without the limit, then the run with it.
        refusal: The start in the free run's deepest penetration.
        wall_time: Wall time of every run [s].
    """

    setup: TreeSimulationSetup
    limit: CollisionLimit
    runs: tuple[CrossingRun, ...]
    refusal: StartRefusal
    wall_time: float

    @property
    def tolerance(self) -> float:
        """How far below the margin a pair may come with the limit [m] (distance_tolerance)."""
        return distance_tolerance(self.limit, 1.0 / self.setup.rate_hz)

    def pair(self, entry: CrossingRun) -> tuple[str, str]:
        """The links of the pair that came closest in ``entry``."""
        return self.limit.links[entry.closest()[1]]

    def free(self, solver: str) -> CrossingRun:
        """The run of ``solver`` without the limit."""
        return next(entry for entry in self.runs if entry.solver == solver and not entry.limited)

    def degradation(self, entry: CrossingRun) -> dict[str, dict[str, float]]:
        """What the limit costs each hand in ``entry``: its errors less the free run's [m]."""
        free = self.free(entry.solver)
        return {
            task: {
                "max_m": float(np.max(error) - np.max(free.hands[task])),
                "final_m": float(error[-1] - free.hands[task][-1]),
            }
            for task, error in entry.hands.items()
        }

    def failures(self) -> list[str]:
        """Why the scenario does not hold, one sentence each; empty when it does."""
        margin = self.limit.margin
        reasons = []
        for entry in self.runs:
            closest, _, k = entry.closest()
            first, second = self.pair(entry)
            where = f"links {first!r} and {second!r} at t = {entry.time[k]:.2f} s"
            if entry.limited and closest < margin - self.tolerance:
                reasons.append(
                    f"{entry.label}: {where} came {closest:.6g} m apart, closer than the margin "
                    f"{margin:g} m"
                )
            if not entry.limited:
                if closest >= 0.0:
                    reasons.append(
                        f"{entry.label}: no pair penetrates (closest {closest:.3g} m, {where}): "
                        "the scenario does not drive the arms through each other"
                    )
                worst = max(float(np.max(error)) for error in entry.hands.values())
                if worst > FREE_HAND_TOLERANCE:
                    reasons.append(
                        f"{entry.label}: a hand missed its line by {worst:.3g} m "
                        f"(> {FREE_HAND_TOLERANCE:g} m): the paths are not within reach"
                    )
            verdict = entry.run.verdict
            if verdict.verdict in FAILING_VERDICTS:
                reasons.append(f"{entry.label}: {verdict.verdict}: {'; '.join(verdict.reasons)}")
            summary = entry.run.summary
            for count, what in (
                (summary.limit_violation_samples, "a position limit"),
                (summary.velocity_violation_samples, "a speed limit"),
            ):
                if count:
                    reasons.append(f"{entry.label}: {count} samples past {what}")
        refusal = self.refusal
        if not refusal.names_the_pair:
            said = f"refused with: {refusal.message}" if refusal.message else "taken"
            reasons.append(
                f"a start {refusal.distance:.3g} m deep in collision ({refusal.source}) was "
                f"{said}; expected simulation.q0 refused naming links {refusal.pair[0]!r} and "
                f"{refusal.pair[1]!r}"
            )
        return reasons


def crossing_report(
    config: Path = SCENARIO,
    solvers: Sequence[str] = SOLVERS,
    out: Path | None = None,
    progress: Progress | None = None,
) -> CrossingReport:
    """Run the scenario of ``config`` with each of ``solvers``, without and with the limit.

    Args:
        config: A crossing simulation file (the shipped one by default): a
            ``collision.limit`` and tasks named as :data:`HAND_TASKS`.
        solvers: The runs' solvers, among :data:`SOLVERS`.
        out: A folder to write each run's CSV into (``sns_without_limit.csv``,
            ``sns.csv``, …); None writes them to a temporary folder.
        progress: Called with each run's label; what it returns gets the run's progress.

    Raises:
        ConfigError: A bad file, or one without the collision limit or the hands' tasks.
        InvalidInputError: What a run refuses before its first step.
    """
    started = time.perf_counter()
    setup = load_tree_simulation(config)
    limit = _limit_of(setup, config)
    free = _without(setup.stack, limit)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch) if out is None else out
        runs = tuple(
            _run(setup, limit, label, solver, stack, limited, folder, progress)
            for solver in solvers
            for label, stack, limited in (
                (f"{solver} without limit", free, False),
                (solver, setup.stack, True),
            )
        )
    refusal = _start_in_collision(config, limit, runs[0])
    return CrossingReport(setup, limit, runs, refusal, time.perf_counter() - started)


def _limit_of(setup: TreeSimulationSetup, config: Path) -> CollisionLimit:
    """The scenario's collision limit; a one-line error if it is not a crossing file."""
    limits = [limit for limit in setup.stack.limits if isinstance(limit, CollisionLimit)]
    names = {task.name for task in setup.stack.tasks}
    if not limits or not set(HAND_TASKS) <= names:
        raise ConfigError(
            f"{config}: expected a crossing file: collision.limit and tasks named "
            + " and ".join(repr(task) for task in HAND_TASKS)
        )
    return limits[0]


def _without(stack: Stack, limit: CollisionLimit) -> Stack:
    """``stack`` without ``limit``: the same tasks, constraints and other limits."""
    return Stack(
        stack.tree,
        stack.levels,
        constraints=stack.constraints,
        limits=[other for other in stack.limits if other is not limit],
        threshold=stack.threshold,
        damping_sq=stack.damping_sq,
        curvature_compensation=stack.curvature_compensation,
    )


def _run(
    setup: TreeSimulationSetup,
    limit: CollisionLimit,
    label: str,
    solver: str,
    stack: Stack,
    limited: bool,
    folder: Path,
    progress: Progress | None,
) -> CrossingRun:
    """One run of ``stack``, its CSV into ``folder``, every sample's distances measured."""
    tree = stack.tree
    chunks: list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]] = []

    def measure(part: StackSeries) -> None:
        distances = [limit.distances(Configuration(tree, q)) for q in part.positions]
        chunks.append((part.time, part.positions, np.array(distances), part.errors))

    run = setup.run_to_csv(
        folder / f"{label.replace(' ', '_')}.csv",
        stack=stack,
        solver=solver,
        label=label,
        progress=None if progress is None else progress(label),
        on_chunk=measure,
    )
    time, positions, distances, errors = (
        np.concatenate([part[i] for part in chunks]) for i in range(4)
    )
    channels = run.layout.channels
    hands = {
        task: errors[:, c]
        for task in HAND_TASKS
        for c, channel in enumerate(channels)
        if channel.task == task and channel.quantity == "position"
    }
    return CrossingRun(label, solver, limited, run, time, positions, distances, hands)


def _start_in_collision(config: Path, limit: CollisionLimit, free: CrossingRun) -> StartRefusal:
    """The scenario of ``config`` started at ``free``'s deepest penetration, as a file."""
    distance, pair, k = free.closest()
    data = copy.deepcopy(Section(read_yaml(config), str(config), "").data)
    simulation = Section(data.get("simulation"), str(config), "simulation").data
    data["simulation"] = {**simulation, "q0": free.positions[k].tolist()}
    try:
        build_tree_simulation(data, str(config))
    except ConfigError as refused:
        message = str(refused)
    else:
        message = ""
    source = f"{free.label} at t = {free.time[k]:.2f} s"
    return StartRefusal(source, limit.links[pair], distance, message)


def write_crossing(report: CrossingReport, out: Path, *, plot: bool = True) -> dict[str, Any]:
    """Write ``metrics.json``, ``report.md`` and (with ``plot``) ``crossing.png`` into ``out``.

    Returns:
        The record written to ``metrics.json``.
    """
    failures = report.failures()
    setup, limit = report.setup, report.limit
    record = {
        "scenario": SCENARIO.name,
        "robot": setup.stack.tree.name,
        "velocity_dof": setup.stack.tree.n_v,
        "levels": len(setup.stack.levels),
        "engine": setup.engine,
        "collision": {
            "pairs": [list(pair) for pair in limit.links],
            "margin_m": limit.margin,
            "influence_m": limit.influence,
            "gain_per_s": limit.gain,
        },
        "goals": {
            "closest_with_limit_min_m": limit.margin - report.tolerance,
            "distance_tolerance_m": report.tolerance,
            "closest_without_limit_below_m": 0.0,
            "hand_error_without_limit_max_m": FREE_HAND_TOLERANCE,
        },
        "runs": {entry.label: entry.record(limit.links) for entry in report.runs},
        "degradation": {
            entry.label: report.degradation(entry) for entry in report.runs if entry.limited
        },
        "start_in_collision": report.refusal.record(),
        "holds": not failures,
        "failures": failures,
        "wall_time_s": report.wall_time,
    }
    (out / "metrics.json").write_text(json.dumps(record, indent=2, allow_nan=False) + "\n")
    (out / "report.md").write_text(_markdown(report, record, plot))
    if plot:
        _figure(report, out / "crossing.png")
    return record


def _mm(value: float) -> str:
    return f"{value * 1e3:.4g}"


def _markdown(report: CrossingReport, record: dict[str, Any], plot: bool) -> str:
    setup, limit = report.setup, report.limit
    tree = setup.stack.tree
    lines = [
        "# Crossing hands: the humanoid's arms kept apart",
        "",
        f"{tree.name}, {tree.n_v} joints, {len(setup.stack.levels)} levels (both hands' "
        f"positions, then the posture), {setup.rate_hz:g} Hz, engine {setup.engine}. Each hand "
        "follows a line past the body's mid-plane; the lines cross. The collision limit keeps "
        f"{limit.rows} pairs of shapes {limit.margin:g} m apart (influence {limit.influence:g} "
        f"m); every joint's position and speed limits are hard.",
        "",
        "| run | verdict | closest [mm] | closest − margin [m] | pair | at [s] | "
        "right hand max / final [mm] | left hand max / final [mm] | limit / speed violations |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, run in record["runs"].items():
        lines.append(
            f"| {label} | {run['verdict']['verdict']} | {run['closest_distance_m'] * 1e3:.4g} | "
            f"{run['closest_distance_m'] - limit.margin:+.2e} | "
            f"{' - '.join(run['closest_pair'])} | {run['closest_time_s']:.2f} | "
            f"{_mm(run['right_hand_error_max_m'])} / {_mm(run['right_hand_error_final_m'])} | "
            f"{_mm(run['left_hand_error_max_m'])} / {_mm(run['left_hand_error_final_m'])} | "
            f"{run['limit_violation_samples']} / {run['velocity_violation_samples']} |"
        )
    lines += ["", "What the limit costs the hands (its run's errors less the free run's):", ""]
    for label, hands in record["degradation"].items():
        costs = "; ".join(
            f"{task} {_mm(cost['max_m'])} mm at most, {_mm(cost['final_m'])} mm at the end"
            for task, cost in hands.items()
        )
        lines.append(f"- {label}: {costs}.")
    refusal = record["start_in_collision"]
    lines += [
        "",
        f"Started in collision ({refusal['start_from']}, links {refusal['pair'][0]!r} and "
        f"{refusal['pair'][1]!r} {refusal['distance_m']:.4g} m apart): "
        + (f"refused: `{refusal['message']}`" if refusal["refused"] else "NOT refused"),
        "",
        "Verdict: " + ("the scenario holds." if record["holds"] else "the scenario DOES NOT HOLD:"),
        *[f"- {reason}" for reason in record["failures"]],
        "",
    ]
    if plot:
        lines += ["![closest distance and hand errors, with and without limit](crossing.png)", ""]
    lines += [f"Wall time {report.wall_time:.1f} s.", ""]
    return "\n".join(lines)


def _figure(report: CrossingReport, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")  # files only, as pyclik.plotting
    import matplotlib.pyplot as plt

    limit = report.limit
    figure, axes = plt.subplots(2, 2, figsize=(12, 8), layout="constrained")
    closest, pairs, right, left = axes.ravel()
    floor = 1e-12  # a log axis draws no zero
    for entry in report.runs:
        style = "-" if entry.limited else "--"
        closest.plot(
            entry.time, np.min(entry.distances, axis=1) * 1e3, style, lw=1.0, label=entry.label
        )
        for axis, task in ((right, HAND_TASKS[0]), (left, HAND_TASKS[1])):
            axis.semilogy(
                entry.time, np.maximum(entry.hands[task], floor), style, lw=1.0, label=entry.label
            )
    shown = next(entry for entry in report.runs if entry.limited)
    near = np.flatnonzero(np.min(shown.distances, axis=0) < limit.influence)
    for row in near:
        pairs.plot(
            shown.time, shown.distances[:, row] * 1e3, lw=0.9, label=" - ".join(limit.links[row])
        )
    for axis in (closest, pairs):
        axis.axhline(limit.margin * 1e3, color="k", lw=0.8, ls=":", label="margin")
        axis.axhline(0.0, color="r", lw=0.6, ls=":")
    for axis, title, ylabel in (
        (closest, "(a) closest pair's distance (dashed: without limit)", "distance [mm]"),
        (pairs, f"(b) {shown.label}: the pairs within the influence distance", "distance [mm]"),
        (right, "(c) right hand's position error", "‖p_d − p‖ [m]"),
        (left, "(d) left hand's position error", "‖p_d − p‖ [m]"),
    ):
        axis.set_title(title)
        axis.set_xlabel("t [s]")
        axis.set_ylabel(ylabel)
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=7)
    figure.suptitle(f"{report.setup.stack.tree.name}: hands crossing, with and without the limit")
    figure.savefig(path, dpi=110)
    plt.close(figure)
