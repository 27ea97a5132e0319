"""The closed loop on the physics twin: the compiled CLIK step driving a :class:`MujocoPlant`.

:func:`~pyclik.sim.simulation.simulate` takes any plant, this one included, through the
reference controller. :func:`simulate_physics` runs the same loop as the ROS outer loop
(:mod:`pyclik.ros.loop`) does on hardware: the compiled step, and for a hard solver the
joint-velocity box taken at the commanded reference, which the arm lags behind, so that
``q_ref + θ̇ dt`` stays inside the limits. It also records what only physics has: the
joint velocities and torques, and the extremes of every joint over every physics step.

For a stack of tasks on a kinematic tree, :func:`~pyclik.sim.stack_run.simulate_stack`
takes the tree's twin as its plant (the box is taken at the reference there too);
:func:`simulate_stack_physics` adds the same records (:class:`StackPhysicsRun`), and
:class:`TreePhysics` reads a tree's twin after any run: the extremes, the overshoot near a
limit and the margin it calibrates, and a verdict that also judges the joints between the
samples, at every physics step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pyclik.control.compiled import DIAGNOSTICS_SIZE, CompiledController
from pyclik.control.controller import ClikController
from pyclik.control.solvers import SolverKind
from pyclik.errors import InvalidInputError
from pyclik.robot.tree import KinematicTree
from pyclik.sim.batch import recorded_result
from pyclik.sim.checks import check_run
from pyclik.sim.mujoco_plant import MujocoPlant, overshoot
from pyclik.sim.mujoco_tree import ContactRecord, FloatingTreePlant
from pyclik.sim.plants import DelayedPlant, Plant
from pyclik.sim.simulation import (
    DEFAULT_RATE_HZ,
    LIMIT_TOLERANCE,
    SimulationResult,
    named_scales,
    scaled_levels,
)
from pyclik.sim.stack_run import StackRun, simulate_stack
from pyclik.sim.verdict import PASSING, RunVerdict, Verdict, lowest_scales
from pyclik.stack.stack import Stack
from pyclik.trajectory.pose import PoseTrajectory, TrajectorySample
from pyclik.trajectory.sampling import check_reachable, sample_times, series_bytes
from pyclik.typing import FloatArray

MARGIN_HEADROOM = 1.5
"""Factor on the measured overshoot in :attr:`PhysicsRun.suggested_limit_margin`.

