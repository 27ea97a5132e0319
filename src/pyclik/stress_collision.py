"""The collision stress suite: the humanoid's two hands sent past each other, the arms kept apart.

A sibling of :mod:`pyclik.stress_wholebody`, in its terms: seeded random runs of one robot,
each judged at every sample. The robot is the paper's dual-arm humanoid
(:func:`collision_humanoid`): 14 joints within ±:data:`JOINT_RANGE` rad and
:data:`JOINT_SPEED` rad/s, its link capsules and torso box
(:func:`~pyclik.paper.humanoid.humanoid_shapes`) and a head (:data:`HEAD`), and
:data:`CHECKED_PAIRS` checked pairs of shapes, which a
:class:`~pyclik.limits.CollisionLimit` (:data:`MARGIN`, :data:`INFLUENCE`,
:data:`DAMPER_GAIN`) keeps apart.

Each run draws, from its own stream ``default_rng([seed, run])``: a start within
:data:`START_SPREAD` of q = 0 on every joint, each hand's target position on the other
side of the torso's mid-plane (:func:`crossing_targets`: the right hand's to the left of it
and the left hand's to the right, in front of the torso, so that the arms' paths cross),
and one K_p for both, log-uniform in :data:`GAIN_RANGE`. The hands' position tasks share
level 1, a posture to q = 0 is level 2; the joint box and the collision limit are hard.
SNS and the QP alternate; :data:`DURATION` at :data:`RATE_HZ` on the ideal plant.

Each run is judged at every sample, the state after the last step included:

- **penetration**: a checked pair closer than the margin by more than
  :data:`PENETRATION_TOLERANCE` [m];
- **limits**: :func:`pyclik.stress_stack.check_limits` (position from inside, speed);
- **failed step**: the step raised :class:`~pyclik.errors.NumericalError` (a non-finite v,
  the QP without a solution);
- **an outcome**: every run ends in one of *refused* (the start is closer than the margin:
  :meth:`~pyclik.limits.CollisionLimit.check_start` names the pair and the distance, and
  nothing runs), *reached* (both hands within :data:`~pyclik.stress.TRACKING_POSITION`
  of their targets), *held by a limit* (a pair within :data:`HELD_BAND` of the margin, or a
  joint within :data:`HELD_BAND` rad of a bound, at the end) or *converging* (the hands'
  error fell by at least :data:`PROGRESS` of itself over the last tenth of the run); a run
  that ends in none of them is **silent**, and fails.

Run ``python -m pyclik.stress_collision --runs 10000`` (``make stress-collision``) for the
summary, written into the checkout's ``docs/benchmarks.md``, section ``stress_collision``
(``--no-write``: printed only).
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.control.sns import DEFAULT_MAX_DAMPING_SQ
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.geometry.distance_kernels import RESULT_SIZE
from pyclik.limits import CollisionLimit, JointBox
from pyclik.paper.humanoid import HUMANOID_BASE, HUMANOID_TOOLS, humanoid_shapes, humanoid_tree
from pyclik.robot import collision_kernels
from pyclik.robot.collision import CollisionModel, Sphere
from pyclik.robot.configuration import Configuration
from pyclik.sim.verdict import tenth
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.stress import TRACKING_POSITION, log_uniform
from pyclik.stress_stack import SOLVERS, check_limits
from pyclik.tasks import FrameTask, PostureTask
from pyclik.typing import FloatArray

RATE_HZ = 100.0
"""Control rate of every run [Hz]."""

DURATION = 2.0
"""Simulated time of every run [s]."""

JOINT_RANGE = 2.0
"""Every joint's position limit, ±this [rad] (the paper prints none)."""

JOINT_SPEED = 1.0
"""Every joint's speed limit [rad/s] (the paper prints none)."""

HEAD = Sphere(np.array([0.0, 0.0, 0.17]), 0.10)
"""The humanoid's head on the torso frame: a sphere of 10 cm radius whose bottom is 2 cm
above the torso box's top [m] (pyclik's choice, as the torso box is): hands crossing high
in front of the torso pass near it."""

MARGIN = 0.02
"""The collision limit's safety distance d_s [m]."""

INFLUENCE = 0.10
"""The collision limit's influence distance d_i [m]: a pair farther apart gives no row."""

DAMPER_GAIN = 20.0
"""The velocity damper's ξ [1/s]: a pair's gap above the margin shrinks at most at 20 times
itself per second, so that the hands approach it over a few tenths of a second."""

START_SPREAD = 0.15
"""Largest offset of a start's joint from q = 0 [rad], uniform per joint."""

