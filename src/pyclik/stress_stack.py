"""The stress suite of stacks: random trees, tasks and limits, and what every run must keep.

A front end, beside the single-arm suite :mod:`pyclik.stress` and in its terms. Each run
draws

- a tree: the paper's humanoid (both arms, 14 joints), Talos's two arms on its torso (14
  joints) or the Franka Panda (7 joints, its fingers removed), the last two from
  example-robot-data's URDFs where that wheel is installed;
- random limits on it: narrow (1 mrad) to full turns, some joints unlimited, speeds from 0.2
  to 5 rad/s, half the runs an acceleration limit (:class:`~pyclik.limits.JointBox`);
- a random stack: one to three levels of frame tasks (pose, position or orientation of any
  moving frame), relative frame tasks (between two frames a joint connects), joint tasks
  and postures, with targets from random configurations, a gain per task of
  ``K_p dt`` in :data:`pyclik.stress.GAIN_DT_RANGE`, weights from 0.1 to 10; no level with
  more rows than the joints that move it (the stack refuses those before the first step);
- a period dt in :data:`pyclik.stress.DT_RANGE`, a start inside the limits or (a quarter of
  the runs) outside some of them, and the solver: SNS or the QP;

and runs :data:`STEPS` steps of the compiled stack step on the ideal plant (the integrated
reference ``q_k+1 = q_k + v_k dt`` is what is commanded), :data:`GROUP_RUNS` runs at a time
through :func:`pyclik.sim.stack_batch.simulate_stack_batch`, which records each step. Each
run is checked for what :mod:`pyclik.stress` checks, on the commanded reference:

- **position**: from a start inside, no sample past a limit by more than
  :data:`~pyclik.stress.TOLERANCE`; a joint that starts outside never moves further out;
- **velocity**: no ``|v_j|`` above its limit;
- **acceleration**: with an acceleration limit, no ``|v_k − v_k−1|/dt`` above it at a step k
  computed with every joint inside at samples k − 1 and k (v_−1 = 0);
- **finite**: no step raises for a non-finite v, and the QP always finds its solution;
- **reported**: no silent run. A run ends with every task met (its errors within
  :data:`~pyclik.stress.TRACKING_POSITION` [m] and :data:`~pyclik.stress.TRACKING_ANGLE`
  [rad] per position, orientation or joint row) or converging (each error falls at least
  at half the rate ``K_p dt`` designs, :func:`pyclik.stress.contracts`, over the last tenth
  of the steps), or the step's diagnostics report a level in the last
  :data:`~pyclik.stress.REPORT_WINDOW` of the steps: scaled below 1, dropped or damped
  (SNS), or not met (its residual ``‖diag(sqrt(w)) (J v − v_d)‖`` above
  :data:`RESIDUAL_TOLERANCE` of its task velocity; every solver).

Level by level, a level can stall while its own step meets it exactly: the sampled loop
drifts off a task met at the velocity level when the levels below move the joints fast in
its null space (a second-order drift, about ``|v|² dt²`` per step). Such levels, in runs
where another level reports, are counted apart (``stalled_beside_report``), for
information.

Run ``python -m pyclik.stress_stack --runs 10000`` (``make stress-tasks``) for the summary,
which is written into the checkout's ``docs/benchmarks.md``, section ``stress_stack``
(``--no-write``: printed only).
"""

from __future__ import annotations

import argparse
import math
import time
import xml.etree.ElementTree as ElementTree
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.errors import InvalidInputError
from pyclik.files import package_file
from pyclik.limits import JointBox
from pyclik.paper.humanoid import humanoid_tree
from pyclik.robot.chain import SerialChain
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.sim.stack_batch import RecordedSteps, StackRunState, simulate_stack_batch
from pyclik.sim.verdict import tenth
from pyclik.stack import Stack
from pyclik.stress import (
    DT_RANGE,
    GAIN_DT_RANGE,
    REPORT_WINDOW,
    TOLERANCE,
    TRACKING_ANGLE,
    TRACKING_POSITION,
    contracts,
    log_uniform,
)
from pyclik.tasks import FrameTask, JointTask, PostureTask, RelativeFrameTask
from pyclik.tasks.base import Task
from pyclik.tasks.frame import FrameRows
from pyclik.typing import FloatArray