Planning inside a margin moves the arm a little differently near the limits, and a real
command stream's timing differs from a simulated one: both change the overshoot by up to
a tenth on the paper's ellipse (docs/design/measured-choices.md), and half as much again
covers both.
"""


@dataclass(frozen=True, eq=False)
class PhysicsRun:
    """One run on the physics twin.

    Attributes:
        result: The run's series at the control rate; ``joint_positions`` are the physics
            state at each sample.
        joint_velocities: Measured q̇ at each sample [rad/s], (K, n).
        efforts: Servo torques of the last physics step before each sample [N·m], (K, n).
        peak_efforts: Largest |τ| of each joint over every physics step [N·m], (n,).
        lowest: Lowest position of each joint over every physics step [rad], (n,).
        highest: Highest position of each joint over every physics step [rad], (n,).
        torque_limits: The servos' torque limits [N·m], (n,).
        reference_lowest: Lowest reference of each joint [rad], (n,).
        reference_highest: Highest reference of each joint [rad], (n,).
    """

    result: SimulationResult
    joint_velocities: FloatArray
    efforts: FloatArray
    peak_efforts: FloatArray
    lowest: FloatArray
    highest: FloatArray
    torque_limits: FloatArray
    reference_lowest: FloatArray
    reference_highest: FloatArray

    @property
    def limit_margin(self) -> float:
        """Smallest distance of any joint inside its limits over every physics step [rad].

        Negative when a joint went past a limit; +inf for a chain without limits.
        """
        return limit_margin(self.lowest, self.highest, self.result.lower, self.result.upper)

    @property
    def overshoot(self) -> FloatArray:
        """How far each joint went past the range of its references [rad], (n,), ≥ 0."""
        return overshoot(self.lowest, self.highest, self.reference_lowest, self.reference_highest)

    @property
    def limited_overshoot(self) -> float:
        """How far the physics passed its references where that matters for a limit [rad].

        The largest overshoot past a side of the references' range that lies nearer its
        limit than the overshoot itself (a side that kept farther away needs no margin, and
        one the references reached does: the state passes it by the overshoot). 0 when no
        joint came near a limit.
        """
        return limited_overshoot(
            self.lowest,
            self.highest,
            self.reference_lowest,
            self.reference_highest,
            self.result.lower,
            self.result.upper,
        )

    @property
    def suggested_limit_margin(self) -> float:
        """The ``limit_margin`` [rad] this run calibrates: overshoot × headroom.

        :attr:`limited_overshoot` times :data:`MARGIN_HEADROOM`. The physics passed the
        references by up to :attr:`limited_overshoot` near a limit; a hard solver planning
        this far inside the limits (a model's ``limit_margin``, :mod:`pyclik.config`), from
        a start as far inside, keeps the physics state inside them on the same motion and
        servos.
        """
        return MARGIN_HEADROOM * self.limited_overshoot


def limit_margin(
    lowest: FloatArray, highest: FloatArray, lower: FloatArray, upper: FloatArray
) -> float:
    """Smallest distance of any joint's extremes inside its limits [rad]; < 0 past one."""
    return float(np.min(np.minimum(lowest - lower, upper - highest), initial=np.inf))


def limited_overshoot(
    lowest: FloatArray,
    highest: FloatArray,
    reference_lowest: FloatArray,
    reference_highest: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
) -> float:
    """:attr:`PhysicsRun.limited_overshoot` of these extremes and limits [rad], ≥ 0."""
    below = reference_lowest - lowest
    above = highest - reference_highest
    near_low = reference_lowest - lower < below
    near_high = upper - reference_highest < above
    return float(max(np.max(below[near_low], initial=0.0), np.max(above[near_high], initial=0.0)))


def simulate_physics(
    controller: ClikController,
    trajectory: PoseTrajectory,
    plant: MujocoPlant,
    q0: object = None,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    label: str = "run",
    strict: bool = False,
) -> PhysicsRun:
    """Run the compiled CLIK step at ``rate_hz`` on ``plant``.

    Each period: sample ``X_d, V_d``, compute θ̇ at the measured θ (the box of a hard
    solver at the reference), integrate ``q_ref += θ̇ dt`` and let the physics run for ``dt``.

    Args:
        controller: The controller, any solver.
        trajectory: Desired pose and twist over time.
        plant: The physics twin, built for ``controller.chain``.
        q0: Initial joint positions [rad], default zeros.
        rate_hz: Control rate [Hz], default 100.
        duration: Simulated time [s], default the trajectory's duration.
        label: Name of the run.
        strict: Refuse a run that the checks before it warn of (:mod:`pyclik.sim.checks`).

    Warns:
        PreflightWarning: For each thing the checks before the run found.

    Raises:
        InvalidInputError: A bad ``q0``, rate or duration.
        PreflightError: ``strict`` and a check found something; nothing ran.
        UnreachableError: A desired position lies beyond the chain's reach.
        NumericalError: θ̇ or the physics became non-finite.
    """
    chain = controller.chain
    compiled = CompiledController(controller)
    q = chain.check_configuration(np.zeros(chain.dof) if q0 is None else q0, "q0")
    # Five joint arrays, the diagnostics and the desired samples, then the result's series.
    held = 4 * series_bytes(chain.dof, len(controller.objectives))
    time = sample_times(trajectory.duration if duration is None else duration, rate_hz, held, label)
    check_run(controller, trajectory, q, rate_hz, plant, label=label, strict=strict)
    dt = 1.0 / rate_hz
    desired = trajectory.sample_many(time)
    check_reachable(chain, time, desired.positions)
    steps, n = time.shape[0], chain.dof
    positions, references, commands = (np.empty((steps, n)) for _ in range(3))
    velocities, efforts = np.empty((steps, n)), np.empty((steps, n))
    diagnostics = np.empty((steps, DIAGNOSTICS_SIZE))
    q = plant.reset(q)
    reference, previous = q.copy(), np.zeros(n)
    hard = controller.hard
    levels = scaled_levels(controller)
    task_scales = dict.fromkeys(levels, 1.0)
    for k in range(steps):
        positions[k], references[k] = q, reference
        velocities[k], efforts[k] = plant.velocities, plant.efforts
        box = reference.copy() if hard else None
        sample = TrajectorySample(
            float(time[k]),
            desired.positions[k],
            desired.rotations[k],
            desired.eulers[k],
            desired.twists[k],
        )
        previous = compiled.step(q, sample, reference, dt, previous, box_position=box)
        commands[k] = previous
        diagnostics[k] = compiled.diagnostics
        if levels:
            scales = named_scales(levels, compiled.last.task_scales)
            task_scales = lowest_scales(task_scales, scales)
        q = plant.step(reference, dt)
    result = recorded_result(
        controller,
        label,
        time,
        positions,
        references,
        commands,
        diagnostics,
        desired.positions,
        desired.rotations,
        task_scales,
    )
    lowest, highest = plant.position_extremes
    return PhysicsRun(
        result,
        velocities,
        efforts,
        plant.peak_efforts,
        lowest,
        highest,
        plant.torque_limits,
        *plant.reference_extremes,
    )


def degraded_by(verdict: RunVerdict, reasons: tuple[str, ...]) -> RunVerdict:
    """``verdict`` with what only the physics saw: a passing run is degraded by any reason.

    The reasons are added to any verdict's; without reasons, ``verdict`` itself.
    """
    if not reasons:
        return verdict
    judged = Verdict.DEGRADED if verdict.verdict in PASSING else verdict.verdict
    gave_way = {} if judged is Verdict.DEGRADED else dict(verdict.gave_way)
    return RunVerdict(judged, (*verdict.reasons, *reasons), gave_way)


@dataclass(frozen=True, eq=False)
class TreePhysics:
    """What a tree's physics twin measured over every physics step of a run.

    Attributes:
        joint_names: The tree's joints, in its order.
        lower: The position limits the run is judged by [rad or m], (n,): the tree's own
            (outside a margin the stack planned inside).
        upper: Upper limits, as ``lower``, (n,).
        peak_efforts: Largest |τ| of each joint [N·m or N], (n,).
        torque_limits: The servos' torque limits [N·m or N], (n,).
        lowest: Lowest position of each joint [rad or m], (n,).
        highest: Highest position of each joint [rad or m], (n,).
        reference_lowest: Lowest reference of each joint [rad or m], (n,).
        reference_highest: Highest reference of each joint [rad or m], (n,).
    """

    joint_names: tuple[str, ...]
    lower: FloatArray
    upper: FloatArray
    peak_efforts: FloatArray
    torque_limits: FloatArray
    lowest: FloatArray
    highest: FloatArray
    reference_lowest: FloatArray
    reference_highest: FloatArray

    @classmethod
    def of(cls, plant: MujocoPlant, judged: KinematicTree) -> TreePhysics:
        """The records of ``plant`` since its reset, judged by ``judged``'s limits."""
        return cls(
            judged.joint_names,
            judged.lower.copy(),
            judged.upper.copy(),
            plant.peak_efforts,
            plant.torque_limits.copy(),
            *plant.position_extremes,
            *plant.reference_extremes,
        )

    @property
    def limit_margin(self) -> float:
        """:attr:`PhysicsRun.limit_margin` [rad]: < 0 when a joint went past a limit."""
        return limit_margin(self.lowest, self.highest, self.lower, self.upper)

    @property
    def overshoot(self) -> FloatArray:
        """How far each joint went past the range of its references [rad or m], (n,), ≥ 0."""
        return overshoot(self.lowest, self.highest, self.reference_lowest, self.reference_highest)

    @property
    def limited_overshoot(self) -> float:
        """:attr:`PhysicsRun.limited_overshoot`: the overshoot where it matters for a limit."""
        return limited_overshoot(
            self.lowest,
            self.highest,
            self.reference_lowest,
            self.reference_highest,
            self.lower,
            self.upper,
        )

    @property
    def suggested_limit_margin(self) -> float:
        """:attr:`PhysicsRun.suggested_limit_margin`: the ``limit_margin`` [rad] it calibrates."""
        return MARGIN_HEADROOM * self.limited_overshoot

    def past_limits(self) -> tuple[str, ...]:
        """One sentence per joint that went past a position limit at some physics step."""
        reasons = []
        for j, name in enumerate(self.joint_names):
            for side, excess, extreme, limit in (
                ("lower", self.lower[j] - self.lowest[j], self.lowest[j], self.lower[j]),
                ("upper", self.highest[j] - self.upper[j], self.highest[j], self.upper[j]),
            ):
                if excess > LIMIT_TOLERANCE:
                    reasons.append(
                        f"physics: joint {name!r} went {excess:.3g} past its {side} limit "
                        f"{limit:g} (reached {extreme:.6g} at a physics step)"
                    )
        return tuple(reasons)

    def judge(self, verdict: RunVerdict) -> RunVerdict:
        """``verdict`` with the joints judged at every physics step too.

        A passing run whose joints went past a limit between samples is degraded; the
        reasons are added to any verdict's.
        """
        return degraded_by(verdict, self.past_limits())

    def record(self) -> dict[str, Any]:
        """The records for metrics.json, each joint's in the tree's order."""
        return {
            "joints": list(self.joint_names),
            "peak_efforts_nm": self.peak_efforts.tolist(),
            "torque_limits_nm": self.torque_limits.tolist(),
            "lowest_positions_rad": self.lowest.tolist(),
            "highest_positions_rad": self.highest.tolist(),
            "past_references_rad": self.overshoot.tolist(),
            "limited_overshoot_rad": self.limited_overshoot,
            "suggested_limit_margin_rad": self.suggested_limit_margin,
        }


@dataclass(frozen=True, eq=False)
class StackPhysicsRun:
    """A run of a stack on its tree's physics twin.

    Attributes:
        run: The run's samples and summary (positions are the physics state at each).
        physics: What the twin measured over every physics step.
        joint_velocities: Measured joint rates at each sample [rad/s or m/s], (K, n).
        efforts: Servo torques of the last physics step before each sample [N·m], (K, n).
        stance: On a standing twin (:class:`~pyclik.sim.mujoco_tree.FloatingTreePlant`),
            whether the robot stood, and how (:class:`StanceReport`); else None.
    """

    run: StackRun
    physics: TreePhysics
    joint_velocities: FloatArray
    efforts: FloatArray
    stance: StanceReport | None = None

    @property
    def verdict(self) -> RunVerdict:
        """The run's verdict, the joints and a standing robot's stance judged at every step.

        A joint past a limit between samples, or a robot that did not stand
        (:attr:`StanceReport.stood`), degrades a passing run.
        """
        return judged_on_twin(self.run.verdict, self.physics, self.stance)


def judged_on_twin(
    verdict: RunVerdict, physics: TreePhysics, stance: StanceReport | None
) -> RunVerdict:
    """``verdict`` with what a tree's twin saw: its joints at every physics step, its stance.

    A joint past a limit between samples (:meth:`TreePhysics.judge`), or a robot that did
    not stand (:attr:`StanceReport.stood`: a foot lost contact, the base fell), degrades a
    passing run; the reasons are added to any verdict's.
    """
    judged = physics.judge(verdict)
    return judged if stance is None else degraded_by(judged, stance.reasons())


class _RecordedPlant:
    """A twin that keeps its joint velocities and torques after its reset and each step."""

    def __init__(self, plant: MujocoPlant) -> None:
        self.plant = plant
        self.measures_base = getattr(plant, "measures_base", False)
        self.velocities: list[FloatArray] = []
        self.efforts: list[FloatArray] = []

    def reset(self, q0: FloatArray) -> FloatArray:
        q = self.plant.reset(q0)
        self.velocities, self.efforts = [], []
        self._record()
        return q

    def step(self, reference: FloatArray, dt: float) -> FloatArray:
        q = self.plant.step(reference, dt)
        self._record()
        return q

    def _record(self) -> None:
        self.velocities.append(self.plant.velocities)
        self.efforts.append(self.plant.efforts)


def simulate_stack_physics(
    stack: Stack,
    plant: MujocoPlant,
    q0: object = None,
    *,
    solver: str = SolverKind.SNS,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    engine: str = "auto",
    label: str = "run",
    judge_by: KinematicTree | None = None,
) -> StackPhysicsRun:
    """:func:`~pyclik.sim.stack_run.simulate_stack` on ``plant``, with the twin's records.

    On a standing twin (:class:`~pyclik.sim.mujoco_tree.FloatingTreePlant`, ``q0`` a
    standing start such as :func:`pyclik.robot.stance.place_on_ground` gives) the loop
    measures the base and commands the joints (:mod:`pyclik.sim.stack_run`), and the run
    also says whether the robot stood (:attr:`StackPhysicsRun.stance`).

    Args:
        stack: The tasks and limits.
        plant: The twin of ``stack.tree`` (``MujocoPlant(tree)``).
        q0: Initial configuration, default the tree's neutral one.
        solver: As :func:`~pyclik.sim.stack_run.simulate_stack`.
        rate_hz: Control rate [Hz].
        duration: Simulated time [s], default the longest trajectory of a task.
        engine: As :func:`~pyclik.sim.stack_run.simulate_stack`.
        label: The run's name.
        judge_by: The tree whose limits the verdict judges, default the stack's.

    Raises:
        InvalidInputError: As :func:`~pyclik.sim.stack_run.simulate_stack`.
        NumericalError: A non-finite joint velocity, or the physics went unstable.
    """
    recorded = _RecordedPlant(plant)
    run = simulate_stack(
        stack,
        q0,
        solver=solver,
        plant=recorded,
        rate_hz=rate_hz,
        duration=duration,
        engine=engine,
        label=label,
        judge_by=judge_by,
    )
    samples = run.samples
    return StackPhysicsRun(
        run,
        TreePhysics.of(plant, stack.tree if judge_by is None else judge_by),
        np.array(recorded.velocities[:samples]),
        np.array(recorded.efforts[:samples]),
        StanceReport.of_twin(plant),
    )


LOADED_FRACTION = 0.01
"""A foot is in contact while the floor carries at least this fraction of the robot's weight
on it: a lifted or tipping foot's last grazing contacts carry less, a standing foot about
half the weight."""

TIPPING_EDGE = 0.001
"""A loaded foot tips about its sole's edge when its centre of pressure comes this close to
it [m]: the floor can push only inside the sole, and a centre of pressure on the edge is
all the moment it can give (the box's corners are its contacts, so the centre of pressure
reaches the edge exactly)."""

FALL_DROP = 0.1
"""A robot fell when its base dropped this far below its start [m]: a standing robot's
base moves millimetres as its knees and the contacts give; a tumbling one's a decimetre
within a fraction of a second of losing its balance."""


def support_margin(point: FloatArray, corners: FloatArray) -> float:
    """Signed distance of ``point`` to the convex hull of ``corners``' edges [m].

    Positive inside (the distance to the nearest edge), negative outside (how far past the
    edge whose line it is farthest beyond); -inf without corners.

    Args:
        point: A point of the ground, (2,) [m].
        corners: Points of the ground, (N, 2) [m].
    """
    hull = convex_hull(corners)
    if hull.shape[0] < 3:
        return -math.inf
    edges = np.roll(hull, -1, axis=0) - hull
    lengths = np.linalg.norm(edges, axis=1)
    # Counter-clockwise: the inside is to the left of every edge.
    offsets = point - hull
    inside = (edges[:, 0] * offsets[:, 1] - edges[:, 1] * offsets[:, 0]) / lengths
    return float(np.min(inside))


def convex_hull(points: FloatArray) -> FloatArray:
    """The convex hull of points of a plane, counter-clockwise (Andrew's monotone chain), (H, 2)."""
    unique = np.unique(np.asarray(points, dtype=np.float64).reshape(-1, 2), axis=0)
    if unique.shape[0] < 3:
        return unique

    def half(ordered: FloatArray) -> list[FloatArray]:
        chain: list[FloatArray] = []
        for p in ordered:
            while len(chain) >= 2:
                a, b = chain[-2], chain[-1]
                if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) > 0.0:
                    break
                chain.pop()
            chain.append(p)
        return chain

    lower, upper = half(unique), half(unique[::-1])
    return np.array(lower[:-1] + upper[:-1])


