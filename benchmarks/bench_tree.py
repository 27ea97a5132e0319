"""One pass of the kinematic tree plus one frame Jacobian, beside Pinocchio's, in one run.

For Talos (the whole robot, floating base: 32 joints, 60 frames) and the paper's humanoid
(14 joints on one torso), at a seeded random configuration:

- ``pyclik from Python``: :func:`~pyclik.robot.tree_kernels.forward_pass` then
  :func:`~pyclik.robot.tree_kernels.frame_jacobian` into buffers allocated beforehand,
  each called from Python (numba's dispatch of the arrays included);
- ``pyclik compiled``: the same two kernels in a compiled loop, per iteration: what a
  compiled stack kernel pays for them;
- ``Pinocchio``: ``forwardKinematics`` then ``computeFrameJacobian`` (LOCAL_WORLD_ALIGNED)
  from Python.

Run ``python benchmarks/bench_tree.py`` (``--rounds 20 --no-write`` for a smoke test); the
table is written into ``docs/architecture.md``, section ``bench_tree``. The machine is
shared and noisy: quote the medians over rounds, and their ratios.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pyclik._benchmark_page import ARCHITECTURE_PAGE, add_page_arguments, open_section
from pyclik._jit import jit
from pyclik.paper.humanoid import humanoid_tree
from pyclik.robot import tree_kernels as kernels
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray, IntArray

# example-robot-data's robots folder, found as the URDF validation finds it.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from validate_urdf import robots_folder

TALOS = "talos_data/robots/talos_reduced.urdf"


@jit
def _compiled_loop(
    iterations: int,
    q: FloatArray,
    floating: bool,
    frame: int,
    joint_parents: IntArray,
    joint_placements: FloatArray,
    joint_axes: FloatArray,
    frame_joints: IntArray,
    frame_placements: FloatArray,
    joint_poses: FloatArray,
    frame_poses: FloatArray,
    jacobian: FloatArray,
) -> None:
    for _ in range(iterations):
        kernels.forward_pass(
            q,
            floating,
            joint_parents,
            joint_placements,
            joint_axes,
            frame_joints,
            frame_placements,
            joint_poses,
            frame_poses,
        )
        kernels.frame_jacobian(
            frame,
            floating,
            joint_parents,
            joint_axes,
            frame_joints,
            joint_poses,
            frame_poses,
            jacobian,
        )


def median_time(call: Callable[[], Any], rounds: int, calls: int) -> float:
    """The median over ``rounds`` of the mean time of ``calls`` calls [s]."""
    call()
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(calls):
            call()
        times.append((time.perf_counter() - start) / calls)
    return float(np.median(times))


def measure(label: str, tree: KinematicTree, model: Any, frame: str, rounds: int) -> str:
    """The three timings of one robot as a table row, with how far the two Jacobians differ."""
    q = tree.random_configurations(1, np.random.default_rng(0))[0]
    index = tree.frame_index(frame)
    joint_poses, frame_poses = kernels.pass_buffers(tree.joint_count, len(tree.frame_names))
    jacobian = np.empty((6, tree.n_v))
    arrays = (tree.joint_parents, tree.joint_placements, tree.kernel_axes)
    frames = (tree.frame_joints, tree.frame_placements)

    def from_python() -> None:
        kernels.forward_pass(q, tree.floating_base, *arrays, *frames, joint_poses, frame_poses)
        kernels.frame_jacobian(
            index,
            tree.floating_base,
            tree.joint_parents,
            tree.kernel_axes,
            tree.frame_joints,
            joint_poses,
            frame_poses,
            jacobian,
        )

    iterations = 1000

    def compiled() -> None:
        _compiled_loop(
            iterations,
            q,
            tree.floating_base,
            index,
            *arrays,
            *frames,
            joint_poses,
            frame_poses,
            jacobian,
        )

    data = model.createData()
    frame_id = model.getFrameId(frame)

    def pinocchio() -> None:
        pin.forwardKinematics(model, data, q)
        pin.computeFrameJacobian(model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED)

    python_time = median_time(from_python, rounds, 200)
    compiled_time = median_time(compiled, rounds, 1) / iterations
    pinocchio_time = median_time(pinocchio, rounds, 200)
    want = pin.computeFrameJacobian(model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED)
    gap = float(np.abs(jacobian - want).max())
    return (
        f"| {label} ({tree.joint_count} joints, {len(tree.frame_names)} frames) "
        f"| {compiled_time * 1e6:.2f} µs | {python_time * 1e6:.2f} µs "
        f"| {pinocchio_time * 1e6:.2f} µs | {gap:.1e} |"
    )


def humanoid_model(tree: KinematicTree) -> Any:
    """The humanoid in Pinocchio, from the tree's own placements (one branch per arm)."""
    model = pin.Model()
    ids = [0] * tree.joint_count
    for j in range(tree.joint_count):
        parent = 0 if tree.joint_parents[j] < 0 else ids[tree.joint_parents[j]]
        ids[j] = model.addJoint(
            parent,
            pin.JointModelRevoluteUnaligned(tree.joint_axes[j]),
            pin.SE3(tree.joint_placements[j]),
            tree.joint_names[j],
        )
    for name, joint, placement in zip(
        tree.frame_names, tree.frame_joints, tree.frame_placements, strict=True
    ):
        parent = 0 if joint < 0 else ids[joint]
        model.addFrame(pin.Frame(name, parent, pin.SE3(placement), pin.FrameType.OP_FRAME))
    return model


HEADER = (
    "| robot | pyclik, compiled loop | pyclik, called from Python "
    "| Pinocchio `forwardKinematics` + `computeFrameJacobian` | Jacobians differ by |\n"
    "| --- | --- | --- | --- | --- |"
)


def main(argv: list[str] | None = None) -> None:
    """Measure Talos and the humanoid; print the table and write it into the docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=200, help="rounds per timing")
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(
        args,
        "bench_tree",
        "python benchmarks/bench_tree.py",
        argv,
        page=ARCHITECTURE_PAGE,
        packages=("pin", "example-robot-data"),
    )
    urdf = robots_folder() / TALOS
    talos = KinematicTree.from_urdf(urdf, floating_base=True)
    talos_model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    humanoid = humanoid_tree()
    rows = [
        measure("Talos, floating base", talos, talos_model, "arm_left_7_link", args.rounds),
        measure("humanoid", humanoid, humanoid_model(humanoid), "right_tool", args.rounds),
    ]
    section.publish(
        "\n".join([HEADER, *rows]),
        f"Medians over {args.rounds} rounds of one full pass plus one frame Jacobian.",
    )


if __name__ == "__main__":
    main()
