"""Compile every numba kernel once, so that no later process pays for it: ``pyclik warmup``.

numba compiles a kernel the first time it is called with a new set of argument types and
keeps the machine code in its cache (next to the sources, or in ``NUMBA_CACHE_DIR``), so
only the first process on a machine compiles. That first process would otherwise be the
first IK call or the first ``pyclik reproduce`` a new user runs. Each task here calls the
public API the way the library's own front ends do, on inputs a few steps long, so that
every kernel is compiled for the argument types those calls give it.
"""

from __future__ import annotations

import importlib
import importlib.util
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numba
import numpy as np

if TYPE_CHECKING:
    from pyclik.control.controller import ClikController
    from pyclik.trajectory.pose import PoseTrajectory

KERNEL_MODULES = (
    "pyclik.control.active_set_qp",
    "pyclik.control.bounds",
    "pyclik.control.compiled",
    "pyclik.control.compiled_sns",
    "pyclik.control.ik",
    "pyclik.geometry.distance_kernels",
    "pyclik.geometry.rotation_kernels",
    "pyclik.limits.collision",
    "pyclik.limits.linear",
    "pyclik.limits.support_polygon",
    "pyclik.paper.tradeoff",
    "pyclik.robot.collision_kernels",
    "pyclik.robot.tree_kernels",
    "pyclik.sim.batch",
    "pyclik.sim.mujoco_plant",
    "pyclik.sim.stack_batch",
    "pyclik.stack._dispatch",
    "pyclik.stack.hold_kernels",
    "pyclik.stack.kernels",
    "pyclik.stack.null_space",
    "pyclik.tasks.com",
    "pyclik.tasks.frame",
    "pyclik.tasks.joint",
    "pyclik.tasks.relative_frame",
)
"""The modules whose functions pyclik compiles with numba (:mod:`pyclik._jit`)."""


@dataclass(frozen=True)
class Compiled:
    """What one warm-up task did.

    Attributes:
        task: What it ran.
        compiled: Kernel signatures compiled (not found in the cache).
        loaded: Kernel signatures loaded from the cache.
        seconds: Wall time [s].
        skipped: Why it did not run ("" if it ran), e.g. a missing extra.
    """

    task: str
    compiled: int
    loaded: int
    seconds: float
    skipped: str = ""


def kernel_counts() -> tuple[int, int]:
    """Kernel signatures compiled and loaded from the cache so far in this process."""
    compiled = loaded = 0
    for module in KERNEL_MODULES:
        for value in vars(importlib.import_module(module)).values():
            if isinstance(value, numba.core.registry.CPUDispatcher):
                stats = value.stats
                compiled += sum(stats.cache_misses.values())
                loaded += sum(stats.cache_hits.values())
    return compiled, loaded


def _clik_steps(folder: Path) -> None:
    """The compiled step and the streamed run of every compiled solver and objective."""
    from pyclik.control.compiled import CompiledController
    from pyclik.sim.stream import simulate_to_csv

    trajectory = _trajectory()
    q = np.full(7, 0.1)
    for controller in _controllers():
        CompiledController(controller).step(q, trajectory.sample(0.1), q.copy(), 0.01, np.zeros(7))
        simulate_to_csv(controller, trajectory, folder / "run.csv")


def _batches(folder: Path) -> None:
    """Batches on both plants, over threads and through the parallel kernel."""
    from pyclik.sim.batch import simulate_batch
    from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant

    controllers, trajectory = _controllers(), _trajectory()
    servo = FirstOrderServoPlant(30.0)
    for plants in (None, servo, DelayedPlant(servo, 1)):
        for kernel_min_runs in (1, len(controllers) + 1):
            simulate_batch(
                controllers,
                trajectory,
                plants=plants,
                record=True,
                kernel_min_runs=kernel_min_runs,
            )


def _reference_steps(folder: Path) -> None:
    """The SNS solver and velocity box that the step-by-step controller calls."""
    from pyclik.control.bounds import compiled_velocity_box
    from pyclik.control.compiled_sns import compiled_sns_solve
    from pyclik.robot.kinematics import jacobian
    from pyclik.sim.simulation import simulate

    hard = _controllers()[-1]
    simulate(hard, _trajectory())
    chain, q = hard.chain, np.full(7, 0.1)
    lower, upper = compiled_velocity_box(q, chain.lower, chain.upper, chain.velocity_limits, 0.01)
    compiled_sns_solve([(jacobian(chain, q), np.ones(6))], lower, upper, secondary=np.zeros(7))


def _inverse_kinematics(folder: Path) -> None:
    """One solve and a batch, as ``pyclik ik`` and :func:`~pyclik.solve_ik_batch` call them."""
    from pyclik.control.ik import IkSolver, solve_ik_batch
    from pyclik.robot.kinematics import forward_kinematics

    chain = _controllers()[-1].chain
    target = forward_kinematics(chain, np.full(7, 0.02)).matrix
    IkSolver(chain).solve(target, None, random_seed=0)
    solve_ik_batch(chain, np.array([target, target]))


def _tradeoff_floor(folder: Path) -> None:
    """The trade-off floor of ``pyclik reproduce`` (best poses inside the limits)."""
    from pyclik.paper.tradeoff import tradeoff_floor
    from pyclik.sim.simulation import simulate

    controller = _controllers()[-1]
    run = simulate(controller, _trajectory())
    tradeoff_floor(controller.chain, run, np.array([0.2, 0.8]))


def _kinematic_tree(folder: Path) -> None:
    """A tree's kinematics: poses, Jacobians, relative ones (the humanoid's two arms)."""
    from pyclik.paper.humanoid import HUMANOID_TOOLS, humanoid_tree

    tree = humanoid_tree()
    q = tree.neutral()
    right, left = HUMANOID_TOOLS["right"], HUMANOID_TOOLS["left"]
    tree.frame_pose(q, right)
    tree.frame_jacobian(q, right)
    tree.relative_pose(q, right, left)
    tree.relative_jacobian(q, right, left)


