"""Whole body: Talos stands on both soles while its right hand follows the paper's ellipse.

The stack of ``pyclik/data/talos_wholebody.yaml`` (``pyclik wholebody``) built with the
API: flat contacts, the support polygon and the joint limits hard. Needs pyclik[wholebody].
"""

import math

import matplotlib.pyplot as plt
import numpy as np

from pyclik.files import package_file
from pyclik.limits import JointBox, SupportPolygon
from pyclik.paper import GAINS_KP2
from pyclik.robot.chain import rot_z
from pyclik.robot.configuration import Configuration
from pyclik.robot.stance import place_on_ground, reference_configuration
from pyclik.robot.tree import KinematicTree
from pyclik.sim.stack_run import simulate_stack
from pyclik.stack import Stack
from pyclik.tasks import ContactTask, FrameTask, PostureTask
from pyclik.trajectory.paths import EllipsePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import time_scaling

SOLES, HAND = ["left_sole_link", "right_sole_link"], "gripper_right_base_link"
talos = KinematicTree.from_urdf(
    package_file("example-robot-data", "talos_data/robots/talos_reduced.urdf"), floating_base=True
)
srdf = package_file("example-robot-data", "talos_data/srdf/talos.srdf")
q0 = place_on_ground(talos, reference_configuration(talos, srdf, "half_sitting"), SOLES, level=True)
start = Configuration(talos, q0)
hand = start.frame_pose(HAND)
reach, across = np.array([-1.0, 0, 1]) / math.sqrt(2), np.array([1.0, 0, 1]) / math.sqrt(2)
ellipse = EllipsePath(hand[:3, 3] - 0.08 * reach, 0.08, 0.05, reach, across)
turn = GeodesicRotation(hand[:3, :3], rot_z(math.radians(10))[:3, :3] @ hand[:3, :3])
trajectory = PoseTrajectory(ellipse, turn, time_scaling("linear", 10.0))
right = FrameTask(HAND, trajectory, gain=GAINS_KP2, name="right hand")
left = FrameTask("gripper_left_base_link", start.frame_pose("gripper_left_base_link"), gain=3.0)
posture = PostureTask(talos, q0[7:], gain=0.5, weight=1e-4)
feet = [ContactTask.at(start, sole, gain=10.0) for sole in SOLES]
polygon = SupportPolygon.of_feet(start, dict.fromkeys(SOLES, (0.21, 0.13)), margin=0.02, gain=2.0)
limits = [JointBox(), polygon]
stack = Stack(talos, [[right], [left], [posture]], constraints=feet, limits=limits, damping_sq=1e-6)
run = simulate_stack(stack, q0, solver="sns")

error = run.error("right hand", "position")
drift = max(np.max(run.error(foot.name, "position")) for foot in feet)
clearance = min(polygon.clearance(talos.center_of_mass(q)[:2]) for q in run.series.positions)
print(
    f"right hand: max {np.max(error) * 1e3:.3f} mm from the ellipse; feet drift max {drift:.1e} m; "
    f"CoM clearance min {clearance * 1e3:.1f} mm; {run.summary.limit_violation_samples} samples "
    f"past a limit ({run.verdict.verdict})"
)
figure, axis = plt.subplots(figsize=(7, 4), layout="constrained")
axis.semilogy(run.series.time, error)
axis.set(xlabel="t [s]", ylabel="right hand ‖p_d − p‖ [m]", title="Talos whole body")
figure.savefig("wholebody.png", dpi=100)
print("Wrote wholebody.png")
