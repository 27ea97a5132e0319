"""YAML files: robot models (DH tables or URDF chains) and simulation settings.

Every problem with a file raises :class:`~pyclik.errors.ConfigError` whose message names
the file, the key (as a dotted path) and what was expected; YAML syntax errors name the
line and column. Unknown keys are errors too, so a typo never silently falls back to a
default. Angles may be written as expressions of ``pi`` (``pi/2``, ``-pi/2``, ``0.5*pi``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pyclik._validation import as_rotation
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability, Objective
from pyclik.control.sns import DEFAULT_THRESHOLD
from pyclik.control.solvers import HARD_SOLVERS, SolverKind
from pyclik.files import LineLoader, LineSection, Section, brief, package_file, read_yaml
from pyclik.geometry.rotations import rpy_matrix
from pyclik.limits import CollisionLimit, JointBox, Limit, LinearLimit, SupportPolygon
from pyclik.paper import (
    ELLIPSE_CENTER,
    ELLIPSE_FIRST_AXIS,
    ELLIPSE_SEMI_AXES,
    GAINS_KP1,
    GAINS_KP2,
    P_INITIAL,
    R_FINAL_PRINTED,
    R_INITIAL,
    for_side,
)
from pyclik.paper.humanoid import (
    SIDES,
    HumanoidDimensions,
    Side,
    humanoid_arm,
    humanoid_shapes,
    humanoid_tree,
)
from pyclik.robot.chain import DH_CONVENTIONS, DHRow, SerialChain, rot_z
from pyclik.robot.collision import Box, Capsule, CollisionModel, Shape, Sphere, urdf_shapes
from pyclik.robot.configuration import Configuration
from pyclik.robot.kinematics import forward_kinematics
from pyclik.robot.stance import place_on_ground, reference_configuration
from pyclik.robot.tree import KinematicTree
from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant, IdealPlant, Plant
from pyclik.sim.stack_run import CHUNK_STEPS, ENGINES, StackRun, StackSeries, simulate_stack_to_csv
from pyclik.stack import Stack
from pyclik.tasks import (
    ComTask,
    ContactTask,
    FrameTask,
    JointTask,
    PostureTask,
    RelativeFrameTask,
    Task,
)
from pyclik.tasks.contact import CONTACT_KINDS, DEFAULT_CONTACT_GAIN, FLAT
from pyclik.tasks.frame import ROW_COUNT, ROW_NAMES
from pyclik.trajectory.motion import read_rotation
from pyclik.trajectory.obstacles import Obstacle, PosePath, Scene
from pyclik.trajectory.paths import EllipsePath, LinePath
from pyclik.trajectory.paths import Path as TaskPath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory, start_at
from pyclik.trajectory.sampling import sample_count
from pyclik.trajectory.timing import TIMINGS, time_scaling
from pyclik.trajectory.waypoints import read_waypoints, waypoint_path
from pyclik.typing import FloatArray

if TYPE_CHECKING:
    from pyclik.sim.mujoco_tree import FootContact


def _chain(spec: Section, name: str, urdf: Path | None = None) -> SerialChain:
    if spec.has("urdf") or (urdf is not None and not spec.has("joints")):
        chain = _urdf_chain(spec, name, urdf)
        spec.finish()
        return chain
    convention = spec.choice("convention", DH_CONVENTIONS, "modified")
    joints = spec.raw("joints")
    if not isinstance(joints, list) or not joints:
        raise spec.error(f"expected a non-empty list of joints, got {brief(joints)}", "joints")
    rows, names, lower, upper, speed = [], [], [], [], []
    for index, entry in enumerate(joints):
        joint = Section(entry, spec.source, f"{spec.path}.joints[{index}]")
        names.append(joint.text("name", f"joint{index + 1}"))
        rows.append(
            DHRow(
                a=joint.number("a", 0.0),
                alpha=joint.number("alpha", 0.0),
                d=joint.number("d", 0.0),
                theta_offset=joint.number("theta_offset", 0.0),
            )
        )
        lower.append(joint.number("lower", -math.inf))
        upper.append(joint.number("upper", math.inf))
        speed.append(joint.number("velocity_limit", math.inf))
        joint.finish()
    base = _transform(spec, "base")
    tool = _transform(spec, "tool")
    spec.finish()
    return spec.build(
        None,
        lambda: SerialChain.from_dh(
            name,
            rows,
            convention=convention,
            base=base,
            tool=tool,
            joint_names=names,
            lower=lower,
            upper=upper,
            velocity_limits=speed,
        ),
    )


def _urdf_chain(spec: Section, name: str | None, urdf: Path | None = None) -> SerialChain:
    """``{urdf: FILE, base: LINK, tip: LINK, tool: {xyz, rpy}}``; FILE relative to the file.

    ``urdf`` may be left out where the model file names one for all its chains.
    """
    path = urdf if not spec.has("urdf") else _relative_to(spec, spec.text("urdf"))
    if path is None:
        raise spec.error("expected the URDF file of the chain, but the key is missing", "urdf")
    base = spec.text("base")
    tip = spec.text("tip")
    tool = _transform(spec, "tool")
    return spec.build(
        "urdf", lambda: SerialChain.from_urdf(path, base=base, tip=tip, tool=tool, name=name)
    )


def _relative_to(spec: Section, name: str) -> Path:
    """``name`` as a path, relative to the folder of the file ``spec`` comes from."""
    path = Path(name)
    return path if path.is_absolute() else Path(spec.source).parent / path


def _model_path(spec: Section, key: str) -> Path:
    """The file under ``key``: a path relative to the config file, or a robot-data wheel's.

    ``{package: example-robot-data, path: talos_data/robots/talos_reduced.urdf}`` names a
    file of an installed wheel of robots (:func:`~pyclik.files.package_file`), so that a
    file runs on any machine where the wheel is.
    """
    if not isinstance(spec.raw(key), dict):
        return _relative_to(spec, spec.text(key))
    part = spec.section(key)
    package, relative = part.text("package"), part.text("path")
    part.finish()
    return part.build("package", partial(package_file, package, relative))


def _transform(spec: Section, key: str) -> FloatArray | None:
    """A fixed transform ``{xyz: [m], rpy: [rad]}``, rpy as URDF (fixed-axis X, Y, Z)."""
    if not spec.has(key):
        return None
    part = spec.section(key)
    transform = _placement(part)
    part.finish()
    return transform


def _placement(spec: Section) -> FloatArray:
    """The transform of the section's ``xyz`` [m] and ``rpy`` [rad] keys, both optional."""
    xyz = spec.vector("xyz", 3, [0.0, 0.0, 0.0])
    roll, pitch, yaw = spec.vector("rpy", 3, [0.0, 0.0, 0.0])
    transform = np.eye(4)
    transform[:3, :3] = rpy_matrix(roll, pitch, yaw)
    transform[:3, 3] = xyz
    return transform


def load_model(path: Path) -> dict[str, SerialChain]:
    """Load every chain of a model file.

    Format::

        chains:
          right_arm:
            convention: modified        # or standard
            base: {xyz: [0, 0, 0], rpy: [0, 0, 0]}   # optional [m], [rad]
            tool: {xyz: [0, 0, 0.1]}                 # optional
            joints:
              - {name: joint1, a: 0, alpha: pi/2, d: 0.325, theta_offset: pi/2,
                 lower: -2.9, upper: 2.9, velocity_limit: 2.0}

    or chains of a URDF (:meth:`SerialChain.from_urdf`), the file relative to the model
    file; several chains may share a base (the two arms of a humanoid)::

        urdf: talos_reduced.urdf         # optional: the URDF of every chain without its own
        chains:
          left_arm: {base: torso_2_link, tip: arm_left_7_link}
          right_arm: {base: torso_2_link, tip: arm_right_7_link, tool: {xyz: [0, 0, -0.1]}}
          other: {urdf: other.urdf, base: base_link, tip: tool0}

    Returns:
        Chains by name, in file order.

    Raises:
        ConfigError: Missing file, malformed YAML, an unknown or missing key, a bad value;
            :class:`~pyclik.errors.UrdfError` for a URDF that cannot give the chain.
    """
    top = Section(read_yaml(path), str(path), "")
    urdf = _relative_to(top, top.text("urdf")) if top.has("urdf") else None
    chains = top.section("chains")
    top.finish()
    if not chains.data:
        raise chains.error("expected at least one chain")
    result = {str(name): _chain(chains.section(str(name)), str(name), urdf) for name in chains.data}
    chains.finish()
    return result


BUILTIN_MODEL = Path(__file__).parent / "data" / "humanoid_upper_body.yaml"
"""The paper's humanoid as a model file: both arms, docs/paper.md's link lengths."""


@dataclass(frozen=True, eq=False)
class SimulationSetup:
    """Everything :func:`~pyclik.sim.simulation.simulate` needs, built from a config.

    Attributes:
        controller: The CLIK controller, with its chain.
        trajectory: Desired pose and twist.
        plant: Joint-level plant.
        q0: Initial joint positions [rad].
        rate_hz: Control rate [Hz].
        label: Name of the run.
        time: Simulated time [s], None for the trajectory's duration T.
        arm: The chain with the arm's own limits, which the run is judged by; the
            controller's chain has them taken ``limit_margin`` inside.
        limit_margin: How far inside the arm's limits the controller plans [rad].
        calibrated: Whether ``limit_margin`` is the twin's calibration (``auto``).
    """

    controller: ClikController
    trajectory: PoseTrajectory
    plant: Plant
    q0: FloatArray
    rate_hz: float
    label: str
    time: float | None = None
    arm: SerialChain | None = None
    limit_margin: float = 0.0
    calibrated: bool = False

    @property
    def judged_chain(self) -> SerialChain:
        """The chain whose limits the run is judged by: the arm's, without the margin."""
        return self.controller.chain if self.arm is None else self.arm

    @property
    def simulated_time(self) -> float:
        """Simulated time [s]: ``time``, or the trajectory's duration."""
        return self.trajectory.duration if self.time is None else self.time


