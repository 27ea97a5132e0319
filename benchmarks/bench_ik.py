"""Positional IK success rate and time per solve: pyclik against its peers, in one run.

Per robot, targets are the tool poses of configurations drawn uniformly inside the joint
limits, and each solver starts from a seed drawn uniformly inside them. A solve succeeds
when the returned configuration is inside the limits and its pose is within 1e-6 m and
1e-5 rad of the target, checked here with pyclik's forward kinematics for every solver
(each peer's own success flag is not trusted). Each solve is timed from Python, one call
per target.

- ``pyclik``: :meth:`pyclik.control.ik.IkSolver.solve` (projected LM, restarts);
- ``rtb ik_LM``: Robotics Toolbox's C++ Levenberg–Marquardt on an ETS of the same URDF
  (``joint_limits=True``, 30 iterations × 100 searches, ``tol`` 1e-13 on ``½eᵀe``);
- ``trac-ik``: TRAC-IK through ``pytracik`` (Speed mode, 5 ms timeout, ε = 1e-6);
- ``pink``: pink's ``solve_ik`` (daqp, ConfigurationLimit) iterated from the seed with
  dt = 1 s until converged or 100 steps, on fewer targets (it is slow).

Success at equal time: the fraction of all targets solved within a budget per solve
(a solve that succeeded but took longer counts as a failure at that budget).

Robots: the paper's humanoid right arm (Table I, with limits ±2 rad on every joint, since
the paper prints none; written to a URDF here for the peers) and, from the
example-robot-data wheel, Franka Panda (panda_link0 → panda_hand_tcp), Kinova Jaco 2
(j2s6s200_link_base → j2s6s200_end_effector), UR5 (base_link → tool0) and Talos's left
arm (torso_2_link → arm_left_7_link), loaded with ``SerialChain.from_urdf`` and checked
against Pinocchio's FK of the same URDF.

Run ``python benchmarks/bench_ik.py`` (``--targets 200 --pink-targets 20 --no-write`` for a
smoke test); it needs the ``bench`` extra. The table is written into ``docs/benchmarks.md``,
section ``bench_ik``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.control.ik import IkSolver
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics
from pyclik.typing import FloatArray

POSITION_TOLERANCE = 1e-6
ANGLE_TOLERANCE = 1e-5
BUDGETS_US = (50.0, 100.0, 250.0, 1000.0, 5000.0)

PEER_PACKAGES = ("roboticstoolbox-python", "pytracik", "pin-pink", "pin", "example-robot-data")
"""The peers' distributions and the robots', whose versions the table's heading names."""


@dataclass(frozen=True)
class Robot:
    """A chain for pyclik and the URDF, base and tip the peers load."""

    name: str
    chain: SerialChain
    urdf: Path
    base: str
    tip: str


@dataclass
class Outcome:
    """Per-target success and time [µs] of one solver on one robot."""

    solver: str
    success: np.ndarray
    times_us: np.ndarray


def robots_folder() -> Path:
    """The robots of the example-robot-data wheel (installed under cmeel's prefix)."""
    import cmeel

    folder = Path(cmeel.__file__).parent.parent / "cmeel.prefix/share/example-robot-data/robots"
    if not folder.is_dir():
        raise SystemExit("example-robot-data is not installed: pip install -e '.[bench]'")
    return folder


def reduced_model(robot_urdf: Path, base: str, tip: str) -> Any:
    """Pinocchio's model of a URDF with every joint off the path base → tip locked at 0."""
    import pinocchio as pin

    full = pin.buildModelFromUrdf(str(robot_urdf))
    base_joint = full.frames[full.getFrameId(base)].parentJoint
    on_path = []
    joint = full.frames[full.getFrameId(tip)].parentJoint
    while joint != base_joint:
        on_path.append(joint)
        joint = full.parents[joint]
    locked = [j for j in range(1, full.njoints) if j not in on_path]
    return pin.buildReducedModel(full, locked, pin.neutral(full))


def pinocchio_configuration(model: Any, q: FloatArray) -> FloatArray:
    """Pinocchio's q (cos, sin for a continuous joint) from joint angles."""
    import pinocchio as pin

    values = []
    for j in range(1, model.njoints):
        if model.joints[j].nq == 2:
            values += [np.cos(q[j - 1]), np.sin(q[j - 1])]
        else:
            values.append(q[j - 1])
    del pin
    return np.array(values)