@dataclass(frozen=True, eq=False)
class StanceReport:
    """Whether a standing twin stood, judged at every physics step of a run.

    It **stood** when no foot lost contact (the floor's normal force on it fell below
    :data:`LOADED_FRACTION` of the weight at a physics step) and the base never dropped
    :data:`FALL_DROP` below its start: a robot that tips over first unloads a foot, one that
    collapses drops. The CoM margin is reported, not judged: the CoM's ground projection may
    leave the support polygon for a moment while the feet's torques still hold the robot.

    Attributes:
        feet: The sole frames, the plant's feet in order.
        time: Each physics step's start [s], (S,).
        weight: The robot's weight, m g [N].
        com_ground: The CoM's ground projection, world x, y [m], (S, 2).
        margin: Its :func:`support_margin` to the support polygon (the convex hull of the
            bottom corners of the feet in contact) [m], (S,); -inf with no foot in contact.
        normal_forces: The floor's vertical force on each foot [N], (S, F).
        forces: The floor's force on each foot, world [N], (S, F, 3).
        centres_of_pressure: Each foot's centre of pressure, world x, y [m], (S, F, 2).
        position_drift: Each sole's largest distance from its start [m], (F,).
        rotation_drift: Each sole's largest rotation from its start [rad], (F,).
        base_drop: How far the base went below its start at most [m], ≥ 0.
        contact_lost: Per foot that lost contact, the first time it did [s].
        fell_at: When the base first dropped :data:`FALL_DROP`, or None [s].
        left_polygon_at: When the CoM's projection first left the support polygon, or None [s].
        pressure_margin: Each loaded foot's centre of pressure's :func:`support_margin` to
            its own sole [m], (S, F); NaN while the foot carries no load.
        tipping: Per foot whose centre of pressure came within :data:`TIPPING_EDGE` of its
            sole's edge (the foot tipping about it) after the foot first lay flat, the
            first time it did [s].
    """

    feet: tuple[str, ...]
    time: FloatArray
    weight: float
    com_ground: FloatArray
    margin: FloatArray
    normal_forces: FloatArray
    forces: FloatArray
    centres_of_pressure: FloatArray
    position_drift: FloatArray
    rotation_drift: FloatArray
    base_drop: float
    contact_lost: dict[str, float]
    fell_at: float | None
    left_polygon_at: float | None
    pressure_margin: FloatArray
    tipping: dict[str, float]

    @classmethod
    def of(cls, plant: FloatingTreePlant) -> StanceReport:
        """The report of every physics step ``plant`` ran since its reset."""
        record: ContactRecord = plant.contact_record()
        if not record.time.size:
            raise InvalidInputError(
                f"StanceReport: the twin of {plant.tree.name} ran no physics step since its reset"
            )
        tree = plant.tree
        gravity = float(np.linalg.norm(plant.model.opt.gravity))
        weight = tree.total_mass * gravity
        normal = record.forces[:, :, 2]
        loaded = normal >= LOADED_FRACTION * weight
        corners = np.array([foot.corners for foot in plant.feet])
        # Each sole's bottom corners in the world at each step, (S, F, 4, 3).
        soles = record.sole_positions[:, :, None, :] + np.einsum(
            "fcj,sfij->sfci", corners, record.sole_rotations
        )
        margins = np.empty(record.time.shape[0])
        for s in range(margins.shape[0]):
            points = soles[s, loaded[s], :, :2].reshape(-1, 2)
            margins[s] = support_margin(record.com[s, :2], points) if points.size else -math.inf
        start_rotations = record.sole_rotations[:1]
        relative = np.einsum("sfji,sfjk->sfik", start_rotations, record.sole_rotations)
        cosine = np.clip((np.trace(relative, axis1=2, axis2=3) - 1.0) / 2.0, -1.0, 1.0)
        feet = tuple(foot.frame for foot in plant.feet)
        unloaded = ~loaded
        lost = {
            feet[f]: float(record.time[np.argmax(unloaded[:, f])])
            for f in range(len(feet))
            if unloaded[:, f].any()
        }
        drop = record.base_height[0] - record.base_height
        fell = np.flatnonzero(drop >= FALL_DROP)
        outside = np.flatnonzero(margins < 0.0)
        pressure = np.full(normal.shape, np.nan)
        for s, f in zip(*np.nonzero(loaded), strict=True):
            pressure[s, f] = support_margin(record.centres_of_pressure[s, f], soles[s, f, :, :2])
        edge = loaded & (pressure <= TIPPING_EDGE)
        # A sole placed with a tilt lands on an edge; it tips once it lay flat first.
        flat = np.maximum.accumulate(loaded & (pressure > TIPPING_EDGE), axis=0)
        edge &= flat
        return cls(
            feet=feet,
            time=record.time,
            weight=weight,
            com_ground=record.com[:, :2],
            margin=margins,
            normal_forces=normal,
            forces=record.forces,
            centres_of_pressure=record.centres_of_pressure,
            position_drift=np.max(
                np.linalg.norm(record.sole_positions - record.sole_positions[:1], axis=2), axis=0
            ),
            rotation_drift=np.max(np.arccos(cosine), axis=0),
            base_drop=float(max(0.0, np.max(drop))),
            contact_lost=lost,
            fell_at=float(record.time[fell[0]]) if fell.size else None,
            left_polygon_at=float(record.time[outside[0]]) if outside.size else None,
            pressure_margin=pressure,
            tipping={
                feet[f]: float(record.time[np.argmax(edge[:, f])])
                for f in range(len(feet))
                if edge[:, f].any()
            },
        )

    @classmethod
    def of_twin(cls, plant: MujocoPlant) -> StanceReport | None:
        """:meth:`of` a standing twin (:class:`FloatingTreePlant`); None for any other twin."""
        return cls.of(plant) if isinstance(plant, FloatingTreePlant) else None

    @property
    def stood(self) -> bool:
        """No foot lost contact and the base did not fall (the class docstring)."""
        return not self.contact_lost and self.fell_at is None

    @property
    def smallest_margin(self) -> float:
        """The CoM's smallest margin in its support polygon over the run [m]."""
        return float(np.min(self.margin, initial=math.inf))

    @property
    def carried(self) -> FloatArray:
        """The floor's vertical force on all the feet together at each physics step [N], (S,)."""
        total: FloatArray = self.normal_forces.sum(axis=1)
        return total

    def summary(self) -> str:
        """One sentence: whether the robot stood, its smallest CoM margin, the feet's forces."""
        verdict = "stood" if self.stood else "did NOT stand"
        margin = (
            f"CoM margin down to {self.smallest_margin * 1e3:.3g} mm"
            if math.isfinite(self.smallest_margin)
            else "at times no foot in contact"
        )
        return (
            f"{verdict}: {margin}; normal forces "
            f"{np.min(self.normal_forces):.4g} to {np.max(self.normal_forces):.4g} N a foot, "
            f"{np.min(self.carried):.4g} to {np.max(self.carried):.4g} N in all (m g = "
            f"{self.weight:.4g} N); soles moved up to {np.max(self.position_drift) * 1e3:.3g} mm "
            f"and {np.max(self.rotation_drift):.3g} rad"
        )

    def reasons(self) -> tuple[str, ...]:
        """One sentence per way the robot did not stand, with its time; none if it stood."""
        reasons = [
            f"stance: foot {foot!r} lost contact at t = {time:.3f} s (the floor carried under "
            f"{LOADED_FRACTION:.0%} of the weight on it)"
            for foot, time in self.contact_lost.items()
        ]
        if self.left_polygon_at is not None:
            lowest = (
                f"margin down to {self.smallest_margin:.3g} m"
                if math.isfinite(self.smallest_margin)
                else "at times no foot in contact"
            )
            reasons.append(
                f"stance: the CoM's ground projection left the support polygon at t = "
                f"{self.left_polygon_at:.3f} s ({lowest})"
            )
        if self.fell_at is not None:
            reasons.append(
                f"stance: the robot fell: its base dropped {FALL_DROP:g} m at t = "
                f"{self.fell_at:.3f} s"
            )
        return tuple(reasons) if not self.stood else ()

    def record(self) -> dict[str, Any]:
        """The report for metrics.json."""
        return {
            "stood": self.stood,
            "feet": list(self.feet),
            "smallest_com_margin_m": self.smallest_margin,
            "mean_normal_forces_n": self.normal_forces.mean(axis=0).tolist(),
            "weight_n": self.weight,
            "sole_drift_m": self.position_drift.tolist(),
            "sole_rotation_drift_rad": self.rotation_drift.tolist(),
            "base_drop_m": self.base_drop,
            "contact_lost_s": self.contact_lost,
            "fell_at_s": self.fell_at,
            "com_left_polygon_at_s": self.left_polygon_at,
            "tipping_at_s": self.tipping,
            "reasons": list(self.reasons()),
        }


def tree_twin_of(plant: Plant) -> MujocoPlant | None:
    """The physics twin behind ``plant`` (through a :class:`DelayedPlant`), or None."""
    while isinstance(plant, DelayedPlant):
        plant = plant.plant
    return plant if isinstance(plant, MujocoPlant) else None