@dataclass(frozen=True, eq=False)
class TaskDefaults:
    """Where the default trajectory runs: the paper's task, or the same task at the tool.

    Attributes:
        start: Start of the default line [m], (3,).
        end: End of the default line [m], (3,).
        center: Centre of the default ellipse and circle [m], (3,).
        first_axis: Direction of the ellipse's semi-axis a, (3,).
        start_rotation: Tool rotation at the start, (3, 3).
        end_rotation: Tool rotation at the end, (3, 3).
    """

    start: FloatArray
    end: FloatArray
    center: FloatArray
    first_axis: FloatArray
    start_rotation: FloatArray
    end_rotation: FloatArray

    @classmethod
    def paper(cls, side: Side) -> TaskDefaults:
        """Table II's task for the humanoid arm ``side`` (the line has P_i = P_f)."""
        return cls(
            for_side(P_INITIAL, side),
            for_side(P_INITIAL, side),
            for_side(ELLIPSE_CENTER, side),
            for_side(ELLIPSE_FIRST_AXIS, side),
            R_INITIAL,
            R_FINAL_PRINTED,
        )

    @classmethod
    def at_tool(cls, chain: SerialChain, q0: FloatArray) -> TaskDefaults:
        """Table II's task moved to start at the tool's pose at ``q0`` (a URDF robot's).

        The ellipse and circle start at the tool as Table II's start at P_i (centre
        ``P_i + (c − P_i)``, semi-axis a along ŷ), the line crosses the ellipse's width
        (``2 (c − P_i)``), and the tool turns by Table II's 10° about the base z axis
        (``R_f ≈ Rz(10°) R_i``).
        """
        tool = forward_kinematics(chain, q0)
        return cls.at_pose(tool.position, tool.rotation)

    @classmethod
    def at_pose(cls, position: FloatArray, rotation: FloatArray) -> TaskDefaults:
        """Table II's task moved to start at ``position`` [m], ``rotation`` (:meth:`at_tool`)."""
        offset = ELLIPSE_CENTER - P_INITIAL
        turn = rot_z(math.radians(10.0))[:3, :3]
        return cls(
            position,
            position + 2.0 * offset,
            position + offset,
            ELLIPSE_FIRST_AXIS,
            rotation,
            turn @ rotation,
        )


@dataclass(frozen=True, eq=False)
class _Model:
    """A simulation's ``model`` section, read.

    Attributes:
        arm: The chain with its position and velocity limits.
        planned: The chain the controller plans with: ``arm``'s limits ``margin`` inside.
        margin: ``limit_margin`` [rad]; None for ``auto``, to be calibrated on the twin.
        side: The side whose version of the paper's task is the default; ``None`` for a
            URDF chain (one not built from a DH table), whose default task starts at its
            tool instead.
    """

    arm: SerialChain
    planned: SerialChain
    margin: float | None
    side: Side | None


AUTO_MARGIN = "auto"
"""``limit_margin: auto``: the margin the physics twin calibrates on the run itself."""


def _model(spec: Section) -> _Model:
    """The ``model`` section: the arm, the chain planned inside its margin, the default side."""
    side: Side | None = "right"
    if spec.has("urdf"):
        chain = _urdf_chain(spec, spec.text("name") if spec.has("name") else None)
        return _limited(spec, chain, None)
    if spec.has("file"):
        chains = load_model(_relative_to(spec, spec.text("file")))
        name = spec.text("chain", next(iter(chains)))
        if name not in chains:
            raise spec.error(f"expected one of {', '.join(chains)}; got {name!r}", "chain")
        chain = chains[name]
        if chain.dh_rows is None:
            side = None
    else:
        spec.choice("builtin", ("humanoid",), "humanoid")
        dims = spec.section("dimensions")
        defaults = HumanoidDimensions()
        lengths = {
            key: dims.number(key, getattr(defaults, key)) for key in ("l1", "l2", "l3", "l4")
        }
        dims.finish()
        side = "left" if spec.choice("arm", SIDES, "right") == "left" else "right"
        chain = spec.build("dimensions", lambda: humanoid_arm(side, HumanoidDimensions(**lengths)))
    return _limited(spec, chain, side)


def _acceleration_limit(spec: Section, joints: int) -> FloatArray | float | None:
    """``acceleration_limit`` [rad/s²]: one number for all joints, one per joint, or None."""
    acceleration = spec.raw("acceleration_limit", None)
    if acceleration is None:
        return None
    if isinstance(acceleration, list):
        return spec.vector("acceleration_limit", joints)
    return spec.number("acceleration_limit")


def _velocity_limits(spec: Section, joints: int) -> FloatArray | None:
    """``velocity_limits`` [rad/s, m/s]: one number for all joints, one per joint, or None.

    None where the key is absent: the model keeps its own.
    """
    speeds = spec.raw("velocity_limits", None)
    if speeds is None:
        return None
    if isinstance(speeds, list):
        return spec.vector("velocity_limits", joints)
    return np.full(joints, spec.number("velocity_limits"))


def _limited(spec: Section, chain: SerialChain, side: Side | None) -> _Model:
    """``chain`` with the section's ``limits``, ``velocity_limits`` and ``limit_margin``.

    The section is finished.
    """
    limits = spec.section("limits")
    lower, upper = chain.lower.copy(), chain.upper.copy()
    for joint_name in limits.data:
        if joint_name not in chain.joint_names:
            raise limits.error(
                f"expected a joint of {chain.name} ({', '.join(chain.joint_names)}), got "
                f"{joint_name!r}"
            )
        j = chain.joint_names.index(str(joint_name))
        lower[j], upper[j] = limits.vector(str(joint_name), 2)
    limits.finish()
    velocity_limits = _velocity_limits(spec, chain.dof)
    margin = _limit_margin(spec, chain.joint_names, lower, upper)
    spec.finish()
    arm = spec.build(
        "limits",
        lambda: chain.with_limits(lower=lower, upper=upper, velocity_limits=velocity_limits),
    )
    inside = margin or 0.0
    planned = arm.with_limits(lower=arm.lower + inside, upper=arm.upper - inside)
    return _Model(arm, planned, margin, side)


def _limit_margin(
    spec: Section, joint_names: Sequence[str], lower: FloatArray, upper: FloatArray
) -> float | None:
    """``limit_margin`` [rad], default 0; None for :data:`AUTO_MARGIN`.

    The servos' share of the limits: the controller plans this far inside them, so the
    arm behind its servos, which passes the references by a little, stays inside
    (measured on the physics twin: PhysicsRun.suggested_limit_margin, pyclik twin).
    """
    if spec.raw("limit_margin") == AUTO_MARGIN:
        return None
    margin = spec.number("limit_margin", 0.0)
    if not margin >= 0.0:
        raise spec.error(f"expected a margin >= 0 [rad] or auto, got {margin}", "limit_margin")
    if np.any(lower + margin > upper - margin):
        j = int(np.argmax(lower + margin > upper - margin))
        raise spec.error(
            f"expected a margin that leaves {joint_names[j]} a range, got {margin} rad "
            f"inside [{lower[j]:g}, {upper[j]:g}] rad",
            "limit_margin",
        )
    return margin


PATHS = ("ellipse", "circle", "line", "waypoints")
"""The paths a config may name (``trajectory.path``)."""


def _trajectory(spec: Section, defaults: TaskDefaults) -> PoseTrajectory:
    kind = spec.choice("path", PATHS, "ellipse")
    path: TaskPath
    times = None
    if kind == "waypoints":
        start = spec.vector("start", 3, defaults.start.tolist())
        points, times = read_waypoints(spec)
        path = spec.build("points", lambda: waypoint_path(start, points, times))
    elif kind == "line":
        start = spec.vector("start", 3, defaults.start.tolist())
        end = spec.vector("end", 3, defaults.end.tolist())
        path = spec.build(None, lambda: LinePath(start, end))
    else:
        center = spec.vector("center", 3, defaults.center.tolist())
        u = spec.vector("first_axis", 3, defaults.first_axis.tolist())
        v = spec.vector("second_axis", 3, [0.0, 0.0, 1.0])
        if kind == "circle":
            radius = spec.number("radius", ELLIPSE_SEMI_AXES[0])
            path = spec.build(None, lambda: EllipsePath.circle(center, radius, u, v))
        else:
            a, b = spec.vector("semi_axes", 2, list(ELLIPSE_SEMI_AXES))
            path = spec.build(None, lambda: EllipsePath(center, a, b, u, v))
    start_rotation = spec.matrix("start_rotation", defaults.start_rotation.tolist())
    end_rotation = spec.matrix("end_rotation", defaults.end_rotation.tolist())
    orientation = spec.build(None, lambda: GeodesicRotation(start_rotation, end_rotation))
    timing_kind = spec.choice("timing", TIMINGS, "linear")
    if times is None:
        duration = spec.number("duration", 10.0)
    else:
        # The times give the path its duration and its speed on each piece.
        for key in ("duration", "timing"):
            if spec.has(key):
                raise spec.error("has no effect with times (they give the timing)", key)
        duration = float(times[-1])
    timing = spec.build("duration", lambda: time_scaling(timing_kind, duration))
    spec.finish()
    return PoseTrajectory(path, orientation, timing)


def _gains(spec: Section) -> FloatArray | float:
    value = spec.raw("gains", "kp2")
    if value == "kp1":
        return GAINS_KP1
    if value == "kp2":
        return GAINS_KP2
    if isinstance(value, list):
        return spec.vector("gains", 6)
    if isinstance(value, str):
        raise spec.error(
            f"expected kp1, kp2, a number or a list of 6 numbers [1/s]; got {value!r}", "gains"
        )
    return spec.to_number(value, "gains")


