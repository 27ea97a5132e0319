"""A physics twin: the arm simulated by MuJoCo, each joint behind a cascaded position servo.

Section VI of the paper sends CLIK's joint references to the hardware's cascaded joint
controllers [18]. :class:`MujocoPlant` stands in for them with rigid-body dynamics: the
chain becomes an MJCF model (:func:`chain_mjcf`, or a user's own MJCF with real inertias),
as does a kinematic tree (:mod:`pyclik.sim.mujoco_tree`), and every joint is driven, at
each physics step, by

* a position loop ``v_ref = K_p (q_ref − q)``, clipped to the chain's speed limit,
* around a PI velocity loop ``τ = K_v (v_ref − q̇) + K_i ∫(v_ref − q̇) dt``,
* plus, optionally, the bias forces ``c(q, q̇) + g(q)`` (MuJoCo's ``qfrc_bias``: gravity,
  Coriolis and centrifugal) as feed-forward,
* the sum clipped to the joint's torque limit (and the integral kept inside it: no wind-up).

With ``feedforward="velocity"`` the drive does what a cyclic-synchronous-position drive
does with its command stream: it interpolates each new reference linearly over the command
period, from where the last ramp stood (so the ramp never leaves the references' convex
hull: a reference inside the limits keeps the ramp inside), and feeds the ramp's velocity
forward, ``v_ref = K_p (q_ramp − q) + q̇_ramp``. ``feedforward="inertia"`` adds the
inertial term of the inverse dynamics, ``M(q) q̈_ramp`` with the full joint-space inertia
(MuJoCo's ``mj_mulM``), which cancels the coupling through which the other joints'
accelerations push a joint; with the bias forces that is ``τ_ff = M(q) q̈ + c(q, q̇) + g(q)``,
what ``mj_inverse`` computes at the measured state (Siciliano et al., *Robotics*, eq. 8.57's
feed-forward). ``q̈_ramp`` is the ramp's change of velocity over one physics step, so
the feed-forward gives the momentum change the ramp asks for in that step.

The joints also have rotor inertia (``armature``), viscous damping and Coulomb friction
(``frictionloss``). ``K_v`` is set per joint from the diagonal of the joint-space inertia
at the reset configuration (``K_v = ω_v M_jj``), so the velocity loop's bandwidth is ω_v
whatever the link masses, as a drive's auto-tuning does; ``K_p`` is the position loop's
bandwidth, the counterpart of :class:`~pyclik.sim.plants.FirstOrderServoPlant`'s ω_b.

The paper prints no masses or inertias. :func:`default_link_inertias` makes plausible ones
from the link lengths (how, in its docstring); every result that depends on them says so.

A URDF with real inertias (``urdf=``) is compiled by MuJoCo directly (:func:`urdf_spec`):
its ``<inertial>`` tags, joint damping and friction and effort limits are the robot's; its
meshes are dropped (dynamics need none), the joints outside the chain are welded, and its
joint ranges are not enforced by the physics (a real arm's hard stops lie beyond its
software limits), so that the twin measures how far the servos pass them.

``mujoco`` is an optional dependency (``pip install 'pyclik[physics]'``), imported when a
plant is built.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from pyclik._jit import jit
from pyclik._validation import as_array, as_choice, as_non_negative, as_positive, as_vector
from pyclik.errors import ConfigError, InvalidInputError, NumericalError, PyclikError
from pyclik.files import read_text
from pyclik.robot.chain import PRISMATIC, REVOLUTE, SerialChain
from pyclik.robot.tree import CONTINUOUS, KinematicTree
from pyclik.typing import FloatArray

DEFAULT_PHYSICS_RATE_HZ = 1000.0
"""Physics steps per second [Hz]; the servo loops run at this rate too."""

STEP_TOLERANCE = 1e-6
"""Time short of a whole physics step by at most this fraction of a step counts as the step.

A caller's durations are differences of clock stamps: at a day of a monotonic clock
(8.6e4 s) each is off by up to 1e-11 s, 1e-8 of a 1 ms step, and a period that came out
short by that would leave the physics one step behind the wall clock for good."""

GRAVITY = (0.0, 0.0, -9.81)
"""Gravity in the chain's base frame [m/s²]: the humanoid's base z axis points up."""

FEEDFORWARDS = ("none", "velocity", "inertia")
"""Values of :attr:`CascadedServo.feedforward`, each adding to the one before it."""

DEFAULT_TORQUE_LIMIT = 40.0
"""Torque limit of every joint's drive [N·m]; see :class:`CascadedServo`."""

URDF_ARMATURE = 0.1
"""Rotor inertia given to each joint of a URDF robot [kg·m²], which a URDF does not carry.

MuJoCo Menagerie's Panda (``franka_emika_panda/panda.xml``) gives its joints 0.1; without
any, the decentralised velocity loops of a light wrist behind a heavy shoulder are far
faster than ω_v through the joints' coupling and chatter at the torque limits.
"""

TOOL_SITE = "tool"
"""Name of the tool site in a generated model."""

JOINT_TYPES = {REVOLUTE: "hinge", CONTINUOUS: "hinge", PRISMATIC: "slide"}
"""MJCF joint type of each joint kind a chain or a tree may have."""


def import_mujoco() -> ModuleType:
    """Import MuJoCo, or say how to install it.

    Raises:
        PyclikError: The ``mujoco`` package is not installed.
    """
    try:
        import mujoco
    except ImportError as exc:
        raise PyclikError(
            f"the MuJoCo plant needs the mujoco package, which is not installed ({exc}); "
            "install it with: pip install 'pyclik[physics]'"
        ) from exc
    module: ModuleType = mujoco
    return module


