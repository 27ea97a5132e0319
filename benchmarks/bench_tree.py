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

Run ``python benchmarks/bench_tree.py`` (``--rounds 20`` for a smoke test). The machine is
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


def measure(label: str, tree: KinematicTree, model: Any, frame: str, rounds: int) -> None:
    """Print the three timings of one robot, and check both give one Jacobian."""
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
    print(
        f"{label:<10} {tree.joint_count:>3} joints {len(tree.frame_names):>3} frames  "
        f"pyclik from Python {python_time * 1e6:6.2f} µs  compiled {compiled_time * 1e6:6.2f} µs  "
        f"Pinocchio {pinocchio_time * 1e6:6.2f} µs  (Jacobians differ by {gap:.1e})"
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


def main() -> None:
    """Measure Talos and the humanoid."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=200, help="rounds per timing")
    rounds = parser.parse_args().rounds
    urdf = robots_folder() / TALOS
    talos = KinematicTree.from_urdf(urdf, floating_base=True)
    talos_model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    measure("Talos", talos, talos_model, "arm_left_7_link", rounds)
    humanoid = humanoid_tree()
    measure("humanoid", humanoid, humanoid_model(humanoid), "right_tool", rounds)


if __name__ == "__main__":
    main()
