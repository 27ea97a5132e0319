"""pyclik: constraint-aware closed-loop inverse kinematics for redundant robot arms.

The layers, each a subpackage: ``geometry`` (rotations) → ``robot`` (``SerialChain`` and
its kinematics) → ``trajectory`` (time scalings, paths, pose trajectories, motion files) →
``control`` (solvers, objectives, ``ClikController`` and its compiled twin) → ``sim``
(plants, ``simulate``, batches, run logs); then the front ends: ``paper`` (the paper's
humanoid, numbers and experiments), tuning, plotting, configuration files, the command
line and ``ros``. Every name of ``__all__`` loads from its module on first use, so
``import pyclik`` (and ``pyclik --help``) pays for neither numpy nor numba nor matplotlib.
"""

import importlib
from typing import TYPE_CHECKING

__version__ = "0.2.0"

__all__ = [
    "ClikController",
    "CompiledController",
    "ConfigError",
    "DHRow",
    "DelayedPlant",
    "EllipsePath",
    "FirstOrderServoPlant",
    "GeodesicRotation",
    "HumanoidDimensions",
    "IdealPlant",
    "IkResult",
    "IkSolver",
    "InvalidInputError",
    "JointLimitAvoidance",
    "LinePath",
    "LinearTimeScaling",
    "Manipulability",
    "Metrics",
    "NotARotationError",
    "NumericalError",
    "OrientationFeedback",
    "PolylinePath",
    "Pose",
    "PoseTrajectory",
    "PreflightError",
    "PreflightWarning",
    "PyclikError",
    "PyclikWarning",
    "QuinticTimeScaling",
    "SerialChain",
    "SimulationResult",
    "SingularityError",
    "SolverKind",
    "StepResult",
    "TrajectorySample",
    "UnreachableError",
    "UrdfError",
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
    "solve_ik",
    "solve_ik_batch",
    "tune",
    "waypoint_trajectory",
]

_MODULES = {
    "pyclik.control.compiled": ("CompiledController",),
    "pyclik.control.controller": ("ClikController", "OrientationFeedback", "StepResult"),
    "pyclik.control.ik": ("IkResult", "IkSolver", "solve_ik", "solve_ik_batch"),
    "pyclik.control.objectives": ("JointLimitAvoidance", "Manipulability"),
    "pyclik.control.solvers": ("SolverKind",),
    "pyclik.errors": (
        "ConfigError",
        "InvalidInputError",
        "NotARotationError",
        "NumericalError",
        "PreflightError",
        "PreflightWarning",
        "PyclikError",
        "PyclikWarning",
        "SingularityError",
        "UnreachableError",
        "UrdfError",
    ),
    "pyclik.paper.humanoid": ("HumanoidDimensions", "humanoid_arm", "humanoid_upper_body"),
    "pyclik.plotting": ("plot_run",),
    "pyclik.robot.chain": ("DHRow", "SerialChain"),
    "pyclik.robot.kinematics": (
        "Pose",
        "forward_kinematics",
        "jacobian",
        "joint_frames",
        "manipulability",
        "manipulability_gradient",
        "singular_values",
    ),
    "pyclik.sim.batch": ("simulate_batch",),
    "pyclik.sim.plants": ("DelayedPlant", "FirstOrderServoPlant", "IdealPlant"),
    "pyclik.sim.simulation": ("Metrics", "SimulationResult", "simulate"),
    "pyclik.trajectory.paths": ("EllipsePath", "LinePath", "PolylinePath"),
    "pyclik.trajectory.pose": ("GeodesicRotation", "PoseTrajectory", "TrajectorySample"),
    "pyclik.trajectory.timing": ("LinearTimeScaling", "QuinticTimeScaling"),
    "pyclik.trajectory.waypoints": ("waypoint_trajectory",),
    "pyclik.tuning": ("tune",),
}
_LAZY = {name: module for module, names in _MODULES.items() for name in names}

if TYPE_CHECKING:
    from pyclik.control.compiled import CompiledController
    from pyclik.control.controller import ClikController, OrientationFeedback, StepResult
    from pyclik.control.ik import IkResult, IkSolver, solve_ik, solve_ik_batch
    from pyclik.control.objectives import JointLimitAvoidance, Manipulability
    from pyclik.control.solvers import SolverKind
    from pyclik.errors import (
        ConfigError,
        InvalidInputError,
        NotARotationError,
        NumericalError,
        PreflightError,
        PreflightWarning,
        PyclikError,
        PyclikWarning,
        SingularityError,
        UnreachableError,
        UrdfError,
    )
    from pyclik.paper.humanoid import HumanoidDimensions, humanoid_arm, humanoid_upper_body
    from pyclik.plotting import plot_run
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
    from pyclik.sim.batch import simulate_batch
    from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant, IdealPlant
    from pyclik.sim.simulation import Metrics, SimulationResult, simulate
    from pyclik.trajectory.paths import EllipsePath, LinePath, PolylinePath
    from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory, TrajectorySample
    from pyclik.trajectory.timing import LinearTimeScaling, QuinticTimeScaling
    from pyclik.trajectory.waypoints import waypoint_trajectory
    from pyclik.tuning import tune


def __getattr__(name: str) -> object:
    """Load each name of the API from its module on first use, and keep it."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pyclik' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
