"""Crossing hands: the humanoid's arms kept 2 cm apart as its hands swap sides.

The scenario of ``pyclik/data/crossing.yaml`` (``pyclik crossing``) built with the API:
each hand on a line past the body's mid-plane, the lines crossing; the collision limit
keeps every checked pair of capsules (and the torso box) 2 cm apart.
"""

import matplotlib.pyplot as plt
import numpy as np

from pyclik.limits import CollisionLimit, JointBox
from pyclik.paper.humanoid import HUMANOID_TOOLS, humanoid_shapes, humanoid_tree
from pyclik.robot.collision import CollisionModel
from pyclik.robot.configuration import Configuration
from pyclik.sim.stack_run import simulate_stack
from pyclik.stack import Stack
from pyclik.tasks import FrameTask, PostureTask
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import time_scaling

arms = humanoid_tree()
tree = arms.with_limits(
    lower=np.full(14, -2.9), upper=np.full(14, 2.9), velocity_limits=np.full(14, 2.0)
)
start = Configuration(tree, tree.neutral())
ends = {"right": [0.40, 0.08, -0.10], "left": [0.40, -0.08, -0.10]}  # past the mid-plane [m]
hands = []
for tool, end in zip(HUMANOID_TOOLS.values(), ends.values(), strict=True):
    pose = start.frame_pose(tool)
    line = LinePath(pose[:3, 3], np.array(end))
    trajectory = PoseTrajectory(
        line, GeodesicRotation(pose[:3, :3], pose[:3, :3]), time_scaling("quintic", 4.0)
    )
    hands.append(FrameTask(tool, trajectory, rows="position", gain=10.0))
posture = PostureTask(tree, tree.neutral(), gain=0.5, weight=1e-4)
limit = CollisionLimit(CollisionModel(tree, humanoid_shapes()), margin=0.02, influence=0.1, gain=10)

for name, limits in (("without the limit", [JointBox()]), ("with the limit", [JointBox(), limit])):
    stack = Stack(tree, [hands, [posture]], limits=limits, damping_sq=1e-6)
    run = simulate_stack(stack, tree.neutral(), solver="sns", duration=5.0)
    closest = np.array(
        [np.min(limit.distances(Configuration(tree, q))) for q in run.series.positions]
    )
    error = run.error(hands[0].name, "position")[-1]
    past = run.summary.limit_violation_samples
    print(
        f"{name}: closest pair {np.min(closest) * 1e3:.1f} mm apart; right hand "
        f"{error * 1e3:.1f} mm from its line's end; {past} samples past a limit"
    )
    plt.plot(run.series.time, closest * 1e3, label=name)
plt.axhline(limit.margin * 1e3, color="k", ls=":", label="margin")
plt.xlabel("t [s]")
plt.ylabel("closest pair's distance [mm]")
plt.legend()
plt.savefig("crossing.png", dpi=100)
print("Wrote crossing.png")