@dataclass(frozen=True, eq=False)
class LinkInertia:
    """Mass properties of one link, in the frame of the joint that moves it.

    Attributes:
        mass: [kg], > 0.
        center: Centre of mass [m], (3,).
        inertia: Inertia tensor about the centre of mass [kg·m²], (3, 3), symmetric
            positive definite.
    """

    mass: float
    center: FloatArray
    inertia: FloatArray

    def __post_init__(self) -> None:
        as_positive("LinkInertia.mass [kg]", self.mass)
        as_vector("LinkInertia.center [m]", self.center, 3)
        tensor = as_array("LinkInertia.inertia [kg·m²]", self.inertia, (3, 3))
        if np.max(np.abs(tensor - tensor.T)) > 1e-12 or np.min(np.linalg.eigvalsh(tensor)) <= 0:
            raise InvalidInputError(
                f"LinkInertia.inertia: expected a symmetric positive definite tensor "
                f"[kg·m²], got {tensor.tolist()}"
            )


@dataclass(frozen=True)
class JointDynamics:
    """Drive-train properties of every joint of a generated model.

    Defaults, for a geared joint of a humanoid arm: a rotor of about 1e-6 kg·m² behind a
    100:1 gear reflects ``1e-6 · 100² = 0.01`` kg·m²; damping and friction are small next
    to the servo's gains and to the gravity torques (≈ 10 N·m at the shoulder).

    Attributes:
        armature: Reflected rotor inertia [kg·m²].
        damping: Viscous friction [N·m·s/rad].
        friction: Coulomb friction (MuJoCo's ``frictionloss``) [N·m].
    """

    armature: float = 0.01
    damping: float = 0.2
    friction: float = 0.1

    def __post_init__(self) -> None:
        for name in ("armature", "damping", "friction"):
            as_non_negative(f"JointDynamics.{name}", getattr(self, name))


@dataclass(frozen=True)
class CascadedServo:
    """Gains and limits of the joint servos (the same for every joint).

    Attributes:
        bandwidth: Position-loop gain K_p, the position loop's bandwidth [rad/s].
        velocity_bandwidth: ω_v, the velocity loop's bandwidth [rad/s];
            ``K_v = ω_v M_jj(q0)`` [N·m·s/rad].
        integral_ratio: ``K_i = integral_ratio · ω_v · K_v`` [N·m/rad]: the PI zero sits a
            factor below ω_v.
        torque_limit: Largest |τ| a joint's drive gives [N·m]; one number or one per joint.
            The default is about 3× the largest static gravity torque of the default
            humanoid arm (4.3 kg at up to 0.3 m: ≈ 12 N·m).
        gravity_compensation: Add the bias forces ``c(q, q̇) + g(q)`` as feed-forward.
        feedforward: From the references (module docstring): ``"none"`` holds each
            reference for its period; ``"velocity"`` ramps to it over the period and feeds
            the ramp's velocity forward; ``"inertia"`` also feeds ``M(q) q̈_ramp`` forward.
    """

    bandwidth: float = 30.0
    velocity_bandwidth: float = 200.0
    integral_ratio: float = 0.25
    torque_limit: float | tuple[float, ...] = DEFAULT_TORQUE_LIMIT
    gravity_compensation: bool = True
    feedforward: str = "none"

    def __post_init__(self) -> None:
        as_positive("CascadedServo.bandwidth [rad/s]", self.bandwidth)
        as_positive("CascadedServo.velocity_bandwidth [rad/s]", self.velocity_bandwidth)
        as_non_negative("CascadedServo.integral_ratio", self.integral_ratio)
        as_choice("CascadedServo.feedforward", self.feedforward, FEEDFORWARDS)

    def torque_limits(self, n: int) -> FloatArray:
        """The torque limit of each of ``n`` joints [N·m], (n,).

        Raises:
            InvalidInputError: Not one number or n, or a limit that is not positive.
        """
        limits = np.broadcast_to(np.asarray(self.torque_limit, dtype=np.float64), (n,)).copy()
        if np.any(~(limits > 0)):
            raise InvalidInputError(
                f"CascadedServo.torque_limit: expected positive limits [N·m], got "
                f"{self.torque_limit!r}"
            )
        return limits


def default_link_inertias(
    chain: SerialChain,
    *,
    mass_per_metre: float = 4.0,
    actuator_mass: float = 0.25,
    radius: float = 0.04,
) -> tuple[LinkInertia, ...]:
    """Plausible mass properties for a chain whose real ones are unknown (the paper's).

    Each link is an actuator (a solid sphere of ``actuator_mass`` and ``radius`` at its
    joint's origin) plus a tube (a solid cylinder of ``radius``, ``mass_per_metre`` per
    metre) from that origin to the next joint's origin (the tool point for the last link).
    For the paper's humanoid arm (links 0.244, 0.236 and 0.150 m) this gives 4.3 kg for the
    arm: a little more than a human arm of these lengths (about 5 % of a 70 kg body, 3.5 kg,
    by Winter's anthropometric tables, *Biomechanics and Motor Control of Human Movement*,
    Table 4.1) and about half a Kinova Gen3's 8.2 kg for its 0.9 m reach.

    Args:
        chain: The chain.
        mass_per_metre: Linear density of the tubes [kg/m].
        actuator_mass: Mass of one actuator [kg].
        radius: Radius of the tubes and the actuators [m].
    """
    segments = [*chain.placements[1:, :3, 3], chain.tool[:3, 3]]
    return assumed_link_inertias(
        [[segment] for segment in segments],
        mass_per_metre=mass_per_metre,
        actuator_mass=actuator_mass,
        radius=radius,
    )


