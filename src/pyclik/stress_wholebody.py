"""The whole-body stress suite: random hand targets while a humanoid stands on both feet.

A sibling of :mod:`pyclik.stress_stack`, in its terms and with its limit checks. It is a
module of its own because its runs share nothing of that suite's draws (random trees and
limits): two fixed humanoids on a floating base, their URDF limits as they are, which the
compiled batch loop does not integrate (:func:`pyclik.sim.stack_batch.unsupported`), so each
run goes through :func:`pyclik.sim.stack_run.simulate_stack`'s loop of the compiled step;
and its checks add the contacts and the balance.

The robots (example-robot-data):

- **Talos** as the whole-body scenario ``talos_wholebody.yaml`` stands: half-sitting from its
  SRDF, placed on the ground, soles of 0.21 m × 0.13 m, the polygon shrunk by 2 cm;
- **Unitree G1** (29 joints), :func:`g1_standing`: knees bent by :data:`G1_KNEE`, each sole
  the ankle roll link's four contact points (:data:`G1_SOLE_POINTS`, its URDF's collision
  spheres) flat on the ground, the polygon their hull shrunk by :data:`G1_MARGIN`.

Each run draws, from its own stream ``default_rng([seed, run])``: one hand or both
(:data:`BOTH_HANDS`), each hand's target a random offset of its pose at the start, a
distance log-uniform in :data:`TARGET_DISTANCE` (inside and far outside reach) and, for
half the targets, a rotation up to :data:`TARGET_TURN` (the pose; else the position only), a
gain K_p log-uniform in :data:`GAIN_RANGE`; the other hand held where it starts; the posture
lowest. The soles are flat contacts (hard equalities above every level), the support
polygon and every joint's URDF position and speed limits are hard (the joint box, no
acceleration limit: the URDFs give none). SNS and the QP alternate; :data:`DURATION` at
:data:`RATE_HZ` on the ideal plant.

Each run is judged at every sample, the state after the last step included:

- **contact**: a sole's drift from where it stood above 1e-6 m or its rotation above
  1e-5 rad (:mod:`pyclik.paper.wholebody`'s ``FOOT_DRIFT`` and ``FOOT_TURN``);
- **balance**: the centre of mass's ground point outside the shrunk polygon by more than
  :data:`BALANCE_TOLERANCE` [m];
- **limits**: :func:`pyclik.stress_stack.check_limits` (position from inside, speed);
- **failed step**: the step raised :class:`~pyclik.errors.NumericalError` (a non-finite v,
  the QP without a solution);
- **silent**: a hand's level (the targets', the held hand's) neither met nor converging at
  the end (:mod:`pyclik.stress_stack`'s rule) while, over the last
  :data:`~pyclik.stress.REPORT_WINDOW` of the steps, its level was never scaled below 1
  (SNS) nor its residual above :data:`~pyclik.stress_stack.RESIDUAL_TOLERANCE` of its task
  velocity; or the run's verdict says ``tracked`` while a target was missed at the end.

Run ``python -m pyclik.stress_wholebody --runs 5000`` (``make stress-wholebody``) for the
summary, written into the checkout's ``docs/benchmarks.md``, section ``stress_wholebody``
(``--no-write``: printed only).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.config import load_tree_simulation
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.limits import JointBox, SupportPolygon
from pyclik.paper.wholebody import FOOT_DRIFT, FOOT_TURN, SCENARIO
from pyclik.robot.configuration import Configuration
from pyclik.robot.kinematics import axis_rotation
from pyclik.robot.stance import place_on_ground
from pyclik.robot.tree import KinematicTree
from pyclik.sim.stack_run import StackRun, simulate_stack
from pyclik.sim.verdict import Verdict, tenth
from pyclik.stack import Stack
from pyclik.stress import REPORT_WINDOW, TRACKING_ANGLE, TRACKING_POSITION, contracts, log_uniform
from pyclik.stress_stack import RESIDUAL_TOLERANCE, SOLVERS, check_limits, example_robot
from pyclik.tasks import ContactTask, FrameTask, PostureTask
from pyclik.tasks.base import Task
from pyclik.typing import FloatArray

RATE_HZ = 100.0
"""Control rate of every run [Hz]."""

DURATION = 1.0
"""Simulated time of every run [s]."""

TARGET_DISTANCE = (0.01, 0.8)
"""Range of a target's distance from the hand's start [m], log-uniform: from within reach
to far outside it (either robot's arm spans about 0.6 m)."""

TARGET_TURN = math.pi / 2.0
"""Largest rotation of a pose target from the hand's start [rad]."""

GAIN_RANGE = (0.5, 20.0)
"""Range of a target's K_p [1/s], log-uniform."""

BOTH_HANDS = 0.3
"""Share of the runs that move both hands."""

HOLD_GAIN = 20.0
"""K_p of the held hand [1/s], as the whole-body scenario holds its left hand."""

POSTURE_GAIN = 0.5
"""K_p of the lowest level's posture to the start [1/s], the whole-body scenario's."""

POSTURE_WEIGHT = 1e-4
"""The posture's weight, the whole-body scenario's."""

DAMPING_SQ = 1e-6
"""SNS's largest λ² and the QP's δ, the whole-body scenario's."""

BALANCE_TOLERANCE = 1e-7
"""How far the centre of mass's ground point may pass the shrunk polygon's edge [m]: the
stack holds the period's end to :data:`~pyclik.stack.hold.HOLD_TOLERANCE` (1e-9 m), and
Newton's last correction leaves its rounding; a hundred times that, far below any margin a
robot needs (the polygon is shrunk by 2 cm)."""

G1_URDF = "g1_description/urdf/g1_29dof_rev_1_0.urdf"
"""Unitree's G1, 29 joints, in example-robot-data's robots folder."""

G1_SOLES = ("left_ankle_roll_link", "right_ankle_roll_link")
"""The G1's sole frames: its ankle roll links, which carry its foot contact points."""

G1_HANDS = ("left_rubber_hand", "right_rubber_hand")
"""The G1's hand frames, left and right."""

G1_SOLE_POINTS = np.array(
    [[-0.05, 0.025, -0.035], [-0.05, -0.025, -0.035], [0.12, 0.03, -0.035], [0.12, -0.03, -0.035]]
)
"""Where a G1 sole touches the ground, in its ankle roll link [m]: the URDF's four
collision spheres (radius 5 mm at z = −0.03 m), each at its lowest point; a sole of
0.17 m × 0.06 m whose centre is 0.035 m ahead of the ankle."""

G1_KNEE = 0.4
"""The G1's standing knee bend [rad]; each hip and ankle pitches by half of it the other
way, so that the soles stay parallel to the pelvis."""

G1_ELBOW = 0.8
"""The G1's standing elbow bend [rad], the forearms forward."""

G1_MARGIN = 0.02
"""How far inside the G1's support polygon its centre of mass must stay [m]."""

Progress = Callable[[str], None]


# -- the robots ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Standing:
    """A humanoid standing on both soles, what every run on it starts from.

    Attributes:
        name: The robot's name in the table.
        tree: Its tree on a floating base, its URDF limits.
        q0: The standing start, (n_q,).
        contacts: Both soles' flat contacts where they stand.
        polygon: Their support polygon, with its margin.
        hands: The left and the right hand's frames.
    """

    name: str
    tree: KinematicTree
    q0: FloatArray
    contacts: tuple[ContactTask, ...]
    polygon: SupportPolygon
    hands: tuple[str, str]


@cache
def talos_standing() -> Standing:
    """Talos as the whole-body scenario stands it (module docstring)."""
    setup = load_tree_simulation(SCENARIO)
    stack = setup.stack
    polygon = next(limit for limit in stack.limits if isinstance(limit, SupportPolygon))
    contacts = tuple(task for task in stack.constraints if isinstance(task, ContactTask))
    hands = ("gripper_left_base_link", "gripper_right_base_link")
    return Standing("talos", stack.tree, setup.q0, contacts, polygon, hands)


def g1_standing_configuration(tree: KinematicTree) -> FloatArray:
    """The G1's standing ``q`` (module docstring), its soles' contact points at z = 0."""
    q = tree.neutral()
    offset = tree.n_q - tree.joint_count
    bends = {"hip_pitch": -G1_KNEE / 2.0, "knee": G1_KNEE, "ankle_pitch": -G1_KNEE / 2.0}
    for side in ("left", "right"):
        for joint, angle in {**bends, "elbow": G1_ELBOW}.items():
            q[offset + tree.joint_index(f"{side}_{joint}_joint")] = angle
    # The sole frames' origins are at the ankle, the contact points below them.
    return place_on_ground(tree, q, G1_SOLES, height=-float(G1_SOLE_POINTS[0, 2]))


@cache
def g1_standing() -> Standing | None:
    """The Unitree G1 standing (module docstring); None without example-robot-data."""
    path = example_robot(G1_URDF)
    if path is None:
        return None
    tree = KinematicTree.from_urdf(path, name="g1", floating_base=True)
    q0 = g1_standing_configuration(tree)
    start = Configuration(tree, q0)
    contacts = tuple(ContactTask.at(start, sole) for sole in G1_SOLES)
    points = [
        (start.frame_pose(sole)[:3, :3] @ G1_SOLE_POINTS.T).T + start.frame_pose(sole)[:3, 3]
        for sole in G1_SOLES
    ]
    polygon = SupportPolygon(np.vstack(points)[:, :2], margin=G1_MARGIN)
    return Standing("g1", tree, q0, contacts, polygon, G1_HANDS)


def standing_robots() -> tuple[list[Standing], list[str]]:
    """The suite's robots, and the ones left out (example-robot-data not installed)."""
    g1 = g1_standing()
    if g1 is None:
        return [], ["Talos", "G1"]
    return [talos_standing(), g1], []


# -- the draws -------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class WholeBodyDraw:
    """One run as drawn.

    Attributes:
        robot: The standing robot.
        stack: The contacts, the hands' levels, the posture and the limits.
        solver: ``"sns"`` or ``"qp"``.
        targets: The names of the hand tasks with a random target.
        held: The name of the held hand's task, empty when both hands move.
    """

    robot: Standing
    stack: Stack
    solver: str
    targets: tuple[str, ...]
    held: str


def random_target(rng: np.random.Generator, pose: FloatArray) -> tuple[FloatArray, str]:
    """A pose offset from ``pose`` (module docstring), and its rows: pose or position."""
    direction = rng.normal(size=3)
    target = pose.copy()
    target[:3, 3] += direction / np.linalg.norm(direction) * log_uniform(rng, TARGET_DISTANCE, 1)
    if rng.random() < 0.5:
        return target, "position"
    axis = rng.normal(size=3)
    turn = axis_rotation(axis / np.linalg.norm(axis), rng.uniform(0.0, TARGET_TURN))
    target[:3, :3] = turn @ pose[:3, :3]
    return target, "pose"


def draw_run(robots: Sequence[Standing], seed: int, run: int) -> WholeBodyDraw:
    """Run ``run``'s robot, stack and solver, from its own random stream (module docstring)."""
    rng = np.random.default_rng([seed, run])
    robot = robots[run % len(robots)]
    solver = SOLVERS[(run // len(robots)) % len(SOLVERS)]
    start = Configuration(robot.tree, robot.q0)
    both = rng.random() < BOTH_HANDS
    moving = [0, 1] if both else [int(rng.integers(2))]
    targets: list[Task] = []
    for side in moving:
        frame = robot.hands[side]
        pose, rows = random_target(rng, start.frame_pose(frame))
        gain = float(log_uniform(rng, GAIN_RANGE, 1)[0])
        targets.append(FrameTask(frame, pose, rows=rows, gain=gain, name=f"{frame} target"))
    levels: list[list[Task]] = [targets]
    held = ""
    if not both:
        frame = robot.hands[1 - moving[0]]
        held = f"{frame} held"
        levels.append([FrameTask(frame, start.frame_pose(frame), gain=HOLD_GAIN, name=held)])
    offset = robot.tree.n_q - robot.tree.joint_count
    posture = PostureTask(
        robot.tree, robot.q0[offset:], gain=POSTURE_GAIN, weight=POSTURE_WEIGHT, name="posture"
    )
    levels.append([posture])
    stack = Stack(
        robot.tree,
        levels,
        constraints=list(robot.contacts),
        limits=[JointBox(None), robot.polygon],
        damping_sq=DAMPING_SQ,
    )
    return WholeBodyDraw(robot, stack, solver, tuple(t.name for t in targets), held)


# -- one run and its checks ------------------------------------------------------------------


@dataclass
class WholeBodyOutcome:
    """What one run did: the properties of the module docstring, and its worst numbers.

    Attributes:
        contact: A sole drifted past the bound.
        balance: The centre of mass left the shrunk polygon past the tolerance.
        position: A joint passed a position limit.
        velocity: A joint passed its speed limit.
        failed_step: The step raised (NumericalError).
        silent: A hand's level stalled unreported, or the verdict said tracked while a
            target was missed.
        tracking: Every target met at the end.
        reported: A hand's level was reported over the last steps.
        feet_drift: The worst sole's largest drift [m].
        feet_turn: The worst sole's largest rotation [rad].
        com_clearance: The centre of mass's smallest clearance to the shrunk polygon [m].
        limit_excess: The largest excess past a position limit [rad or m].
        speed_ratio: The largest joint speed over its limit.
        message: Why the run failed a property, for the table; empty if it did not.
    """

    contact: bool = False
    balance: bool = False
    position: bool = False
    velocity: bool = False
    failed_step: bool = False
    silent: bool = False
    tracking: bool = False
    reported: bool = False
    feet_drift: float = 0.0
    feet_turn: float = 0.0
    com_clearance: float = math.inf
    limit_excess: float = 0.0
    speed_ratio: float = 0.0
    message: str = ""


def simulate_draw(draw: WholeBodyDraw, duration: float = DURATION) -> WholeBodyOutcome:
    """Run ``draw`` on the ideal plant for ``duration`` [s] and judge it (module docstring)."""
    robot, stack = draw.robot, draw.stack
    try:
        run = simulate_stack(
            stack, robot.q0, solver=draw.solver, rate_hz=RATE_HZ, duration=duration
        )
    except NumericalError as exc:
        return WholeBodyOutcome(failed_step=True, message=str(exc))
    return judge(draw, run)


def judge(draw: WholeBodyDraw, run: StackRun) -> WholeBodyOutcome:
    """The properties of the module docstring, of ``draw`` as it ran."""
    stack, tree = draw.stack, draw.stack.tree
    series = run.series
    dt = 1.0 / run.rate_hz
    after = tree.integrate(series.references[-1], series.velocities[-1] * dt)
    q = np.vstack([series.positions, after])
    outcome = WholeBodyOutcome()
    limits = check_limits(stack, q, series.velocities, dt)
    outcome.position, outcome.velocity = limits.position, limits.velocity
    outcome.limit_excess, outcome.speed_ratio = limits.worst_excess, limits.worst_speed_ratio
    drift, turn = sole_drift(draw.robot, q)
    outcome.feet_drift, outcome.feet_turn = float(np.max(drift)), float(np.max(turn))
    outcome.contact = outcome.feet_drift > FOOT_DRIFT or outcome.feet_turn > FOOT_TURN
    clearance = [draw.robot.polygon.clearance(tree.center_of_mass(qk)[:2]) for qk in q]
    outcome.com_clearance = float(np.min(clearance))
    outcome.balance = outcome.com_clearance < -BALANCE_TOLERANCE
    silent = _silent_levels(draw, run)
    missed = [name for name in draw.targets if not _met(run, name, -1)]
    outcome.tracking = not missed
    verdict_silent = run.verdict.verdict is Verdict.TRACKED and bool(missed)
    outcome.silent = bool(silent) or verdict_silent
    outcome.reported = _reported(draw, run)
    reasons = []
    if outcome.contact:
        reasons.append(f"a sole drifted {outcome.feet_drift:.3g} m, {outcome.feet_turn:.3g} rad")
    if outcome.balance:
        reasons.append(f"the CoM {-outcome.com_clearance:.3g} m outside the shrunk polygon")
    if outcome.position or outcome.velocity:
        reasons.append(
            f"limits: excess {limits.worst_excess:.3g}, speed {limits.worst_speed_ratio:.3g}× "
            "its limit"
        )
    if silent:
        reasons.append(f"levels {silent} stalled, not reported")
    if verdict_silent:
        reasons.append(f"the verdict says tracked, {missed} missed")
    outcome.message = "; ".join(reasons)
    return outcome


def sole_drift(robot: Standing, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Each sample's worst sole drift [m] and rotation [rad] from where it stood, (K,) each."""
    tree = robot.tree
    drift = np.zeros(q.shape[0])
    turn = np.zeros(q.shape[0])
    indices = [tree.frame_index(contact.frame) for contact in robot.contacts]
    for k, qk in enumerate(q):
        frames = tree.forward_kinematics(qk)[1]
        for index, contact in zip(indices, robot.contacts, strict=True):
            stood = contact.target
            drift[k] = max(drift[k], float(np.linalg.norm(frames[index, :3, 3] - stood[:3, 3])))
            relative = stood[:3, :3].T @ frames[index, :3, :3]
            # The angle from the skew part and the trace: exact near 0, unlike acos alone.
            sine = np.linalg.norm(relative - relative.T) / (2.0 * math.sqrt(2.0))
            turn[k] = max(turn[k], math.atan2(sine, (np.trace(relative) - 1.0) / 2.0))
    return drift, turn


def _level_of(stack: Stack, name: str) -> int:
    """The index in ``stack.levels`` of the level with the task ``name``."""
    return next(k for k, level in enumerate(stack.levels) if any(t.name == name for t in level))


def _task_norms(run: StackRun, task: Task) -> FloatArray:
    """The task's whole error norm at each sample, from its channels, (K,)."""
    channels = [c for c, channel in enumerate(run.layout.channels) if channel.task == task.name]
    norms: FloatArray = np.sqrt(np.sum(run.series.errors[:, channels] ** 2, axis=1))
    return norms


def _met(run: StackRun, name: str, k: int) -> bool:
    """Whether task ``name``'s every channel is within its tracking tolerance at sample k."""
    for c, channel in enumerate(run.layout.channels):
        if channel.task != name:
            continue
        tolerance = TRACKING_POSITION if channel.unit == "m" else TRACKING_ANGLE
        if run.series.errors[k, c] > tolerance:
            return False
    return True


def _hand_levels(draw: WholeBodyDraw) -> list[int]:
    """The judged levels: the targets' and the held hand's."""
    names = [draw.targets[0], draw.held] if draw.held else [draw.targets[0]]
    return [_level_of(draw.stack, name) for name in names]


def _level_reported(draw: WholeBodyDraw, run: StackRun, level: int) -> bool:
    """Whether ``level`` was scaled below 1 or unmet by its residual over the last steps."""
    series = run.series
    samples = series.time.shape[0]
    window = slice(samples - math.ceil(REPORT_WINDOW * samples), samples)
    if series.scales.shape[1] and np.any(series.scales[window, level] < 1.0):
        return True
    tasks = draw.stack.levels[level]
    asked = np.sqrt(
        sum(t.weight * (float(np.max(t.gain)) * _task_norms(run, t)[window]) ** 2 for t in tasks)
    )
    return bool(np.any(series.residuals[window, level] > RESIDUAL_TOLERANCE * asked + 1e-12))


def _settling(draw: WholeBodyDraw, run: StackRun, level: int) -> bool:
    """Whether every task of ``level`` is met or converging at the end (the stack suite's rule)."""
    samples = run.series.time.shape[0]
    window = max(2, tenth(samples))
    dt = 1.0 / run.rate_hz
    for task in draw.stack.levels[level]:
        if _met(run, task.name, -1):
            continue
        norms = _task_norms(run, task)
        slowest = 1.0 - float(np.max(np.abs(1.0 - task.gain * dt)))
        converging = contracts(
            norms[-1:], np.array([np.max(norms[-window:])]), np.array([slowest]), window
        )[0]
        if not converging:
            return False
    return True


def _silent_levels(draw: WholeBodyDraw, run: StackRun) -> list[int]:
    """The hand levels neither met nor converging at the end, and not reported."""
    return [
        level
        for level in _hand_levels(draw)
        if not _settling(draw, run, level) and not _level_reported(draw, run, level)
    ]


def _reported(draw: WholeBodyDraw, run: StackRun) -> bool:
    """Whether a hand level was reported over the last steps."""
    return any(_level_reported(draw, run, level) for level in _hand_levels(draw))


# -- the suite -------------------------------------------------------------------------------


@dataclass
class WholeBodyStressReport:
    """What the suite found; every violation count, ``failed_steps`` and ``silent`` must be 0.

    Attributes:
        runs: Runs drawn, by robot and solver in ``by_case``.
        steps: Steps simulated.
        contact_violations: Runs with a sole's drift past the bound.
        balance_violations: Runs with the centre of mass outside the shrunk polygon.
        position_violations: Runs past a position limit.
        velocity_violations: Runs with a speed over its limit.
        failed_steps: Runs whose step raised (NumericalError).
        silent: Runs with a hand's level stalled unreported, or tracked by the verdict
            while a target was missed.
        tracking: Runs with every target met at the end.
        reported: Runs with a hand's level reported at the end.
        feet_drift: The worst sole drift of any run [m].
        feet_turn: The worst sole rotation of any run [rad].
        com_clearance: The smallest clearance of the CoM to the shrunk polygon [m].
        limit_excess: The largest excess past a position limit [rad or m].
        speed_ratio: The largest joint speed over its limit.
        worst_drift_run: The run of the worst sole drift, ``run N, robot solver``.
        worst_clearance_run: The run of the smallest CoM clearance, likewise.
        left_out: Robots left out (example-robot-data not installed).
        by_case: Runs per ``(robot, solver)``.
        failures: The first messages of failed runs, for the table.
        wall_time: Wall time of the suite [s].
    """

    runs: int = 0
    steps: int = 0
    contact_violations: int = 0
    balance_violations: int = 0
    position_violations: int = 0
    velocity_violations: int = 0
    failed_steps: int = 0
    silent: int = 0
    tracking: int = 0
    reported: int = 0
    feet_drift: float = 0.0
    feet_turn: float = 0.0
    com_clearance: float = math.inf
    limit_excess: float = 0.0
    speed_ratio: float = 0.0
    worst_drift_run: str = ""
    worst_clearance_run: str = ""
    left_out: list[str] = field(default_factory=list)
    by_case: dict[str, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    wall_time: float = 0.0

    @property
    def violations(self) -> int:
        """Runs that broke a property, summed over the properties."""
        return (
            self.contact_violations
            + self.balance_violations
            + self.position_violations
            + self.velocity_violations
            + self.failed_steps
            + self.silent
        )

    def add(self, outcome: WholeBodyOutcome, case: str, steps: int, run: int) -> None:
        """Count run number ``run``."""
        self.runs += 1
        self.steps += steps
        self.by_case[case] = self.by_case.get(case, 0) + 1
        self.contact_violations += outcome.contact
        self.balance_violations += outcome.balance
        self.position_violations += outcome.position
        self.velocity_violations += outcome.velocity
        self.failed_steps += outcome.failed_step
        self.silent += outcome.silent
        self.tracking += outcome.tracking
        self.reported += outcome.reported
        if outcome.feet_drift > self.feet_drift:
            self.feet_drift, self.worst_drift_run = outcome.feet_drift, f"run {run}, {case}"
        if outcome.com_clearance < self.com_clearance:
            self.com_clearance = outcome.com_clearance
            self.worst_clearance_run = f"run {run}, {case}"
        self.feet_turn = max(self.feet_turn, outcome.feet_turn)
        self.limit_excess = max(self.limit_excess, outcome.limit_excess)
        self.speed_ratio = max(self.speed_ratio, outcome.speed_ratio)
        if outcome.message and len(self.failures) < 5:
            self.failures.append(f"run {run}, {case}: {outcome.message}")

    def table(self) -> str:
        """The summary as a Markdown table."""
        rows = [
            ("runs", f"{self.runs:,}"),
            ("by robot and solver", ", ".join(f"{k} {v:,}" for k, v in self.by_case.items())),
            ("steps", f"{self.steps:,}"),
            (
                f"contact violations (drift > {FOOT_DRIFT:g} m or {FOOT_TURN:g} rad)",
                f"{self.contact_violations}",
            ),
            (
                f"balance violations (CoM > {BALANCE_TOLERANCE:g} m past the shrunk polygon)",
                f"{self.balance_violations}",
            ),
            ("position violations", f"{self.position_violations}"),
            ("velocity violations", f"{self.velocity_violations}"),
            ("failed steps (non-finite v or QP without solution)", f"{self.failed_steps}"),
            ("silent (a hand level stalled unreported, or tracked while missed)", f"{self.silent}"),
            (
                "end: every target met / a hand level reported",
                f"{self.tracking:,} / {self.reported:,}",
            ),
            (
                "worst feet drift / rotation",
                f"{self.feet_drift:.3g} m ({self.worst_drift_run}) / {self.feet_turn:.3g} rad",
            ),
            (
                "smallest CoM clearance to the shrunk polygon",
                f"{self.com_clearance:.3g} m ({self.worst_clearance_run})",
            ),
            (
                "worst limit excess / speed over its limit",
                f"{self.limit_excess:.3g} / {self.speed_ratio:.3g}×",
            ),
            ("wall time", f"{self.wall_time:.1f} s"),
        ]
        if self.left_out:
            rows.append(("left out (example-robot-data not installed)", ", ".join(self.left_out)))
        rows += [("failure", message) for message in self.failures]
        lines = ["| property | value |", "|---|---|"]
        lines += [f"| {name} | {value} |" for name, value in rows]
        return "\n".join(lines)


def wholebody_stress_suite(
    runs: int, seed: int = 0, *, duration: float = DURATION, progress: Progress | None = None
) -> WholeBodyStressReport:
    """Draw ``runs`` random runs (module docstring), run and judge each.

    Args:
        runs: Number of runs.
        seed: Seed of the random draws.
        duration: Simulated time of each run [s].
        progress: Called with a line of text every 500 runs.

    Raises:
        InvalidInputError: A run that is refused before its first step (a bug of the draws).
    """
    started = time.perf_counter()
    robots, left_out = standing_robots()
    report = WholeBodyStressReport(left_out=left_out)
    if not robots:
        return report
    for run in range(runs):
        if progress is not None and run % 500 == 0:
            progress(f"run {run:,}/{runs:,}")
        draw = draw_run(robots, seed, run)
        try:
            outcome = simulate_draw(draw, duration)
        except InvalidInputError as exc:
            raise InvalidInputError(f"run {run}: the drawn run is refused: {exc}") from None
        steps = round(duration * RATE_HZ) + 1
        report.add(outcome, f"{draw.robot.name} {draw.solver}", steps, run)
    report.wall_time = time.perf_counter() - started
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pyclik.stress_wholebody``: run the suite, print the table; 1 on a violation."""
    parser = argparse.ArgumentParser(prog="python -m pyclik.stress_wholebody", description=__doc__)
    parser.add_argument("--runs", type=int, default=5000, help="number of runs (5000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")
    parser.add_argument(
        "--duration", type=float, default=DURATION, help=f"seconds per run ({DURATION:g})"
    )
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(args, "stress_wholebody", "python -m pyclik.stress_wholebody", argv)
    report = wholebody_stress_suite(args.runs, args.seed, duration=args.duration, progress=print)
    section.publish(report.table(), f"Exit {1 if report.violations else 0}.")
    return 1 if report.violations else 0


if __name__ == "__main__":
    raise SystemExit(main())