STEPS = 200
"""Control steps per run."""

SOLVERS = ("sns", "qp")
"""The compiled stack's solvers, drawn evenly."""

RESIDUAL_TOLERANCE = 1e-6
"""A level's residual above this fraction of its weighted task velocity reports it unmet."""

MAX_LEVELS = 3
"""Most priority levels of a random stack."""

MAX_TASKS_PER_LEVEL = 3
"""Most tasks drawn for one level."""

GROUP_RUNS = 1000
"""Runs drawn and run together (one batch): their recorded steps are a few MB."""

PANDA_FINGERS = ("panda_leftfinger", "panda_rightfinger")
"""The Panda's finger links: one finger mimics the other, which a tree refuses."""

Progress = Callable[[str], None]


# -- the trees -------------------------------------------------------------------------------


def example_robot(relative: str) -> Path | None:
    """A file of example-robot-data's ``robots`` folder, None without the wheel."""
    try:
        return package_file("example-robot-data", relative)
    except InvalidInputError:
        return None


def urdf_without(text: str, links: Sequence[str], header: str = "") -> str:
    """The URDF ``text`` without ``links``, the joints to them and every visual or collision.

    Args:
        text: A URDF document.
        links: Links to drop with the joints whose child they are.
        header: An element to put first in the robot (such as MuJoCo's ``<mujoco>``
            extension), or nothing.
    """
    robot = ElementTree.fromstring(text)
    for element in list(robot):
        child = element.find("child")
        dropped_link = element.tag == "link" and element.get("name") in links
        to_dropped = element.tag == "joint" and child is not None and child.get("link") in links
        if dropped_link or to_dropped:
            robot.remove(element)
    for link in robot.iter("link"):
        for shape in [*link.findall("visual"), *link.findall("collision")]:
            link.remove(shape)
    if header:
        robot.insert(0, ElementTree.fromstring(header))
    return ElementTree.tostring(robot, encoding="unicode")


def panda_urdf(header: str = "") -> str | None:
    """The Panda's URDF up to its hand (no fingers, no meshes); None without the wheel."""
    path = example_robot("panda_description/urdf/panda.urdf")
    return None if path is None else urdf_without(path.read_text(), PANDA_FINGERS, header)


def stress_trees() -> tuple[list[KinematicTree], list[str]]:
    """The trees of the suite, and the ones left out (example-robot-data not installed)."""
    trees = [humanoid_tree()]
    talos = example_robot("talos_data/robots/talos_reduced.urdf")
    panda = panda_urdf()
    if talos is None or panda is None:
        return trees, ["Talos's arms", "Panda"]
    arms = [
        SerialChain.from_urdf(talos, base="torso_2_link", tip=f"arm_{side}_7_link", name=side)
        for side in ("left", "right")
    ]
    trees.append(
        KinematicTree.from_chains(
            arms, name="talos_arms", base="torso_2_link", tool_frames=["left_hand", "right_hand"]
        )
    )
    trees.append(KinematicTree.from_urdf(panda, name="panda"))
    return trees, []


def random_limits(rng: np.random.Generator, tree: KinematicTree) -> KinematicTree:
    """``tree`` with random limits, as :mod:`pyclik.stress` draws them for the arm."""
    n = tree.joint_count
    wide = rng.random() < 0.5
    centre = rng.uniform(-0.3, 0.3, n) if wide else rng.uniform(-1.5, 1.5, n)
    width = log_uniform(rng, (math.pi, 2.0 * math.pi) if wide else (1e-3, 2.0 * math.pi), n)
    free = rng.random(n) < 0.1
    return replace(
        tree,
        lower=np.where(free, -np.inf, centre - width / 2.0),
        upper=np.where(free, np.inf, centre + width / 2.0),
        velocity_limits=log_uniform(rng, (0.2, 5.0), n),
    )


def _drawing_range(tree: KinematicTree) -> tuple[FloatArray, FloatArray]:
    """The limits, [−π, π] where a joint has none."""
    return (
        np.where(np.isfinite(tree.lower), tree.lower, -math.pi),
        np.where(np.isfinite(tree.upper), tree.upper, math.pi),
    )


