"""Tasks on trees against pink and mink: the same problems, one run, side by side.

Five problems, each solved closed loop by every library from the same starts towards the
same targets, with the same gains, weights and period as far as their APIs allow:

- **dual-arm box**: the paper's dual-arm task (:mod:`pyclik.paper.dual_arm`: its tree, 14
  joints with θ1 ∈ [0, 0.05] rad, the others within ±π, which URDF needs and the task never
  reaches, and 1 rad/s, from q = 0): the box frame at the right
  hand along the paper's ellipse (its pose at each step the target, for 10 s), the left
  hand's pose relative to the box held, then a posture, the second level that the paper's
  one-level task lacks and that pink and mink weigh;
- **dual arm, far targets**: the humanoid with every joint within ±2 rad and 1 rad/s (as
  in ``benchmarks/bench_stack.py``), from starts up to 0.6 rad from random reachable
  targets: the right hand's pose, the left hand's relative to the right hand's, then a
  posture. The speed limits bind for the first second or two: the solvers' saturated
  steps;
- **Panda**: example-robot-data's Franka Panda up to ``panda_hand`` (its fingers, one of
  them a mimic joint, removed), 7 joints with the URDF's limits: the hand's pose, then a
  posture;
- **Talos whole body** (:func:`talos_problem`): the shipped scenario
  ``pyclik/data/talos_wholebody.yaml`` (``pyclik wholebody``) as
  :func:`~pyclik.config.load_tree_simulation` loads it: example-robot-data's Talos with a
  free-flyer base, 6 + 32 DOF, from the SRDF's half-sitting with the soles on the ground;
  both soles' contacts held hard, the right gripper along the scenario's ellipse (the
  paper's, its plane turned 45° so that it reaches 16 cm forward and down, K_p2, 10 s), the
  left gripper held, then the half-sitting posture; the URDF's position and speed limits
  and the centre of mass inside the soles' polygon shrunk by 2 cm. Its table adds the
  soles' drift, the centre of mass outside the shrunk polygon, and a reach line: pink with
  the right arm alone;
- **collision** (:func:`collision_problem`): the humanoid of
  :func:`pyclik.stress_collision.collision_humanoid` (±2 rad, 1 rad/s, its capsules, torso
  box and head, 23 checked pairs of shapes), from q = 0, both hands' positions sent past
  each other in front of the torso to random targets, the arms kept 2 cm apart by pyclik's
  :class:`~pyclik.limits.CollisionLimit` and by mink's ``CollisionAvoidanceLimit`` on the
  same geometry (MuJoCo geoms of the same sizes on the same bodies, whose distances are
  checked against pyclik's; pink is left out, :data:`COLLISION_DIFFERENCES`). Its table
  adds the closest distance of any pair over the runs and the verdict on the issue's goal.

The libraries:

- ``pyclik SNS`` and ``pyclik QP``: :class:`~pyclik.stack.compiled.CompiledStack` on the
  tree, with the pose tasks in level 1 and the posture in level 2 (SNS ranks them; the QP
  weighs them); ``pyclik SNS, numba loop`` is the same step timed inside a compiled loop;
- ``pink``: ``pink.solve_ik`` with daqp on Pinocchio's model of the URDF;
- ``mink``: ``mink.solve_ik`` with daqp on the MJCF MuJoCo compiles from the same URDF.

The humanoid has no URDF of its own: one is written here from the tree's joint placements
and axes (:func:`tree_urdf`), and every peer's forward kinematics is checked against the
tree's before anything is measured.

On Talos pyclik's entries are :class:`~pyclik.stack.compiled.CompiledStack` on the
scenario's own stack (its levels, contacts, limits, damping and curvature compensation),
checked against :meth:`~pyclik.stack.Stack.solve` on its first steps; pink and mink take
its frames, gains, weights and targets (:data:`WHOLE_BODY_DIFFERENCES`), hold the soles by
hard equality constraints and the centre of mass by a cost (neither has a polygon
constraint); MuJoCo's model is the URDF with a free joint added, its base quaternion and
linear velocity converted at each step.

Per library and problem the script prints the median time of one step called from Python
(the configuration's update, i.e. forward kinematics and Jacobians, and the solve; setting
the targets and the integration are the harness's and not timed), the tasks' errors at
the end,
measured by pyclik's tree on the library's final configuration, and the commanded samples
past a position or speed limit. The tables, with the command, date and machine, are written
into ``docs/benchmarks.md``: the arms' problems (box, far targets, Panda) in section
``bench_tasks``, Talos's in ``bench_tasks_talos``, the collision problem's in
``bench_tasks_collision``. A run writes only the sections of the problems it runs, so that
``--problems talos`` leaves the others' tables as they were.

The machine is shared, and it runs in phases: for seconds to minutes every computation
takes about 1.4 times as long. So that a library's steps do not all land in a phase the
others' miss, each problem runs in rounds (``--rounds N``, default :data:`ROUNDS`): a round
runs every library once, in the tables' order, and
:func:`~pyclik._benchmark_page.machine_reference_us` is measured after each. A table's
step times, and the ratios between libraries, are medians over the steps of every round;
its other columns are the first round's (the runs are deterministic: a line says whether
the rounds reached the same results), and the line under it gives each round's machine
reference, so that a slowed round shows.

Run ``python benchmarks/bench_tasks.py`` (``make bench-tasks``; ``--targets 1 --steps 20
--rounds 1 --no-write`` for a smoke test; ``--problems talos`` for one problem). The
machine is shared and noisy: quote medians, beside the machine reference.
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace
from functools import partial
from typing import Any, Generic, TypeVar

import numpy as np

from pyclik._benchmark_page import add_page_arguments, machine_reference_us, open_section
from pyclik._jit import jit
from pyclik.config import TreeSimulationSetup, load_tree_simulation
from pyclik.control.sns import DEFAULT_MAX_DAMPING_SQ
from pyclik.errors import PyclikError
from pyclik.limits import CollisionLimit, JointBox, SupportPolygon
from pyclik.paper import dual_arm, parameters
from pyclik.paper.humanoid import HUMANOID_TOOLS, humanoid_tree
from pyclik.paper.wholebody import HAND_TASK, SCENARIO, shrunk_polygon
from pyclik.robot.collision import Capsule, CollisionModel, Sphere
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack import _dispatch as builtin_dispatch
from pyclik.stack.compiled import CompiledStack
from pyclik.stress_collision import POSTURE_GAIN as STRESS_POSTURE_GAIN
from pyclik.stress_collision import POSTURE_WEIGHT as STRESS_POSTURE_WEIGHT
from pyclik.stress_collision import (
    PairDistances,
    collision_limit,
    crossing_targets,
    hands_stack,
)
from pyclik.stress_stack import example_robot, panda_urdf, urdf_without
from pyclik.tasks import FrameTask, PostureTask, RelativeFrameTask
from pyclik.tasks.base import Task
from pyclik.tasks.contact import ContactTask
from pyclik.trajectory.pose import PoseTrajectory
from pyclik.typing import FloatArray, IntArray

DT = 0.01
"""Control period [s] of every library."""

GAIN = 10.0
"""K_p [1/s] of every task; pink's and mink's task gain is ``α = K_p dt``."""

POSTURE_WEIGHT = 1e-4
"""The posture's weight against the pose tasks' 1 (pink's and mink's cost: its root)."""

QP_DAMPING = 1e-12
"""Weight of ``‖v‖²`` in every QP (pink's and mink's default)."""

STEPS = 300
"""Closed-loop steps per target (3 s at :data:`DT`)."""

TARGETS = 5
"""Random reachable targets per problem."""

ROUNDS = 3
"""Rounds per problem, each running every library once (``--rounds``)."""

LOOP_CHUNK = 10
"""Steps per timed compiled loop."""

TOLERANCE = 1e-9
"""Excess over a position [rad] or speed [rad/s] limit that counts as a violation."""

PEER_PACKAGES = ("pin", "pin-pink", "mink", "mujoco", "daqp")
"""The peers' distributions, whose versions the tables' heading names."""

INERTIAL = (
    '<inertial><mass value="0.1"/>'
    '<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>'
)
"""A small inertial for the written URDF's links: MuJoCo refuses a moving body without
mass; kinematics do not depend on it."""

MUJOCO_COMPILER = '<mujoco><compiler fusestatic="false" discardvisual="true"/></mujoco>'
"""MuJoCo's URDF extension: keep fixed links as bodies (the task frames are among them)."""

# -- the problems ----------------------------------------------------------------------------


@dataclass(frozen=True)
class PoseGoal:
    """A pose task of a problem: ``frame``'s pose in the world, or in ``relative_to``'s."""

    frame: str
    relative_to: str | None = None

    @property
    def label(self) -> str:
        """The task's name in the tables."""
        return self.frame if self.relative_to is None else f"{self.frame} in {self.relative_to}"

    def pose(self, tree: KinematicTree, q: FloatArray) -> FloatArray:
        """The task's measured pose at ``q``, (4, 4)."""
        if self.relative_to is None:
            return tree.frame_pose(q, self.frame)
        return tree.relative_pose(q, self.relative_to, self.frame)


Targets = Callable[[int, float], list[FloatArray]]
"""Run k's target pose of each goal at time t [s]."""


@dataclass(frozen=True)
class Problem:
    """One benchmark problem: a tree, its URDF, the pose tasks, the posture and the runs."""

    name: str
    tree: KinematicTree
    urdf: str
    goals: tuple[PoseGoal, ...]
    posture: FloatArray
    starts: FloatArray
    """Each run's start, (runs, n)."""
    targets: Targets
    checked: FloatArray
    """Configurations at which each peer's poses of the task frames are checked."""
    duration: float | None = None
    """The runs' length [s] where the targets move (set before every step), else None."""

    def steps(self, given: int | None) -> int:
        """Steps per run: ``--steps`` where given, else the duration's or :data:`STEPS`."""
        if given is not None:
            return given
        return STEPS if self.duration is None else round(self.duration / DT)


def static_targets(goals: tuple[PoseGoal, ...], tree: KinematicTree, at: FloatArray) -> Targets:
    """Targets that hold, for run k, the goals' poses at configuration ``at[k]``."""
    poses = [[goal.pose(tree, q) for goal in goals] for q in at]
    return lambda k, _: poses[k]