def assumed_link_inertias(
    segments: Sequence[Sequence[FloatArray]],
    *,
    mass_per_metre: float = 4.0,
    actuator_mass: float = 0.25,
    radius: float = 0.04,
) -> tuple[LinkInertia, ...]:
    """:func:`default_link_inertias`' actuator and tubes, for links given by their segments.

    Link ``i`` is an actuator at its joint's origin plus one tube along each vector of
    ``segments[i]`` (from that origin [m], in the joint's frame): a chain's link has one,
    to the next joint; a tree's link one to each child joint's origin.

    Args:
        segments: Per link, its tubes' vectors [m], each (3,).
        mass_per_metre: Linear density of the tubes [kg/m].
        actuator_mass: Mass of one actuator [kg].
        radius: Radius of the tubes and the actuators [m].
    """
    density = as_positive("mass_per_metre [kg/m]", mass_per_metre)
    motor = as_positive("actuator_mass [kg]", actuator_mass)
    r = as_positive("radius [m]", radius)
    links = []
    for tubes in segments:
        lengths = [float(np.linalg.norm(segment)) for segment in tubes]
        masses = [density * length for length in lengths]
        mass = motor + sum(masses)
        first_moment = sum(
            (tube * segment / 2.0 for tube, segment in zip(masses, tubes, strict=True)),
            np.zeros(3),
        )
        center = first_moment / mass
        # The sphere's and the cylinders' own tensors, moved to the common centre (Steiner).
        inertia = (0.4 * motor * r * r) * np.eye(3) + _steiner(motor, -center)
        for segment, length, tube in zip(tubes, lengths, masses, strict=True):
            if length > 0.0:
                along = segment / length
                axial, transverse = 0.5 * tube * r * r, tube * (3 * r * r + length * length) / 12
                own = transverse * np.eye(3) + (axial - transverse) * np.outer(along, along)
                inertia += own + _steiner(tube, segment / 2.0 - center)
        links.append(LinkInertia(mass, center, inertia))
    return tuple(links)


def _steiner(mass: float, offset: FloatArray) -> FloatArray:
    """Parallel-axis term of a point mass at ``offset`` [kg·m²], (3, 3)."""
    result: FloatArray = mass * (float(offset @ offset) * np.eye(3) - np.outer(offset, offset))
    return result


def chain_mjcf(
    chain: SerialChain,
    inertias: Sequence[LinkInertia] | None = None,
    joints: JointDynamics | None = None,
    *,
    physics_rate_hz: float = DEFAULT_PHYSICS_RATE_HZ,
    gravity: Sequence[float] = GRAVITY,
) -> str:
    """The MJCF model of ``chain``: one body per joint, nested, and a ``tool`` site.

    Body ``i`` sits at the chain's placement ``i`` in its parent (written as position and
    unit quaternion with 17 significant digits, so MuJoCo's FK is the chain's to rounding),
    its joint turns about the chain's axis through the body's origin, and the tool site is
    the chain's tool transform in the last body. Geoms are visual only (no contacts).

    Args:
        chain: The chain.
        inertias: One per joint, default :func:`default_link_inertias`.
        joints: Drive-train properties, default :class:`JointDynamics`.
        physics_rate_hz: Physics rate [Hz], the model's timestep is its inverse.
        gravity: Gravity in the base frame [m/s²], (3,).

    Raises:
        InvalidInputError: Wrong number of inertias, or a bad rate or gravity.
    """
    links = default_link_inertias(chain) if inertias is None else tuple(inertias)
    if len(links) != chain.dof:
        raise InvalidInputError(
            f"inertias of {chain.name}: expected {chain.dof} LinkInertia, got {len(links)}"
        )
    drive = joints or JointDynamics()
    timestep = 1.0 / as_positive("physics_rate_hz [Hz]", physics_rate_hz)
    g = as_vector("gravity [m/s²]", gravity, 3)

    def frame(transform: FloatArray) -> str:
        position, quaternion = mjcf_frame(transform)
        return f'pos="{position}" quat="{quaternion}"'

    lines = [
        f'<mujoco model="{chain.name}">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{timestep:.17g}" integrator="implicitfast" gravity="{numbers(g)}"/>',
        '  <default><geom contype="0" conaffinity="0" group="1" rgba="0.6 0.6 0.7 1"/></default>',
        "  <worldbody>",
    ]
    segments = [*chain.placements[1:, :3, 3], chain.tool[:3, 3]]
    for index, (name, link) in enumerate(zip(chain.joint_names, links, strict=True)):
        pad = "  " * (index + 2)
        lines += [
            f'{pad}<body name="{name}_link" {frame(chain.placements[index])}>',
            f'{pad}  <joint name="{name}" type="{JOINT_TYPES[chain.joint_kinds[index]]}" '
            f'axis="{numbers(chain.axes[index])}" armature="{drive.armature:.17g}" '
            f'damping="{drive.damping:.17g}" frictionloss="{drive.friction:.17g}"/>',
            f'{pad}  <inertial pos="{numbers(link.center)}" mass="{link.mass:.17g}" '
            f'fullinertia="{numbers(full_inertia(link))}"/>',
            f'{pad}  <geom type="sphere" size="0.04" mass="0"/>',
        ]
        if np.linalg.norm(segments[index]) > 0.0:
            lines.append(
                f'{pad}  <geom type="capsule" size="0.03" fromto="0 0 0 '
                f'{numbers(segments[index])}" mass="0"/>'
            )
    lines.append(f'{"  " * (chain.dof + 2)}<site name="{TOOL_SITE}" {frame(chain.tool)}/>')
    lines += [f"{'  ' * (index + 2)}</body>" for index in reversed(range(chain.dof))]
    lines += ["  </worldbody>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def numbers(values: Any) -> str:
    """Numbers as an MJCF attribute: space-separated, 17 significant digits (exact doubles)."""
    return " ".join(f"{float(v):.17g}" for v in np.ravel(values))


def mjcf_frame(transform: FloatArray) -> tuple[str, str]:
    """A rigid transform's ``pos`` and ``quat`` attributes (:func:`numbers`), (4, 4) [m]."""
    quaternion = np.empty(4)
    import_mujoco().mju_mat2Quat(quaternion, np.ascontiguousarray(transform[:3, :3]).ravel())
    return numbers(transform[:3, 3]), numbers(quaternion)


def full_inertia(link: LinkInertia) -> FloatArray:
    """A link's tensor as MJCF's ``fullinertia``: xx yy zz xy xz yz [kg·m²], (6,)."""
    t = link.inertia
    return np.array([t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]])