def random_start(rng: np.random.Generator, tree: KinematicTree) -> FloatArray:
    """Inside the limits, or (a quarter of the draws) up to 0.5 rad outside some of them."""
    low, high = _drawing_range(tree)
    q: FloatArray = rng.uniform(low, high)
    if rng.random() < 0.25:
        n = tree.joint_count
        out = rng.random(n) < 0.4
        above = rng.random(n) < 0.5
        beyond = rng.uniform(0.0, 0.5, n)
        q = np.where(out & above, high + beyond, np.where(out, low - beyond, q))
    return q


# -- the stacks ------------------------------------------------------------------------------


def _moving_frames(tree: KinematicTree) -> list[str]:
    return [name for f, name in enumerate(tree.frame_names) if tree.frame_joints[f] >= 0]


def random_task(
    rng: np.random.Generator, tree: KinematicTree, target_at: Configuration, dt: float, name: str
) -> Task:
    """One task of a random kind, ``name``, its target taken at ``target_at``; gain, weight."""
    gain = float(log_uniform(rng, GAIN_DT_RANGE, 1)[0]) / dt
    weight = float(log_uniform(rng, (0.1, 10.0), 1)[0])
    frames = _moving_frames(tree)
    kind = rng.random()
    rows = ("pose", "position", "orientation")[int(rng.integers(3))]
    if kind < 0.45:
        frame = frames[int(rng.integers(len(frames)))]
        return FrameTask(
            frame, target_at.frame_pose(frame), rows=rows, gain=gain, weight=weight, name=name
        )
    if kind < 0.65:
        while True:
            a, b = rng.choice(len(frames), size=2, replace=False)
            joint_a = tree.frame_joints[tree.frame_index(frames[a])]
            if joint_a != tree.frame_joints[tree.frame_index(frames[b])]:
                break
        relative = target_at.relative_pose(frames[a], frames[b])
        return RelativeFrameTask(
            frames[a], frames[b], relative, rows=rows, gain=gain, weight=weight, name=name
        )
    q = target_at.joint_positions
    if kind < 0.85:
        count = int(rng.integers(1, tree.joint_count + 1))
        joints = sorted(rng.choice(tree.joint_count, size=count, replace=False))
        return JointTask(
            [tree.joint_names[j] for j in joints], q[joints], gain=gain, weight=weight, name=name
        )
    return PostureTask(tree, q, gain=gain, weight=weight, name=name)


def random_stack(rng: np.random.Generator, tree: KinematicTree, dt: float, solver: str) -> Stack:
    """Random levels of random tasks (module docstring) and the joint box.

    A task that would give its level more rows than joint velocities that move it goes to
    the next level instead, so that the stack passes its own checks.
    """
    low, high = _drawing_range(tree)
    # Every target from one configuration inside the limits (the tasks agree and can all be
    # met), or each from its own, inside the limits or anywhere (they may conflict).
    draw = rng.random()
    shared = rng.uniform(low, high)
    levels: list[list[Task]] = []
    for _ in range(int(rng.integers(1, MAX_LEVELS + 1))):
        level: list[Task] = []
        columns: set[int] = set()
        for _ in range(int(rng.integers(1, MAX_TASKS_PER_LEVEL + 1))):
            if draw < 0.4:
                q = shared
            elif draw < 0.7:
                q = rng.uniform(low, high)
            else:
                q = rng.uniform(-math.pi, math.pi, low.size)
            # Named apart: a run's columns are told apart by name (two may share a frame).
            name = f"level {len(levels)} task {len(level)}"
            task = random_task(rng, tree, Configuration(tree, q), dt, name)
            moved = columns | {int(c) for c in task.columns(tree)}
            if sum(t.rows for t in level) + task.rows <= len(moved):
                level.append(task)
                columns = moved
        if level:
            levels.append(level)
    if not levels:
        levels.append([PostureTask(tree, gain=1.0 / dt)])
    acceleration = float(log_uniform(rng, (1.0, 300.0), 1)[0]) if rng.random() < 0.5 else None
    # The QP weighs every task: its δ small beside the weights; SNS damps near singularities.
    damping_sq = 1e-9 if solver == "qp" else float(log_uniform(rng, (1e-6, 1e-1), 1)[0])
    return Stack(tree, levels, limits=[JointBox(acceleration)], damping_sq=damping_sq)