def draws(
    tree: KinematicTree, count: int, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray]:
    """Targets in the middle 80 % of the limits and starts up to 0.6 rad from them, inside."""
    middle = 0.5 * (tree.lower + tree.upper)
    half = 0.5 * (tree.upper - tree.lower)
    targets = rng.uniform(middle - 0.8 * half, middle + 0.8 * half, (count, tree.joint_count))
    starts = np.clip(
        targets + rng.uniform(-0.6, 0.6, targets.shape), middle - 0.95 * half, middle + 0.95 * half
    )
    return starts, targets


def box_problem() -> Problem:
    """Problem (a): the paper's dual-arm box along the ellipse, and a posture (module docstring)."""
    tree = dual_arm.dual_arm_tree()
    # URDF's revolute joints need bounds: ±π where the paper's tree has none, never reached.
    tree = tree.with_limits(
        lower=np.where(np.isfinite(tree.lower), tree.lower, -math.pi),
        upper=np.where(np.isfinite(tree.upper), tree.upper, math.pi),
    )
    start = np.zeros(tree.joint_count)
    left = HUMANOID_TOOLS["left"]
    grip = tree.relative_pose(start, dual_arm.BOX_FRAME, left)
    trajectory = parameters.ellipse_trajectory()

    def targets(_: int, t: float) -> list[FloatArray]:
        sample = trajectory.sample(t)
        pose = np.eye(4)
        pose[:3, :3] = sample.rotation
        pose[:3, 3] = sample.position
        return [pose, grip]

    return Problem(
        name="dual-arm box: the paper's ellipse, 14 joints",
        tree=tree,
        urdf=tree_urdf(tree),
        goals=(PoseGoal(dual_arm.BOX_FRAME), PoseGoal(left, relative_to=dual_arm.BOX_FRAME)),
        posture=start,
        starts=start[np.newaxis],
        targets=targets,
        checked=tree.random_configurations(3, np.random.default_rng(1)),
        duration=trajectory.duration,
    )


def dual_arm_problem(targets: int, rng: np.random.Generator) -> Problem:
    """Problem (b): the humanoid's hands holding one box, far targets (module docstring)."""
    tree = humanoid_tree()
    tree = replace(
        tree,
        lower=np.full(tree.joint_count, -2.0),
        upper=np.full(tree.joint_count, 2.0),
        velocity_limits=np.full(tree.joint_count, 1.0),
    )
    starts, configurations = draws(tree, targets, rng)
    goals = (PoseGoal("right_tool"), PoseGoal("left_tool", relative_to="right_tool"))
    return Problem(
        name="dual arm, far targets: humanoid, 14 joints",
        tree=tree,
        urdf=tree_urdf(tree),
        goals=goals,
        posture=np.zeros(tree.joint_count),
        starts=starts,
        targets=static_targets(goals, tree, configurations),
        checked=configurations,
    )


def panda_problem(targets: int, rng: np.random.Generator) -> Problem | None:
    """Problem (c): the Panda's hand and a posture; None without example-robot-data."""
    urdf = panda_urdf(MUJOCO_COMPILER)
    if urdf is None:
        return None
    tree = KinematicTree.from_urdf(urdf, name="panda")
    starts, configurations = draws(tree, targets, rng)
    goals = (PoseGoal("panda_hand"),)
    return Problem(
        name="Panda, 7 joints",
        tree=tree,
        urdf=urdf,
        goals=goals,
        posture=0.5 * (tree.lower + tree.upper),
        starts=starts,
        targets=static_targets(goals, tree, configurations),
        checked=configurations,
    )


# -- the Talos whole-body problem --------------------------------------------------------------

TALOS_URDF = "talos_data/robots/talos_reduced.urdf"
"""The scenario's URDF under example-robot-data's ``robots`` folder, which the peers load too:
32 joints (legs, torso, arms, grippers, head) below ``base_link``, which floats."""

COM_WEIGHT = (1.0, 1.0, 0.0)
"""The peers' weights of the centre of mass's x, y and z held at their start: horizontal
only, where pyclik has the support polygon, a hard limit that neither peer has."""

REFERENCE_STEPS = 5
"""Closed-loop steps at the start on which pyclik's compiled step is checked against
:meth:`~pyclik.stack.Stack.solve`."""

REFERENCE_TOLERANCE = 1e-8
"""Largest difference [rad/s, m/s] allowed between the compiled step and the reference
(SNS agrees to about 1e-12; the QP's kernel and daqp to their tolerances)."""


@dataclass(frozen=True)
class WholeBodyProblem:
    """The shipped whole-body scenario, the same for every library.

    :data:`pyclik.paper.wholebody.SCENARIO` as pyclik loads it: the soles' contacts held
    hard, the right hand along the scenario's ellipse, the left hand held, the posture,
    the box and the support polygon. The peers take its frames, gains, weights and targets
    (:data:`WHOLE_BODY_DIFFERENCES`). ``q`` and ``v`` follow the tree (Pinocchio's).

    Attributes:
        name: The name in the tables.
        setup: The scenario: its stack (contacts, levels, limits), q0 and rate.
        urdf: The tree's URDF document, without meshes, with MuJoCo's compiler extension.
        hand: The task that follows the ellipse.
        held: The task that holds the other hand.
        posture: The posture task.
        contacts: The soles' contacts.
        polygon: The support polygon the centre of mass stays in, shrunk by its margin.
        checked: Configurations at which each peer's kinematics are checked, (k, n_q).
    """

    name: str
    setup: TreeSimulationSetup
    urdf: str
    hand: FrameTask
    held: FrameTask
    posture: PostureTask
    contacts: tuple[ContactTask, ...]
    polygon: SupportPolygon
    checked: FloatArray

    @property
    def tree(self) -> KinematicTree:
        """The floating-base tree of the scenario's stack."""
        return self.setup.stack.tree

    @property
    def start(self) -> FloatArray:
        """The scenario's q0 (half-sitting, the soles on the ground), (n_q,)."""
        return self.setup.q0

    @property
    def feet(self) -> tuple[str, ...]:
        """The contacts' frames."""
        return tuple(contact.frame for contact in self.contacts)

    @property
    def trajectory(self) -> PoseTrajectory:
        """The hand's trajectory (the scenario's ellipse)."""
        assert self.hand.trajectory is not None  # talos_problem checks it
        return self.hand.trajectory

    def hand_target(self, t: float) -> FloatArray:
        """The hand's target pose at time ``t`` [s], (4, 4)."""
        sample = self.trajectory.sample(t)
        pose = np.eye(4)
        pose[:3, :3] = sample.rotation
        pose[:3, 3] = sample.position
        return pose

    def steps(self, given: int | None) -> int:
        """Steps of the run: ``--steps`` where given, else the trajectory's duration."""
        return given if given is not None else round(self.trajectory.duration / DT)

    def com_outside(self, q: FloatArray) -> float:
        """How far the centre of mass's projection is outside the shrunk polygon [m], ≥ 0."""
        return distance_outside(self.tree.center_of_mass(q)[:2], shrunk_polygon(self.polygon))


def talos_problem() -> WholeBodyProblem | None:
    """The shipped scenario, loaded as ``pyclik wholebody`` loads it (module docstring).

    None without example-robot-data.
    """
    path = example_robot(TALOS_URDF)
    if path is None:
        return None
    setup = load_tree_simulation(SCENARIO)
    stack = setup.stack
    if abs(1.0 / setup.rate_hz - DT) > 1e-12:
        raise SystemExit(f"{SCENARIO}: rate_hz {setup.rate_hz:g}, expected {1 / DT:g}")
    named = {task.name: task for task in stack.tasks}
    hand, held, posture = (named.get(name) for name in (HAND_TASK, "left hand", "posture"))
    contacts = tuple(task for task in stack.constraints if isinstance(task, ContactTask))
    polygons = [limit for limit in stack.limits if isinstance(limit, SupportPolygon)]
    if (
        not isinstance(hand, FrameTask)
        or hand.trajectory is None
        or not isinstance(held, FrameTask)
        or not isinstance(posture, PostureTask)
        or not contacts
        or not polygons
    ):
        raise SystemExit(
            f"{SCENARIO}: expected contacts, a support polygon, a frame task {HAND_TASK!r} "
            "along a trajectory, a frame task 'left hand' and a posture task 'posture'"
        )
    tree = stack.tree
    return WholeBodyProblem(
        name=f"Talos whole body: the scenario's ellipse, {tree.n_v} DOF",
        setup=setup,
        urdf=urdf_without(path.read_text(), (), MUJOCO_COMPILER),
        hand=hand,
        held=held,
        posture=posture,
        contacts=contacts,
        polygon=polygons[0],
        checked=tree.random_configurations(3, np.random.default_rng(2)),
    )


def _cross(o: FloatArray, a: FloatArray, b: FloatArray) -> float:
    """The z of ``(a − o) × (b − o)``: positive where o, a, b turn counter-clockwise."""
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def distance_outside(point: FloatArray, polygon: FloatArray) -> float:
    """How far 2-D ``point`` is outside the convex counter-clockwise ``polygon`` [m]; 0 inside."""
    ends = np.roll(polygon, -1, axis=0)
    if all(_cross(a, b, point) >= 0.0 for a, b in zip(polygon, ends, strict=True)):
        return 0.0
    edges = ends - polygon
    along = np.clip(np.einsum("ij,ij->i", point - polygon, edges) / np.sum(edges**2, 1), 0, 1)
    nearest = polygon + along[:, None] * edges
    return float(np.min(np.linalg.norm(point - nearest, axis=1)))


# -- URDFs for the peers -----------------------------------------------------------------------


def _numbers(values: Sequence[float] | FloatArray) -> str:
    return " ".join(repr(float(value)) for value in values)


