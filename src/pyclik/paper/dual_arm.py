"""The paper's dual-arm task (Section VI): the humanoid carries a box with both hands.

The paper runs dual-arm tasks on its humanoid but prints none; this is the one pyclik
ships. The box is held at the right hand's tool point: its frame ``box`` is fixed there, and
follows the paper's ellipse with its rotation (Table II with the project's readings: centre
h = −0.405, ``R(s) = R_i exp(log(R_iᵀR_f) s)``, T = 10 s, 100 Hz). The left hand holds its
pose relative to the box as it is at q = 0: 0.65 m along the box's y axis, the same
rotation, the box's width between the hands. Both in one level, 12 rows on 14 joints, with
K_p2 on the box and :data:`GRIP_GAIN` on the grip, solved by SNS with the paper's λ²
as the single arm's hard run with one 6-D level is, so that the two compare. The joint
limits are hard: the box of the single-arm hard runs (θ1 ∈ [0, 0.05] rad, every |θ̇| ≤ 1
rad/s) on all 14 joints.

The same task is the simulation file ``pyclik/data/dual_arm_box.yaml`` (``pyclik simulate
--config``) and ``examples/dual_arm_box.py``.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pyclik.limits import JointBox
from pyclik.paper import parameters
from pyclik.paper.humanoid import HUMANOID_TOOLS, HumanoidDimensions, humanoid_tree
from pyclik.robot.tree import KinematicTree
from pyclik.sim.simulation import SimulationResult
from pyclik.sim.stack_run import StackRun, simulate_stack
from pyclik.stack import Stack
from pyclik.tasks import FrameTask, RelativeFrameTask
from pyclik.trajectory.pose import PoseTrajectory

BOX_FRAME = "box"
"""The carried box's frame, fixed at the right hand's tool point."""

BOX_TASK = "box"
"""Name of the task that moves the box along the ellipse."""

GRIP_TASK = "grip"
"""Name of the task that holds the left hand's pose relative to the box."""

GRIP_GAIN = 20.0
"""K_p of the grip [1/s]: the hands' relative pose is held to a few hundredths of a
millimetre at 100 Hz (K_p·dt = 0.2, well inside the discrete loop's stability)."""

HELD_DISTANCE = 1e-4
"""The relative position the grip is to hold [m]: 0.1 mm."""

HELD_ANGLE = 1e-3
"""The relative rotation the grip is to hold [rad]: 1 mrad."""


def dual_arm_tree(dimensions: HumanoidDimensions | None = None) -> KinematicTree:
    """The humanoid tree with the hard-limit runs' limits and the ``box`` frame.

    θ1 ∈ :data:`~pyclik.paper.parameters.THETA1_LIMITS` (the paper's only printed range)
    and every joint's speed at most
    :data:`~pyclik.paper.parameters.HARD_VELOCITY_LIMIT`.
    """
    tree = humanoid_tree(dimensions).with_frame(BOX_FRAME, HUMANOID_TOOLS["right"], np.eye(4))
    lower, upper = tree.lower.copy(), tree.upper.copy()
    lower[0], upper[0] = parameters.THETA1_LIMITS
    speeds = np.full(tree.joint_count, parameters.HARD_VELOCITY_LIMIT)
    return tree.with_limits(lower=lower, upper=upper, velocity_limits=speeds)


def box_stack(tree: KinematicTree, trajectory: PoseTrajectory) -> Stack:
    """The box along ``trajectory`` and the grip held at its pose at q = 0, in one level."""
    q0 = np.zeros(tree.joint_count)
    grip = tree.relative_pose(q0, BOX_FRAME, HUMANOID_TOOLS["left"])
    return Stack(
        tree,
        [
            [
                FrameTask(BOX_FRAME, trajectory, gain=parameters.GAINS_KP2, name=BOX_TASK),
                RelativeFrameTask(
                    BOX_FRAME, HUMANOID_TOOLS["left"], grip, gain=GRIP_GAIN, name=GRIP_TASK
                ),
            ],
        ],
        limits=[JointBox()],
        damping_sq=parameters.DAMPING_SQ,
    )


@dataclass(frozen=True, eq=False)
class DualArmResult:
    """The dual-arm run and its headline numbers.

    Attributes:
        run: The run (every sample).
        grip_distance_max: Largest relative position error of the hands [m].
        grip_angle_max: Largest relative rotation error of the hands [rad].
        box_distance_max: Largest distance of the box from the ellipse ‖p_d − p‖ [m].
        box_angle_max: Largest geodesic angle of the box from its rotation path [rad].
    """

    run: StackRun
    grip_distance_max: float
    grip_angle_max: float
    box_distance_max: float
    box_angle_max: float

    @property
    def grip_held(self) -> bool:
        """Whether the hands' relative pose stayed within 0.1 mm and 1 mrad."""
        return self.grip_distance_max <= HELD_DISTANCE and self.grip_angle_max <= HELD_ANGLE


def carry_box(
    dimensions: HumanoidDimensions | None = None,
    duration: float = parameters.DURATION,
    timing: str = "linear",
    rate_hz: float = parameters.RATE_HZ,
) -> DualArmResult:
    """Run the dual-arm task on the ideal plant from q = 0 (SNS, the compiled stack)."""
    tree = dual_arm_tree(dimensions)
    trajectory = parameters.ellipse_trajectory(duration, timing)
    run = simulate_stack(
        box_stack(tree, trajectory), rate_hz=rate_hz, label="dual-arm: carrying a box"
    )
    return DualArmResult(
        run,
        float(np.max(run.error(GRIP_TASK, "position"))),
        float(np.max(run.error(GRIP_TASK, "angle"))),
        float(np.max(run.error(BOX_TASK, "position"))),
        float(np.max(run.error(BOX_TASK, "angle"))),
    )


def compile_step() -> None:
    """Compile the dual-arm run's kernels into numba's cache: :func:`carry_box`, two periods.

    The kernels are compiled for the types of their arguments, which no setting of the run
    changes, so a process that runs this leaves nothing to compile for any later
    :func:`carry_box` (``pyclik reproduce`` runs it beside its other work).
    """
    carry_box(duration=2.0 / parameters.RATE_HZ)


def start_compiling() -> subprocess.Popen[bytes]:
    """:func:`compile_step` in a process of its own, started now (the caller waits for it).

    numba compiles one kernel at a time per process, holding the GIL, so a second process is
    what puts a second core to compiling.
    """
    command = f"from {__name__} import compile_step; compile_step()"
    return subprocess.Popen(
        [sys.executable, "-c", command], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )


def plot_carried_box(result: DualArmResult, one_arm: SimulationResult, path: Path) -> Path:
    """The run's figure (:func:`~pyclik.plotting.plot_stack_run`), one arm's errors beside.

    Args:
        result: The dual-arm run.
        one_arm: The single arm on the same ellipse (the hard run with one 6-D SNS level),
            whose distance ‖p_d − p‖ and geodesic angle are drawn on the box's panels.
        path: The PNG to write.
    """
    from pyclik.plotting import Overlay, plot_stack_run

    label = f"one arm: {one_arm.label}"
    distance = np.linalg.norm(one_arm.desired_positions - one_arm.actual_positions, axis=1)
    overlays = [
        Overlay(f"{BOX_TASK} position", label, one_arm.time, distance),
        Overlay(f"{BOX_TASK} angle", label, one_arm.time, one_arm.angle_error),
    ]
    title = "Dual-arm: the humanoid carries a box along the paper's ellipse (SNS, hard limits)"
    return plot_stack_run(result.run, path, title, overlays)
