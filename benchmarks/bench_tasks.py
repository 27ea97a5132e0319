"""Tasks on trees against pink and mink: the same problems, one run, side by side.

Three problems, each solved closed loop by every library from the same starts towards the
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
  posture.

The libraries:

- ``pyclik SNS`` and ``pyclik QP``: :class:`~pyclik.stack.compiled.CompiledStack` on the
  tree, with the pose tasks in level 1 and the posture in level 2 (SNS ranks them; the QP
  weighs them); ``pyclik SNS, numba loop`` is the same step timed inside a compiled loop;
- ``pink``: ``pink.solve_ik`` with daqp on Pinocchio's model of the URDF;
- ``mink``: ``mink.solve_ik`` with daqp on the MJCF MuJoCo compiles from the same URDF.

The humanoid has no URDF of its own: one is written here from the tree's joint placements
and axes (:func:`tree_urdf`), and every peer's forward kinematics is checked against the
tree's before anything is measured.

Per library and problem the script prints the median time of one step called from Python
(the configuration's update, i.e. forward kinematics and Jacobians, and the solve; setting
the targets and the integration are the harness's and not timed), the tasks' errors at
the end,
measured by pyclik's tree on the library's final configuration, and the commanded samples
past a position or speed limit. The tables, with the command, date and machine, are written
into ``docs/benchmarks.md``, section ``bench_tasks``.

Run ``python benchmarks/bench_tasks.py`` (``make bench-tasks``; ``--targets 1 --steps 20
--no-write`` for a smoke test). The machine is shared and noisy: quote medians.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik._jit import jit
from pyclik.control.sns import DEFAULT_MAX_DAMPING_SQ
from pyclik.errors import PyclikError
from pyclik.limits import JointBox
from pyclik.paper import dual_arm, parameters
from pyclik.paper.humanoid import HUMANOID_TOOLS, humanoid_tree
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack import _dispatch as builtin_dispatch
from pyclik.stack.compiled import CompiledStack
from pyclik.stress_stack import panda_urdf
from pyclik.tasks import FrameTask, PostureTask, RelativeFrameTask
from pyclik.tasks.base import Task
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
"""One step at q (the tree's joint order): the joint velocity [rad/s] in the same order."""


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
    tree = problem.tree
    frames = {goal.frame for goal in problem.goals} | {
        goal.relative_to for goal in problem.goals if goal.relative_to is not None
    }
    for q in problem.checked:
        for frame in sorted(frames):
            error = float(
                np.max(np.abs(pose(_to_peer(q, order), frame) - tree.frame_pose(q, frame)))
            )
            if error > 1e-9:
                raise SystemExit(
                    f"{name}: {problem.name}: frame {frame}'s pose differs from the tree's by "
                    f"{error:.1e}"
                )


# -- the runs --------------------------------------------------------------------------------


@dataclass
class Measured:
    """One library on one problem, over every target."""

    name: str
    step_us: list[float] = field(default_factory=list)
    loop_us: list[float] = field(default_factory=list)
    position_errors: list[list[float]] = field(default_factory=list)
    """Per target, each goal's final position error [m]."""
    angle_errors: list[list[float]] = field(default_factory=list)
    """Per target, each goal's final angle error [rad]."""
    position_violations: int = 0
    speed_violations: int = 0
    worst_excess: float = 0.0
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
                position = np.maximum(tree.lower - q, q - tree.upper).max()
                speed = (np.abs(velocity) - tree.velocity_limits).max()
                measured.position_violations += int(position > TOLERANCE)
                measured.speed_violations += int(speed > TOLERANCE)
                measured.worst_excess = max(measured.worst_excess, position, speed, 0.0)
        except (PyclikError, ValueError, ArithmeticError) as exc:
            measured.failure = f"{type(exc).__name__}: {exc}"
            return measured
        if library.loop is not None and problem.duration is None:
            measured.loop_us.append(library.loop(problem.starts[k]))
        positions, angles = [], []
        for goal, target in zip(problem.goals, poses, strict=True):
            pose = goal.pose(tree, q)
            positions.append(float(np.linalg.norm(target[:3, 3] - pose[:3, 3])))
            cosine = 0.5 * (np.trace(target[:3, :3].T @ pose[:3, :3]) - 1.0)
            angles.append(float(np.arccos(np.clip(cosine, -1.0, 1.0))))
        measured.position_errors.append(positions)
        measured.angle_errors.append(angles)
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
        ratios = ", ".join(f"{np.median(p.step_us) / median:.1f}×" for p in peers)
        errors = " / ".join(
            f"{1e3 * max(p[g] for p in result.position_errors):.3g}, "
            f"{1e3 * max(a[g] for a in result.angle_errors):.3g}"
            for g in range(len(problem.goals))
        )
        lines.append(
            f"| {result.name} | {median:.1f} µs | {ratios} | {errors} | "
            f"{result.position_violations} / {result.speed_violations} |"
        )
        if result.loop_us:
            loop = float(np.median(result.loop_us))
            ratios = ", ".join(f"{np.median(p.step_us) / loop:.1f}×" for p in peers)
            lines.append(f"| {result.name}, numba loop | {loop:.1f} µs | {ratios} | (same run) | |")
    medians = {r.name: float(np.median(r.step_us)) for r in results if r.step_us}
    if "pyclik SNS" in medians and "pyclik QP" in medians:
        ratio = medians["pyclik QP"] / medians["pyclik SNS"]
        lines += ["", f"pyclik QP ÷ pyclik SNS, the same run: {ratio:.2f}×."]
    return lines


DIFFERENCES = """\
What differs between the libraries, as far as their APIs go:

- errors: pyclik's pose error is `p_d − p` and `log(R_d Rᵀ)` in the world frame (in the
  first hand's frame for the relative task); pink's and mink's is the SE(3) log of the
  body-frame error, which couples translation and rotation. The final errors of every
  library are measured the same way, by pyclik's tree on its final configuration;
- priorities: pyclik SNS ranks the pose tasks strictly above the posture; pyclik QP, pink and
  mink weigh them (1 against the posture's 1e-4), so the posture pulls the tasks a little;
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


def main(argv: Sequence[str] | None = None) -> None:
    """Run every library on both problems, print the tables and write them to the docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=TARGETS, help="targets per problem")
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help=f"closed-loop steps per run (default {STEPS}, the box's 10 s: 1000)",
    )
    parser.add_argument("--seed", type=int, default=0)
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(
        args, "bench_tasks", "python benchmarks/bench_tasks.py", argv, packages=PEER_PACKAGES
    )
    rng = np.random.default_rng(args.seed)
    box = box_problem()
    problems = [box, dual_arm_problem(args.targets, rng)]
    panda = panda_problem(args.targets, rng)
    if panda is None:
        print("example-robot-data is not installed: the Panda is left out")
    else:
        problems.append(panda)
    lines = []
    for problem in problems:
        libraries: list[Library | None] = [
            pyclik_library(problem, "sns"),
            pyclik_library(problem, "qp"),
            pink_library(problem),
            mink_library(problem),
        ]
        steps = problem.steps(args.steps)
        results = [run(library, problem, steps) for library in libraries if library]
        missing = [
            name for name, lib in zip(("pink", "mink"), libraries[2:], strict=True) if lib is None
        ]
        lines += table(problem, results)
        if missing:
            lines.append(f"\n{', '.join(missing)}: not installed")
        lines.append("")
    lines.append(DIFFERENCES)
    section.publish(
        "\n".join(lines),
        f"The box: one run of {box.steps(args.steps)} steps; the others: {args.targets} "
        f"targets × {problems[1].steps(args.steps)} steps; dt = {DT * 1e3:g} ms; medians "
        "over every step.",
    )


if __name__ == "__main__":
    main()