def _objectives(spec: Section, chain: SerialChain) -> list[Objective]:
    entries = spec.raw("objectives", [])
    if not isinstance(entries, list):
        raise spec.error(f"expected a list of objectives, got {brief(entries)}", "objectives")
    objectives: list[Objective] = []
    for index, entry in enumerate(entries):
        item = Section(entry, spec.source, f"{spec.path}.objectives[{index}]")
        kind = item.choice("type", ("manipulability", "joint_limits"), "manipulability")
        beta = item.number("beta")
        item.finish()
        objective: Objective
        if kind == "manipulability":
            objective = item.build("beta", partial(Manipulability, beta))
        else:
            objective = item.build("beta", partial(JointLimitAvoidance.from_chain, chain, beta))
        objectives.append(objective)
    return objectives


PLANTS = ("ideal", "servo", "mujoco")
"""The plants a config may name (``simulation.plant``)."""


@dataclass(frozen=True, eq=False)
class _Standing:
    """What the twin of a tree standing on its contacts takes from its file.

    Attributes:
        feet: A box under each contact's sole, its size the support polygon's.
        effort_limits: Each joint's effort limit, its URDF's [N·m or N], (n,).
    """

    feet: tuple[FootContact, ...]
    effort_limits: FloatArray


def _standing(top: Section, tree: KinematicTree, constraints: Sequence[Task]) -> _Standing:
    """The feet and effort limits of a floating tree's twin (``simulation.plant: mujoco``).

    Every contact of ``constraints`` is a foot: a box the size its sole has in
    ``limits.support_polygon.feet``. A floating tree without contacts would fall at once on
    the twin, and a point contact has no sole to stand a box on: both are refused.
    """
    from pyclik.sim.mujoco_tree import FootContact, urdf_effort_limits

    if not constraints:
        raise top.section("simulation").error(
            "mujoco: a floating base stands on the twin on its contacts' soles, and "
            "constraints has none, so it would fall at once; add contacts, or plant: ideal",
            "plant",
        )
    polygon = top.section("limits").section("support_polygon")
    given = polygon.raw("feet") if isinstance(polygon.raw("feet"), dict) else {}
    sizes = Section(given, top.source, "limits.support_polygon.feet")
    feet = []
    for index, contact in enumerate(constraints):
        entry = Section(None, top.source, f"constraints[{index}]")
        if not isinstance(contact, ContactTask) or contact.contact != FLAT:
            raise entry.error(
                "the twin stands a flat sole (a box) under each contact, and a point contact "
                "has none: contact: flat, or simulation.plant: ideal",
                "contact",
            )
        if not sizes.has(contact.frame):
            raise entry.error(
                f"the twin needs the size of the sole under {contact.frame!r}: give it in "
                f"limits.support_polygon.feet ({contact.frame}: [length, width] [m])",
                "frame",
            )
        length, width = sizes.vector(contact.frame, 2)
        feet.append(
            entry.build("frame", partial(FootContact, contact.frame, float(length), float(width)))
        )
    urdf = _model_path(top.section("robot"), "urdf")
    return _Standing(tuple(feet), urdf_effort_limits(tree, urdf))


def _model_file(spec: Section, key: str, kind: str) -> Path | None:
    """The file under ``key``, relative to the config file; None if absent."""
    if not spec.has(key):
        return None
    path = Path(spec.text(key))
    if not path.is_absolute():
        path = Path(spec.source).parent / path
    if not path.is_file():
        raise spec.error(f"expected {kind} file, got {str(path)!r}, which is not one", key)
    return path


def _mujoco_plant(
    spec: Section,
    robot: SerialChain | KinematicTree,
    bandwidth: float,
    standing: _Standing | None = None,
) -> Plant:
    """The physics twin of ``simulation.physics`` (:mod:`pyclik.sim.mujoco_plant`).

    A tree's model is generated from it (or loaded from ``mjcf``); ``urdf`` and
    ``tool_site`` belong to a chain's, the tree's inertials to its ``robot`` section. A
    standing tree (``standing``: its feet and effort limits) is a
    :class:`~pyclik.sim.mujoco_tree.FloatingTreePlant` whose servos default to
    :data:`~pyclik.sim.mujoco_tree.STANDING_SERVO`'s; its model always has the feet, so it
    takes no ``mjcf``.
    """
    from pyclik.sim.mujoco_plant import (
        DEFAULT_PHYSICS_RATE_HZ,
        FEEDFORWARDS,
        TOOL_SITE,
        CascadedServo,
        JointDynamics,
        MujocoPlant,
    )
    from pyclik.sim.mujoco_tree import STANDING_SERVO, FloatingTreePlant

    servo_defaults = CascadedServo() if standing is None else STANDING_SERVO
    joint_defaults = JointDynamics()
    if isinstance(robot, KinematicTree):
        for key in ("urdf", "tool_site"):
            if spec.has(key):
                raise spec.error(
                    "belongs to a single arm's twin; a tree's model is written from its "
                    "robot section (its URDF's inertials), or loaded from mjcf",
                    key,
                )
    if standing is not None and spec.has("mjcf"):
        raise spec.error(
            "a standing tree's twin is written with its feet (limits.support_polygon.feet); "
            "a loaded model has none",
            "mjcf",
        )
    limit = spec.raw("torque_limit")
    torque_limit: float | tuple[float, ...] = (
        tuple(spec.vector("torque_limit", len(robot.joint_names)))
        if isinstance(limit, list)
        else servo_defaults.torque_limit
        if limit is None
        else spec.number("torque_limit")
    )
    compensation = spec.raw("gravity_compensation", True)
    if not isinstance(compensation, bool):
        raise spec.error(
            f"expected true or false, got {brief(compensation)}", "gravity_compensation"
        )
    feedforward = spec.choice("feedforward", FEEDFORWARDS, servo_defaults.feedforward)
    servo = spec.build(
        None,
        lambda: CascadedServo(
            bandwidth=bandwidth,
            velocity_bandwidth=spec.number("velocity_bandwidth", servo_defaults.velocity_bandwidth),
            integral_ratio=spec.number("integral_ratio", servo_defaults.integral_ratio),
            torque_limit=torque_limit,
            gravity_compensation=compensation,
            feedforward=feedforward,
        ),
    )
    rate_hz = spec.number("rate_hz", DEFAULT_PHYSICS_RATE_HZ)
    mjcf, urdf = _model_file(spec, "mjcf", "an MJCF"), _model_file(spec, "urdf", "a URDF")
    if mjcf is not None and urdf is not None:
        raise spec.error("expected an mjcf or a urdf, got both", "urdf")
    tool_site = spec.text("tool_site", TOOL_SITE)
    drive = {
        key: spec.number(key, getattr(joint_defaults, key))
        for key in ("armature", "damping", "friction")
        if spec.has(key)
    }
    if mjcf is not None and drive:
        raise spec.error(f"{', '.join(drive)}: a loaded mjcf has its own", "mjcf")
    joints = spec.build(None, lambda: JointDynamics(**drive)) if drive else None
    spec.finish()
    if standing is not None and isinstance(robot, KinematicTree):
        return spec.build(
            None,
            lambda: FloatingTreePlant(
                robot,
                standing.feet,
                joints=joints,
                servo=servo,
                effort_limits=standing.effort_limits,
                physics_rate_hz=rate_hz,
            ),
        )
    return spec.build(
        None,
        lambda: MujocoPlant(
            robot,
            mjcf=mjcf,
            tool_site=tool_site,
            joints=joints,
            servo=servo,
            physics_rate_hz=rate_hz,
            urdf=urdf,
        ),
    )