def _shape_distances(folder: Path) -> None:
    """Every pair of shapes' distance and its Jacobian row, through the checked functions."""
    from pyclik.geometry import distance

    start, end, centre, rotation, sizes = (
        np.zeros(3),
        np.ones(3),
        np.full(3, 2.0),
        np.eye(3),
        np.ones(3),
    )
    found = [
        distance.capsule_capsule_distance(start, end, 0.1, centre, end, 0.1),
        distance.capsule_sphere_distance(start, end, 0.1, centre, 0.1),
        distance.capsule_box_distance(start, end, 0.1, centre, rotation, sizes),
        distance.sphere_sphere_distance(start, 0.1, centre, 0.1),
        distance.sphere_box_distance(start, 0.1, centre, rotation, sizes),
    ]
    jacobian = np.zeros((6, 7))
    distance.distance_jacobian_row(found[0], np.eye(4), jacobian, np.eye(4), jacobian)


def _collision_shapes(folder: Path) -> None:
    """The humanoid's collision shapes placed in the world, its pairs measured at neutral."""
    from pyclik.paper.humanoid import humanoid_shapes, humanoid_tree
    from pyclik.robot.collision import CollisionModel

    tree = humanoid_tree()
    CollisionModel(tree, humanoid_shapes()).pair_distances(tree.neutral())


def _stacks(folder: Path) -> None:
    """The compiled stack step and loop, SNS and QP: the paper's dual-arm task, a few periods."""
    from pyclik.paper import ellipse_trajectory
    from pyclik.paper.dual_arm import box_stack, dual_arm_tree
    from pyclik.sim.stack_batch import simulate_stack_batch
    from pyclik.sim.stack_run import simulate_stack

    trajectory = ellipse_trajectory(duration=0.05)
    for solver in ("sns", "qp"):
        simulate_stack(box_stack(dual_arm_tree(), trajectory), solver=solver, engine="compiled")
        simulate_stack_batch([box_stack(dual_arm_tree(), trajectory)], solver=solver, record=True)


def _physics_twin(folder: Path) -> None:
    """The twin's servo kernels, a few physics steps (needs MuJoCo)."""
    from pyclik.sim.mujoco_plant import CascadedServo, MujocoPlant

    chain = _controllers()[0].chain
    for feedforward in ("none", "velocity", "inertia"):
        plant = MujocoPlant(chain, servo=CascadedServo(feedforward=feedforward))
        q = plant.reset(np.zeros(chain.dof))
        plant.step(q + 0.001, 0.01)


TASKS: tuple[tuple[str, Callable[[Path], None], str | None], ...] = (
    ("compiled CLIK steps and streamed runs (pinv, dls, sns, qp)", _clik_steps, None),
    ("batch simulation (threads, parallel kernel, servo and delay)", _batches, None),
    ("SNS solver and velocity box", _reference_steps, None),
    ("inverse kinematics (one target, a batch)", _inverse_kinematics, None),
    ("trade-off floor", _tradeoff_floor, None),
    ("kinematic tree", _kinematic_tree, None),
    ("distances between shapes", _shape_distances, None),
    ("collision shapes", _collision_shapes, None),
    ("task stacks (SNS and QP)", _stacks, None),
    ("physics twin servos", _physics_twin, "mujoco"),
)
"""Each task: what it compiles, the function, the optional package it needs."""


def _trajectory() -> PoseTrajectory:
    """The paper's ellipse, five control periods long."""
    from pyclik.paper import ellipse_trajectory

    return ellipse_trajectory(duration=0.05)


def _controllers() -> list[ClikController]:
    """A controller of every compiled solver and objective; the last one is the hard one."""
    from pyclik.control.controller import ClikController
    from pyclik.control.objectives import JointLimitAvoidance, Manipulability
    from pyclik.paper import THETA1_LIMITS
    from pyclik.paper.humanoid import humanoid_arm

    arm = humanoid_arm("right")
    lower, upper = arm.lower.copy(), arm.upper.copy()
    lower[0], upper[0] = THETA1_LIMITS
    limited = arm.with_limits(lower=lower, upper=upper, velocity_limits=[1.0] * arm.dof)
    return [
        ClikController(arm, solver="pinv"),
        ClikController(arm, objectives=[Manipulability(1.0)]),
        ClikController(limited, objectives=[JointLimitAvoidance.from_chain(limited, 0.005)]),
        ClikController(limited, solver="qp", priorities=["position", "orientation"]),
        ClikController(limited, solver="sns", priorities=["position", "orientation"]),
    ]


def warmup(progress: Callable[[int, int], None] | None = None) -> list[Compiled]:
    """Run every task of :data:`TASKS`, each kernel compiled unless the cache has it.

    Args:
        progress: Called with (tasks done, tasks) after each task.

    Returns:
        One :class:`Compiled` per task, in order.
    """
    results = []
    with tempfile.TemporaryDirectory(prefix="pyclik-warmup-") as folder:
        for done, (task, run, needs) in enumerate(TASKS, start=1):
            if needs is not None and importlib.util.find_spec(needs) is None:
                results.append(Compiled(task, 0, 0, 0.0, f"needs the {needs} package"))
            else:
                compiled, loaded = kernel_counts()
                started = time.perf_counter()
                run(Path(folder))
                seconds = time.perf_counter() - started
                now_compiled, now_loaded = kernel_counts()
                results.append(
                    Compiled(task, now_compiled - compiled, now_loaded - loaded, seconds)
                )
            if progress is not None:
                progress(done, len(TASKS))
    return results