def _rpy(rotation: FloatArray) -> tuple[float, float, float]:
    """URDF's roll, pitch, yaw of a rotation (``R = Rz(y) Ry(p) Rx(r)``), gimbal lock too."""
    pitch = math.asin(max(-1.0, min(1.0, -float(rotation[2, 0]))))
    if math.cos(pitch) > 1e-9:
        roll = math.atan2(rotation[2, 1], rotation[2, 2])
        return roll, pitch, math.atan2(rotation[1, 0], rotation[0, 0])
    return 0.0, pitch, math.atan2(-rotation[0, 1], rotation[1, 1])


def _origin(transform: FloatArray) -> str:
    xyz, rpy = _numbers(transform[:3, 3]), _numbers(_rpy(transform[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def tree_urdf(tree: KinematicTree) -> str:
    """A URDF of a fixed-base tree of revolute joints, for the peers that read URDF.

    The root link is the tree's root; each joint moves a link ``<joint>_body``; every other
    frame is a link of its name on a fixed joint ``<frame>_fixed``.
    """

    def body(joint: int) -> str:
        return tree.root if joint < 0 else f"{tree.joint_names[joint]}_body"

    parts = [f'<robot name="{tree.name}">', MUJOCO_COMPILER, f'<link name="{tree.root}"/>']
    for j, name in enumerate(tree.joint_names):
        limits = (
            f'lower="{float(tree.lower[j])!r}" upper="{float(tree.upper[j])!r}" effort="1" '
            f'velocity="{float(tree.velocity_limits[j])!r}"'
        )
        parts += [
            f'<link name="{body(j)}">{INERTIAL}</link>',
            f'<joint name="{name}" type="revolute">'
            f'<parent link="{body(int(tree.joint_parents[j]))}"/>'
            f'<child link="{body(j)}"/>{_origin(tree.joint_placements[j])}'
            f'<axis xyz="{_numbers(tree.joint_axes[j])}"/><limit {limits}/></joint>',
        ]
    for f, name in enumerate(tree.frame_names):
        if name == tree.root:
            continue
        parts += [
            f'<link name="{name}">{INERTIAL}</link>',
            f'<joint name="{name}_fixed" type="fixed">'
            f'<parent link="{body(int(tree.frame_joints[f]))}"/><child link="{name}"/>'
            f"{_origin(tree.frame_placements[f])}</joint>",
        ]
    parts.append("</robot>")
    return "\n".join(parts)


# -- the libraries -------------------------------------------------------------------------------

Solve = Callable[[FloatArray], FloatArray]
"""One step at the tree's q: its velocity v (joint rates [rad/s], a floating base's twist first)."""


@dataclass
class Library:
    """A library on one problem: how to set a target, and its step."""

    name: str
    set_targets: Callable[[list[FloatArray]], None]
    solve: Solve
    loop: Callable[[FloatArray], float] | None = None
    """The per-step time [µs] of a compiled closed loop from q, where the library has one."""


def _stack(problem: Problem, damping_sq: float) -> tuple[Stack, list[Task]]:
    """The problem as a pyclik stack: the pose tasks, then the posture; the joint box."""
    tree = problem.tree
    goals: list[Task] = [
        FrameTask(goal.frame, gain=GAIN)
        if goal.relative_to is None
        else RelativeFrameTask(goal.relative_to, goal.frame, gain=GAIN)
        for goal in problem.goals
    ]
    posture = PostureTask(tree, problem.posture, gain=GAIN, weight=POSTURE_WEIGHT)
    # The peers' steps take no curvature term, so neither does this one: pyclik's default
    # for SNS and the QP subtracts the next period's predicted curvature, one more forward
    # pass per step (about 1.7 µs on the box, measured beside this table).
    stack = Stack(
        tree,
        [goals, [posture]],
        limits=[JointBox()],
        damping_sq=damping_sq,
        curvature_compensation=False,
    )
    return stack, goals


def pyclik_library(problem: Problem, solver: str) -> Library:
    """:class:`CompiledStack` with ``solver`` (SNS: its default λ²_max; QP: δ = 1e-12)."""
    stack, goals = _stack(problem, QP_DAMPING if solver == "qp" else DEFAULT_MAX_DAMPING_SQ)
    compiled = CompiledStack(stack, solver=solver)

    def set_targets(poses: list[FloatArray]) -> None:
        for goal, pose in zip(goals, poses, strict=True):
            goal.set_target(pose)  # type: ignore[attr-defined]
        compiled.refresh()

    def solve(q: FloatArray) -> FloatArray:
        return compiled.step(q, DT)

    loop = (lambda q: loop_us(compiled, q)) if solver == "sns" else None
    return Library(f"pyclik {solver.upper()}", set_targets, solve, loop)


@jit
def _closed_loop(
    ints: IntArray,
    floats: FloatArray,
    work: FloatArray,
    q: FloatArray,
    previous: FloatArray,
    dt: float,
    velocity: FloatArray,
    outputs: FloatArray,
    saturated_by: IntArray,
    steps: int,
) -> None:
    """``steps`` stack steps, each integrated into ``q`` (the ideal plant), in machine code."""
    for _ in range(steps):
        builtin_dispatch.sns_step(
            ints, floats, work, q, previous, q, dt, velocity, outputs, saturated_by
        )
        for j in range(q.shape[0]):
            q[j] += velocity[j] * dt


def loop_us(compiled: CompiledStack, start: FloatArray) -> float:
    """Median per-step time [µs] of the closed loop from ``start``, over :data:`STEPS` steps.

    Timed in chunks of :data:`LOOP_CHUNK` steps, so that the median leaves out the chunks
    another process preempted.
    """
    packed = compiled.packed
    n_v = start.shape[0]
    q = start.copy()
    previous, velocity = np.zeros(n_v), np.empty(n_v)
    outputs = np.zeros(packed.outputs.size)
    saturated_by = np.full(n_v, -1, dtype=np.int64)

    def steps(at: FloatArray, count: int) -> None:
        _closed_loop(
            packed.ints,
            packed.floats,
            packed.work,
            at,
            previous,
            DT,
            velocity,
            outputs,
            saturated_by,
            count,
        )

    steps(q.copy(), 1)
    times = []
    for _ in range(STEPS // LOOP_CHUNK):
        tic = time.perf_counter()
        steps(q, LOOP_CHUNK)
        times.append((time.perf_counter() - tic) / LOOP_CHUNK)
    return float(np.median(times) * 1e6)


def _order(names: Sequence[str], tree: KinematicTree) -> IntArray | None:
    """Where each of the tree's joints is in a peer's order of ``names``; None if the same."""
    order = np.array([list(names).index(name) for name in tree.joint_names], dtype=np.int64)
    return None if np.array_equal(order, np.arange(order.size)) else order


def pink_library(problem: Problem) -> Library | None:
    """Pink's ``solve_ik`` (daqp) on Pinocchio's model of the URDF; None without pink."""
    try:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask as PinkFrameTask
        from pink.tasks import PostureTask as PinkPostureTask
        from pink.tasks import RelativeFrameTask as PinkRelativeFrameTask
    except ImportError:
        return None
    model = pin.buildModelFromXML(problem.urdf)
    data = model.createData()
    order = _order(list(model.names)[1:], problem.tree)
    tree = problem.tree
    check_fk("pink", problem, lambda q, frame: pink_pose(pin, model, data, q, frame), order)
    alpha = GAIN * DT
    goals: list[Any] = [
        PinkFrameTask(goal.frame, position_cost=1.0, orientation_cost=1.0, gain=alpha)
        if goal.relative_to is None
        else PinkRelativeFrameTask(
            goal.frame, goal.relative_to, position_cost=1.0, orientation_cost=1.0, gain=alpha
        )
        for goal in problem.goals
    ]
    posture = PinkPostureTask(cost=math.sqrt(POSTURE_WEIGHT), gain=alpha)
    posture.set_target(_to_peer(problem.posture, order))
    tasks = [*goals, posture]
    limits = [ConfigurationLimit(model, config_limit_gain=1.0), VelocityLimit(model)]
    configuration = pink.Configuration(model, data, _to_peer(tree.neutral(), order))

    def set_targets(poses: list[FloatArray]) -> None:
        for task, pose in zip(goals, poses, strict=True):
            task.set_target(pin.SE3(pose.copy()))

    def solve(q: FloatArray) -> FloatArray:
        configuration.update(_to_peer(q, order))
        velocity = pink.solve_ik(
            configuration, tasks, DT, solver="daqp", damping=QP_DAMPING, limits=limits
        )
        return _from_peer(velocity, order)

    return Library("pink", set_targets, solve)


def pink_pose(pin: Any, model: Any, data: Any, q: FloatArray, frame: str) -> FloatArray:
    """Pinocchio's world pose of ``frame`` at its ``q``."""
    pin.framesForwardKinematics(model, data, q)
    pose: FloatArray = data.oMf[model.getFrameId(frame)].homogeneous
    return pose


def mink_library(problem: Problem) -> Library | None:
    """Mink's ``solve_ik`` (daqp) on the MJCF MuJoCo compiles from the URDF; None without."""
    try:
        import mink
        import mujoco
    except ImportError:
        return None
    model = mujoco.MjModel.from_xml_string(problem.urdf)
    names = [model.joint(i).name for i in range(model.njnt)]
    order = _order(names, problem.tree)
    data = mujoco.MjData(model)

    def mujoco_pose(q: FloatArray, frame: str) -> FloatArray:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        body = model.body(frame).id
        pose = np.eye(4)
        pose[:3, :3] = data.xmat[body].reshape(3, 3)
        pose[:3, 3] = data.xpos[body]
        return pose

    check_fk("mink", problem, mujoco_pose, order)
    tree = problem.tree
    alpha = GAIN * DT
    goals: list[Any] = [
        mink.FrameTask(goal.frame, "body", position_cost=1.0, orientation_cost=1.0, gain=alpha)
        if goal.relative_to is None
        else mink.RelativeFrameTask(
            goal.frame,
            "body",
            goal.relative_to,
            "body",
            position_cost=1.0,
            orientation_cost=1.0,
            gain=alpha,
        )
        for goal in problem.goals
    ]
    posture = mink.PostureTask(model, cost=math.sqrt(POSTURE_WEIGHT), gain=alpha)
    posture.set_target(_to_peer(problem.posture, order))
    tasks = [*goals, posture]
    speeds = dict(zip(tree.joint_names, tree.velocity_limits.tolist(), strict=True))
    limits = [mink.ConfigurationLimit(model, gain=1.0), mink.VelocityLimit(model, speeds)]
    configuration = mink.Configuration(model, _to_peer(tree.neutral(), order))

    def set_targets(poses: list[FloatArray]) -> None:
        for task, pose in zip(goals, poses, strict=True):
            task.set_target(mink.SE3.from_matrix(pose))

    def solve(q: FloatArray) -> FloatArray:
        configuration.update(_to_peer(q, order))
        velocity = mink.solve_ik(
            configuration, tasks, DT, solver="daqp", damping=QP_DAMPING, limits=limits
        )
        return _from_peer(velocity, order)

    return Library("mink", set_targets, solve)


# -- the peers on the whole-body problem ------------------------------------------------------


@dataclass(frozen=True)
class WholeBodyLibrary:
    """A library on the whole-body problem: how it follows the scenario's time, and its step."""

    name: str
    follow: Callable[[float], None]
    """Move the targets to time t [s] of the scenario's trajectory (the harness's, not timed)."""
    solve: Callable[[FloatArray, FloatArray], FloatArray]
    """v at q, given the last period's v (pyclik's curvature compensation predicts with it)."""
    agreement: float | None = None
    """pyclik's: the largest difference [rad/s, m/s] of its compiled step from
    :meth:`~pyclik.stack.Stack.solve` over the first :data:`REFERENCE_STEPS` steps."""


def pyclik_whole_body(problem: WholeBodyProblem, solver: str) -> WholeBodyLibrary:
    """:class:`CompiledStack` on the scenario's stack with ``solver``, as the scenario runs it.

    The compiled step whatever the file's ``engine``, first checked against
    :meth:`~pyclik.stack.Stack.solve` on :data:`REFERENCE_STEPS` closed-loop steps.
    """
    stack = problem.setup.stack
    compiled = CompiledStack(stack, solver=solver)
    tree = problem.tree
    q, previous = problem.start.copy(), np.zeros(tree.n_v)
    agreement = 0.0
    for step in range(REFERENCE_STEPS):
        compiled.packed.update(step * DT)
        velocity = compiled.step(q, DT, previous)
        reference = stack.solve(
            Configuration(tree, q), DT, solver=solver, previous_velocity=previous
        ).joint_velocity
        difference = float(np.max(np.abs(velocity - reference)))
        if difference > REFERENCE_TOLERANCE:
            raise SystemExit(
                f"pyclik {solver}: {problem.name}: the compiled step differs from Stack.solve "
                f"by {difference:.1e} at step {step}"
            )
        agreement = max(agreement, difference)
        q, previous = tree.integrate(q, velocity * DT), velocity

    def solve(at: FloatArray, last: FloatArray) -> FloatArray:
        return compiled.step(at, DT, last)

    return WholeBodyLibrary(f"pyclik {solver.upper()}", compiled.packed.update, solve, agreement)


def whole_body_checks(
    problem: WholeBodyProblem,
    pose: Callable[[FloatArray, str], FloatArray],
    com: Callable[[FloatArray], FloatArray],
) -> list[Check]:
    """A peer's task frames' poses and centre of mass against the tree's, at the tree's q."""
    tree = problem.tree
    frames = {*problem.feet, problem.hand.frame, problem.held.frame}
    return [
        *frame_checks(tree, frames, pose),
        ("the centre of mass", com, tree.center_of_mass),
    ]


def peer_gain(task: Task) -> float:
    """A peer's gain α = K_p dt of ``task``: one per task, its first row's (the position's)."""
    return float(task.gain[0]) * DT


def posture_target(problem: WholeBodyProblem) -> FloatArray:
    """The posture's target as a peer's configuration: q0's base, the task's joints."""
    target = problem.start.copy()
    target[problem.tree.n_q - problem.tree.joint_count :] = problem.posture.target
    return target


def pink_whole_body(problem: WholeBodyProblem) -> WholeBodyLibrary | None:
    """Pink's ``solve_ik`` (daqp) with the soles as equality constraints; None without pink.

    Pinocchio's free-flyer has the tree's ``q`` and ``v`` conventions and, from the URDF,
    its joint order, which is checked.
    """
    try:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import ComTask
        from pink.tasks import FrameTask as PinkFrameTask
        from pink.tasks import PostureTask as PinkPosture
    except ImportError:
        return None
    tree = problem.tree
    model = pin.buildModelFromXML(problem.urdf, pin.JointModelFreeFlyer())
    data = model.createData()
    if tuple(model.names)[2:] != tree.joint_names:
        raise SystemExit(f"pink: {problem.name}: Pinocchio's joint order is not the tree's")
    check_agreement(
        f"pink: {problem.name}",
        problem.checked,
        whole_body_checks(
            problem,
            lambda q, frame: pink_pose(pin, model, data, q, frame),
            lambda q: np.array(pin.centerOfMass(model, data, q)),
        ),
    )

    def frame_task(task: FrameTask, target: FloatArray) -> Any:
        cost = math.sqrt(task.weight)
        peer = PinkFrameTask(
            task.frame, position_cost=cost, orientation_cost=cost, gain=peer_gain(task)
        )
        peer.set_target(pin.SE3(target))
        return peer

    hand = frame_task(problem.hand, problem.hand_target(0.0))
    held = frame_task(problem.held, problem.held.target)
    feet = [frame_task(contact, contact.target) for contact in problem.contacts]
    com = ComTask(cost=np.sqrt(COM_WEIGHT), gain=GAIN * DT)
    com.set_target(tree.center_of_mass(problem.start))
    posture = PinkPosture(cost=math.sqrt(problem.posture.weight), gain=peer_gain(problem.posture))
    posture.set_target(posture_target(problem))
    tasks = [hand, held, com, posture]
    limits = [ConfigurationLimit(model, config_limit_gain=1.0), VelocityLimit(model)]
    configuration = pink.Configuration(model, data, problem.start.copy())
    damping = problem.setup.stack.damping_sq

    def follow(t: float) -> None:
        hand.set_target(pin.SE3(problem.hand_target(t)))

    def solve(q: FloatArray, _: FloatArray) -> FloatArray:
        configuration.update(q)
        velocity = pink.solve_ik(
            configuration,
            tasks,
            DT,
            solver="daqp",
            damping=damping,
            limits=limits,
            constraints=feet,
        )
        return np.asarray(velocity, dtype=float)

    return WholeBodyLibrary("pink", follow, solve)


def pink_arm_alone(problem: WholeBodyProblem) -> WholeBodyLibrary | None:
    """Pink with only the hand's arm moving: the rest locked at the start; None without pink.

    The reach check of the problem: the hand's task and the posture on Pinocchio's model
    reduced to the seven joints from the shoulder to the wrist, the same limits; its step
    returns the whole tree's ``v``, zero but for those joints.
    """
    try:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask as PinkFrameTask
        from pink.tasks import PostureTask as PinkPosture
    except ImportError:
        return None
    tree = problem.tree
    side = "right" if "right" in problem.hand.frame else "left"
    arm = [j for j, name in enumerate(tree.joint_names) if name.startswith(f"arm_{side}_")]
    full = pin.buildModelFromXML(problem.urdf, pin.JointModelFreeFlyer())
    moving = {name for j, name in enumerate(tree.joint_names) if j in arm}
    locked = [i for i, name in enumerate(full.names) if i > 0 and name not in moving]
    model = pin.buildReducedModel(full, locked, problem.start)
    data = model.createData()
    columns = np.array(arm) + tree.joint_offset
    entries = np.array(arm) + (tree.n_q - tree.joint_count)
    cost = math.sqrt(problem.hand.weight)
    hand = PinkFrameTask(
        problem.hand.frame,
        position_cost=cost,
        orientation_cost=cost,
        gain=peer_gain(problem.hand),
    )
    posture = PinkPosture(cost=math.sqrt(problem.posture.weight), gain=peer_gain(problem.posture))
    posture.set_target(posture_target(problem)[entries])
    limits = [ConfigurationLimit(model, config_limit_gain=1.0), VelocityLimit(model)]
    configuration = pink.Configuration(model, data, problem.start[entries])
    damping = problem.setup.stack.damping_sq

    def follow(t: float) -> None:
        hand.set_target(pin.SE3(problem.hand_target(t)))

    def solve(q: FloatArray, _: FloatArray) -> FloatArray:
        configuration.update(q[entries])
        velocity = np.zeros(tree.n_v)
        velocity[columns] = pink.solve_ik(
            configuration, [hand, posture], DT, solver="daqp", damping=damping, limits=limits
        )
        return velocity

    return WholeBodyLibrary(f"pink, the {side} arm alone", follow, solve)


def mink_whole_body(problem: WholeBodyProblem) -> WholeBodyLibrary | None:
    """Mink's ``solve_ik`` (daqp) with the soles as equality constraints; None without mink.

    MuJoCo compiles the URDF with a free joint added to the root body. Its ``qpos`` holds
    the base's quaternion as (qw, qx, qy, qz) and its ``qvel`` the base's linear velocity in
    the world's axes (the tree's: in the base's), the joints in its own order: each step
    converts both ways.
    """
    try:
        import mink
        import mujoco
    except ImportError:
        return None
    tree = problem.tree
    spec = mujoco.MjSpec.from_string(problem.urdf)
    spec.body(tree.root).add_freejoint()
    model = spec.compile()
    data = mujoco.MjData(model)
    order = _order([model.joint(i).name for i in range(1, model.njnt)], tree)
    base_rotation = np.empty(9)

    def to_mujoco(q: FloatArray) -> FloatArray:
        return np.concatenate([q[:3], q[6:7], q[3:6], _to_peer(q[7:], order)])

    def from_mujoco(qpos: FloatArray, qvel: FloatArray) -> FloatArray:
        mujoco.mju_quat2Mat(base_rotation, qpos[3:7])
        linear = base_rotation.reshape(3, 3).T @ qvel[:3]
        return np.concatenate([linear, qvel[3:6], _from_peer(qvel[6:], order)])

    def mujoco_pose(q: FloatArray, frame: str) -> FloatArray:
        data.qpos[:] = to_mujoco(q)
        mujoco.mj_kinematics(model, data)
        body = model.body(frame).id
        pose = np.eye(4)
        pose[:3, :3] = data.xmat[body].reshape(3, 3)
        pose[:3, 3] = data.xpos[body]
        return pose

    def mujoco_com(q: FloatArray) -> FloatArray:
        data.qpos[:] = to_mujoco(q)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        return np.array(data.subtree_com[0])

    check_agreement(
        f"mink: {problem.name}",
        problem.checked,
        whole_body_checks(problem, mujoco_pose, mujoco_com),
    )

    def frame_task(task: FrameTask, target: FloatArray) -> Any:
        cost = math.sqrt(task.weight)
        peer = mink.FrameTask(
            task.frame, "body", position_cost=cost, orientation_cost=cost, gain=peer_gain(task)
        )
        peer.set_target(mink.SE3.from_matrix(target))
        return peer

    hand = frame_task(problem.hand, problem.hand_target(0.0))
    held = frame_task(problem.held, problem.held.target)
    feet = [frame_task(contact, contact.target) for contact in problem.contacts]
    com = mink.ComTask(cost=np.sqrt(COM_WEIGHT), gain=GAIN * DT)
    com.set_target(tree.center_of_mass(problem.start))
    posture = mink.PostureTask(
        model, cost=math.sqrt(problem.posture.weight), gain=peer_gain(problem.posture)
    )
    posture.set_target(to_mujoco(posture_target(problem)))
    tasks = [hand, held, com, posture]
    speeds = dict(zip(tree.joint_names, tree.velocity_limits.tolist(), strict=True))
    limits = [mink.ConfigurationLimit(model, gain=1.0), mink.VelocityLimit(model, speeds)]
    configuration = mink.Configuration(model, to_mujoco(problem.start))
    damping = problem.setup.stack.damping_sq

    def follow(t: float) -> None:
        hand.set_target(mink.SE3.from_matrix(problem.hand_target(t)))

    def solve(q: FloatArray, _: FloatArray) -> FloatArray:
        qpos = to_mujoco(q)
        configuration.update(qpos)
        velocity = mink.solve_ik(
            configuration,
            tasks,
            DT,
            solver="daqp",
            damping=damping,
            limits=limits,
            constraints=feet,
        )
        return from_mujoco(qpos, velocity)

    return WholeBodyLibrary("mink", follow, solve)


def _to_peer(q: FloatArray, order: IntArray | None) -> FloatArray:
    if order is None:
        return q.copy()
    peer = np.empty_like(q)
    peer[order] = q
    return peer


def _from_peer(v: FloatArray, order: IntArray | None) -> FloatArray:
    return np.asarray(v, dtype=float) if order is None else np.asarray(v, dtype=float)[order]


def check_fk(
    name: str,
    problem: Problem,
    pose: Callable[[FloatArray, str], FloatArray],
    order: IntArray | None,
) -> None:
    """Exit naming the library if its pose of a task frame differs from the tree's by > 1e-9."""
    frames = {goal.frame for goal in problem.goals} | {
        goal.relative_to for goal in problem.goals if goal.relative_to is not None
    }
    check_agreement(
        f"{name}: {problem.name}",
        problem.checked,
        frame_checks(problem.tree, frames, lambda q, frame: pose(_to_peer(q, order), frame)),
    )


Check = tuple[str, Callable[[FloatArray], FloatArray], Callable[[FloatArray], FloatArray]]
"""What is compared, the peer's value at the tree's q and the tree's own."""


def frame_checks(
    tree: KinematicTree, frames: set[str], pose: Callable[[FloatArray, str], FloatArray]
) -> list[Check]:
    """The comparisons of each frame's world pose: the peer's ``pose`` and the tree's."""

    def checked(frame: str) -> Check:
        return (
            f"frame {frame}'s pose",
            lambda q: pose(q, frame),
            lambda q: tree.frame_pose(q, frame),
        )

    return [checked(frame) for frame in sorted(frames)]


def check_agreement(what: str, configurations: FloatArray, checks: list[Check]) -> None:
    """Exit naming ``what`` and the quantity if a peer's value and the tree's differ by > 1e-9."""
    for q in configurations:
        for quantity, peer, own in checks:
            error = float(np.max(np.abs(peer(q) - own(q))))
            if error > 1e-9:
                raise SystemExit(f"{what}: {quantity} differs from the tree's by {error:.1e}")


# -- the runs --------------------------------------------------------------------------------


@dataclass
class Violations:
    """The commanded samples past a joint's position or speed limit, over a run."""

    position: int = 0
    speed: int = 0
    worst_excess: float = 0.0
    """The largest excess over a limit [rad or rad/s]."""

    def record(self, tree: KinematicTree, joints: FloatArray, rates: FloatArray) -> None:
        """Count one sample: the joints' positions reached and the rates commanded."""
        position = float(np.maximum(tree.lower - joints, joints - tree.upper).max())
        speed = float((np.abs(rates) - tree.velocity_limits).max())
        self.position += int(position > TOLERANCE)
        self.speed += int(speed > TOLERANCE)
        self.worst_excess = max(self.worst_excess, position, speed, 0.0)


def pose_error(target: FloatArray, pose: FloatArray) -> tuple[float, float]:
    """The position [m] and angle [rad] of ``pose`` from ``target``, both (4, 4)."""
    cosine = 0.5 * (np.trace(target[:3, :3].T @ pose[:3, :3]) - 1.0)
    return (
        float(np.linalg.norm(target[:3, 3] - pose[:3, 3])),
        float(np.arccos(np.clip(cosine, -1.0, 1.0))),
    )


TIMED = {"timed": True}
"""The metadata of a result's times [µs], which the rounds pool (:func:`run_rounds`); its
other fields are what the runs reached, the same in every round."""


@dataclass
class Measured:
    """One library on one problem, over every target."""

    name: str
    step_us: list[float] = field(default_factory=list, metadata=TIMED)
    loop_us: list[float] = field(default_factory=list, metadata=TIMED)
    position_errors: list[list[float]] = field(default_factory=list)
    """Per target, each goal's final position error [m]."""
    angle_errors: list[list[float]] = field(default_factory=list)
    """Per target, each goal's final angle error [rad]."""
    violations: Violations = field(default_factory=Violations)
    failure: str | None = None


def run(library: Library, problem: Problem, steps: int) -> Measured:
    """Every run from its start, ``steps`` closed-loop steps each (the ideal plant)."""
    tree = problem.tree
    measured = Measured(library.name)
    for k in range(problem.starts.shape[0]):
        poses = problem.targets(k, 0.0)
        library.set_targets(poses)
        q = problem.starts[k].copy()
        try:
            for _ in range(min(steps, 20)):
                library.solve(q)  # warm-up: compilation, caches
            for step in range(steps):
                if problem.duration is not None:
                    poses = problem.targets(k, step * DT)
                    library.set_targets(poses)
                tic = time.perf_counter()
                velocity = library.solve(q)
                measured.step_us.append((time.perf_counter() - tic) * 1e6)
                q = q + velocity * DT
                measured.violations.record(tree, q, velocity)
        except (PyclikError, ValueError, ArithmeticError) as exc:
            measured.failure = f"{type(exc).__name__}: {exc}"
            return measured
        if library.loop is not None and problem.duration is None:
            measured.loop_us.append(library.loop(problem.starts[k]))
        errors = [
            pose_error(target, goal.pose(tree, q))
            for goal, target in zip(problem.goals, poses, strict=True)
        ]
        measured.position_errors.append([position for position, _ in errors])
        measured.angle_errors.append([angle for _, angle in errors])
    return measured


@dataclass
class WholeBodyMeasured:
    """One library on the whole-body problem, over its run."""

    name: str
    step_us: list[float] = field(default_factory=list, metadata=TIMED)
    hand_max: tuple[float, float] = (0.0, 0.0)
    """The hand's largest position [m] and angle [rad] errors along the ellipse."""
    hand_final: tuple[float, float] = (0.0, 0.0)
    held_max: tuple[float, float] = (0.0, 0.0)
    """The held hand's largest position [m] and angle [rad] from its start pose."""
    feet_max: tuple[float, float] = (0.0, 0.0)
    """The soles' largest position [m] and angle [rad] from their start poses."""
    com_outside: float = 0.0
    """The centre of mass's largest horizontal distance outside the support polygon [m]."""
    violations: Violations = field(default_factory=Violations)
    failure: str | None = None


def _larger(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    return max(a[0], b[0]), max(a[1], b[1])


def run_whole_body(
    library: WholeBodyLibrary, problem: WholeBodyProblem, steps: int
) -> WholeBodyMeasured:
    """One run from the start, ``steps`` closed-loop steps on the ideal plant (``q ⊕ v dt``).

    Every quantity is measured by the tree on the configuration each step reaches, against
    the target that step was given.
    """
    tree = problem.tree
    offset = tree.n_q - tree.joint_count
    frames = [tree.frame_index(task.frame) for task in (problem.hand, problem.held)]
    feet = [tree.frame_index(foot) for foot in problem.feet]
    start = tree.forward_kinematics(problem.start)[1]
    measured = WholeBodyMeasured(library.name)
    q, previous = problem.start.copy(), np.zeros(tree.n_v)
    try:
        library.follow(0.0)
        for _ in range(min(steps, 20)):
            library.solve(q, previous)  # warm-up: compilation, caches
        for step in range(steps):
            library.follow(step * DT)
            target = problem.hand_target(step * DT)
            tic = time.perf_counter()
            velocity = library.solve(q, previous)
            measured.step_us.append((time.perf_counter() - tic) * 1e6)
            q, previous = tree.integrate(q, velocity * DT), velocity
            measured.violations.record(tree, q[offset:], velocity[tree.joint_offset :])
            poses = tree.forward_kinematics(q)[1]
            measured.hand_final = pose_error(target, poses[frames[0]])
            measured.hand_max = _larger(measured.hand_max, measured.hand_final)
            held = pose_error(start[frames[1]], poses[frames[1]])
            measured.held_max = _larger(measured.held_max, held)
            for foot in feet:
                measured.feet_max = _larger(measured.feet_max, pose_error(start[foot], poses[foot]))
            measured.com_outside = max(measured.com_outside, problem.com_outside(q))
    except (PyclikError, ValueError, ArithmeticError) as exc:
        measured.failure = f"{type(exc).__name__}: {exc}"
    return measured


# -- the table ---------------------------------------------------------------------------------


def table(problem: Problem, results: list[Measured]) -> list[str]:
    """The Markdown table of one problem: medians, ratios to pyclik SNS, errors, violations."""
    goals = " / ".join(goal.label for goal in problem.goals)
    header = (
        f"| {problem.name} | step from Python | pink, mink ÷ this | final error, max over "
        f"targets: {goals} [mm, mrad] | samples past a limit: position / speed |"
    )
    lines = [header, "| --- | ---: | ---: | --- | ---: |"]
    peers = [r for r in results if r.name in ("pink", "mink") and r.step_us]
    for result in results:
        if result.failure is not None:
            lines.append(f"| {result.name} | failed: {result.failure} | | | |")
            continue
        median = float(np.median(result.step_us))
        errors = " / ".join(
            f"{1e3 * max(p[g] for p in result.position_errors):.3g}, "
            f"{1e3 * max(a[g] for a in result.angle_errors):.3g}"
            for g in range(len(problem.goals))
        )
        lines.append(
            f"| {result.name} | {median:.1f} µs | {peer_ratios(peers, median)} | {errors} | "
            f"{result.violations.position} / {result.violations.speed} |"
        )
        if result.loop_us:
            loop = float(np.median(result.loop_us))
            lines.append(
                f"| {result.name}, numba loop | {loop:.1f} µs | {peer_ratios(peers, loop)} | "
                "(same run) | |"
            )
    medians = {r.name: float(np.median(r.step_us)) for r in results if r.step_us}
    if "pyclik SNS" in medians and "pyclik QP" in medians:
        ratio = medians["pyclik QP"] / medians["pyclik SNS"]
        lines += ["", f"pyclik QP ÷ pyclik SNS, the same run: {ratio:.2f}×."]
    return lines


def peer_ratios(peers: Sequence[Measured | WholeBodyMeasured], median: float) -> str:
    """Each peer's median step over ``median``, as the tables print them."""
    return ", ".join(f"{np.median(p.step_us) / median:.1f}×" for p in peers)


def whole_body_table(
    problem: WholeBodyProblem, results: list[WholeBodyMeasured], reach: WholeBodyMeasured | None
) -> list[str]:
    """The Markdown table of the whole-body problem, and the reach line of the arm alone."""

    def pair(values: tuple[float, float]) -> str:
        return f"{1e3 * values[0]:.3g}, {1e3 * values[1]:.3g}"

    lines = [
        f"| {problem.name} | step from Python | pink, mink ÷ this | {problem.hand.frame} on "
        f"the ellipse, max / final [mm, mrad] | {problem.held.frame} held, max [mm, mrad] | "
        "soles' drift, max [mm, mrad] | CoM outside the support polygon shrunk by "
        f"{1e3 * problem.polygon.margin:g} mm, max [mm] | samples past a limit: position / "
        "speed (the largest excess [rad, rad/s]) |",
        "| --- | ---: | ---: | --- | --- | --- | ---: | ---: |",
    ]
    peers = [r for r in results if r.name in ("pink", "mink") and r.step_us]
    for result in results:
        if result.failure is not None:
            lines.append(f"| {result.name} | failed: {result.failure} | | | | | | |")
            continue
        median = float(np.median(result.step_us))
        lines.append(
            f"| {result.name} | {median:.1f} µs | {peer_ratios(peers, median)} | "
            f"{pair(result.hand_max)} / {pair(result.hand_final)} | {pair(result.held_max)} | "
            f"{pair(result.feet_max)} | {1e3 * result.com_outside:.3g} | "
            f"{result.violations.position} / {result.violations.speed} "
            f"({result.violations.worst_excess:.1e}) |"
        )
    if reach is not None:
        outcome = (
            f"failed: {reach.failure}"
            if reach.failure is not None
            else f"{pair(reach.hand_max)} / {pair(reach.hand_final)} [mm, mrad]"
        )
        lines += [
            "",
            f"Reach: {reach.name} (base, legs, torso, head and the other arm locked at the "
            f"start), {problem.hand.frame} on the ellipse, max / final: {outcome}.",
        ]
    medians = {r.name: float(np.median(r.step_us)) for r in results if r.step_us}
    if "pyclik SNS" in medians and "pyclik QP" in medians:
        ratio = medians["pyclik QP"] / medians["pyclik SNS"]
        lines += ["", f"pyclik QP ÷ pyclik SNS, the same run: {ratio:.2f}×."]
    return lines


# -- the collision problem ---------------------------------------------------------------------

GEOMETRY_TOLERANCE = 1e-6
"""Largest difference [m] allowed between MuJoCo's distance of a checked pair and pyclik's:
``mj_geomDistance`` of a capsule and a box iterates to about this; the capsule pairs agree
to rounding."""


@dataclass(frozen=True)
class CollisionProblem:
    """The hands crossing in front of the torso, their arms kept apart, for every library.

    Attributes:
        name: The name in the tables.
        limit: pyclik's collision limit: the model (:func:`collision_humanoid`), margin,
            influence distance and damper gain that mink's limit takes too.
        urdf: The tree's URDF document, with MuJoCo's compiler extension (no shapes).
        targets: Each run's right and left hand target positions, (3,) each [m].
        checked: Configurations at which mink's distances are checked, (k, 14).
    """

    name: str
    limit: CollisionLimit
    urdf: str
    targets: list[tuple[FloatArray, FloatArray]]
    checked: FloatArray

    @property
    def tree(self) -> KinematicTree:
        """The humanoid with its limits."""
        return self.limit.model.tree


def collision_problem(targets: int, rng: np.random.Generator) -> CollisionProblem:
    """The collision problem (module docstring): ``targets`` random crossing target pairs."""
    limit = collision_limit()
    tree = limit.model.tree
    return CollisionProblem(
        name=f"collision: hands crossing, humanoid, 14 joints, {limit.rows} pairs",
        limit=limit,
        urdf=tree_urdf(tree),
        targets=[crossing_targets(rng) for _ in range(targets)],
        checked=tree.random_configurations(3, np.random.default_rng(3)),
    )


Start = Callable[[tuple[FloatArray, FloatArray]], Solve]
"""A library's step for one run's hand targets."""


def pyclik_collision(problem: CollisionProblem, solver: str) -> tuple[str, Start]:
    """:class:`CompiledStack` of :func:`~pyclik.stress_collision.hands_stack` with ``solver``."""
    damping = QP_DAMPING if solver == "qp" else DEFAULT_MAX_DAMPING_SQ

    def start(targets: tuple[FloatArray, FloatArray]) -> Solve:
        stack = hands_stack(
            targets, GAIN, problem.limit, damping_sq=damping, curvature_compensation=False
        )
        compiled = CompiledStack(stack, solver=solver)
        return lambda q: compiled.step(q, DT)

    return f"pyclik {solver.upper()}", start


def mujoco_shapes(spec: Any, model: CollisionModel) -> dict[str, list[str]]:
    """Add each link's shapes to MuJoCo's body of that link as geoms; their names per link."""
    import mujoco

    names: dict[str, list[str]] = {}
    for link in model.links:
        body = spec.body(link)
        names[link] = []
        for i, shape in enumerate(model.shapes[link]):
            geom = body.add_geom()
            geom.name = f"{link}_shape{i}"
            names[link].append(geom.name)
            if isinstance(shape, Capsule):
                geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
                geom.fromto = np.concatenate([shape.start, shape.end])
                geom.size = [shape.radius, 0.0, 0.0]
            elif isinstance(shape, Sphere):
                geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
                geom.pos = shape.center
                geom.size = [shape.radius, 0.0, 0.0]
            else:
                geom.type = mujoco.mjtGeom.mjGEOM_BOX
                quaternion = np.empty(4)
                mujoco.mju_mat2Quat(quaternion, shape.rotation.ravel())
                geom.pos, geom.quat, geom.size = shape.center, quaternion, shape.half_extents
    return names


def mink_collision(problem: CollisionProblem) -> tuple[str, Start] | None:
    """Mink's ``solve_ik`` (daqp) with its ``CollisionAvoidanceLimit``; None without mink.

    The shapes are MuJoCo geoms of the same sizes on the same bodies (:func:`mujoco_shapes`),
    each checked pair of links one pair of geom groups; mink's pairs, distances at
    :attr:`CollisionProblem.checked` and poses are checked against pyclik's first.
    """
    try:
        import mink
        import mujoco
    except ImportError:
        return None
    tree, model = problem.tree, problem.limit.model
    spec = mujoco.MjSpec.from_string(problem.urdf)
    geoms = mujoco_shapes(spec, model)
    mj_model = spec.compile()
    data = mujoco.MjData(mj_model)
    order = _order([mj_model.joint(i).name for i in range(mj_model.njnt)], tree)
    limit = problem.limit
    collision = mink.CollisionAvoidanceLimit(
        mj_model,
        [(geoms[first], geoms[second]) for first, second in model.pairs],
        gain=limit.rate(DT) * DT,
        minimum_distance_from_collisions=limit.margin,
        collision_detection_distance=limit.influence,
    )
    if len(collision.geom_id_pairs) != limit.rows:
        raise SystemExit(
            f"mink: {problem.name}: {len(collision.geom_id_pairs)} geom pairs, pyclik "
            f"checks {limit.rows}"
        )
    pair_ids = [
        (mj_model.geom(a).id, mj_model.geom(b).id)
        for first, second in model.pairs
        for a, b in itertools.product(geoms[first], geoms[second])
    ]
    fromto = np.empty(6)

    def mujoco_distances(q: FloatArray) -> FloatArray:
        data.qpos[:] = _to_peer(q, order)
        mujoco.mj_kinematics(mj_model, data)
        return np.array(
            [mujoco.mj_geomDistance(mj_model, data, a, b, 10.0, fromto) for a, b in pair_ids]
        )

    measure = PairDistances(model)
    for q in problem.checked:
        error = float(np.max(np.abs(mujoco_distances(q) - measure(tree.forward_kinematics(q)[1]))))
        if error > GEOMETRY_TOLERANCE:
            raise SystemExit(f"mink: {problem.name}: a pair's distance differs by {error:.1e} m")
    alpha = GAIN * DT
    hands = [
        mink.FrameTask(frame, "body", position_cost=1.0, orientation_cost=0.0, gain=alpha)
        for frame in HUMANOID_TOOLS.values()
    ]
    posture = mink.PostureTask(
        mj_model, cost=math.sqrt(STRESS_POSTURE_WEIGHT), gain=STRESS_POSTURE_GAIN * DT
    )
    posture.set_target(_to_peer(tree.neutral(), order))
    speeds = dict(zip(tree.joint_names, tree.velocity_limits.tolist(), strict=True))
    limits = [
        mink.ConfigurationLimit(mj_model, gain=1.0),
        mink.VelocityLimit(mj_model, speeds),
        collision,
    ]
    configuration = mink.Configuration(mj_model, _to_peer(tree.neutral(), order))

    def start(targets: tuple[FloatArray, FloatArray]) -> Solve:
        for task, position in zip(hands, targets, strict=True):
            pose = np.eye(4)
            pose[:3, 3] = position
            task.set_target(mink.SE3.from_matrix(pose))

        def solve(q: FloatArray) -> FloatArray:
            configuration.update(_to_peer(q, order))
            velocity = mink.solve_ik(
                configuration,
                [*hands, posture],
                DT,
                solver="daqp",
                damping=QP_DAMPING,
                limits=limits,
            )
            return _from_peer(velocity, order)

        return solve

    return "mink", start


@dataclass
class CollisionMeasured:
    """One library on the collision problem, over every run."""

    name: str
    step_us: list[float] = field(default_factory=list, metadata=TIMED)
    closest: float = math.inf
    """The closest any checked pair came over the runs, measured by pyclik [m]."""
    closest_pair: tuple[str, str] = ("", "")
    hand_errors: list[tuple[float, float]] = field(default_factory=list)
    """Per run, the right and the left hand's final position error [m]."""
    violations: Violations = field(default_factory=Violations)
    failure: str | None = None


def run_collision(
    name: str, start: Start, problem: CollisionProblem, steps: int
) -> CollisionMeasured:
    """Every run from q = 0, ``steps`` closed-loop steps each (the ideal plant)."""
    tree = problem.tree
    measure = PairDistances(problem.limit.model)
    tools = [tree.frame_index(frame) for frame in HUMANOID_TOOLS.values()]
    measured = CollisionMeasured(name)
    for targets in problem.targets:
        solve = start(targets)
        q = tree.neutral()
        try:
            for _ in range(min(steps, 20)):
                solve(q)  # warm-up: compilation, caches
            for _ in range(steps):
                tic = time.perf_counter()
                velocity = solve(q)
                measured.step_us.append((time.perf_counter() - tic) * 1e6)
                q = q + velocity * DT
                measured.violations.record(tree, q, velocity)
                distances = measure(tree.forward_kinematics(q)[1])
                pair = int(np.argmin(distances))
                if distances[pair] < measured.closest:
                    measured.closest = float(distances[pair])
                    measured.closest_pair = problem.limit.links[pair]
        except (PyclikError, ValueError, ArithmeticError) as exc:
            measured.failure = f"{type(exc).__name__}: {exc}"
            return measured
        poses = tree.forward_kinematics(q)[1]
        right, left = (
            float(np.linalg.norm(poses[tool, :3, 3] - target))
            for tool, target in zip(tools, targets, strict=True)
        )
        measured.hand_errors.append((right, left))
    return measured


Result = TypeVar("Result", Measured, WholeBodyMeasured, CollisionMeasured)
Entry = TypeVar("Entry")


@dataclass
class Rounds(Generic[Result]):
    """Every library's results on one problem, over the rounds.

    Attributes:
        results: Each library's first round, its times (the fields of :data:`TIMED`) those
            of every round.
        references: :func:`~pyclik._benchmark_page.machine_reference_us` after each
            round [µs].
        differing: The libraries whose rounds did not all reach the first round's results.
    """

    results: list[Result]
    references: list[float]
    differing: list[str]

    def lines(self) -> list[str]:
        """The lines under the table: each round's machine reference, whether they agree."""
        agreement = (
            f"The rounds reached different results for {', '.join(self.differing)}: the "
            "columns but the step times are the first round's."
            if self.differing
            else "The rounds reached the same results in every column but the step times."
        )
        references = ", ".join(f"{reference:.1f}" for reference in self.references)
        return ["", f"Machine reference per round [µs]: {references}. {agreement}"]


def run_rounds(
    rounds: int, entries: Sequence[Entry], measure: Callable[[Entry], Result]
) -> Rounds[Result]:
    """``rounds`` rounds of ``measure`` on every entry in turn, the machine reference after each.

    Each library's steps are spread over the rounds, so that a slowed phase of the shared
    machine slows every library's median alike instead of one library's alone.
    """
    per_round: list[list[Result]] = []
    references = []
    for _ in range(rounds):
        per_round.append([measure(entry) for entry in entries])
        references.append(machine_reference_us())
    results: list[Result] = []
    differing = []
    for first, *others in zip(*per_round, strict=True):
        timed = [f.name for f in fields(first) if f.metadata.get("timed")]
        pooled = {name: [t for r in (first, *others) for t in getattr(r, name)] for name in timed}
        results.append(replace(first, **pooled))
        untimed: dict[str, list[float]] = {name: [] for name in timed}
        if any(replace(other, **untimed) != replace(first, **untimed) for other in others):
            differing.append(first.name)
    return Rounds(results, references, differing)


COLLISION_GOAL_US = 15.0
"""The issue's goal for the 14-joint dual-arm step with 20 pairs: a median at most this [µs]."""

COLLISION_GOAL_RATIO = 5.0
"""And at least this many times faster than mink's in the same run."""


def collision_table(problem: CollisionProblem, results: list[CollisionMeasured]) -> list[str]:
    """The Markdown table of the collision problem, and the goal's verdict."""
    margin = problem.limit.margin
    lines = [
        f"| {problem.name} | step from Python | mink ÷ this | closest pair over the runs "
        f"(margin {1e3 * margin:g}) [mm] | final hand error, max over targets: right / left "
        "[mm] | samples past a limit: position / speed |",
        "| --- | ---: | ---: | --- | --- | ---: |",
    ]
    mink = next((r for r in results if r.name == "mink" and r.step_us), None)
    medians = {r.name: float(np.median(r.step_us)) for r in results if r.step_us}
    for result in results:
        if result.failure is not None:
            lines.append(f"| {result.name} | failed: {result.failure} | | | | |")
            continue
        median = medians[result.name]
        versus = "" if mink is None else f"{medians['mink'] / median:.1f}×"
        right = max(error[0] for error in result.hand_errors)
        left = max(error[1] for error in result.hand_errors)
        lines.append(
            f"| {result.name} | {median:.1f} µs | {versus} | {1e3 * result.closest:.4f} "
            f"({' and '.join(result.closest_pair)}) | {1e3 * right:.3g} / {1e3 * left:.3g} | "
            f"{result.violations.position} / {result.violations.speed} |"
        )
    verdicts = []
    for name in ("pyclik SNS", "pyclik QP"):
        if name not in medians or "mink" not in medians:
            continue
        ratio = medians["mink"] / medians[name]
        met = medians[name] <= COLLISION_GOAL_US and ratio >= COLLISION_GOAL_RATIO
        verdicts.append(
            f"{name} {medians[name]:.1f} µs, {ratio:.1f}× mink: {'met' if met else 'not met'}"
        )
    if verdicts:
        lines += [
            "",
            f"The goal, a median of at most {COLLISION_GOAL_US:g} µs and at least "
            f"{COLLISION_GOAL_RATIO:g}× mink in the same run: {'; '.join(verdicts)}.",
        ]
    return lines


COLLISION_DIFFERENCES = """\
The collision problem, as each library states it:

- the robot: the paper's humanoid, every joint within ±2 rad and 1 rad/s, from q = 0
  (the hands 0.65 m apart); each run sends the right hand's position to a random target
  on the left of the torso's mid-plane and the left hand's to the right
  (`pyclik.stress_collision.crossing_targets`), K_p = 10 1/s (mink's α = 0.1), the
  posture to q = 0 below (weight 1e-4, K_p = 0.5 1/s);
- the shapes: `humanoid_shapes`' capsules on the upper arms, forearms and hands and the
  torso box, and a head sphere (`pyclik.stress_collision.HEAD`); the pairs: every pair of
  links with shapes but an arm's consecutive links, 17 pairs of links, 23 of shapes. Mink
  has the same capsules, box and sphere as MuJoCo geoms on the same bodies of the MJCF that
  MuJoCo compiles from the URDF, one geom pair per pyclik row (checked), and its distances
  (`mj_geomDistance`) agree with pyclik's at three random configurations to 1e-6 m;
- the damper: pyclik's `CollisionLimit` (margin 2 cm, influence 0.1 m, ξ = 20 1/s) and
  mink's `CollisionAvoidanceLimit` with the same minimum distance, detection distance and
  gain ξ dt = 0.2: both rows are `ḋ ≥ −ξ (d − d_s)` within the detection distance. Inside
  the margin mink's bound is 0 (the gap may not shrink), pyclik's asks it to grow back;
- the closest distance is measured by pyclik's kernels on each library's configuration
  after every step; pink is left out: its collision avoidance is a barrier on Pinocchio's
  geometry model (coal), not a limit of this kind."""


DIFFERENCES = """\
What differs between the libraries, as far as their APIs go:

- errors: pyclik's pose error is `p_d − p` and `log(R_d Rᵀ)` in the world frame (in the
  first hand's frame for the relative task); pink's and mink's is the SE(3) log of the
  body-frame error, which couples translation and rotation. The final errors of every
  library are measured the same way, by pyclik's tree on its final configuration;
- priorities: pyclik SNS ranks the pose tasks strictly above the posture (a level of its
  own, which SNS weighs as its only task: its weight does not matter there); pyclik QP, pink
  and mink weigh them (1 against the posture's 1e-4), so the posture pulls the tasks a
  little;
- gains: K_p = 10 1/s for every task; pink's and mink's task gain is α = K_p dt = 0.1;
- limits: the same position and speed limits: pyclik's box, pink's and mink's inequality
  rows `G Δq ≤ h`, each with a position-limit gain of 1 (pink's default 0.5, mink's 0.95);
- QP: every QP weighs `‖v‖²` by 1e-12; pink and mink solve theirs by daqp through
  qpsolvers, pyclik's QP by its compiled dual active-set kernel (daqp's algorithm, held to
  daqp's solutions by the tests), warm-started from the last step's active set;
- targets: the box's moves along the ellipse at each step, set before the step and not
  timed, with no feed-forward (pink and mink take none); the other problems' are fixed;
- SNS's adaptive damping has its default λ²_max 1e-3 (none of the others damp);
- a step is the configuration's update (forward kinematics, Jacobians) and the solve;
  the peers' joints are permuted to their order where it differs (MuJoCo's)."""


PROBLEMS = ("box", "far", "panda", "talos", "collision")
"""The problems ``--problems`` chooses from: the dual-arm box, its far targets, the Panda,
Talos's whole body, the hands crossing with collision avoidance."""


def _missing(libraries: Sequence[object | None], peers: Sequence[str]) -> list[str]:
    """Where a peer's library is None, a line saying that it is not installed, else none."""
    absent = [name for name, library in zip(peers, libraries, strict=True) if library is None]
    return [f"\n{', '.join(absent)}: not installed"] if absent else []


WHOLE_BODY_DIFFERENCES = """\
Talos's whole body, the shipped scenario (`pyclik/data/talos_wholebody.yaml`, loaded by
`load_tree_simulation`: talos_reduced.urdf with a free-flyer base, 6 + 32 DOF, from the
SRDF's half-sitting with the soles on the ground), as each library states it:

- pyclik: `CompiledStack` on the scenario's stack, SNS and the QP: the soles' flat contacts
  (gain 50) as hard equalities above the levels [right hand], [left hand], [posture]; the
  box of the URDF's position and speed limits; the support polygon (each sole 0.21 × 0.13
  m, talos_reduced_box.urdf's collision boxes, shrunk by 2 cm) as rows `G v ≤ h`; λ² =
  1e-6 (SNS's λ²_max, the QP's weight of `‖v‖²`); the curvature compensation on (a second
  forward pass per step, the scenario's default); each step checked against `Stack.solve`
  on the first steps. SNS ranks the levels; the QP weighs them (1, 1 and the posture's
  1e-4);
- the soles: pink and mink keep both where they start by hard equality constraints
  (`solve_ik`'s `constraints`: each sole's `FrameTask` row block `J Δq = −α e`, α = 0.5,
  the contacts' K_p dt), not costs;
- the centre of mass: neither peer has a support-polygon constraint, so a `ComTask` keeps
  its start's x and y (weight 1, z free, α = 0.1); the table measures how far every
  library's leaves the shrunk polygon;
- the right hand: its target at each step the scenario's ellipse at that time (no
  feed-forward for the peers, which take none; pyclik's task has the trajectory's twist as
  its feed-forward); K_p2 is per row (2.56 1/s on the position, 0.0256, 0.0711 and 0.64 on
  the world's rotation axes) and a peer has one gain per task: α = 2.56 dt, the
  position's. The left hand held at its start pose (K_p = 20, α = 0.2), both weight 1
  (pink's and mink's costs: the roots of the weights); the posture to half-sitting at
  weight 1e-4 and K_p = 0.5 (α = 0.005). No priorities: the peers weigh every task in one
  cost, as pyclik's QP;
- limits: `ConfigurationLimit` (gain 1) and `VelocityLimit`, the URDF's, on the 32 joints
  (none on the base); the grippers start at their upper bound, 0, where daqp's tolerance
  lets them past by up to about 1e-6 rad; every QP weighs `‖v‖²` by the scenario's 1e-6;
- conventions: mink's `qpos` stores the base's quaternion as (qw, qx, qy, qz) and its
  `qvel` the base's linear velocity in world axes, converted inside the timed step; every
  run is integrated by the tree (`q ⊕ v dt` on SE(3), Pinocchio's) and measured by it;
- the reach line: pink with only the right arm's seven joints moving, the same hand task
  and limits, shows the ellipse is beyond the arm alone."""


def timing(rounds: int) -> str:
    """The end of a table's heading: the period, the rounds, what the medians are over."""
    return (
        f"dt = {DT * 1e3:g} ms; {rounds} rounds, each running every library once in the "
        "table's order; medians over every step of every round."
    )


def main(argv: Sequence[str] | None = None) -> None:
    """Run every library on the chosen problems, print the tables and write them to the docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=TARGETS, help="targets per problem")
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help=f"closed-loop steps per run (default {STEPS}; the box's 10 s: 1000, Talos's 12 s: "
        "1200)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--rounds",
        type=int,
        default=ROUNDS,
        help="rounds per problem, each running every library once in turn, the machine "
        "reference measured after each; the step times are medians over every round "
        f"(default {ROUNDS})",
    )
    parser.add_argument(
        "--problems",
        nargs="+",
        choices=PROBLEMS,
        default=list(PROBLEMS),
        help="the problems to run (default all); a section of the page is written where one "
        "of its problems runs (the arms: box, far, panda; talos; collision), with those that ran",
    )
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    chosen = set(args.problems)
    command = "python benchmarks/bench_tasks.py"
    # Talos and the collision problem have sections of their own, so that either runs
    # alone without emptying the others' tables.
    section = (
        open_section(args, "bench_tasks", command, argv, packages=PEER_PACKAGES)
        if chosen & {"box", "far", "panda"}
        else None
    )
    talos_section = (
        open_section(args, "bench_tasks_talos", command, argv, packages=PEER_PACKAGES)
        if "talos" in chosen
        else None
    )
    collision_section = (
        open_section(args, "bench_tasks_collision", command, argv, packages=PEER_PACKAGES)
        if "collision" in chosen
        else None
    )
    # Both random problems are drawn whichever run, so that each one's targets depend on
    # the seed alone.
    rng = np.random.default_rng(args.seed)
    box = box_problem()
    far = dual_arm_problem(args.targets, rng)
    panda = panda_problem(args.targets, rng)
    collision = collision_problem(args.targets, rng)
    talos = talos_problem() if "talos" in chosen else None
    if panda is None and "panda" in chosen:
        print("example-robot-data is not installed: the Panda is left out")
    problems = [
        problem
        for key, problem in (("box", box), ("far", far), ("panda", panda))
        if key in chosen and problem is not None
    ]
    lines = []
    for problem in problems:
        libraries: list[Library | None] = [
            pyclik_library(problem, "sns"),
            pyclik_library(problem, "qp"),
            pink_library(problem),
            mink_library(problem),
        ]
        present = [library for library in libraries if library]
        measure = partial(run, problem=problem, steps=problem.steps(args.steps))
        rounds = run_rounds(args.rounds, present, measure)
        lines += table(problem, rounds.results) + rounds.lines()
        lines += _missing(libraries[2:], ("pink", "mink"))
        lines.append("")
    if problems:
        lines += [DIFFERENCES, ""]
    counts = []
    if "box" in chosen:
        counts.append(f"the box: one run of {box.steps(args.steps)} steps")
    if {"far", "panda"} & chosen:
        counts.append(
            f"far targets and the Panda: {args.targets} targets × {far.steps(args.steps)} steps"
        )
    if section is not None:
        summary = "; ".join(counts)
        section.publish(
            "\n".join(lines).strip("\n"),
            f"{summary[0].upper()}{summary[1:]}; {timing(args.rounds)}",
        )
    if talos_section is not None and talos is None:
        talos_section.publish("example-robot-data is not installed: Talos is left out.", "")
    elif talos_section is not None and talos is not None:
        peers = [pink_whole_body(talos), mink_whole_body(talos)]
        entries = [pyclik_whole_body(talos, "sns"), pyclik_whole_body(talos, "qp"), *peers]
        steps = talos.steps(args.steps)
        whole_body = run_rounds(
            args.rounds,
            [library for library in entries if library],
            partial(run_whole_body, problem=talos, steps=steps),
        )
        # The reach line reports where the arm gets to, not its time: one run says it.
        alone = pink_arm_alone(talos)
        talos_lines = whole_body_table(
            talos,
            whole_body.results,
            None if alone is None else run_whole_body(alone, talos, steps),
        )
        talos_lines += whole_body.lines()
        agreements = [
            f"{library.name} {library.agreement:.1e}"
            for library in entries
            if library is not None and library.agreement is not None
        ]
        talos_lines += [
            "",
            f"pyclik's compiled steps against Stack.solve over the first {REFERENCE_STEPS} "
            f"steps, the largest difference of v [rad/s, m/s]: {', '.join(agreements)}.",
            *_missing(peers, ("pink", "mink")),
            "",
            WHOLE_BODY_DIFFERENCES,
        ]
        talos_section.publish(
            "\n".join(talos_lines).strip("\n"),
            f"Talos: one run of {steps} steps; {timing(args.rounds)}",
        )
    if collision_section is not None:
        steps = args.steps if args.steps is not None else STEPS
        avoiding: list[tuple[str, Start] | None] = [
            pyclik_collision(collision, "sns"),
            pyclik_collision(collision, "qp"),
            mink_collision(collision),
        ]
        crossing = run_rounds(
            args.rounds,
            [entry for entry in avoiding if entry],
            lambda entry: run_collision(*entry, collision, steps),
        )
        collision_lines = [
            *collision_table(collision, crossing.results),
            *crossing.lines(),
            *_missing(avoiding[2:], ("mink",)),
            "",
            COLLISION_DIFFERENCES,
        ]
        collision_section.publish(
            "\n".join(collision_lines),
            f"The collision problem: {args.targets} targets × {steps} steps; {timing(args.rounds)}",
        )


if __name__ == "__main__":
    main()