# -- one run and its checks ------------------------------------------------------------------


@dataclass
class RunOutcome:
    """What one run did: the properties of the module docstring."""

    position: bool = False
    velocity: bool = False
    acceleration: bool = False
    non_finite: bool = False
    silent: bool = False
    stalled_beside_report: bool = False
    tracking: bool = False
    converging: bool = False
    reported_by_scale: bool = False
    reported_by_residual: bool = False
    scaled: bool = False
    outside: bool = False
    message: str = ""


def _row_groups(task: Task) -> list[tuple[slice, float]]:
    """Each group of a task's rows with the tracking tolerance of its unit."""
    mode = getattr(task, "mode", None)
    if mode is None:
        return [(slice(0, task.rows), TRACKING_ANGLE)]
    if mode == FrameRows.POSE:
        return [(slice(0, 3), TRACKING_POSITION), (slice(3, 6), TRACKING_ANGLE)]
    tolerance = TRACKING_POSITION if mode == FrameRows.POSITION else TRACKING_ANGLE
    return [(slice(0, 3), tolerance)]


@dataclass(frozen=True)
class StackDraw:
    """One run of the suite as drawn: its stack, solver, start and period.

    Attributes:
        stack: The tasks and limits, on the tree with the run's limits.
        solver: ``"sns"`` or ``"qp"``.
        start: The start q (n,).
        dt: The control period [s].
    """

    stack: Stack
    solver: str
    start: FloatArray
    dt: float


def simulate_stacks(draws: Sequence[StackDraw], steps: int) -> list[RunOutcome]:
    """``steps`` compiled steps of each run on the ideal plant, checked (module docstring).

    The runs go through :func:`~pyclik.sim.stack_batch.simulate_stack_batch`, whole in
    compiled loops over the cores, each recording its steps; the checks read them.
    """
    batch = simulate_stack_batch(
        [draw.stack for draw in draws],
        [draw.start for draw in draws],
        solver=[draw.solver for draw in draws],
        rate_hz=[1.0 / draw.dt for draw in draws],
        duration=[(steps - 1) * draw.dt for draw in draws],
        record=True,
        # The checks read the joints, velocities and raw outputs, never the poses.
        record_poses=False,
    )
    return [
        check_run(draw.stack, batch.states[i], batch.steps(i), steps)
        for i, draw in enumerate(draws)
    ]


def simulate_stack(
    stack: Stack, solver: str, start: FloatArray, dt: float, steps: int
) -> RunOutcome:
    """One run of :func:`simulate_stacks`."""
    return simulate_stacks([StackDraw(stack, solver, start, dt)], steps)[0]


@dataclass(frozen=True)
class LimitCheck:
    """What a run did with its joints' limits (module docstring), and its worst numbers.

    Attributes:
        position: Past a position limit from inside, or further out from outside.
        velocity: A speed above its limit.
        acceleration: An acceleration above its limit at a step computed inside.
        outside: Whether the run started outside a limit.
        worst_excess: The largest excess past a position limit at a sample [rad or m].
        worst_speed_ratio: The largest ``|v_j|`` over its limit.
    """

    position: bool
    velocity: bool
    acceleration: bool
    outside: bool
    worst_excess: float
    worst_speed_ratio: float


def check_limits(stack: Stack, q: FloatArray, velocities: FloatArray, dt: float) -> LimitCheck:
    """The limit properties of a run on ``stack``'s tree (module docstring).

    Args:
        stack: The run's stack: its tree's limits, its joint box's acceleration limits.
        q: The configuration at every sample, the state after the last step included,
            (K + 1, n_q); a floating base's part is not judged.
        velocities: Each step's v, (K, n_v).
        dt: The control period [s].
    """
    tree = stack.tree
    joints = q[:, tree.n_q - tree.joint_count :]
    speeds = velocities[:, tree.n_v - tree.joint_count :]
    boxes = [limit for limit in stack.limits if isinstance(limit, JointBox)]
    accelerations = boxes[0].accelerations(tree) if boxes else np.full(tree.joint_count, np.inf)
    ran = speeds.shape[0]
    excess = np.maximum(np.maximum(tree.lower - joints, joints - tree.upper), 0.0)
    outside = bool(np.any(excess[0] > 0.0))
    inside = ~np.any(excess[:ran] > TOLERANCE, axis=1)
    was_inside = np.concatenate([[not outside], inside])[:ran]
    jumps = np.abs(np.diff(speeds, axis=0, prepend=np.zeros((1, tree.joint_count)))) / dt
    grown, before = excess[1:], excess[:-1]
    return LimitCheck(
        position=bool(
            (not outside and np.any(grown > TOLERANCE)) or np.any(grown > before + TOLERANCE)
        ),
        velocity=bool(np.any(np.abs(speeds) > tree.velocity_limits + TOLERANCE)),
        acceleration=bool(np.any(jumps[was_inside & inside] > accelerations + TOLERANCE)),
        outside=outside,
        worst_excess=float(np.max(excess, initial=0.0)),
        worst_speed_ratio=float(np.max(np.abs(speeds) / tree.velocity_limits, initial=0.0)),
    )