def check_against_pinocchio(chain: SerialChain, robot_urdf: Path, base: str, tip: str) -> None:
    """Stop unless the chain's FK equals Pinocchio's (base → tip) at 20 random configurations."""
    import pinocchio as pin

    model = reduced_model(robot_urdf, base, tip)
    data = model.createData()
    rng = np.random.default_rng(0)
    for q in draw(chain, rng, 20):
        pin.forwardKinematics(model, data, pinocchio_configuration(model, q))
        pin.updateFramePlacements(model, data)
        expected = (
            np.linalg.inv(data.oMf[model.getFrameId(base)].homogeneous)
            @ data.oMf[model.getFrameId(tip)].homogeneous
        )
        if not np.allclose(forward_kinematics(chain, q).matrix, expected, atol=1e-10):
            raise SystemExit(f"{chain.name}: the chain's FK differs from Pinocchio's")


def chain_urdf(chain: SerialChain) -> str:
    """A URDF of ``chain``: link_0 → joint frames → tool, for the peers that read URDF."""
    from scipy.spatial.transform import Rotation

    def origin(transform: FloatArray) -> str:
        rpy = Rotation.from_matrix(transform[:3, :3]).as_euler("xyz")
        return f'<origin xyz="{numbers(transform[:3, 3])}" rpy="{numbers(rpy)}"/>'

    def numbers(values: FloatArray) -> str:
        return " ".join(repr(float(value)) for value in values)

    parts = [f'<robot name="{chain.name}">', '<link name="link_0"/>']
    for j in range(chain.dof):
        axis = chain.axes[j]
        parts += [
            f'<link name="link_{j + 1}"/>',
            f'<joint name="{chain.joint_names[j]}" type="revolute">'
            f'<parent link="link_{j}"/><child link="link_{j + 1}"/>{origin(chain.placements[j])}'
            f'<axis xyz="{numbers(axis)}"/>'
            f'<limit lower="{float(chain.lower[j])!r}" upper="{float(chain.upper[j])!r}" '
            'effort="1" velocity="1"/>'
            "</joint>",
        ]
    parts += [
        '<link name="tool"/>',
        f'<joint name="tool_joint" type="fixed"><parent link="link_{chain.dof}"/>'
        f'<child link="tool"/>{origin(chain.tool)}</joint>',
        "</robot>",
    ]
    return "\n".join(parts)