TARGET_FORWARD = (0.20, 0.45)
"""Range of a hand target's x, in front of the torso (its box's face is at 0.10 m) [m]."""

TARGET_ACROSS = (0.0, 0.25)
"""Range of how far a hand's target is past the torso's mid-plane y = 0, on the other
hand's side [m] (the shoulders are at y = ∓0.325 m)."""

TARGET_HEIGHT = (-0.35, 0.05)
"""Range of a hand target's z (the shoulders' axis is at z = 0) [m]."""

GAIN_RANGE = (1.0, 10.0)
"""Range of the hands' K_p [1/s], log-uniform."""

POSTURE_GAIN = 0.5
"""K_p of the posture to q = 0 [1/s]."""

POSTURE_WEIGHT = 1e-4
"""The posture's weight (the QP's; SNS ranks it below the hands)."""

PENETRATION_TOLERANCE = 1e-6
"""How far a pair may come inside the margin [m]: the damper's rows hold to first order
over a period and the stack holds the period's end (:mod:`pyclik.stack.hold`); this bounds
what is left of the second order, a thousandth of a millimetre, far below any margin."""

HELD_BAND = 1e-3
"""A pair within this of the margin [m], or a joint within this of a bound [rad], at the
end: the run is held by that limit."""

PROGRESS = 0.01
"""The fraction of itself the hands' error must fall by over the last tenth of a run for
the run to be converging."""

Progress = Callable[[str], None]


# -- the robot -------------------------------------------------------------------------------

ARM_LINKS = {
    "right": ("joint3", "joint5", "joint7"),
    "left": ("joint10", "joint12", "joint14"),
}
"""Each arm's links with a capsule: upper arm, forearm, hand (:func:`humanoid_shapes`)."""


@cache
def collision_humanoid() -> CollisionModel:
    """The humanoid with its limits and shapes, and the pairs checked (module docstring).

    Every pair of links with shapes but an arm's consecutive links (the upper arm and the
    forearm, the forearm and the hand, which share a joint): the torso's box and the head
    with every arm link (the upper arms too, which the automatic pairs leave out as
    adjacent to the torso), every link of one arm with every link of the other, and each
    upper arm with its own hand; 17 pairs of links, :data:`CHECKED_PAIRS` of shapes.
    """
    tree = humanoid_tree()
    joints = tree.joint_count
    tree = tree.with_limits(
        lower=np.full(joints, -JOINT_RANGE),
        upper=np.full(joints, JOINT_RANGE),
        velocity_limits=np.full(joints, JOINT_SPEED),
    )
    shapes = dict(humanoid_shapes())
    shapes[HUMANOID_BASE] = (*shapes[HUMANOID_BASE], HEAD)
    consecutive = {pair for arm in ARM_LINKS.values() for pair in itertools.pairwise(arm)}
    links = [HUMANOID_BASE, *ARM_LINKS["right"], *ARM_LINKS["left"]]
    pairs = [pair for pair in itertools.combinations(links, 2) if pair not in consecutive]
    return CollisionModel(tree, shapes, pairs)


CHECKED_PAIRS = 23
"""The shape pairs :func:`collision_humanoid` checks: the torso's two shapes with six arm
links (12), the arms' nine pairs and each upper arm with its own hand (2)."""