def urdf_spec(chain: SerialChain, urdf: str | Path) -> Any:
    """MuJoCo's model of a URDF robot for ``chain``, with its own inertias, as an ``MjSpec``.

    The links keep their ``<inertial>`` tags; ``<visual>`` and ``<collision>`` are dropped
    (no meshes to find), every joint outside the chain becomes fixed, fixed links stay
    bodies of their own (``fusestatic="false"``, so the frames are the URDF's), and the tool
    site sits at the chain's tool transform in the body of the chain's last joint.

    Args:
        chain: The chain, from the same URDF (:meth:`SerialChain.from_urdf`).
        urdf: A path to the URDF file, or URDF text.

    Raises:
        InvalidInputError: An unreadable file or not a URDF document.
        PyclikError: MuJoCo rejects the model.
    """
    import xml.etree.ElementTree as ElementTree

    mujoco = import_mujoco()
    text = _model_text(urdf, "URDF")
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise InvalidInputError(
            f"MujocoPlant: cannot read the URDF {brief_source(urdf)}: {exc}"
        ) from exc
    if root.tag != "robot":
        raise InvalidInputError(
            f"MujocoPlant: expected a URDF <robot> document, got <{root.tag}> in "
            f"{brief_source(urdf)}"
        )
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for joint in root.iter("joint"):
        if joint.get("name") not in chain.joint_names:
            joint.set("type", "fixed")
    for extension in root.findall("mujoco"):
        root.remove(extension)
    extension = ElementTree.SubElement(root, "mujoco")
    ElementTree.SubElement(extension, "compiler", fusestatic="false", discardvisual="true")
    try:
        spec = mujoco.MjSpec.from_string(ElementTree.tostring(root, encoding="unicode"))
        model = spec.compile()
    except ValueError as exc:
        raise PyclikError(f"MujocoPlant: MuJoCo rejected the URDF of {chain.name}: {exc}") from exc
    last = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, chain.joint_names[-1]))
    if last < 0:
        raise InvalidInputError(
            f"MujocoPlant: expected a joint named {chain.joint_names[-1]!r} in the URDF of "
            f"{chain.name}"
        )
    quaternion = np.empty(4)
    mujoco.mju_mat2Quat(quaternion, np.ascontiguousarray(chain.tool[:3, :3]).ravel())
    spec.body(model.body(model.jnt_bodyid[last]).name).add_site(
        name=TOOL_SITE, pos=chain.tool[:3, 3], quat=quaternion
    )
    return spec


def check_fixed_base(tree: KinematicTree) -> None:
    """Refuse a floating base, which the twin does not model.

    Raises:
        InvalidInputError: ``tree`` has a floating base.
    """
    if tree.floating_base:
        raise InvalidInputError(
            f"MujocoPlant: the tree {tree.name} has a floating base ({tree.root!r} moves "
            "freely); MujocoPlant holds trees on a fixed base only (floating_base: false); a "
            "standing robot's twin is pyclik.sim.mujoco_tree.FloatingTreePlant(tree, feet)"
        )


def _tree_mjcf(
    tree: KinematicTree,
    inertias: Sequence[LinkInertia] | None,
    joints: JointDynamics | None,
    physics_rate_hz: float,
) -> str:
    """:func:`pyclik.sim.mujoco_tree.tree_mjcf`, imported here: that module builds on this one."""
    from pyclik.sim.mujoco_tree import tree_mjcf

    return tree_mjcf(tree, inertias, joints, physics_rate_hz=physics_rate_hz)


def _model_text(model: str | Path, kind: str) -> str:
    """The document ``model``: given as text, or a file read through :func:`pyclik.files.read_text`.

    Args:
        model: A path, or the document itself.
        kind: What the document is ("URDF", "MJCF"), for the messages.

    Raises:
        InvalidInputError: The file is missing, not a regular file, too large or not text.
    """
    if not isinstance(model, Path):
        return model
    try:
        return read_text(model, kind)
    except ConfigError as exc:
        raise InvalidInputError(f"MujocoPlant: cannot read the {kind} file {exc}") from exc


def brief_source(source: str | Path) -> str:
    """A file's name, or ``"text"`` for a document given as a string."""
    return str(source) if isinstance(source, Path) else "text"