def build_simulation(data: object, source: str = "<config>") -> SimulationSetup:
    """Build a :class:`SimulationSetup` from a parsed config; every key has a default.

    Format (all sections and keys optional; defaults shown)::

        model: {builtin: humanoid, arm: right, dimensions: {l3: 0.236, l4: 0.150},
                limits: {joint1: [0, 0.05]}}     # or {file: model.yaml, chain: right_arm}
        # or a URDF chain, the file relative to this one (limits, velocity_limits as above):
        model: {urdf: panda.urdf, base: panda_link0, tip: panda_hand, tool: {xyz: [0, 0, 0.1]}}
        # limit_margin [rad] (default 0), in any model: the chain's position limits taken
        # that far inside, for the servos' overshoot past the references (calibrate it on
        # the physics twin: pyclik twin, PhysicsRun.suggested_limit_margin).
        # For a URDF chain, q0 defaults to the middle of the limits (0 where unlimited) and
        # the trajectory's positions and rotations to Table II's task moved to the tool's
        # pose at q0 (TaskDefaults.at_tool): the paths start at the tool, which turns 10°.
        trajectory: {path: ellipse, center: [0.386, -0.405, -0.244], semi_axes: [0.08, 0.05],
                     # with model.arm left, the positions and first_axis default to their
                     # mirror images (y → −y), so the path starts at the left arm's P_i
                     duration: 10, timing: linear, start_rotation: R_i, end_rotation: R_f}
        # path: circle (radius [m], center, first_axis, second_axis), line (start, end [m]),
        # or waypoints: straight from start (default as the line's) through points [m],
        # reaching each at its time [s] (increasing from above 0, at constant speed between
        # them), or without times in duration (pyclik.trajectory.waypoints):
        trajectory: {path: waypoints, points: [[0.4, -0.3, -0.2], [0.4, -0.3, -0.1]],
                     times: [2, 4]}
        controller: {solver: dls, damping_sq: 0.001, gains: kp2, orientation_feedback: log,
                     objectives: [{type: joint_limits, beta: 0.005}]}
        # The hard solvers (solver: sns or qp) keep θ̇ inside the box of the model's
        # position and velocity limits (model: {velocity_limits: 1.0} or a list of n
        # [rad/s]; unlimited by default, an infinite box) and of an optional acceleration
        # limit [rad/s²], one number or a list of n:
        controller: {solver: sns, gains: kp2, tasks: [position, orientation],
                     acceleration_limit: null, damping_threshold: 0.01, damping_sq: 0.001}
        # tasks: names in decreasing priority (position, orientation, pose); default [pose].
        # For sns, damping_sq is λ²_max of the adaptive damping (ε = damping_threshold);
        # for qp, δ of ‖θ̇‖², with task_weights: one weight > 0 per entry of tasks.
        # curvature_compensation: true/false; default null, on for sns and qp (the
        # forward kinematics' curvature over one period is taken off the task velocity).
        simulation: {rate_hz: 100, plant: ideal, bandwidth: 30, q0: [0, 0, 0, 0, 0, 0, 0],
                     label: run, time: null, start: trajectory}
        # plant: ideal, servo (a first-order lag of bandwidth [rad/s]) or mujoco, the
        # physics twin (pyclik[physics]), whose position loops have that bandwidth:
        simulation: {plant: mujoco, bandwidth: 30,
                     physics: {velocity_bandwidth: 200, integral_ratio: 0.25,
                               torque_limit: 40, gravity_compensation: true, rate_hz: 1000,
                               feedforward: none, armature: 0.01, damping: 0.2, friction: 0.1}}
        # feedforward: none, velocity (each reference ramped to over its period, the
        # ramp's velocity fed forward) or inertia (also M(q) q̈ of the ramp).
        # physics.mjcf: a model file with real inertias instead of the generated one
        # (with tool_site: its tool's site); armature, damping, friction are then its own.
        # physics.urdf: the model's URDF, with its real inertias and effort limits
        # (MujocoPlant's urdf); armature, damping, friction then set its chain's joints
        # (default: armature 0.1 kg·m², the URDF's damping and friction).
        # time: simulated time [s], default the trajectory's duration (held at its end
        # pose after it); start: current moves the trajectory to start at the tool's pose
        # at q0, as motion files' start: current does.

    Raises:
        ConfigError: Naming ``source``, the key and what was expected.
    """
    top = Section(data, source, "")
    model = _model(top.section("model"))
    chain, side = model.planned, model.side
    sim = top.section("simulation")
    # A URDF's q = 0 may lie outside its limits (the Panda's joint 4): start mid-range.
    middle = np.zeros(chain.dof)
    limited = np.isfinite(chain.lower) & np.isfinite(chain.upper)
    middle[limited] = (chain.lower[limited] + chain.upper[limited]) / 2.0
    start = middle if side is None else np.zeros(chain.dof)
    # Inside the arm's limits, the default start is inside the margin too, as the
    # controller plans.
    inside = (model.arm.lower <= start) & (start <= model.arm.upper)
    start = np.where(inside, np.clip(start, chain.lower, chain.upper), start)
    q0 = sim.vector("q0", chain.dof, start.tolist())
    defaults = (
        sim.build("q0", lambda: TaskDefaults.at_tool(chain, q0))
        if side is None
        else TaskDefaults.paper(side)
    )
    trajectory = _trajectory(top.section("trajectory"), defaults)
    control = top.section("controller")
    gains = _gains(control)
    objectives = _objectives(control, chain)
    solver = control.text("solver", "dls")
    damping_sq = control.number("damping_sq", 1e-3)
    feedback = control.text("orientation_feedback", "log")
    tasks = control.raw("tasks", ["pose"])
    if not isinstance(tasks, list) or not all(isinstance(name, str) for name in tasks):
        raise control.error(f"expected a list of task names, got {brief(tasks)}", "tasks")
    weights = control.vector("task_weights", len(tasks), [1.0] * len(tasks))
    acceleration_limit = _acceleration_limit(control, chain.dof)
    threshold = control.number("damping_threshold", DEFAULT_THRESHOLD)
    compensation = control.raw("curvature_compensation", None)
    control.finish()
    controller = control.build(
        None,
        lambda: ClikController(
            chain,
            solver=solver,
            gains=gains,
            damping_sq=damping_sq,
            objectives=objectives,
            orientation_feedback=feedback,
            priorities=tasks,
            task_weights=weights,
            acceleration_limit=acceleration_limit,
            damping_threshold=threshold,
            curvature_compensation=compensation,
        ),
    )
    rate_hz = sim.number("rate_hz", 100.0)
    plant_kind = sim.choice("plant", PLANTS, "ideal")
    bandwidth = sim.number("bandwidth", 30.0)
    plant: Plant = (
        IdealPlant()
        if plant_kind == "ideal"
        else sim.build("bandwidth", lambda: FirstOrderServoPlant(bandwidth))
    )
    if sim.has("physics") and plant_kind != "mujoco":
        raise sim.error("has no effect without plant: mujoco", "physics")
    if plant_kind == "mujoco":
        plant = _mujoco_plant(sim.section("physics"), chain, bandwidth)
    label = sim.text("label", "run")
    time = None if sim.raw("time") is None else sim.number("time")
    if sim.choice("start", ("trajectory", "current"), "trajectory") == "current":
        tool = sim.build("q0", lambda: forward_kinematics(chain, q0))
        trajectory = start_at(trajectory, tool.position, tool.rotation)
    sim.finish()
    top.finish()
    if rate_hz <= 0:
        raise sim.error(f"expected a positive rate [Hz], got {rate_hz}", "rate_hz")
    if time is not None and not time > 0:
        raise sim.error(f"expected a positive simulated time [s], got {time}", "time")
    simulated = trajectory.duration if time is None else time
    sim.build("rate_hz", lambda: sample_count(simulated, rate_hz))
    setup = SimulationSetup(
        controller, trajectory, plant, q0, rate_hz, label, time, model.arm, model.margin or 0.0
    )
    if model.margin is None:
        if plant_kind != "mujoco":
            raise top.section("model").error(
                f"{AUTO_MARGIN} calibrates the margin on the physics twin: expected "
                "simulation.plant mujoco (--plant mujoco), or a margin [rad]",
                "limit_margin",
            )
        return _calibrated(top.data, source, setup)
    return setup