def crossing_targets(rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """The right and the left hand's target positions [m], each past the mid-plane.

    Each on the other hand's side of the torso's mid-plane, in front of the torso (module
    docstring): the right hand's ``y`` positive, the left hand's negative.
    """
    targets = []
    for side in (1.0, -1.0):
        targets.append(
            np.array(
                [
                    rng.uniform(*TARGET_FORWARD),
                    side * rng.uniform(*TARGET_ACROSS),
                    rng.uniform(*TARGET_HEIGHT),
                ]
            )
        )
    return targets[0], targets[1]


# -- the draws and the runs ------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CollisionDraw:
    """One run as drawn.

    Attributes:
        solver: ``"sns"`` or ``"qp"``.
        start: The start, (14,) [rad].
        targets: The right and the left hand's target positions, (3,) each [m].
        gain: The hands' K_p [1/s].
    """

    solver: str
    start: FloatArray
    targets: tuple[FloatArray, FloatArray]
    gain: float


def draw_run(seed: int, run: int) -> CollisionDraw:
    """Run ``run``'s draw, from its own random stream (module docstring)."""
    rng = np.random.default_rng([seed, run])
    joints = collision_humanoid().tree.joint_count
    start = rng.uniform(-START_SPREAD, START_SPREAD, joints)
    targets = crossing_targets(rng)
    gain = float(log_uniform(rng, GAIN_RANGE, 1)[0])
    return CollisionDraw(SOLVERS[run % len(SOLVERS)], start, targets, gain)


def hands_stack(
    targets: tuple[FloatArray, FloatArray],
    gain: float,
    limit: CollisionLimit | None,
    *,
    damping_sq: float = DEFAULT_MAX_DAMPING_SQ,
    curvature_compensation: bool | None = None,
) -> Stack:
    """Both hands' position tasks, then the posture; the joint box and ``limit`` hard.

    Args:
        targets: The right and the left hand's target positions, (3,) each [m].
        gain: The hands' K_p [1/s].
        limit: The collision limit, or None for none.
        damping_sq: SNS's largest λ², the QP's weight of ``‖v‖²`` (:class:`Stack`).
        curvature_compensation: As :class:`Stack` takes it.
    """
    tree = collision_humanoid().tree
    hands = []
    for frame, position in zip(HUMANOID_TOOLS.values(), targets, strict=True):
        pose = np.eye(4)
        pose[:3, 3] = position
        hands.append(FrameTask(frame, pose, rows="position", gain=gain, name=frame))
    posture = PostureTask(
        tree, tree.neutral(), gain=POSTURE_GAIN, weight=POSTURE_WEIGHT, name="posture"
    )
    limits = [JointBox(), *([] if limit is None else [limit])]
    return Stack(
        tree,
        [hands, [posture]],
        limits=limits,
        damping_sq=damping_sq,
        curvature_compensation=curvature_compensation,
    )


def collision_limit() -> CollisionLimit:
    """The suite's limit on :func:`collision_humanoid` (module docstring)."""
    return CollisionLimit(
        collision_humanoid(), margin=MARGIN, influence=INFLUENCE, gain=DAMPER_GAIN
    )


class PairDistances:
    """Every checked pair's signed distance at the tree's frame poses, in compiled code."""

    def __init__(self, model: CollisionModel) -> None:
        self.model = model
        self.world = model.world_buffers()
        self.result = np.zeros(RESULT_SIZE)
        self.distances = np.zeros(model.shape_pairs.shape[0])

    def __call__(self, frame_poses: FloatArray) -> FloatArray:
        """The distances [m], (p,), in the array this object reuses.

        Args:
            frame_poses: The frames' world poses of
                :meth:`~pyclik.robot.tree.KinematicTree.forward_kinematics`, (m, 4, 4) [m].
        """
        model, world = self.model, self.world
        model.place(frame_poses, world)
        collision_kernels.pair_distances(
            model.shape_pairs,
            world.capsule_ends,
            world.capsule_radii,
            world.sphere_centres,
            world.sphere_radii,
            world.box_centres,
            world.box_rotations,
            world.box_half_extents,
            self.result,
            self.distances,
        )
        return self.distances


@dataclass
class CollisionOutcome:
    """What one run did: its outcome, the properties it broke, its worst numbers.

    Attributes:
        outcome: ``"refused"``, ``"reached"``, ``"held"``, ``"converging"``, ``"silent"``
            or ``"failed step"``.
        penetration: A pair came inside the margin past the tolerance.
        position: A joint passed a position limit.
        velocity: A joint passed its speed limit.
        closest: The closest any pair came [m]; +inf for a refused start.
        closest_pair: Its two links.
        limit_excess: The largest excess past a position limit [rad].
        speed_ratio: The largest joint speed over its limit.
        hand_error: The worse hand's position error at the end [m].
        message: Why the run was refused or failed; empty otherwise.
    """

    outcome: str
    penetration: bool = False
    position: bool = False
    velocity: bool = False
    closest: float = math.inf
    closest_pair: tuple[str, str] = ("", "")
    limit_excess: float = 0.0
    speed_ratio: float = 0.0
    hand_error: float = 0.0
    message: str = ""


def simulate_draw(
    draw: CollisionDraw, *, avoid: bool = True, duration: float = DURATION
) -> CollisionOutcome:
    """Run ``draw`` on the ideal plant for ``duration`` [s] and judge it (module docstring).

    Args:
        draw: The run.
        avoid: With the collision limit (False: the same run without it, which shows the
            checks catch arms driven through each other).
        duration: Simulated time [s].
    """
    limit = collision_limit()
    tree = limit.model.tree
    try:
        limit.check_start(Configuration(tree, draw.start))
    except InvalidInputError as exc:
        return CollisionOutcome("refused", message=str(exc))
    stack = hands_stack(draw.targets, draw.gain, limit if avoid else None)
    compiled = CompiledStack(stack, draw.solver)
    measure = PairDistances(limit.model)
    dt = 1.0 / RATE_HZ
    steps = round(duration * RATE_HZ)
    tools = [tree.frame_index(frame) for frame in HUMANOID_TOOLS.values()]
    targets = np.array(draw.targets)
    q = np.empty((steps + 1, tree.n_q))
    velocities = np.empty((steps, tree.n_v))
    errors = np.empty(steps + 1)
    distances = np.empty((steps + 1, limit.rows))
    q[0] = draw.start
    for k in range(steps + 1):
        poses = tree.forward_kinematics(q[k])[1]
        distances[k] = measure(poses)
        errors[k] = float(np.max(np.linalg.norm(poses[tools, :3, 3] - targets, axis=1)))
        if k == steps:
            break
        try:
            velocities[k] = compiled.step(q[k], dt)
        except NumericalError as exc:
            return CollisionOutcome("failed step", message=str(exc))
        q[k + 1] = q[k] + velocities[k] * dt
    return judge(stack, limit, q, velocities, distances, errors)


def judge(
    stack: Stack,
    limit: CollisionLimit,
    q: FloatArray,
    velocities: FloatArray,
    distances: FloatArray,
    errors: FloatArray,
) -> CollisionOutcome:
    """The properties of the module docstring, of a run as it ran.

    Args:
        stack: The run's stack.
        limit: The collision limit (its margin, its pairs' links).
        q: Every sample's configuration, the state after the last step included, (K + 1, n).
        velocities: Each step's v, (K, n) [rad/s].
        distances: Every sample's pair distances, (K + 1, p) [m].
        errors: Every sample's worse hand's position error, (K + 1,) [m].
    """
    tree = stack.tree
    limits = check_limits(stack, q, velocities, 1.0 / RATE_HZ)
    sample, pair = np.unravel_index(int(np.argmin(distances)), distances.shape)
    closest = float(distances[sample, pair])
    window = tenth(errors.shape[0])
    at_bound = np.min(np.minimum(q[-1] - tree.lower, tree.upper - q[-1])) <= HELD_BAND
    if errors[-1] <= TRACKING_POSITION:
        outcome = "reached"
    elif np.min(distances[-1]) <= limit.margin + HELD_BAND or at_bound:
        outcome = "held"
    elif errors[-1] <= (1.0 - PROGRESS) * errors[-1 - window]:
        outcome = "converging"
    else:
        outcome = "silent"
    result = CollisionOutcome(
        outcome,
        penetration=closest < limit.margin - PENETRATION_TOLERANCE,
        position=limits.position,
        velocity=limits.velocity,
        closest=closest,
        closest_pair=limit.links[pair],
        limit_excess=limits.worst_excess,
        speed_ratio=limits.worst_speed_ratio,
        hand_error=float(errors[-1]),
    )
    reasons = []
    if result.penetration:
        first, second = result.closest_pair
        reasons.append(
            f"{first} and {second} {limit.margin - closest:.3g} m inside the margin at sample "
            f"{sample} ({closest:.6g} m apart)"
        )
    if result.position or result.velocity:
        reasons.append(
            f"limits: excess {limits.worst_excess:.3g} rad, speed {limits.worst_speed_ratio:.3g}× "
            "its limit"
        )
    if outcome == "silent":
        reasons.append(
            f"silent: the hands {errors[-1]:.3g} m off, neither held by a limit nor converging"
        )
    result.message = "; ".join(reasons)
    return result


# -- the suite -------------------------------------------------------------------------------

OUTCOMES = ("refused", "reached", "held", "converging", "silent", "failed step")
"""Every outcome a run can end in; the last two fail it."""


@dataclass
class CollisionStressReport:
    """What the suite found; penetrations, limit violations, silent and failed runs must be 0.

    Attributes:
        runs: Runs drawn.
        steps: Steps simulated.
        by_solver: Runs per solver.
        outcomes: Runs per outcome (:data:`OUTCOMES`).
        penetrations: Runs with a pair inside the margin past the tolerance.
        position_violations: Runs past a position limit.
        velocity_violations: Runs with a speed over its limit.
        closest: The closest any pair came in any run [m].
        closest_run: That run, its solver and its pair.
        limit_excess: The largest excess past a position limit [rad].
        speed_ratio: The largest joint speed over its limit.
        refusals: The first refusals' messages, for the table.
        failures: The first failed runs' messages, for the table.
        wall_time: Wall time of the suite [s].
    """

    runs: int = 0
    steps: int = 0
    by_solver: dict[str, int] = field(default_factory=dict)
    outcomes: dict[str, int] = field(default_factory=lambda: dict.fromkeys(OUTCOMES, 0))
    penetrations: int = 0
    position_violations: int = 0
    velocity_violations: int = 0
    closest: float = math.inf
    closest_run: str = ""
    limit_excess: float = 0.0
    speed_ratio: float = 0.0
    refusals: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    wall_time: float = 0.0

    @property
    def violations(self) -> int:
        """Runs that broke a property, summed over the properties."""
        return (
            self.penetrations
            + self.position_violations
            + self.velocity_violations
            + self.outcomes["silent"]
            + self.outcomes["failed step"]
        )

    def add(self, outcome: CollisionOutcome, solver: str, steps: int, run: int) -> None:
        """Count run number ``run``."""
        self.runs += 1
        self.steps += steps if outcome.outcome != "refused" else 0
        self.by_solver[solver] = self.by_solver.get(solver, 0) + 1
        self.outcomes[outcome.outcome] += 1
        self.penetrations += outcome.penetration
        self.position_violations += outcome.position
        self.velocity_violations += outcome.velocity
        if outcome.closest < self.closest:
            self.closest = outcome.closest
            self.closest_run = f"run {run}, {solver}, {' and '.join(outcome.closest_pair)}"
        self.limit_excess = max(self.limit_excess, outcome.limit_excess)
        self.speed_ratio = max(self.speed_ratio, outcome.speed_ratio)
        if outcome.outcome == "refused":
            if len(self.refusals) < 2:
                self.refusals.append(f"run {run}: {outcome.message}")
        elif outcome.message and len(self.failures) < 5:
            self.failures.append(f"run {run}, {solver}: {outcome.message}")

    def table(self) -> str:
        """The summary as a Markdown table."""
        counts = self.outcomes
        rows = [
            ("runs", f"{self.runs:,}"),
            ("by solver", ", ".join(f"{k} {v:,}" for k, v in self.by_solver.items())),
            ("steps", f"{self.steps:,}"),
            (
                f"penetrations (a pair > {PENETRATION_TOLERANCE:g} m inside the "
                f"{MARGIN:g} m margin)",
                f"{self.penetrations}",
            ),
            ("position violations", f"{self.position_violations}"),
            ("velocity violations", f"{self.velocity_violations}"),
            ("failed steps (non-finite v or QP without solution)", f"{counts['failed step']}"),
            ("silent (neither reached, held by a limit nor converging)", f"{counts['silent']}"),
            (
                "end: reached / held by a limit / converging / start refused",
                f"{counts['reached']:,} / {counts['held']:,} / {counts['converging']:,} / "
                f"{counts['refused']:,}",
            ),
            ("closest pair distance", f"{self.closest:.6g} m ({self.closest_run})"),
            (
                "worst limit excess / speed over its limit",
                f"{self.limit_excess:.3g} rad / {self.speed_ratio:.3g}×",
            ),
            ("wall time", f"{self.wall_time:.1f} s"),
        ]
        rows += [("start refused", message) for message in self.refusals]
        rows += [("failure", message) for message in self.failures]
        lines = ["| property | value |", "|---|---|"]
        lines += [f"| {name} | {value} |" for name, value in rows]
        return "\n".join(lines)


def collision_stress_suite(
    runs: int, seed: int = 0, *, duration: float = DURATION, progress: Progress | None = None
) -> CollisionStressReport:
    """Draw ``runs`` random runs (module docstring), run and judge each.

    Args:
        runs: Number of runs.
        seed: Seed of the random draws.
        duration: Simulated time of each run [s].
        progress: Called with a line of text every 500 runs.
    """
    started = time.perf_counter()
    report = CollisionStressReport()
    for run in range(runs):
        if progress is not None and run % 500 == 0:
            progress(f"run {run:,}/{runs:,}")
        draw = draw_run(seed, run)
        outcome = simulate_draw(draw, duration=duration)
        report.add(outcome, draw.solver, round(duration * RATE_HZ), run)
    report.wall_time = time.perf_counter() - started
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pyclik.stress_collision``: run the suite, print the table; 1 on a violation."""
    parser = argparse.ArgumentParser(prog="python -m pyclik.stress_collision", description=__doc__)
    parser.add_argument("--runs", type=int, default=10000, help="number of runs (10000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")
    parser.add_argument(
        "--duration", type=float, default=DURATION, help=f"seconds per run ({DURATION:g})"
    )
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(args, "stress_collision", "python -m pyclik.stress_collision", argv)
    report = collision_stress_suite(args.runs, args.seed, duration=args.duration, progress=print)
    section.publish(report.table(), f"Exit {1 if report.violations else 0}.")
    return 1 if report.violations else 0


if __name__ == "__main__":
    raise SystemExit(main())