class MujocoPlant:
    """The arm, or a tree's joints, simulated by MuJoCo, each behind a :class:`CascadedServo`.

    Satisfies :class:`~pyclik.sim.plants.Plant`: :meth:`step` holds a reference for ``dt``
    and returns the measured joint positions. It also exposes what a robot's joint states
    carry (:attr:`velocities`, :attr:`efforts`) and what the twin reports (the extremes
    of the positions and the peak torques over every physics step since :meth:`reset`).

    Args:
        robot: A kinematic chain, or a :class:`~pyclik.robot.tree.KinematicTree` on a fixed
            base (generated by :func:`pyclik.sim.mujoco_tree.tree_mjcf`, a site per frame);
            its joint names name the model's joints, its speed limits clip the position
            loop's output, and the positions are its joints', in its order.
        mjcf: A model to load instead of generating one: a path to an MJCF file, or MJCF
            text. It must have the robot's joints (and a chain's ``tool_site``); its
            actuators are disabled (the servos apply the torques), its other joints are
            left passive.
        tool_site: Site whose pose is a chain's tool's, in a loaded model.
        urdf: A URDF to load instead (a path, or URDF text), with its real inertias
            (:func:`urdf_spec`); the tool pose is then in the frame of the chain's base
            link. Each drive's torque limit is the smaller of the servo's and the URDF's
            effort limit. ``joints`` then sets the chain's joints' drive train; by default
            they keep the URDF's damping and friction and get :data:`URDF_ARMATURE`.
        inertias: Link mass properties of a generated model, one per joint (default
            :func:`default_link_inertias`; for a tree
            :func:`~pyclik.sim.mujoco_tree.tree_link_inertias`); not with ``mjcf``.
        joints: Drive-train properties of a generated model (default
            :class:`JointDynamics`; for a tree with inertials of its own, armature
            :data:`URDF_ARMATURE`); not with ``mjcf``.
        servo: Servo gains and limits, default :class:`CascadedServo`.
        physics_rate_hz: Physics and servo rate [Hz], default 1000.

    Raises:
        InvalidInputError: Inconsistent arguments, a tree with a floating base, a model
            without the robot's joints or the tool site, or a velocity loop too fast for the
            physics rate.
        PyclikError: MuJoCo is not installed or rejects the model.
    """

    def __init__(
        self,
        robot: SerialChain | KinematicTree,
        *,
        mjcf: str | Path | None = None,
        tool_site: str = TOOL_SITE,
        inertias: Sequence[LinkInertia] | None = None,
        joints: JointDynamics | None = None,
        servo: CascadedServo | None = None,
        physics_rate_hz: float = DEFAULT_PHYSICS_RATE_HZ,
        urdf: str | Path | None = None,
    ) -> None:
        mujoco = import_mujoco()
        self._mujoco = mujoco
        self.robot = robot
        if isinstance(robot, KinematicTree):
            self._check_tree(robot)
            if urdf is not None:
                raise InvalidInputError(
                    f"MujocoPlant: the tree {robot.name} carries its URDF's inertials: give "
                    "the tree alone, or an mjcf"
                )
            if tool_site != TOOL_SITE:
                raise InvalidInputError(
                    f"MujocoPlant: tool_site names a chain's tool; the tree {robot.name}'s "
                    "frames are its model's sites"
                )
        self.servo = servo or CascadedServo()
        self.physics_rate_hz = as_positive("physics_rate_hz [Hz]", physics_rate_hz)
        # The servo is explicit in the step: ω_v h must stay well below 2 for stability.
        if self.servo.velocity_bandwidth / self.physics_rate_hz > 0.5:
            raise InvalidInputError(
                f"MujocoPlant: expected velocity_bandwidth <= physics_rate_hz / 2 "
                f"[rad/s], got {self.servo.velocity_bandwidth:g} at "
                f"{self.physics_rate_hz:g} Hz"
            )
        if mjcf is not None and (inertias is not None or joints is not None):
            raise InvalidInputError(
                "MujocoPlant: inertias and joints describe a generated model; a loaded mjcf "
                "has its own"
            )
        if urdf is not None and inertias is not None:
            raise InvalidInputError(
                "MujocoPlant: inertias describe a generated model; a loaded urdf has its own"
            )
        if mjcf is not None and urdf is not None:
            raise InvalidInputError("MujocoPlant: expected an mjcf or a urdf, got both")
        if isinstance(robot, SerialChain) and urdf is not None:
            self.mjcf = ""
            self.model = urdf_spec(robot, urdf).compile()
            self.model.opt.timestep = 1.0 / self.physics_rate_hz
            self.model.jnt_limited[:] = 0
        elif mjcf is None:
            self.mjcf = (
                self._generated_tree_model(robot, inertias, joints)
                if isinstance(robot, KinematicTree)
                else chain_mjcf(robot, inertias, joints, physics_rate_hz=physics_rate_hz)
            )
            self.model = self._compile(mujoco.MjModel.from_xml_string, self.mjcf)
        else:
            self.mjcf = _model_text(mjcf, "MJCF")
            # From a path, MuJoCo finds the file's includes and meshes beside it.
            loader = (
                mujoco.MjModel.from_xml_path
                if isinstance(mjcf, Path)
                else mujoco.MjModel.from_xml_string
            )
            self.model = self._compile(loader, str(mjcf))
            self.model.opt.timestep = 1.0 / self.physics_rate_hz
            self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
        self.data = mujoco.MjData(self.model)
        self._joint_ids = np.array([self._id("joint", name) for name in robot.joint_names])
        # A chain's tool pose is read from its site; a tree's frames are read by name.
        self.tool_site = tool_site if isinstance(robot, SerialChain) else None
        if self.tool_site is not None:
            self._id("site", self.tool_site)
        n = len(robot.joint_names)
        self._qpos_index = self.model.jnt_qposadr[self._joint_ids].astype(np.int64)
        self._dof_index = self.model.jnt_dofadr[self._joint_ids].astype(np.int64)
        self.torque_limits = self.servo.torque_limits(n)
        if urdf is not None:
            dofs = self._dof_index
            self.model.dof_armature[dofs] = URDF_ARMATURE if joints is None else joints.armature
            if joints is not None:
                self.model.dof_damping[dofs] = joints.damping
                self.model.dof_frictionloss[dofs] = joints.friction
            efforts = np.where(
                self.model.jnt_actfrclimited[self._joint_ids],
                np.max(np.abs(self.model.jnt_actfrcrange[self._joint_ids]), axis=1),
                np.inf,
            )
            self.torque_limits = np.minimum(self.torque_limits, efforts)
        # The chain's base in MuJoCo's world: the first joint's body sits at the chain's
        # first placement from it (the identity for a generated model).
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_kinematics(self.model, self.data)
        first = self.model.jnt_bodyid[self._joint_ids[0]]
        body = np.eye(4)
        body[:3, :3] = self.data.xmat[first].reshape(3, 3)
        body[:3, 3] = self.data.xpos[first]
        self._world_to_base = (
            np.linalg.inv(body @ np.linalg.inv(robot.placements[0]))
            if isinstance(robot, SerialChain) and urdf is not None
            else np.eye(4)
        )
        self._speed_limits = np.array(robot.velocity_limits, dtype=np.float64)
        self._integral = np.zeros(n)
        self._kv = np.zeros(n)
        self._ki = np.zeros(n)
        self._reference = np.zeros(n)
        # The ramp of feedforward "velocity" and "inertia": from _start to _reference over
        # _period; _target and _ramp_velocity are where it stands and how fast it moves.
        self._start = np.zeros(n)
        self._target = np.zeros(n)
        self._ramp_velocity = np.zeros(n)
        self._period = 0.0
        self._elapsed = 0.0
        self._ramp_acceleration = np.zeros(self.model.nv)
        self._feed_torque = np.zeros(self.model.nv)
        self._efforts = np.zeros(n)
        self._peak = np.zeros(n)
        self._low = np.zeros(n)
        self._high = np.zeros(n)
        self._reference_low = np.zeros(n)
        self._reference_high = np.zeros(n)
        self._pending = 0.0
        # One physics step now compiles (or loads) the servo kernel, so that the first
        # step of a run, or of a ROS node's timer, is not late by that.
        rest = robot.neutral() if isinstance(robot, KinematicTree) else np.zeros(n)
        self.reset(rest)
        self.step(rest, self.timestep)
        self.reset(rest)

    def _check_tree(self, tree: KinematicTree) -> None:
        """Refuse a tree this plant cannot hold: a floating base (:func:`check_fixed_base`)."""
        check_fixed_base(tree)

    def _generated_tree_model(
        self,
        tree: KinematicTree,
        inertias: Sequence[LinkInertia] | None,
        joints: JointDynamics | None,
    ) -> str:
        """The generated model of ``tree``: :func:`~pyclik.sim.mujoco_tree.tree_mjcf`'s."""
        return _tree_mjcf(tree, inertias, joints, self.physics_rate_hz)

    def _set_configuration(self, q: object, name: str) -> FloatArray:
        """Write the robot's configuration ``q`` into the state; return its joint positions."""
        joints = self.robot.check_configuration(q, name)
        self.data.qpos[self._qpos_index] = joints
        return joints

    def _joint_reference(self, reference: object) -> FloatArray:
        """The joints' part of a commanded reference, checked: all of it here."""
        return self.robot.check_configuration(reference, "reference")

    def _servo_inertia(
        self, mass_matrix: FloatArray
    ) -> tuple[FloatArray, Callable[[FloatArray], FloatArray]]:
        """What the velocity loops are tuned to at the reset state.

        Args:
            mass_matrix: MuJoCo's joint-space inertia there, (nv, nv).

        Returns:
            Each joint's inertia [kg·m² or kg], (n,), and the joints' inverse inertia as
            a map of a joint-torque matrix to accelerations, ``X ↦ M_jj⁻¹ X``: here the
            joints' block of ``M``, the robot's base fixed.
        """
        block = mass_matrix[np.ix_(self._dof_index, self._dof_index)]
        diagonal: FloatArray = mass_matrix[self._dof_index, self._dof_index]

        def mobility(torques: FloatArray) -> FloatArray:
            accelerations: FloatArray = np.asarray(np.linalg.solve(block, torques), np.float64)
            return accelerations

        return diagonal, mobility

    def _bias_forces(self) -> FloatArray:
        """The bias forces the servos feed forward at this physics step [N·m], (nv,).

        MuJoCo's ``qfrc_bias`` (``c(q, q̇) + g(q)``), as ``mj_step1`` left it.
        """
        bias: FloatArray = self.data.qfrc_bias
        return bias

    def _after_physics_step(self) -> None:
        """Called after every physics step, for what a subclass records there."""

    def _compile(self, loader: Any, source: str) -> Any:
        try:
            return loader(source)
        except ValueError as exc:
            raise PyclikError(
                f"MujocoPlant: MuJoCo rejected the model of {self.robot.name}: {exc}"
            ) from exc

    def _id(self, kind: str, name: str) -> int:
        mujoco = self._mujoco
        object_type = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "site": mujoco.mjtObj.mjOBJ_SITE}[kind]
        index = int(mujoco.mj_name2id(self.model, object_type, name))
        if index < 0:
            raise InvalidInputError(
                f"MujocoPlant: expected a {kind} named {name!r} in the model of {self.robot.name}"
            )
        if kind == "joint":
            joint_kind = self.robot.joint_kinds[self.robot.joint_names.index(name)]
            expected = {"hinge": mujoco.mjtJoint.mjJNT_HINGE, "slide": mujoco.mjtJoint.mjJNT_SLIDE}
            if int(self.model.jnt_type[index]) != expected[JOINT_TYPES[joint_kind]]:
                raise InvalidInputError(
                    f"MujocoPlant: joint {name!r} is {joint_kind} in {self.robot.name}, expected "
                    f"a {JOINT_TYPES[joint_kind]} joint in the model"
                )
        return index

    def __repr__(self) -> str:
        s = self.servo
        return (
            f"MujocoPlant({self.robot.name}, bandwidth={s.bandwidth:g} rad/s, "
            f"velocity_bandwidth={s.velocity_bandwidth:g} rad/s, "
            f"torque_limit={s.torque_limit!r} N·m, gravity_compensation="
            f"{s.gravity_compensation}, feedforward={s.feedforward}, physics "
            f"{self.physics_rate_hz:g} Hz)"
        )

    @property
    def timestep(self) -> float:
        """Physics step [s]."""
        return float(self.model.opt.timestep)

    def reset(self, q0: FloatArray) -> FloatArray:
        """Place the robot at ``q0`` [rad] at rest, tune ``K_v`` there; return the measurement."""
        mujoco = self._mujoco
        mujoco.mj_resetData(self.model, self.data)
        q = self._set_configuration(q0, "q0")
        mujoco.mj_forward(self.model, self.data)
        mass_matrix = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, mass_matrix)
        diagonal, mobility = self._servo_inertia(mass_matrix)
        self._kv = self.servo.velocity_bandwidth * diagonal
        # The decentralised velocity loops together: q̈ = M⁻¹ K_v (v_ref − q̇), explicit in
        # the physics step, is stable while every eigenvalue λ of M⁻¹ K_v has λ h < 2
        # (forward Euler's |1 − λ h| < 1). The joints' coupling makes the largest λ a
        # multiple of ω_v: about 7× on the default humanoid, 13× on the Panda.
        fastest = float(np.max(np.linalg.eigvals(mobility(np.diag(self._kv))).real))
        if fastest * self.timestep >= 2.0:
            bound = 2.0 / self.timestep * self.servo.velocity_bandwidth / fastest
            raise InvalidInputError(
                f"MujocoPlant: the velocity loops of {self.robot.name} at q0 are unstable at "
                f"{self.physics_rate_hz:g} Hz: through the joints' coupling they are as fast "
                f"as {fastest:.0f} rad/s, expected below {2.0 / self.timestep:.0f} rad/s; "
                f"lower velocity_bandwidth below {bound:.0f} rad/s (now "
                f"{self.servo.velocity_bandwidth:g}), raise the physics rate or the armature"
            )
        self._ki = self.servo.integral_ratio * self.servo.velocity_bandwidth * self._kv
        self._integral[:] = 0.0
        self._reference, self._start, self._target = q.copy(), q.copy(), q.copy()
        self._ramp_velocity[:] = 0.0
        self._period = self._elapsed = 0.0
        self._efforts[:] = 0.0
        self._peak[:] = 0.0
        self._low, self._high = q.copy(), q.copy()
        self._reference_low, self._reference_high = q.copy(), q.copy()
        self._pending = 0.0
        return self.configuration

    def command(self, reference: FloatArray, period: float) -> None:
        """Take a new reference [rad], sent once per ``period`` [s] (the command period).

        With ``feedforward="none"`` the servos hold it from now on; otherwise they ramp to
        it over ``period`` from where the last ramp stands, feeding the ramp forward.

        Raises:
            InvalidInputError: A reference of the wrong size or not finite, or
                ``period < 0``.
        """
        reference = self._joint_reference(reference)
        period = as_non_negative("period [s]", period)
        np.minimum(self._reference_low, reference, out=self._reference_low)
        np.maximum(self._reference_high, reference, out=self._reference_high)
        if self.servo.feedforward == "none":
            self._target = reference.copy()
        else:
            # From where the last ramp stands now (_target is where it stood one physics
            # step ago), so that the ramps join without a pause.
            done = 1.0 if self._period <= 0.0 else min(1.0, self._elapsed / self._period)
            self._start = self._start + (self._reference - self._start) * done
            self._elapsed = 0.0
        self._reference, self._period = reference, period

    def step(self, reference: FloatArray, dt: float) -> FloatArray:
        """Command ``reference`` [rad] for a period ``dt`` [s], run it; return the measurement.

        :meth:`command`, then :meth:`advance`.

        Raises:
            InvalidInputError: A reference of the wrong size or not finite, or ``dt < 0``.
            NumericalError: The physics went unstable (non-finite state).
        """
        self.command(reference, dt)
        return self.advance(dt)

    def advance(self, dt: float) -> FloatArray:
        """Run ``dt`` [s] of physics under the last command; return :attr:`configuration`.

        Runs as many physics steps as fit in ``dt`` plus what earlier calls left over, so
        calls of any length add up to the right simulated time. Time within
        :data:`STEP_TOLERANCE` of a step counts as that step.

        Raises:
            InvalidInputError: ``dt < 0``.
            NumericalError: The physics went unstable (non-finite state).
        """
        self._pending += as_non_negative("dt [s]", dt)
        h = self.timestep
        steps = math.floor(self._pending / h + STEP_TOLERANCE)
        self._pending -= steps * h
        mujoco, model, data = self._mujoco, self.model, self.data
        qpos, qvel, applied = data.qpos, data.qvel, data.qfrc_applied
        compensation = 1.0 if self.servo.gravity_compensation else 0.0
        ramp = self.servo.feedforward != "none"
        inertia = self.servo.feedforward == "inertia"
        for _ in range(steps):
            mujoco.mj_step1(model, data)
            bias = self._bias_forces()
            if ramp:
                ramp_references(
                    self._start,
                    self._reference,
                    self._elapsed,
                    self._period,
                    h,
                    self._dof_index,
                    self._target,
                    self._ramp_velocity,
                    self._ramp_acceleration,
                )
                self._elapsed += h
                if inertia:
                    # M(q) q̈_ramp: mj_step1 has computed the inertia at this state.
                    mujoco.mj_mulM(model, data, self._feed_torque, self._ramp_acceleration)
            servo_torques(
                qpos,
                qvel,
                bias,
                applied,
                self._qpos_index,
                self._dof_index,
                self._target,
                self._ramp_velocity,
                self._feed_torque,
                self._integral,
                self.servo.bandwidth,
                self._kv,
                self._ki,
                self._speed_limits,
                self.torque_limits,
                compensation,
                h,
                self._efforts,
                self._peak,
                self._low,
                self._high,
            )
            mujoco.mj_step2(model, data)
            self._after_physics_step()
        q = self.positions
        np.minimum(self._low, q, out=self._low)
        np.maximum(self._high, q, out=self._high)
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            raise NumericalError(
                f"MujocoPlant: the physics of {self.robot.name} went unstable (non-finite "
                f"state at t = {data.time:.4g} s); lower the servo gains or raise the rate"
            )
        return self.configuration

    @property
    def positions(self) -> FloatArray:
        """Joint positions now [rad], (n,)."""
        result: FloatArray = self.data.qpos[self._qpos_index].copy()
        return result

    @property
    def configuration(self) -> FloatArray:
        """What :meth:`step` measures: the robot's configuration now, here its joints."""
        return self.positions

    @property
    def velocities(self) -> FloatArray:
        """Joint velocities now [rad/s], (n,)."""
        result: FloatArray = self.data.qvel[self._dof_index].copy()
        return result

    @property
    def efforts(self) -> FloatArray:
        """Torques the servos applied in the last physics step [N·m], (n,)."""
        return self._efforts.copy()

    @property
    def peak_efforts(self) -> FloatArray:
        """Largest |τ| of each joint since :meth:`reset` [N·m], (n,)."""
        return self._peak.copy()

    @property
    def position_extremes(self) -> tuple[FloatArray, FloatArray]:
        """Lowest and highest position of each joint over every physics step [rad]."""
        return self._low.copy(), self._high.copy()

    @property
    def reference_extremes(self) -> tuple[FloatArray, FloatArray]:
        """Lowest and highest reference of each joint commanded since :meth:`reset` [rad]."""
        return self._reference_low.copy(), self._reference_high.copy()

    @property
    def overshoot(self) -> FloatArray:
        """How far each joint went past its references' range since reset [rad], (n,), ≥ 0."""
        return overshoot(self._low, self._high, self._reference_low, self._reference_high)

    def tool_pose(self, q: FloatArray) -> FloatArray:
        """A chain's tool site's pose at joint positions ``q`` by MuJoCo's kinematics, (4, 4).

        In the chain's base frame. Sets the state to ``q`` at rest; call :meth:`reset`
        before stepping again.

        Raises:
            InvalidInputError: A bad ``q``, or a tree's plant (it has frames, no tool).
        """
        if self.tool_site is None:
            raise InvalidInputError(
                f"MujocoPlant: the tree {self.robot.name} has no tool; ask frame_pose for a frame"
            )
        result: FloatArray = self._world_to_base @ self.frame_pose(q, self.tool_site)
        return result

    def frame_pose(self, q: FloatArray, site: str) -> FloatArray:
        """The world pose of the model's site ``site`` at joint positions ``q``, (4, 4) [m].

        A generated tree's model has a site per frame of the tree, named after it. Sets the
        state to ``q`` at rest; call :meth:`reset` before stepping again.

        Raises:
            InvalidInputError: A bad ``q``, or no site of that name.
        """
        index = self._id("site", site)
        self._set_configuration(q, "q")
        self._mujoco.mj_kinematics(self.model, self.data)
        pose = np.eye(4)
        pose[:3, :3] = self.data.site_xmat[index].reshape(3, 3)
        pose[:3, 3] = self.data.site_xpos[index]
        return pose


