"""The compiled SNS step of Talos's whole body, with contacts and the support polygon's rows.

The stack (38 velocities, the floating base's six among them): both soles held flat
(:class:`~pyclik.tasks.ContactTask`, the stack's constraints), level 1 both hands' poses,
level 2 a posture at weight 1e-2; limits: the URDF's joint box and the support polygon's
rows (soles 0.2 × 0.1 m, margin 0.02 m) as a fixed :class:`~pyclik.limits.LinearLimit`
whose G and h are written from :meth:`~pyclik.limits.SupportPolygon.inequalities` before
each step (:meth:`~pyclik.stack.compiled.CompiledStack.refresh`, outside the timing).
The right hand's goal is 0.3 m forward and 0.3 m down, so the legs and the base work, and
the centre of mass reaches the shrunk polygon's edge, where its row is held.

Each step of the closed loop is timed from Python (``CompiledStack.step``, median and 90th
percentile), and every ``--check``-th step is compared with :meth:`pyclik.stack.Stack.solve`
(the largest difference of v is printed). Run ``python benchmarks/bench_whole_body_sns.py
[--steps 2000] [--check 50]``; the machine is shared and noisy: quote medians.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from pyclik.limits import JointBox, LinearLimit, SupportPolygon
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack.compiled import CompiledStack
from pyclik.tasks import ContactTask, FrameTask, PostureTask
from pyclik.typing import FloatArray

# example-robot-data's robots folder, found as the URDF validation finds it.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from validate_urdf import robots_folder

TALOS = "talos_data/robots/talos_reduced.urdf"
DT = 0.01
SOLES = ("left_sole_link", "right_sole_link")
HANDS = ("gripper_right_base_link", "gripper_left_base_link")
REACH = np.array([0.3, 0.0, -0.3])
"""The right hand's goal from where it starts [m]."""


def standing(talos: KinematicTree) -> FloatArray:
    """Talos with its knees bent, the base 1 m up."""
    q = talos.neutral()
    q[2] = 1.0
    for side in ("left", "right"):
        for joint, angle in ((3, -0.4), (4, 0.8), (5, -0.4)):
            q[7 + talos.joint_index(f"leg_{side}_{joint}_joint")] = angle
    return q


def whole_body(talos: KinematicTree, q: FloatArray) -> tuple[Stack, SupportPolygon, LinearLimit]:
    """The stack of the module docstring, its polygon and the rows that stand for it."""
    at = Configuration(talos, q)
    feet = [ContactTask.at(at, sole) for sole in SOLES]
    polygon = SupportPolygon.of_feet(at, dict.fromkeys(SOLES, (0.2, 0.1)), margin=0.02)
    goals = [at.frame_pose(hand).copy() for hand in HANDS]
    goals[0][:3, 3] += REACH
    hands = [FrameTask(hand, goal, gain=5.0) for hand, goal in zip(HANDS, goals, strict=True)]
    posture = PostureTask(talos, q[7:], gain=1.0, weight=1e-2)
    rows = LinearLimit(*polygon.inequalities(at, DT), name="support polygon rows")
    stack = Stack(talos, [hands, [posture]], constraints=feet, limits=[JointBox(), rows])
    return stack, polygon, rows


def main(argv: list[str] | None = None) -> None:
    """Run the loop; print the step's median and what the run did."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps of the loop")
    parser.add_argument("--check", type=int, default=50, help="steps between two checks")
    args = parser.parse_args(argv)
    talos = KinematicTree.from_urdf(robots_folder() / TALOS, floating_base=True)
    q = standing(talos)
    stack, polygon, rows = whole_body(talos, q)
    stack.check_start(Configuration(talos, q))
    compiled = CompiledStack(stack, "sns")
    compiled.step(q, DT)  # compiles, or loads the cache
    previous = np.zeros(talos.n_v)
    times, held, worst = [], 0, 0.0
    for step in range(args.steps):
        at = Configuration(talos, q)
        rows.matrix[:], rows.bound[:] = polygon.inequalities(at, DT)
        compiled.refresh()
        start = time.perf_counter_ns()
        velocity = compiled.step(q, DT, previous)
        times.append(time.perf_counter_ns() - start)
        held += 1 if compiled.last.active_inequalities else 0
        if args.check and step % args.check == 0:
            reference = stack.solve(at, DT, previous_velocity=previous).joint_velocity
            worst = max(worst, float(np.max(np.abs(reference - velocity))))
        previous = velocity
        q = talos.integrate(q, velocity * DT)
    end = Configuration(talos, q)
    microseconds = np.array(times) / 1e3
    print(
        f"Talos whole-body SNS step from Python: median {np.median(microseconds):.1f} us, "
        f"90th percentile {np.percentile(microseconds, 90):.1f} us over {args.steps} steps; "
        f"{held} steps held polygon rows; |v - Stack.solve| <= {worst:.1e}; right hand "
        f"{np.linalg.norm(stack.levels[1][0].error(end)[:3]) * 1e3:.3f} mm from its goal, "
        f"centre of mass {polygon.clearance(end.center_of_mass()[:2]) * 1e3:.3f} mm inside"
    )


if __name__ == "__main__":
    main()