def check_run(
    stack: Stack, state: StackRunState, recorded: RecordedSteps, steps: int
) -> RunOutcome:
    """The properties of the module docstring, of a run of ``steps`` steps as it ran."""
    dt = 1.0 / state.rate_hz
    outcome = RunOutcome()
    # q at every sample the steps reached: the recorded ones, then the state after the last.
    q = np.vstack([recorded.series.positions, state.q])
    limits = check_limits(stack, q, recorded.series.velocities, dt)
    outcome.position, outcome.velocity = limits.position, limits.velocity
    outcome.acceleration, outcome.outside = limits.acceleration, limits.outside
    failure = state.failed_step()
    if failure is not None:
        outcome.non_finite = True
        outcome.message = failure
        return outcome
    layout = state.compiled.packed.outputs
    levels = [len(level) for level in stack.levels]
    tasks = stack.tasks
    starts = state.compiled.packed.row_starts

    def task_errors(k: int) -> tuple[FloatArray, ...]:
        errors = recorded.outputs[k, layout.errors]
        return tuple(
            errors[first : first + task.rows] for task, first in zip(tasks, starts, strict=True)
        )

    window_start = steps - math.ceil(REPORT_WINDOW * steps)
    tail = steps - max(2, tenth(steps))
    task_level = np.repeat(np.arange(len(levels)), levels)
    reported = np.zeros(len(levels), dtype=bool)
    late_max = np.zeros(len(tasks))
    for k in range(min(tail, window_start), steps):
        errors = task_errors(k)
        if k >= tail:
            late_max = np.maximum(late_max, [np.linalg.norm(e) for e in errors])
        if k >= window_start:
            outputs = recorded.outputs[k]
            scales = tuple(outputs[: layout.levels]) if state.layout.has_scales else ()
            damping = tuple(outputs[layout.damping][: layout.levels]) if scales else ()
            residuals = tuple(outputs[layout.residuals])
            outcome.scaled |= any(s < 1.0 for s in scales)
            by_scale = _reported_by_scale(len(levels), scales, damping)
            by_residual = _unmet(stack, errors, residuals)
            outcome.reported_by_scale |= bool(np.any(by_scale))
            outcome.reported_by_residual |= bool(np.any(by_residual & ~by_scale))
            reported |= by_scale | by_residual
    final = task_errors(steps - 1)
    window = steps - tail
    met = np.ones(len(levels), dtype=bool)
    settling = np.ones(len(levels), dtype=bool)
    for t, (task, error) in enumerate(zip(tasks, final, strict=True)):
        within = all(np.linalg.norm(error[rows]) <= tol for rows, tol in _row_groups(task))
        # The slowest row's rate: |1 − K_p dt| largest, given as the K_p dt that has it.
        slowest = 1.0 - float(np.max(np.abs(1.0 - task.gain * dt)))
        contracting = contracts(
            np.array([np.linalg.norm(error)]), late_max[t : t + 1], np.array([slowest]), window
        )[0]
        met[task_level[t]] &= within
        settling[task_level[t]] &= within or bool(contracting)
    outcome.tracking = bool(np.all(met))
    outcome.converging = bool(np.all(settling)) and not outcome.tracking
    stalled = np.flatnonzero(~settling & ~reported).tolist()
    outcome.silent = bool(np.any(~settling)) and not np.any(reported)
    outcome.stalled_beside_report = bool(stalled) and bool(np.any(reported))
    if outcome.silent:
        outcome.message = f"levels {stalled} stalled, no level reported"
    return outcome