def overshoot(
    lowest: FloatArray,
    highest: FloatArray,
    reference_lowest: FloatArray,
    reference_highest: FloatArray,
) -> FloatArray:
    """How far each joint's positions went past the range of its references [rad], ≥ 0."""
    result: FloatArray = np.maximum(
        0.0, np.maximum(reference_lowest - lowest, highest - reference_highest)
    )
    return result


@jit
def ramp_references(
    start: FloatArray,
    end: FloatArray,
    elapsed: float,
    period: float,
    h: float,
    dof_index: Any,
    target: FloatArray,
    velocity: FloatArray,
    acceleration: FloatArray,
) -> None:
    """The reference ramp at ``elapsed`` [s] into its ``period`` and over the next step ``h``.

    Writes ``target``, ``velocity`` and ``acceleration``.

    ``q_ramp(t) = start + (end − start) min(1, t / period)``; ``velocity`` is
    ``(q_ramp(t + h) − q_ramp(t)) / h`` and ``acceleration`` (by dof) its change since the
    last step over ``h``.
    """
    now = 1.0 if period <= 0.0 else min(1.0, elapsed / period)
    ahead = 1.0 if period <= 0.0 else min(1.0, (elapsed + h) / period)
    for j in range(start.shape[0]):
        span = end[j] - start[j]
        target[j] = start[j] + span * now
        speed = span * (ahead - now) / h
        acceleration[dof_index[j]] = (speed - velocity[j]) / h
        velocity[j] = speed


