"""pyclik: constraint-aware closed-loop inverse kinematics for redundant robot arms.

The layers, each a subpackage: ``geometry`` (rotations) → ``robot`` (``SerialChain`` and
its kinematics) → ``trajectory`` (time scalings, paths, pose trajectories, motion files) →
``control`` (solvers, objectives, ``ClikController`` and its compiled twin) → ``sim``
(plants, ``simulate``, batches, run logs); then the front ends: ``paper`` (the paper's
humanoid, numbers and experiments), tuning, plotting, configuration files, the command
line and ``ros``. The compiled step
(``CompiledController``), the batch simulator (``simulate_batch``), tuning (``tune``) and
plotting (``plot_run``) load on first use, so ``import pyclik`` pays for neither numba nor
matplotlib.
"""

import importlib
from typing import TYPE_CHECKING

from pyclik.control.controller import ClikController, OrientationFeedback, StepResult
from pyclik.control.objectives import JointLimitAvoidance, Manipulability
from pyclik.control.solvers import SolverKind
from pyclik.errors import (
    ConfigError,
    InvalidInputError,
    NotARotationError,
    NumericalError,
    PyclikError,
    SingularityError,
    UnreachableError,
)
from pyclik.paper.humanoid import HumanoidDimensions, humanoid_arm, humanoid_upper_body
from pyclik.robot.chain import DHRow, SerialChain
from pyclik.robot.kinematics import (
    Pose,
    forward_kinematics,
    jacobian,
    joint_frames,
    manipulability,
    manipulability_gradient,
    singular_values,
)
from pyclik.sim.plants import FirstOrderServoPlant, IdealPlant
from pyclik.sim.simulation import Metrics, SimulationResult, simulate
from pyclik.trajectory.paths import EllipsePath, LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory, TrajectorySample
from pyclik.trajectory.timing import LinearTimeScaling, QuinticTimeScaling

__version__ = "0.1.0"

__all__ = [
    "ClikController",
    "CompiledController",
    "ConfigError",
    "DHRow",
    "EllipsePath",
    "FirstOrderServoPlant",
    "GeodesicRotation",
    "HumanoidDimensions",
    "IdealPlant",
    "InvalidInputError",
    "JointLimitAvoidance",
    "LinePath",
    "LinearTimeScaling",
    "Manipulability",
    "Metrics",
    "NotARotationError",
    "NumericalError",
    "OrientationFeedback",
    "Pose",
    "PoseTrajectory",
    "PyclikError",
    "QuinticTimeScaling",
    "SerialChain",
    "SimulationResult",
    "SingularityError",
    "SolverKind",
    "StepResult",
    "TrajectorySample",
    "UnreachableError",
    "__version__",
    "forward_kinematics",
    "humanoid_arm",
    "humanoid_upper_body",
    "jacobian",
    "joint_frames",
    "manipulability",
    "manipulability_gradient",
    "plot_run",
    "simulate",
    "simulate_batch",
    "singular_values",
    "tune",
]

_LAZY = {
    "CompiledController": "pyclik.control.compiled",
    "plot_run": "pyclik.plotting",
    "simulate_batch": "pyclik.sim.batch",
    "tune": "pyclik.tuning",
}

if TYPE_CHECKING:
    from pyclik.control.compiled import CompiledController
    from pyclik.plotting import plot_run
    from pyclik.sim.batch import simulate_batch
    from pyclik.tuning import tune


def __getattr__(name: str) -> object:
    """Load the heavy parts of the API (numba, matplotlib) on first use."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pyclik' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)