def _reported_by_scale(
    levels: int, scales: tuple[float, ...], damping: tuple[float, ...]
) -> np.ndarray[tuple[int], np.dtype[np.bool_]]:
    """SNS's report of each level: scaled below 1, dropped or damped (the QP has none)."""
    result: np.ndarray[tuple[int], np.dtype[np.bool_]] = np.zeros(levels, dtype=bool)
    if scales:
        result |= (np.array(scales) < 1.0) | (np.array(damping) > 0.0)
    return result


def _unmet(
    stack: Stack, errors: tuple[FloatArray, ...], residuals: tuple[float, ...]
) -> np.ndarray[tuple[int], np.dtype[np.bool_]]:
    """Each level whose residual is above :data:`RESIDUAL_TOLERANCE` of its task velocity."""
    flags = np.zeros(len(stack.levels), dtype=bool)
    errors_left = iter(errors)
    for k, level in enumerate(stack.levels):
        asked = math.sqrt(
            sum(task.weight * float(np.sum((task.gain * next(errors_left)) ** 2)) for task in level)
        )
        flags[k] = residuals[k] > RESIDUAL_TOLERANCE * asked + 1e-12
    return flags


# -- the suite -------------------------------------------------------------------------------


@dataclass
class StackStressReport:
    """What the suite found; every ``*_violations``, ``non_finite`` and ``silent`` must be 0.

    Attributes:
        runs: Runs drawn, by tree and solver in ``by_case``.
        steps: Steps simulated.
        position_violations: Runs past a position limit from inside, or further out.
        velocity_violations: Runs with a speed over its limit.
        acceleration_violations: Runs with an acceleration over its limit at a step
            computed inside the limits.
        non_finite: Runs whose step raised (a non-finite v, or the QP without a solution).
        silent: Runs with a task neither met nor converging, and no level reported.
        stalled_beside_report: Runs with a level neither met, converging nor reported
            while another level reports (module docstring).
        tracking: Runs with every task met at the end.
        converging: Runs with every task met or converging, not all met.
        reported_by_scale: Runs with a level scaled, dropped or damped at the end (SNS).
        reported_by_residual: Runs with a level not met at the end and reported only by its
            residual.
        scaled: Runs with a level scaled below 1 at the end.
        outside_starts: Runs started outside their limits.
        left_out: Trees left out (example-robot-data not installed).
        by_case: Runs per ``(tree, solver)``.
        failures: The first messages of failed runs, for the table.
        wall_time: Wall time of the suite [s].
    """

    runs: int = 0
    steps: int = 0
    position_violations: int = 0
    velocity_violations: int = 0
    acceleration_violations: int = 0
    non_finite: int = 0
    silent: int = 0
    stalled_beside_report: int = 0
    tracking: int = 0
    converging: int = 0
    reported_by_scale: int = 0
    reported_by_residual: int = 0
    scaled: int = 0
    outside_starts: int = 0
    left_out: list[str] = field(default_factory=list)
    by_case: dict[str, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    wall_time: float = 0.0

    @property
    def violations(self) -> int:
        """Runs that broke a property, summed over the properties."""
        return (
            self.position_violations
            + self.velocity_violations
            + self.acceleration_violations
            + self.non_finite
            + self.silent
        )

    def add(self, outcome: RunOutcome, case: str, steps: int, run: int) -> None:
        """Count run number ``run``."""
        self.runs += 1
        self.steps += steps
        self.by_case[case] = self.by_case.get(case, 0) + 1
        self.position_violations += outcome.position
        self.velocity_violations += outcome.velocity
        self.acceleration_violations += outcome.acceleration
        self.non_finite += outcome.non_finite
        self.silent += outcome.silent
        self.stalled_beside_report += outcome.stalled_beside_report
        self.tracking += outcome.tracking
        self.converging += outcome.converging
        self.reported_by_scale += outcome.reported_by_scale
        self.reported_by_residual += outcome.reported_by_residual
        self.scaled += outcome.scaled
        self.outside_starts += outcome.outside
        if outcome.message and len(self.failures) < 5:
            self.failures.append(f"run {run}, {case}: {outcome.message}")

    def table(self) -> str:
        """The summary as a Markdown table."""
        rows = [
            ("runs", f"{self.runs:,}"),
            ("by tree and solver", ", ".join(f"{k} {v:,}" for k, v in self.by_case.items())),
            ("steps", f"{self.steps:,}"),
            ("position violations", f"{self.position_violations}"),
            ("velocity violations", f"{self.velocity_violations}"),
            ("acceleration violations", f"{self.acceleration_violations}"),
            ("non-finite v or QP without solution", f"{self.non_finite}"),
            ("silent (a task neither met nor converging, no level reported)", f"{self.silent}"),
            (
                "a level stalled, met by its steps, while another reports",
                f"{self.stalled_beside_report}",
            ),
            ("end: every task met / met or converging", f"{self.tracking:,} / {self.converging:,}"),
            (
                "end reported: scaled, dropped or damped (SNS) / by residual only",
                f"{self.reported_by_scale:,} / {self.reported_by_residual:,}",
            ),
            ("scaled at the end (SNS)", f"{self.scaled:,}"),
            ("starts outside the limits", f"{self.outside_starts:,}"),
            ("wall time", f"{self.wall_time:.1f} s"),
        ]
        if self.left_out:
            rows.append(("left out (example-robot-data not installed)", ", ".join(self.left_out)))
        rows += [("failure", message) for message in self.failures]
        lines = ["| property | value |", "|---|---|"]
        lines += [f"| {name} | {value} |" for name, value in rows]
        return "\n".join(lines)


def draw_run(
    trees: Sequence[KinematicTree], seed: int, run: int
) -> tuple[Stack, str, FloatArray, float]:
    """Run ``run``'s stack, solver, start and period dt [s], from its own random stream.

    Each run draws from ``default_rng([seed, run])``, so that any one is drawn again alone.

    Raises:
        InvalidInputError: The stack drawn is refused by its checks (a bug of the drawing).
    """
    rng = np.random.default_rng([seed, run])
    tree = random_limits(rng, trees[run % len(trees)])
    solver = SOLVERS[(run // len(trees)) % len(SOLVERS)]
    dt = float(log_uniform(rng, DT_RANGE, 1)[0])
    try:
        stack = random_stack(rng, tree, dt, solver)
    except InvalidInputError as exc:
        raise InvalidInputError(f"run {run}: the drawn stack is refused: {exc}") from None
    return stack, solver, random_start(rng, tree), dt


def stack_stress_suite(
    runs: int, seed: int = 0, *, steps: int = STEPS, progress: Progress | None = None
) -> StackStressReport:
    """Draw ``runs`` random runs (module docstring), run and check each.

    Args:
        runs: Number of runs.
        seed: Seed of the random draws.
        steps: Control steps per run.
        progress: Called with a line of text every :data:`GROUP_RUNS` runs.
    """
    started = time.perf_counter()
    trees, left_out = stress_trees()
    report = StackStressReport(left_out=left_out)
    for first in range(0, runs, GROUP_RUNS):
        if progress is not None:
            progress(f"run {first:,}/{runs:,}")
        numbers = range(first, min(first + GROUP_RUNS, runs))
        draws = [StackDraw(*draw_run(trees, seed, run)) for run in numbers]
        for run, draw, outcome in zip(numbers, draws, simulate_stacks(draws, steps), strict=True):
            report.add(outcome, f"{draw.stack.tree.name} {draw.solver}", steps, run)
    report.wall_time = time.perf_counter() - started
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pyclik.stress_stack``: run the suite, print the table; 1 on any violation."""
    parser = argparse.ArgumentParser(prog="python -m pyclik.stress_stack", description=__doc__)
    parser.add_argument("--runs", type=int, default=10_000, help="number of runs (10000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")
    parser.add_argument("--steps", type=int, default=STEPS, help=f"steps per run ({STEPS})")
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(args, "stress_stack", "python -m pyclik.stress_stack", argv)
    report = stack_stress_suite(args.runs, args.seed, steps=args.steps, progress=print)
    section.publish(report.table(), f"Exit {1 if report.violations else 0}.")
    return 1 if report.violations else 0


if __name__ == "__main__":
    raise SystemExit(main())