@jit
def servo_torques(
    qpos: FloatArray,
    qvel: FloatArray,
    bias: FloatArray,
    applied: FloatArray,
    qpos_index: Any,
    dof_index: Any,
    target: FloatArray,
    feed_velocity: FloatArray,
    feed_torque: FloatArray,
    integral: FloatArray,
    position_gain: float,
    kv: FloatArray,
    ki: FloatArray,
    speed_limits: FloatArray,
    torque_limits: FloatArray,
    compensation: float,
    h: float,
    efforts: FloatArray,
    peak: FloatArray,
    low: FloatArray,
    high: FloatArray,
) -> None:
    """One physics step of every joint's cascaded servo; writes ``applied`` and ``efforts``.

    ``v_ref = clip(K_p (q_ref − q) + q̇_ff, ±v_max)``; ``e_v = v_ref − q̇``;
    ``I ← clip(I + K_i e_v h, ±τ_max)``; ``τ = clip(K_v e_v + I + bias + τ_ff, ±τ_max)``.
    Also folds the positions into the extremes and |τ| into the peaks.
    """
    for j in range(target.shape[0]):
        q = qpos[qpos_index[j]]
        dof = dof_index[j]
        low[j] = min(low[j], q)
        high[j] = max(high[j], q)
        limit = torque_limits[j]
        speed = position_gain * (target[j] - q) + feed_velocity[j]
        speed = min(max(speed, -speed_limits[j]), speed_limits[j])
        error = speed - qvel[dof]
        integral[j] = min(max(integral[j] + ki[j] * error * h, -limit), limit)
        torque = kv[j] * error + integral[j] + compensation * bias[dof] + feed_torque[dof]
        torque = min(max(torque, -limit), limit)
        applied[dof] = torque
        efforts[j] = torque
        peak[j] = max(peak[j], abs(torque))