def _calibrated(data: dict[str, object], source: str, setup: SimulationSetup) -> SimulationSetup:
    """``setup`` planned inside the margin the twin calibrates on it (``limit_margin: auto``).

    The run once on its own twin without a margin measures how far the servos pass their
    references near a limit (:attr:`~pyclik.sim.twin.PhysicsRun.suggested_limit_margin`);
    the setup is then built again with that margin.
    """
    import warnings

    from pyclik.errors import PreflightWarning
    from pyclik.sim.mujoco_plant import MujocoPlant
    from pyclik.sim.twin import simulate_physics

    plant = setup.plant
    if not isinstance(plant, MujocoPlant):
        raise TypeError(f"_calibrated: expected the physics twin, got {plant!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PreflightWarning)  # the run itself warns
        run = simulate_physics(
            setup.controller,
            setup.trajectory,
            plant,
            setup.q0,
            rate_hz=setup.rate_hz,
            duration=setup.simulated_time,
            label=setup.label,
        )
    model = {**(Section(data.get("model"), source, "model").data)}
    model["limit_margin"] = run.suggested_limit_margin
    planned = build_simulation({**data, "model": model}, source)
    return replace(planned, calibrated=True)


def load_simulation(path: Path) -> SimulationSetup:
    """Read a simulation config file; see :func:`build_simulation` for the format."""
    return build_simulation(read_yaml(path), str(path))


# -- simulation files of a stack of tasks on a kinematic tree ------------------------------

TREE_PLANTS = ("ideal", "servo", "mujoco")
"""The plants a tree's simulation file may name (``simulation.plant``)."""

TREE_BUILTINS = ("humanoid_tree",)
"""The trees a simulation file may name as ``robot.builtin``."""

TASK_TYPES = ("frame", "relative_frame", "com", "joint", "posture")
"""The ``type`` of a task in a simulation file."""


@dataclass(frozen=True, eq=False)
class TreeSimulationSetup:
    """Everything :func:`~pyclik.sim.stack_run.simulate_stack` needs, built from a file.

    Attributes:
        stack: The tasks and limits on the tree, checked.
        solver: ``"sns"``, ``"qp"``, ``"dls"`` or ``"pinv"``.
        plant: The joints' plant.
        q0: Initial configuration, (n_q,).
        rate_hz: Control rate [Hz].
        label: Name of the run.
        time: Simulated time [s], None for the longest trajectory of a task.
        judged: The tree with the robot's own limits, which the verdict judges; the
            stack's tree plans ``limit_margin`` inside them.
        limit_margin: How far inside the robot's position limits the stack plans [rad].
        calibrated: Whether ``limit_margin`` was calibrated on the physics twin
            (``robot: {limit_margin: auto}``).
        engine: How each step is computed, one of
            :data:`~pyclik.sim.stack_run.ENGINES` (``simulation.engine``).
        collision: The links' collision shapes and the pairs to check, of the file's
            ``collision`` section; None without one.
        scene: The obstacles of the file's ``scene`` (a scene file or the mapping of
            one, docs/formats/scene.md); None without one.
    """

    stack: Stack
    solver: str
    plant: Plant
    q0: FloatArray
    rate_hz: float
    label: str
    time: float | None = None
    judged: KinematicTree | None = None
    limit_margin: float = 0.0
    calibrated: bool = False
    engine: str = "auto"
    collision: CollisionModel | None = None
    scene: Scene | None = None

    @property
    def judged_tree(self) -> KinematicTree:
        """The tree whose limits the verdict judges: :attr:`judged`, else the stack's."""
        return self.stack.tree if self.judged is None else self.judged

    def run_to_csv(
        self,
        path: Path,
        *,
        stack: Stack | None = None,
        solver: str | None = None,
        label: str | None = None,
        chunk_steps: int = CHUNK_STEPS,
        progress: Callable[[int, int], None] | None = None,
        on_chunk: Callable[[StackSeries], None] | None = None,
    ) -> StackRun:
        """Simulate this setup, its CSV written to ``path`` as it goes.

        :func:`~pyclik.sim.stack_run.simulate_stack_to_csv` with the file's initial
        configuration, plant, rate, duration, engine and judged tree; ``stack``, ``solver``
        and ``label`` default to the file's and let a scenario run variants of it (another
        solver, a limit left out).

        Args:
            path: The CSV file to write.
            stack: The tasks and limits, default :attr:`stack`.
            solver: The solver, default :attr:`solver`.
            label: The run's name, default :attr:`label`.
            chunk_steps: Steps per chunk, >= 1.
            progress: Called with (steps done, steps in all) after each chunk.
            on_chunk: Called with each chunk's samples once they are written.
        """
        return simulate_stack_to_csv(
            self.stack if stack is None else stack,
            path,
            self.q0,
            solver=self.solver if solver is None else solver,
            plant=self.plant,
            rate_hz=self.rate_hz,
            duration=self.time,
            engine=self.engine,
            label=self.label if label is None else label,
            chunk_steps=chunk_steps,
            progress=progress,
            judge_by=self.judged_tree,
            on_chunk=on_chunk,
        )


def is_tree_simulation(data: object) -> bool:
    """Whether a parsed simulation file states tasks on a tree (:func:`build_tree_simulation`)."""
    return isinstance(data, dict) and "tasks" in data


def build_tree_simulation(data: object, source: str = "<config>") -> TreeSimulationSetup:
    """Build a :class:`TreeSimulationSetup` from a parsed file: tasks in levels on a tree.

    Everything is checked here, before the first step; an unknown frame or joint, a
    relative task between frames no joint connects, a level with more equality rows than
    the joints can give, or a trajectory whose frame the tree lacks is a one-line
    :class:`~pyclik.errors.ConfigError` naming the task's key; contacts that over-constrain
    the robot at q0 or a centre of mass outside its support polygon there name
    ``simulation.q0`` (:meth:`~pyclik.stack.stack.Stack.check_start`). Format (defaults
    shown)::

        robot:
          builtin: humanoid_tree                 # both of the paper's arms on the torso
          dimensions: {l3: 0.236, l4: 0.150}     # builtin only
          # or a URDF, relative to this file, whole or below a link:
          # urdf: talos.urdf, root: base_link, floating_base: false
          # or one of an installed robot-data wheel (pip install 'pyclik[wholebody]'):
          # urdf: {package: example-robot-data, path: talos_data/robots/talos_reduced.urdf}
          # (floating_base: true needs the URDF's inertials)
          frames: {box: {parent: right_tool, xyz: [0, 0, 0], rpy: [0, 0, 0]}}  # extra frames
          limits: {joint1: [0, 0.05]}            # [rad or m], by joint
          velocity_limits: 1.0                   # one value, or one per joint
          limit_margin: 0                        # [rad]: plan that far inside the limits
                                                 # (auto: calibrated on the twin)
        tasks:                                   # levels, highest priority first
          - - {type: frame, frame: box, name: box, rows: pose, gains: kp2, weight: 1,
               trajectory: {path: ellipse, ...}} # the single-arm trajectory's keys, its
                                                 # defaults Table II's task at the frame
            - {type: relative_frame, frame_a: box, frame_b: left_tool, name: grip,
               gains: 20, target: current}       # or {position: [m], rotation: 3×3 | rpy}
          - [{type: posture, gains: 0.1, target: current}]
        # a frame task holds target: current (its pose at q0, the default) or
        # {position, rotation | rpy} instead of a trajectory; com: target current or
        # [x, y, z] [m]; joint: joints: [names], target: current or one value per joint;
        # a level may be one task's mapping instead of a list.
        constraints:                             # hard equalities above every level
          - {type: contact, frame: left_sole_link, contact: flat, gain: 50,
             target: current, name: null}        # flat: 6 rows, point: 3; or a target
                                                 # {position, rotation | rpy}
        limits:
          box: {acceleration_limit: null}        # the joint box; box: none for none
          linear: [{name: rows, G: [[...]], h: [...]}]   # G v <= h (solver qp)
          support_polygon: {feet: {left_sole_link: [0.21, 0.13]}, margin: 0.02, gain: null}
          # the CoM's ground point inside the soles' polygon ([length, width] [m] each,
          # where they are at q0) shrunk by margin [m]; or points: [[x, y], ...] [m];
          # gain [1/s]: each edge's clearance shrinks at most that fast (null: one period)
        collision:                               # optional: the links' collision shapes
          links: {joint7: [{type: sphere, center: [0, 0, 0], radius: 0.06}]}  # [m]
          exclude: [[torso, "joint1?"]]          # or pairs: [[joint5, joint12]]; adjacent: 1
          limit: {margin: 0.01, influence: 0.05, gain: null}  # optional: keep the pairs
          # margin [m] apart; pairs beyond influence [m] give no row; gain [1/s] the
          # velocity damper's (null: one period); with a scene, the links keep off its
          # obstacles too: obstacle_links: [joint7] (default null: every link with shapes)
        # (docs/formats/collision.md: capsules, spheres, boxes per link, replacing the
        # URDF's <collision> or the humanoid's; the pairs to check)
        scene: obstacles.yaml                    # optional: obstacles, a scene file relative
                                                 # to this one, or its mapping inline
                                                 # (docs/formats/scene.md)
        solver: {kind: sns, damping_sq: 0.001, damping_threshold: 0.01}  # sns qp dls pinv
        # solver: curvature_compensation: true/false; default null, on for sns and qp (the
        # single arm's), which subtract each frame, relative-frame and CoM task's predicted
        # curvature over one period; dls and pinv refuse true.
        simulation: {rate_hz: 100, plant: ideal, bandwidth: 30, delay_steps: 0,
                     q0: null, time: null, label: run, start: trajectory, engine: auto}
        # q0: default 0 for the builtin tree, the middle of the limits for a URDF (0 where
        # unlimited, a floating base at the origin; a default joint starts inside the
        # limit_margin); or standing: {reference: half_sitting, srdf: FILE or {package,
        # path}, on_ground: [left_sole_link, ...], height: 0}, the SRDF's group_state with
        # the floating base moved so that the lowest of on_ground is at height [m]
        # (level: true first lays each of them flat, moving the legs);
        # engine: compiled, numpy (Stack.solve, every limit) or auto (compiled where it
        # applies); time: default the longest trajectory; start: current moves each
        # frame task's trajectory to start at its frame's pose at q0 (as a single arm's).
        # plant: ideal, servo (a first-order lag of bandwidth [rad/s]) or mujoco, the
        # tree's physics twin (pyclik.sim.mujoco_tree), whose position loops have that
        # bandwidth, with a single arm's physics keys but urdf and tool_site (the tree's
        # inertials are its URDF's, else assumed ones). A floating tree's twin stands on
        # its contacts (FloatingTreePlant): each a flat sole, a box of its size in
        # limits.support_polygon.feet; its servos default to STANDING_SERVO's
        # (velocity_bandwidth 25, integral_ratio 0, no torque_limit but the URDF's effort
        # limits), it takes no mjcf, and no contacts or a point contact are refused:
        simulation: {plant: mujoco, bandwidth: 30,
                     physics: {velocity_bandwidth: 200, torque_limit: 40, rate_hz: 1000,
                               feedforward: none, armature: 0.01, mjcf: null}}
        # The verdict judges the robot's own limits, on the twin at every physics step
        # too, and a standing twin's stance (a foot that lost contact, a fall);
        # robot.limit_margin auto runs once on the twin to measure the margin
        # (TreePhysics.suggested_limit_margin), then inside it.

    Raises:
        ConfigError: Naming ``source``, the key and what was expected.
    """
    top = Section(data, source, "")
    judged, builtin, margin, own_shapes = _tree(top.section("robot"))
    if judged.floating_base and top.has("constraints") and not judged.total_mass > 0.0:
        # A base held by contacts moves as the balance of the whole body lets it, which the
        # bodies' masses decide; a flying base (no contacts) is kinematics and needs none.
        raise top.section("robot").error(
            f"{judged.name} has no <inertial> on its moving links: a floating base standing "
            "on contacts needs the robot's masses (its centre of mass, its balance)",
            "floating_base",
        )
    inside = margin or 0.0
    tree = judged.with_limits(lower=judged.lower + inside, upper=judged.upper - inside)
    sim = top.section("simulation")
    q0 = _tree_q0(sim, tree, judged, builtin)
    start_current = sim.choice("start", ("trajectory", "current"), "trajectory") == "current"
    tasks = top.raw("tasks")
    if not isinstance(tasks, list) or not tasks:
        raise top.error(f"expected a non-empty list of levels, got {brief(tasks)}", "tasks")
    levels = [
        [
            _task(
                Section(entry, source, f"tasks[{k}]" + (f"[{i}]" if many else "")),
                tree,
                q0,
                start_current,
            )
            for i, entry in enumerate(level if many else [level])
        ]
        for k, level in enumerate(tasks)
        for many in [isinstance(level, list)]
    ]
    constraints = _constraints(top, tree, q0)
    limits = _tree_limits(top.section("limits"), tree, q0)
    scene = _scene(top)
    collision, avoidance = (
        _collision(top.section("collision"), tree, own_shapes, scene)
        if top.has("collision")
        else (None, None)
    )
    if avoidance is not None:
        limits.append(avoidance)
    solver_section = top.section("solver")
    solver = solver_section.choice("kind", tuple(SolverKind), SolverKind.SNS)
    damping_sq = solver_section.number("damping_sq", 1e-3)
    threshold = solver_section.number("damping_threshold", DEFAULT_THRESHOLD)
    compensation = solver_section.raw("curvature_compensation", None)
    if compensation is not None and not isinstance(compensation, bool):
        raise solver_section.error(
            f"expected true, false or null, got {brief(compensation)}", "curvature_compensation"
        )
    if compensation and solver not in HARD_SOLVERS:
        raise solver_section.error(
            f"only the hard solvers (sns, qp) take it; {solver} keeps the paper's eq. (6)-(7)",
            "curvature_compensation",
        )
    solver_section.finish()
    stack = top.build(
        "tasks",
        lambda: Stack(
            tree,
            levels,
            constraints=constraints,
            limits=limits,
            threshold=threshold,
            damping_sq=damping_sq,
            curvature_compensation=compensation,
        ),
    )
    rate_hz = sim.number("rate_hz", 100.0)
    plant_kind = sim.choice("plant", TREE_PLANTS, "ideal")
    bandwidth = sim.number("bandwidth", 30.0)
    if sim.has("bandwidth") and plant_kind == "ideal":
        raise sim.error("has no effect without plant: servo or mujoco", "bandwidth")
    if sim.has("physics") and plant_kind != "mujoco":
        raise sim.error("has no effect without plant: mujoco", "physics")
    plant: Plant = (
        IdealPlant()
        if plant_kind == "ideal"
        else sim.build("bandwidth", lambda: FirstOrderServoPlant(bandwidth))
    )
    if plant_kind == "mujoco":
        # The model is the robot's: its ranges are the limits the verdict judges.
        standing = _standing(top, judged, constraints) if judged.floating_base else None
        plant = _mujoco_plant(sim.section("physics"), judged, bandwidth, standing)
    delay = sim.raw("delay_steps", 0)
    if delay:
        plant = sim.build("delay_steps", lambda: DelayedPlant(plant, delay))
    label = sim.text("label", "run")
    time = None if sim.raw("time") is None else sim.number("time")
    engine = sim.choice("engine", ENGINES, "auto")
    sim.finish()
    top.finish()
    if rate_hz <= 0:
        raise sim.error(f"expected a positive rate [Hz], got {rate_hz}", "rate_hz")
    if time is not None and not time > 0:
        raise sim.error(f"expected a positive simulated time [s], got {time}", "time")
    # What depends on the start (dependent contacts, a centre of mass outside its polygon)
    # is refused here too, naming the file, before anything runs.
    top.build("simulation.q0", lambda: stack.check_start(Configuration(tree, q0)))
    if time is None and not any(
        isinstance(task, FrameTask) and task.trajectory is not None for task in stack.tasks
    ):
        raise sim.error("expected a simulated time [s]: no task follows a trajectory", "time")
    setup = TreeSimulationSetup(
        stack,
        solver,
        plant,
        q0,
        rate_hz,
        label,
        time,
        judged,
        inside,
        False,
        engine,
        collision,
        scene,
    )
    if margin is not None:
        return setup
    if plant_kind != "mujoco" or delay:
        raise top.section("robot").error(
            f"{AUTO_MARGIN} calibrates the margin on the physics twin: expected "
            "simulation.plant mujoco (--plant mujoco) without delay_steps, or a margin [rad]",
            "limit_margin",
        )
    return _calibrated_tree(top.data, source, setup)


def _calibrated_tree(
    data: dict[str, object], source: str, setup: TreeSimulationSetup
) -> TreeSimulationSetup:
    """``setup`` planned inside the margin its twin calibrates on it (``limit_margin: auto``).

    The tree's :func:`_calibrated`: the run once on its own twin without a margin measures
    how far the servos pass their references near a limit
    (:attr:`~pyclik.sim.twin.TreePhysics.suggested_limit_margin`); the setup is then built
    again with that margin.
    """
    from pyclik.sim.mujoco_plant import MujocoPlant
    from pyclik.sim.twin import simulate_stack_physics

    plant = setup.plant
    if not isinstance(plant, MujocoPlant):
        raise TypeError(f"_calibrated_tree: expected the physics twin, got {plant!r}")
    run = simulate_stack_physics(
        setup.stack,
        plant,
        setup.q0,
        solver=setup.solver,
        rate_hz=setup.rate_hz,
        duration=setup.time,
        label=setup.label,
        judge_by=setup.judged,
    )
    robot = {**(Section(data.get("robot"), source, "robot").data)}
    robot["limit_margin"] = run.physics.suggested_limit_margin
    planned = build_tree_simulation({**data, "robot": robot}, source)
    return replace(planned, calibrated=True)


def load_tree_simulation(path: Path) -> TreeSimulationSetup:
    """Read a tree's simulation file; see :func:`build_tree_simulation` for the format."""
    return build_tree_simulation(read_yaml(path), str(path))


RobotShapes = Callable[[KinematicTree], dict[str, tuple[Shape, ...]]]
"""The robot's own collision shapes on a tree of it: its URDF's, or the humanoid's."""


def _tree(spec: Section) -> tuple[KinematicTree, bool, float | None, RobotShapes]:
    """The ``robot`` section: its tree, whether it is builtin, its ``limit_margin``, its shapes.

    The tree has the section's frames and limits; the margin [rad] is None for
    :data:`AUTO_MARGIN`. The shapes are read only when asked for (a ``collision`` section):
    a URDF's meshes are fitted then.
    """
    builtin = not spec.has("urdf")
    if not builtin:
        path = _model_path(spec, "urdf")
        root = spec.text("root") if spec.has("root") else None
        floating = spec.raw("floating_base", False)
        if not isinstance(floating, bool):
            raise spec.error(f"expected true or false, got {brief(floating)}", "floating_base")
        tree = spec.build(
            "urdf", lambda: KinematicTree.from_urdf(path, root=root, floating_base=floating)
        )
        own_shapes: RobotShapes = partial(urdf_shapes, urdf=path)
    else:
        spec.choice("builtin", TREE_BUILTINS, "humanoid_tree")
        dims = spec.section("dimensions")
        defaults = HumanoidDimensions()
        lengths = {
            key: dims.number(key, getattr(defaults, key)) for key in ("l1", "l2", "l3", "l4")
        }
        dims.finish()
        tree = spec.build("dimensions", lambda: humanoid_tree(HumanoidDimensions(**lengths)))
        own_shapes = partial(_humanoid_shapes, HumanoidDimensions(**lengths))
    frames = spec.section("frames")
    for name in frames.data:
        frame = frames.section(str(name))
        parent = frame.text("parent")
        placement = _placement(frame)
        frame.finish()
        tree = frames.build(str(name), partial(tree.with_frame, str(name), parent, placement))
    frames.finish()
    limits = spec.section("limits")
    lower, upper = tree.lower.copy(), tree.upper.copy()
    for joint_name in limits.data:
        j = limits.build(str(joint_name), partial(tree.joint_index, str(joint_name)))
        lower[j], upper[j] = limits.vector(str(joint_name), 2)
    limits.finish()
    velocity_limits = _velocity_limits(spec, tree.joint_count)
    margin = _limit_margin(spec, tree.joint_names, lower, upper)
    spec.finish()
    limited = spec.build(
        "limits",
        lambda: tree.with_limits(lower=lower, upper=upper, velocity_limits=velocity_limits),
    )
    return limited, builtin, margin, own_shapes


def _humanoid_shapes(
    dimensions: HumanoidDimensions, tree: KinematicTree
) -> dict[str, tuple[Shape, ...]]:
    """The humanoid's shapes, which depend on its dimensions only (not on ``tree``)."""
    return humanoid_shapes(dimensions)


COLLISION_SHAPES = ("capsule", "sphere", "box")
"""The ``type`` of a shape in a simulation file's ``collision.links``."""


def _collision(
    spec: Section, tree: KinematicTree, own_shapes: RobotShapes, scene: Scene | None
) -> tuple[CollisionModel, CollisionLimit | None]:
    """The ``collision`` section: the links' shapes, the pairs to check, and the limit.

    The robot's own shapes (its URDF's ``<collision>``, the humanoid's capsules and box),
    each link's replaced by those ``links`` gives it; then ``pairs`` (or the automatic
    ones, ``adjacent`` deep) minus the ``exclude`` filters (docs/formats/collision.md).
    With a ``limit`` subsection, the :class:`~pyclik.limits.collision.CollisionLimit`
    that keeps those pairs apart, and off the file's ``scene`` obstacles
    (:func:`_collision_limit`); else None.
    """
    links = spec.section("links")
    shapes = dict(own_shapes(tree))
    for link in links.data:
        name = str(link)
        links.build(name, partial(tree.frame_index, name))
        entries = links.raw(name)
        if not isinstance(entries, list):
            raise links.error(f"expected a list of shapes, got {brief(entries)}", name)
        shapes[name] = tuple(
            _collision_shape(Section(entry, spec.source, f"{links.path}.{name}[{i}]"))
            for i, entry in enumerate(entries)
        )
    links.finish()
    pairs = _name_lists(spec, "pairs")
    if pairs is not None and spec.has("adjacent"):
        raise spec.error("has no effect with pairs (the pairs are given)", "adjacent")
    adjacent = spec.raw("adjacent", 1)
    exclude = _name_lists(spec, "exclude") or []
    damper = None if spec.raw("limit") is None else spec.section("limit")
    spec.finish()
    key = "pairs" if pairs is not None else "exclude" if exclude else "adjacent"
    model = spec.build(
        key, lambda: CollisionModel(tree, shapes, pairs, adjacent=adjacent, exclude=exclude)
    )
    return model, None if damper is None else _collision_limit(damper, model, scene)


def _collision_limit(spec: Section, model: CollisionModel, scene: Scene | None) -> CollisionLimit:
    """``collision.limit``: ``{margin, influence, gain, obstacle_links}`` of the damper.

    ``margin`` [m] the safety distance (default 0.01), ``influence`` [m] beyond which a
    pair's row is inactive (default 0.05), ``gain`` [1/s] the damper's ξ (null, the
    default: one period's rows); with a ``scene``, ``obstacle_links`` the links that keep
    off its obstacles (null, the default: every link with shapes).
    """
    margin = spec.number("margin", 0.01)
    influence = spec.number("influence", 0.05)
    gain = None if spec.raw("gain") is None else spec.number("gain")
    avoiding = spec.raw("obstacle_links")
    if avoiding is not None and (
        not isinstance(avoiding, list) or not all(isinstance(link, str) for link in avoiding)
    ):
        raise spec.error(f"expected a list of link names, got {brief(avoiding)}", "obstacle_links")
    spec.finish()
    if not margin >= 0.0:
        raise spec.error(f"expected a safety distance >= 0 [m], got {margin:g}", "margin")
    if not influence > margin:
        raise spec.error(
            f"expected a distance beyond the margin ({margin:g} m) [m], got {influence:g}",
            "influence",
        )
    if gain is not None and not gain > 0.0:
        raise spec.error(f"expected a positive rate [1/s] or null, got {gain:g}", "gain")
    if avoiding is not None and scene is None:
        raise spec.error(
            "names links to keep off obstacles, but the file has no scene", "obstacle_links"
        )
    return spec.build(
        "obstacle_links" if avoiding is not None else None,
        lambda: CollisionLimit(
            model,
            margin=margin,
            influence=influence,
            gain=gain,
            scene=scene,
            obstacle_links=avoiding,
        ),
    )


def _name_lists(spec: Section, key: str) -> list[str | list[str]] | None:
    """``key``'s list of link names or patterns, each one name or a pair; None if absent."""
    value = spec.raw(key)
    if value is None:
        return None
    if not isinstance(value, list) or not all(
        isinstance(entry, str)
        or (isinstance(entry, list) and all(isinstance(name, str) for name in entry))
        for entry in value
    ):
        raise spec.error(f"expected a list of names or [name, name] pairs, got {brief(value)}", key)
    return value


def _collision_shape(spec: Section) -> Shape:
    """One shape of ``collision.links``: ``{type: capsule | sphere | box, …}`` [m]."""
    kind = spec.choice("type", COLLISION_SHAPES, "capsule")
    shape: Shape
    if kind == "capsule":
        start, end = spec.vector("start", 3), spec.vector("end", 3)
        radius = spec.number("radius")
        shape = spec.build("radius", lambda: Capsule(start, end, radius))
    elif kind == "sphere":
        center, radius = spec.vector("center", 3, [0.0, 0.0, 0.0]), spec.number("radius")
        shape = spec.build("radius", lambda: Sphere(center, radius))
    else:
        pose = _placement(spec)
        half = spec.vector("half_extents", 3)
        shape = spec.build("half_extents", lambda: Box(pose[:3, 3], pose[:3, :3], half))
    spec.finish()
    return shape


def _scene(top: Section) -> Scene | None:
    """``scene``: a scene file's name (relative to this file) or a scene's mapping; or None."""
    if not top.has("scene"):
        return None
    if isinstance(top.raw("scene"), str):
        return load_scene(_relative_to(top, top.text("scene")))
    return build_scene(top.section("scene"))


def load_scene(path: Path) -> Scene:
    """Read a scene file, the obstacles of a world (docs/formats/scene.md).

    Format::

        obstacles:
          - name: table                                  # unique
            shape: {type: box, half_extents: [0.4, 0.6, 0.02]}   # in the obstacle's frame,
                                                         # as collision.links' shapes [m]
            pose: {position: [0.5, 0, 0.7], rpy: [0, 0, 0]}      # or rotation: 3×3
          - name: ball
            shape: {type: sphere, radius: 0.05}
            path:                                        # waypoints, times increasing [s]
              - {time: 0, position: [0.4, -0.3, 1.0]}
              - {time: 4, position: [0.4, 0.3, 1.0], rpy: [0, 0, pi/2]}

    Raises:
        ConfigError: The file is missing, over the size guard, malformed, or a key is
            unknown, missing or wrong; naming the file, the line and the key.
    """
    return build_scene(LineSection(read_yaml(Path(path), LineLoader), str(path), ""))


def build_scene(spec: Section) -> Scene:
    """The :class:`~pyclik.trajectory.obstacles.Scene` of a scene's mapping (:func:`load_scene`).

    Raises:
        ConfigError: Naming the file, the key (and the line, for a :class:`LineSection`).
    """
    entries = spec.raw("obstacles")
    if not isinstance(entries, list) or not entries:
        raise spec.error(
            f"expected a non-empty list of obstacles, got {brief(entries)}", "obstacles"
        )
    obstacles: list[Obstacle] = []
    for index, entry in enumerate(entries):
        part = _entry(spec, "obstacles", index, entry)
        obstacle = _obstacle(part)
        if any(obstacle.name == other.name for other in obstacles):
            raise part.error(f"obstacle {obstacle.name!r} is named twice", "name")
        obstacles.append(obstacle)
    spec.finish()
    return spec.build("obstacles", lambda: Scene(obstacles))


def _entry(spec: Section, key: str, index: int, entry: object) -> Section:
    """Item ``index`` of ``spec``'s list ``key``, a mapping, as a section of ``spec``'s kind."""
    if not isinstance(entry, dict):
        raise spec.error(
            f"expected a mapping, got {type(entry).__name__} {brief(entry)}", f"{key}[{index}]"
        )
    path = ".".join(part for part in (spec.path, f"{key}[{index}]") if part)
    return type(spec)(entry, spec.source, path)


def _obstacle(spec: Section) -> Obstacle:
    """One obstacle of ``obstacles``: ``name``, ``shape``, and ``pose`` or ``path``."""
    name = spec.text("name")
    if not name:
        raise spec.error("expected a non-empty name", "name")
    if not isinstance(spec.raw("shape"), dict):
        raise spec.error(f"expected a shape's mapping, got {brief(spec.raw('shape'))}", "shape")
    shape = _collision_shape(spec.section("shape"))
    if spec.has("pose") == spec.has("path"):
        raise spec.error(
            "expected either pose (static) or path (moving), got "
            + ("both" if spec.has("pose") else "neither")
        )
    if spec.has("pose"):
        pose = _obstacle_pose(spec.section("pose"))
        path = spec.build("pose", partial(PosePath.fixed, pose))
    else:
        waypoints = spec.raw("path")
        if not isinstance(waypoints, list) or not waypoints:
            raise spec.error(
                f"expected a non-empty list of waypoints, got {brief(waypoints)}", "path"
            )
        times: list[float] = []
        poses: list[FloatArray] = []
        for index, entry in enumerate(waypoints):
            part = _entry(spec, "path", index, entry)
            time = part.number("time")
            if time < 0.0:
                raise part.error(f"expected a time >= 0 [s], got {time:g}", "time")
            if index and not time > times[-1]:
                raise part.error(
                    f"expected a time after the waypoint before ({times[-1]:g} s), got {time:g} s",
                    "time",
                )
            times.append(time)
            poses.append(_obstacle_pose(part))
        matrices = np.array(poses)
        path = spec.build(
            "path", lambda: PosePath(np.array(times), matrices[:, :3, 3], matrices[:, :3, :3])
        )
    spec.finish()
    return spec.build(None, lambda: Obstacle(name, shape, path))


def _obstacle_pose(spec: Section) -> FloatArray:
    """``position`` [m] and ``rotation`` (3×3) or ``rpy`` [rad] (default none) of ``spec``."""
    pose = np.eye(4)
    pose[:3, 3] = spec.vector("position", 3)
    rotation = read_rotation(spec)
    if rotation is not None:
        pose[:3, :3] = rotation
    spec.finish()
    return pose


def _tree_q0(
    spec: Section, tree: KinematicTree, judged: KinematicTree, builtin: bool
) -> FloatArray:
    """``simulation.q0``, default 0 for a builtin tree, else the middle of the limits.

    A default joint inside the robot's limits (``judged``'s) starts inside the planned
    ones (``tree``'s, a margin inside), as the stack plans: the builtin tree's θ1 = 0 sits
    on its lower limit.
    """
    q0 = tree.neutral()
    offset = tree.n_q - tree.joint_count
    if not builtin:
        limited = np.isfinite(tree.lower) & np.isfinite(tree.upper)
        q0[offset:][limited] = (tree.lower[limited] + tree.upper[limited]) / 2.0
    joints = q0[offset:]
    inside = (judged.lower <= joints) & (joints <= judged.upper)
    q0[offset:] = np.where(inside, np.clip(joints, tree.lower, tree.upper), joints)
    if spec.raw("q0") is None:
        return q0
    if isinstance(spec.raw("q0"), dict):
        return _standing_q0(spec.section("q0"), tree)
    given = spec.vector("q0", tree.n_q)
    return spec.build("q0", lambda: tree.check_configuration(given, "q0"))


def _standing_q0(spec: Section, tree: KinematicTree) -> FloatArray:
    """``simulation.q0: {reference, srdf, on_ground, height, level}``: a standing start.

    The joints at the SRDF's ``group_state`` ``reference`` (:mod:`pyclik.robot.stance`),
    with ``level`` the legs moved so that each frame of ``on_ground`` lies flat, the
    floating base moved up or down so that the lowest of them is at ``height`` [m].
    """
    name = spec.text("reference")
    srdf = _model_path(spec, "srdf")
    q0 = spec.build("srdf", lambda: reference_configuration(tree, srdf, name))
    soles = spec.raw("on_ground", [])
    if not isinstance(soles, list) or not all(isinstance(sole, str) for sole in soles):
        raise spec.error(f"expected a list of frame names, got {brief(soles)}", "on_ground")
    height = spec.number("height", 0.0)
    level = spec.raw("level", False)
    if not isinstance(level, bool):
        raise spec.error(f"expected true or false, got {brief(level)}", "level")
    spec.finish()
    if soles:
        if not tree.floating_base:
            raise spec.error(
                "expected robot.floating_base: true to put it on the ground", "on_ground"
            )
        q0 = spec.build("on_ground", lambda: place_on_ground(tree, q0, soles, height, level=level))
    return q0


def _task(spec: Section, tree: KinematicTree, q0: FloatArray, start_current: bool) -> Task:
    """One task of ``tasks``, checked against ``tree``; the section finished.

    With ``start_current`` a frame task's trajectory starts at the frame's pose at ``q0``.
    """
    kind = spec.choice("type", TASK_TYPES, "frame")
    weight = spec.number("weight", 1.0)
    name = spec.text("name") if spec.has("name") else None
    task: Task
    if kind in ("frame", "relative_frame"):
        rows = spec.choice("rows", tuple(ROW_NAMES), "pose")
        gains = _task_gains(spec, ROW_COUNT[ROW_NAMES[rows]])
        if kind == "frame":
            frame = spec.text("frame")
            task = _frame_task(spec, tree, q0, frame, rows, gains, weight, name, start_current)
        else:
            frame_a, frame_b = spec.text("frame_a"), spec.text("frame_b")
            task = spec.build(
                None,
                lambda: RelativeFrameTask(
                    frame_a, frame_b, rows=rows, gain=gains, weight=weight, name=name
                ),
            )
            spec.build("frame_b", lambda: task.check(tree))
            current = tree.relative_pose(q0, frame_a, frame_b)
            target = _pose_target(spec, current)
            spec.build("target", partial(task.set_target, target))
    elif kind == "com":
        gains = _task_gains(spec, 3)
        task = spec.build(
            None, lambda: ComTask(gain=gains, weight=weight, name=name or "centre of mass")
        )
        spec.build("type", lambda: task.check(tree))
        point = spec.raw("target", "current")
        target = tree.center_of_mass(q0) if point == "current" else spec.vector("target", 3)
        spec.build("target", partial(task.set_target, target))
    else:
        joints = list(tree.joint_names)
        if kind == "joint":
            names = spec.raw("joints")
            if not isinstance(names, list) or not all(isinstance(j, str) for j in names):
                raise spec.error(f"expected a list of joint names, got {brief(names)}", "joints")
            joints = names
        gains = _task_gains(spec, len(joints))
        task = spec.build(
            None,
            lambda: (
                JointTask(joints, gain=gains, weight=weight, name=name)
                if kind == "joint"
                else PostureTask(tree, gain=gains, weight=weight, name=name or "posture")
            ),
        )
        spec.build("joints", lambda: task.check(tree))
        offset = tree.n_q - tree.joint_count
        at_q0 = [q0[offset + tree.joint_index(joint)] for joint in joints]
        value = spec.raw("target", "current")
        positions = at_q0 if value == "current" else spec.vector("target", len(joints))
        spec.build("target", partial(task.set_target, positions))
    spec.finish()
    return task


def _frame_task(
    spec: Section,
    tree: KinematicTree,
    q0: FloatArray,
    frame: str,
    rows: str,
    gains: FloatArray | float,
    weight: float,
    name: str | None,
    start_current: bool,
) -> FrameTask:
    """A frame task of ``tasks``: a trajectory, or a fixed target (default its pose at q0).

    With ``start_current`` the trajectory is moved to start at the frame's pose at ``q0``
    (:func:`~pyclik.trajectory.pose.start_at`).
    """
    probe = spec.build(None, lambda: FrameTask(frame, rows=rows, gain=gains, weight=weight))
    key = "trajectory" if spec.has("trajectory") else "frame"
    if spec.has("trajectory") and spec.has("target"):
        raise spec.error("expected a trajectory or a target, got both", "target")
    spec.build(key, lambda: probe.check(tree))
    pose = tree.frame_pose(q0, frame)
    target: object
    if spec.has("trajectory"):
        defaults = TaskDefaults.at_pose(pose[:3, 3], pose[:3, :3])
        target = _trajectory(spec.section("trajectory"), defaults)
        if start_current:
            target = start_at(target, pose[:3, 3], pose[:3, :3])
    else:
        target = _pose_target(spec, pose)
    return spec.build(
        None,
        lambda: FrameTask(frame, target, rows=rows, gain=gains, weight=weight, name=name),
    )


def _pose_target(spec: Section, current: FloatArray) -> FloatArray:
    """``target``: ``current`` (default) or ``{position: [m], rotation: 3×3 | rpy: [rad]}``."""
    value = spec.raw("target", "current")
    if value == "current":
        return current
    part = spec.section("target")
    pose = np.eye(4)
    pose[:3, 3] = part.vector("position", 3, current[:3, 3].tolist())
    if part.has("rotation") and part.has("rpy"):
        raise part.error("expected either rotation or rpy, got both")
    if part.has("rpy"):
        pose[:3, :3] = rpy_matrix(*part.vector("rpy", 3))
    else:
        matrix = part.matrix("rotation", current[:3, :3].tolist())
        pose[:3, :3] = part.build("rotation", lambda: as_rotation("rotation", matrix))
    part.finish()
    return pose


def _task_gains(spec: Section, rows: int) -> FloatArray | float:
    """``gains``: one number, one per row, or kp1 / kp2 for a 6-row pose task [1/s]."""
    value = spec.raw("gains", 1.0)
    if value in ("kp1", "kp2"):
        if rows != 6:
            raise spec.error(f"expected {value} on a task of 6 rows (pose), not {rows}", "gains")
        return GAINS_KP1 if value == "kp1" else GAINS_KP2
    if isinstance(value, list):
        return spec.vector("gains", rows)
    return spec.to_number(value, "gains")


def _constraints(top: Section, tree: KinematicTree, q0: FloatArray) -> list[Task]:
    """``constraints``: the contacts held as hard equalities above every level.

    Each ``{type: contact, frame, contact: flat | point, gain, target, name}``; its target
    ``current`` (default: where the frame is at ``q0``) or ``{position, rotation | rpy}``.
    """
    entries = top.raw("constraints", [])
    if not isinstance(entries, list):
        raise top.error(f"expected a list of contacts, got {brief(entries)}", "constraints")
    return [
        _contact(Section(entry, top.source, f"constraints[{index}]"), tree, q0)
        for index, entry in enumerate(entries)
    ]


def _contact(spec: Section, tree: KinematicTree, q0: FloatArray) -> ContactTask:
    """One contact of ``constraints``, checked against ``tree``; the section finished."""
    spec.choice("type", ("contact",), "contact")
    frame = spec.text("frame")
    kind = spec.choice("contact", CONTACT_KINDS, FLAT)
    value = spec.raw("gain", DEFAULT_CONTACT_GAIN)
    rows = 6 if kind == FLAT else 3
    gain = spec.vector("gain", rows) if isinstance(value, list) else spec.to_number(value, "gain")
    name = spec.text("name") if spec.has("name") else None
    probe = spec.build(None, lambda: ContactTask(frame, None, contact=kind, name=name))
    spec.build("frame", lambda: probe.check(tree))
    target = _pose_target(spec, tree.frame_pose(q0, frame))
    contact = spec.build(
        "gain", lambda: ContactTask(frame, target, contact=kind, gain=gain, name=name)
    )
    spec.finish()
    return contact


def _support_polygon(spec: Section, tree: KinematicTree, q0: FloatArray) -> SupportPolygon:
    """``limits.support_polygon``: ``{feet: {sole: [length, width]}, margin, gain}`` or points.

    The feet's polygon is taken where they are at ``q0``; ``gain`` [1/s] is the velocity
    damper's (null, the default: one period's rows); the section finished.
    """
    margin = spec.number("margin", 0.0)
    gain = None if spec.raw("gain") is None else spec.number("gain")
    if gain is not None and not gain > 0.0:
        raise spec.error(f"expected a positive rate [1/s] or null, got {gain:g}", "gain")
    if spec.has("feet") == spec.has("points"):
        raise spec.error("expected feet (sole: [length, width] [m]) or points, one of them")
    polygon: SupportPolygon
    if spec.has("feet"):
        feet = spec.section("feet")
        sizes = {str(sole): feet.vector(str(sole), 2) for sole in feet.data}
        feet.finish()
        start = Configuration(tree, q0)
        sized = {sole: (float(size[0]), float(size[1])) for sole, size in sizes.items()}
        polygon = spec.build(
            "feet", lambda: SupportPolygon.of_feet(start, sized, margin=margin, gain=gain)
        )
    else:
        points = spec.raw("points")
        polygon = spec.build("points", lambda: SupportPolygon(points, margin=margin, gain=gain))
    spec.build(None, lambda: polygon.check(tree))
    spec.finish()
    return polygon


def _tree_limits(spec: Section, tree: KinematicTree, q0: FloatArray) -> list[Limit]:
    """``limits``: the joint box (default on), linear rows and a support polygon; finished."""
    limits: list[Limit] = []
    if spec.raw("box", {}) != "none":
        box = spec.section("box")
        accelerations = _acceleration_limit(box, tree.joint_count)
        box.finish()
        joint_box = JointBox(acceleration_limit=accelerations)
        box.build("acceleration_limit", lambda: joint_box.check(tree))
        limits.append(joint_box)
    rows = spec.raw("linear", [])
    if not isinstance(rows, list):
        raise spec.error(f"expected a list of rows G v <= h, got {brief(rows)}", "linear")
    for index, entry in enumerate(rows):
        path = ".".join(part for part in (spec.path, "linear") if part)
        item = Section(entry, spec.source, f"{path}[{index}]")
        matrix = item.raw("G")
        bound = item.raw("h")
        name = item.text("name", f"linear limit {index}")
        item.finish()
        limit = item.build("G", partial(LinearLimit, matrix, bound, name=name))
        item.build("G", partial(limit.check, tree))
        limits.append(limit)
    if spec.has("support_polygon"):
        limits.append(_support_polygon(spec.section("support_polygon"), tree, q0))
    spec.finish()
    return limits
