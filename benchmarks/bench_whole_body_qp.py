"""The Talos whole-body QP step: ``CompiledStack(stack, "qp").step`` from Python, and its parts.

The stack: Talos (example-robot-data, floating base, 38 velocities) standing with bent knees;
both soles flat as constraints (hard equalities), the support polygon of the soles
(0.2 × 0.1 m) shrunk by 0.02 m, the joint box of the URDF's limits; level 1 the right
hand's pose (moving on a 0.15 m loop) and the left hand's pose held, level 2 a posture at
weight 1e-2. A closed loop of ``--steps`` periods of 10 ms, the target moved and refreshed
between steps (outside the timing); each step timed alone, the first 100 left out.

The parts, each the median of one call over the same states: the forward pass alone, the
dispatch module's ``fill_tasks`` (the pass, the tasks' rows, the limits' rows), ``qp_terms``
(with the curvature's second pass, the weights, the box, ``H`` and ``f``) and ``qp_step``
(with the solve): each adds to the one before.

Run ``python benchmarks/bench_whole_body_qp.py [--steps 3000]``; the machine is shared and
noisy: quote medians.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pyclik.limits import JointBox, SupportPolygon
from pyclik.robot import tree_kernels
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack import _dispatch as builtin_dispatch
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.kernels import QpInt
from pyclik.stress_stack import example_robot
from pyclik.tasks import ContactTask, FrameTask, PostureTask
from pyclik.typing import FloatArray

DT = 0.01
SOLES = ("left_sole_link", "right_sole_link")
HANDS = ("gripper_right_base_link", "gripper_left_base_link")
WARM_UP = 100


def talos() -> KinematicTree:
    """Talos on a floating base, from example-robot-data."""
    path = example_robot("talos_data/robots/talos_reduced.urdf")
    if path is None:
        raise SystemExit("bench_whole_body_qp: needs example-robot-data (pip install it)")
    return KinematicTree.from_urdf(path, floating_base=True)


def standing(tree: KinematicTree) -> FloatArray:
    """Knees bent, the base 1 m up."""
    q = tree.neutral()
    q[2] = 1.0
    for side in ("left", "right"):
        for joint, angle in ((3, -0.4), (4, 0.8), (5, -0.4)):
            q[7 + tree.joint_index(f"leg_{side}_{joint}_joint")] = angle
    return q


def whole_body(tree: KinematicTree, q: FloatArray) -> Stack:
    """The module docstring's stack at ``q``."""
    at = Configuration(tree, q)
    feet = [ContactTask.at(at, sole) for sole in SOLES]
    polygon = SupportPolygon.of_feet(at, dict.fromkeys(SOLES, (0.2, 0.1)), margin=0.02)
    hands = [FrameTask(hand, at.frame_pose(hand), gain=5.0) for hand in HANDS]
    posture = PostureTask(tree, q[7:], gain=1.0, weight=1e-2)
    return Stack(tree, [hands, [posture]], constraints=feet, limits=[JointBox(), polygon])


def median_us(call: Callable[[FloatArray, FloatArray], object], states: list[Any]) -> float:
    """Median [µs] of one call per state."""
    samples = []
    for q, previous in states:
        started = time.perf_counter_ns()
        call(q, previous)
        samples.append(time.perf_counter_ns() - started)
    return float(np.median(samples)) / 1e3


def main() -> None:
    """Run the loop and print the medians."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000)
    steps = parser.parse_args().steps
    tree = talos()
    q = standing(tree)
    stack = whole_body(tree, q)
    stack.check_start(Configuration(tree, q))
    hand = stack.levels[1][0]
    assert isinstance(hand, FrameTask)
    start = hand.target.copy()
    compiled = CompiledStack(stack, "qp")
    previous = np.zeros(tree.n_v)
    samples = []
    states = []
    for k in range(steps):
        phase = 2.0 * np.pi * k / 400
        target = start.copy()
        target[:3, 3] += [0.15 * np.sin(phase), 0.1 * (1.0 - np.cos(phase)), 0.1 * np.sin(phase)]
        hand.set_target(target)
        compiled.refresh()
        started = time.perf_counter_ns()
        v = compiled.step(q, DT, previous)
        samples.append(time.perf_counter_ns() - started)
        states.append((q.copy(), previous.copy()))
        previous = v
        q = tree.integrate(q, v * DT)
    timed = np.array(samples[WARM_UP:]) / 1e3
    print(
        f"CompiledStack.step (qp), Talos whole body, {timed.size} steps: median "
        f"{np.median(timed):.2f} µs, 90th percentile {np.percentile(timed, 90):.2f} µs "
        f"(last status {int(compiled._qp_ints[QpInt.STATUS])})"
    )

    packed = compiled.packed
    ints, floats, work = packed.ints, packed.floats, packed.work
    n_v, joints, frames = tree.n_v, tree.joint_count, len(tree.frame_names)
    joint_poses = np.zeros((joints + 1, 4, 4))
    frame_poses = np.zeros((frames, 4, 4))
    placements = tree.joint_placements.reshape(-1, 4, 4)
    axes = tree.kernel_axes.reshape(-1, 4)
    frame_placements = tree.frame_placements.reshape(-1, 4, 4)
    outputs = np.zeros(packed.outputs.size)
    hessian = np.zeros((n_v, n_v))
    vectors = np.zeros((4, n_v))
    velocity = np.empty(n_v)
    saturated = np.zeros(n_v, dtype=np.int64)
    picked = states[WARM_UP : WARM_UP + 1000]
    parts = {
        "forward pass": lambda q, _: tree_kernels.forward_pass(
            q,
            True,
            tree.joint_parents,
            placements,
            axes,
            tree.frame_joints,
            frame_placements,
            joint_poses,
            frame_poses,
        ),
        "+ task and limit rows (fill_tasks)": lambda q, _: builtin_dispatch.fill_tasks(
            ints, floats, work, q, DT
        ),
        "+ curvature, weights, box, H, f (qp_terms)": lambda q, previous: builtin_dispatch.qp_terms(
            ints,
            floats,
            work,
            q,
            previous,
            q[7:],
            DT,
            hessian,
            vectors[0],
            vectors[1],
            vectors[2],
            outputs,
            saturated,
        ),
        "+ solve (qp_step)": lambda q, previous: builtin_dispatch.qp_step(
            ints,
            floats,
            work,
            q,
            previous,
            q[7:],
            DT,
            velocity,
            outputs,
            saturated,
            compiled._qp_floats,
            compiled._qp_ints,
        ),
    }
    for name, call in parts.items():
        print(f"  {name}: {median_us(call, picked):.2f} µs")


if __name__ == "__main__":
    main()