def build_robots(folder: Path, names: list[str]) -> list[Robot]:
    """The robots named in ``names`` (see the module docstring)."""
    robots = []
    if "humanoid" in names:
        arm = humanoid_arm("right").with_limits(lower=np.full(7, -2.0), upper=np.full(7, 2.0))
        path = Path(tempfile.mkdtemp()) / "humanoid_right_arm.urdf"
        path.write_text(chain_urdf(arm))
        robots.append(Robot("humanoid", arm, path, "link_0", "tool"))
    described = {
        "panda": ("panda_description/urdf/panda.urdf", "panda_link0", "panda_hand_tcp"),
        "kinova": (
            "kinova_description/robots/kinova.urdf",
            "j2s6s200_link_base",
            "j2s6s200_end_effector",
        ),
        "ur5": ("ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
        "talos_arm": ("talos_data/robots/talos_full_v2.urdf", "torso_2_link", "arm_left_7_link"),
    }
    for name, (relative, base, tip) in described.items():
        if name in names:
            urdf = folder / relative
            chain = SerialChain.from_urdf(urdf, base=base, tip=tip, name=name)
            check_against_pinocchio(chain, urdf, base, tip)
            robots.append(Robot(name, chain, urdf, base, tip))
    return robots


class PeerError(Exception):
    """A peer loads the robot differently from its URDF; it is not measured on it."""


def check_peer_kinematics(chain: SerialChain, fk: Callable[[FloatArray], FloatArray]) -> None:
    """Raise :class:`PeerError` unless the peer's tool pose equals the chain's (1e-9)."""
    for q in draw(chain, np.random.default_rng(1), 5):
        gap = float(np.max(np.abs(fk(q) - forward_kinematics(chain, q).matrix)))
        if gap > 1e-9:
            raise PeerError(f"its forward kinematics differs from the URDF's by {gap:.3g}")


def draw(chain: SerialChain, rng: np.random.Generator, m: int) -> FloatArray:
    """Configurations uniform inside the limits (±π for an unlimited joint), (m, n)."""
    return chain.random_configurations(m, rng)


def solved(chain: SerialChain, q: FloatArray | None, target: FloatArray) -> bool:
    """Inside the limits and within both tolerances of ``target``, by pyclik's FK."""
    if q is None or not np.all(np.isfinite(q)) or q.shape != (chain.dof,):
        return False
    if np.any(q < chain.lower) or np.any(q > chain.upper):
        return False
    pose = forward_kinematics(chain, q)
    relative = target[:3, :3] @ pose.rotation.T
    angle = np.arccos(np.clip((np.trace(relative) - 1.0) / 2.0, -1.0, 1.0))
    position = np.linalg.norm(target[:3, 3] - pose.position)
    return bool(position <= POSITION_TOLERANCE and angle <= ANGLE_TOLERANCE * (1 + 1e-6))


def measure(
    name: str,
    chain: SerialChain,
    solve: Callable[[FloatArray, FloatArray], FloatArray | None],
    targets: FloatArray,
    seeds: FloatArray,
) -> Outcome:
    """Time ``solve`` on each target from its seed and check its answer with :func:`solved`."""
    solve(targets[0], seeds[0])  # warm-up (compilation, caches)
    success = np.zeros(len(targets), dtype=bool)
    times = np.zeros(len(targets))
    for i, (target, seed) in enumerate(zip(targets, seeds, strict=True)):
        started = time.perf_counter_ns()
        q = solve(target, seed)
        times[i] = (time.perf_counter_ns() - started) / 1e3
        success[i] = solved(chain, q, target)
    return Outcome(name, success, times)


def pyclik_solver(robot: Robot) -> Callable[[FloatArray, FloatArray], FloatArray | None]:
    """The solver of pyclik.control.ik, a new random seed per solve."""
    solver = IkSolver(robot.chain)
    counter = iter(range(1 << 62))

    def solve(target: FloatArray, seed: FloatArray) -> FloatArray | None:
        result = solver.solve(target, seed, random_seed=next(counter))
        return result.q if result.success else None

    return solve


def rtb_solver(robot: Robot) -> Callable[[FloatArray, FloatArray], FloatArray | None]:
    """RTB's C++ ik_LM on the ETS base → tip of the same URDF."""
    import roboticstoolbox as rtb

    # RTB resolves package:// through the ament prefixes; the wheel's robots are in cmeel's.
    os.environ.setdefault("AMENT_PREFIX_PATH", str(robots_folder().parents[2]))
    model = rtb.Robot.URDF(str(robot.urdf))
    ets = model.ets(start=robot.base, end=robot.tip)
    if ets.n != robot.chain.dof:
        raise PeerError(f"RTB's chain has {ets.n} joints, the URDF's {robot.chain.dof}")
    check_peer_kinematics(robot.chain, lambda q: np.asarray(ets.fkine(q).A))

    def solve(target: FloatArray, seed: FloatArray) -> FloatArray | None:
        solution = ets.ik_LM(target, q0=seed, tol=1e-13, joint_limits=True)
        return np.asarray(solution.q) if solution.success else None

    return solve


def trac_ik_solver(robot: Robot) -> Callable[[FloatArray, FloatArray], FloatArray | None]:
    """TRAC-IK (pytracik) on the same URDF."""
    import pytracik
    from scipy.spatial.transform import Rotation

    solver = pytracik.TRAC_IK(
        robot.base, robot.tip, robot.urdf.read_text(), 0.005, 1e-6, pytracik.SolveType.Speed
    )
    # pytracik reads some URDFs' limits as [0, 0] (the Panda's): give it the chain's, the
    # float range standing for an unlimited joint as it does for a continuous one.
    unlimited = float(np.finfo(np.float32).max)
    pytracik.set_joint_limits(
        solver,
        np.where(np.isfinite(robot.chain.lower), robot.chain.lower, -unlimited),
        np.where(np.isfinite(robot.chain.upper), robot.chain.upper, unlimited),
    )
    check_peer_kinematics(robot.chain, lambda q: np.asarray(pytracik.fk(solver, q)))

    def solve(target: FloatArray, seed: FloatArray) -> FloatArray | None:
        x, y, z, w = Rotation.from_matrix(target[:3, :3]).as_quat()
        p = target[:3, 3]
        result = pytracik.ik(solver, seed, p[0], p[1], p[2], x, y, z, w)
        return np.asarray(result[1:]) if result[0] >= 0 else None

    return solve


def pink_solver(robot: Robot) -> Callable[[FloatArray, FloatArray], FloatArray | None]:
    """The solve_ik of pink iterated, on Pinocchio's model of the same URDF reduced to the chain."""
    import pink
    import pink.exceptions
    import pinocchio as pin
    from pink.limits import ConfigurationLimit
    from pink.tasks import FrameTask

    model = reduced_model(robot.urdf, robot.base, robot.tip)
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateFramePlacements(model, data)
    base_pose = data.oMf[model.getFrameId(robot.base)]
    limits = [ConfigurationLimit(model)]

    def solve(target: FloatArray, seed: FloatArray) -> FloatArray | None:
        configuration = pink.Configuration(model, data, pinocchio_configuration(model, seed))
        task = FrameTask(robot.tip, position_cost=1.0, orientation_cost=1.0)
        task.set_target(base_pose * pin.SE3(target))
        for _ in range(100):
            error = task.compute_error(configuration)
            if (
                np.linalg.norm(error[:3]) < 0.5 * POSITION_TOLERANCE
                and np.linalg.norm(error[3:]) < 0.5 * ANGLE_TOLERANCE
            ):
                break
            try:
                velocity = pink.solve_ik(configuration, [task], 1.0, solver="daqp", limits=limits)
            except pink.exceptions.PinkError:  # no QP solution, or an iterate past a limit
                return None
            configuration.integrate_inplace(velocity, 1.0)
        q = configuration.q
        angles = []
        index = 0
        for j in range(1, model.njoints):
            if model.joints[j].nq == 2:
                angles.append(np.arctan2(q[index + 1], q[index]))
                index += 2
            else:
                angles.append(q[index])
                index += 1
        return np.array(angles)

    return solve


PEERS = {"rtb ik_LM": rtb_solver, "trac-ik": trac_ik_solver, "pink": pink_solver}


def duration(us: float) -> str:
    """A time per solve in µs below 1 ms, else in ms."""
    return f"{us:.0f} µs" if us < 1000.0 else f"{us / 1000.0:.1f} ms"


def table(results: list[tuple[Robot, list[Outcome]]], notes: list[str]) -> str:
    """One Markdown table of every robot: success, median, p99, success within each budget.

    Args:
        results: Per robot, the outcome of each solver.
        notes: One line per peer that did not load a robot, printed below the table.
    """
    header = "| robot | solver | targets | success | median | p99 |"
    header += "".join(f" ≤ {b:g} µs |" if b < 1000 else f" ≤ {b / 1000:g} ms |" for b in BUDGETS_US)
    lines = [header, "| --- | --- |" + " ---: |" * (4 + len(BUDGETS_US))]
    for robot, outcomes in results:
        label = f"{robot.name} ({robot.chain.dof} joints, `{robot.base}` → `{robot.tip}`)"
        for k, outcome in enumerate(outcomes):
            row = (
                f"| {'' if k else label} | {outcome.solver} | {len(outcome.success):,} | "
                f"{100 * outcome.success.mean():.2f} % | {duration(np.median(outcome.times_us))} "
                f"| {duration(np.percentile(outcome.times_us, 99))} |"
            )
            for budget in BUDGETS_US:
                within = outcome.success & (outcome.times_us <= budget)
                row += f" {100 * within.mean():.2f} % |"
            lines.append(row)
    if notes:
        lines += ["", *notes]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Run every solver on every robot, print the table and write it into the docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=10_000)
    parser.add_argument("--pink-targets", type=int, default=1_000)
    parser.add_argument(
        "--robots", default="humanoid,panda,kinova,ur5,talos_arm", help="comma-separated"
    )
    parser.add_argument("--peers", default=",".join(PEERS), help="comma-separated")
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(
        args, "bench_ik", "python benchmarks/bench_ik.py", argv, packages=PEER_PACKAGES
    )
    started = time.perf_counter()
    robots = build_robots(robots_folder(), args.robots.split(","))
    results = []
    notes = []
    for robot in robots:
        rng = np.random.default_rng(2026)
        targets = np.array(
            [
                forward_kinematics(robot.chain, q).matrix
                for q in draw(robot.chain, rng, args.targets)
            ]
        )
        seeds = draw(robot.chain, rng, args.targets)
        outcomes = [measure("pyclik", robot.chain, pyclik_solver(robot), targets, seeds)]
        for peer in args.peers.split(","):
            if not peer:
                continue
            count = args.pink_targets if peer == "pink" else args.targets
            try:
                solve = PEERS[peer](robot)
            except Exception as exc:  # a peer that cannot load this robot is reported
                notes.append(f"- {robot.name}: {peer} did not load the robot: {exc}")
                continue
            outcomes.append(measure(peer, robot.chain, solve, targets[:count], seeds[:count]))
        results.append((robot, outcomes))
    section.publish(table(results, notes), f"{time.perf_counter() - started:.0f} s wall in all.")


if __name__ == "__main__":
    main()
