"""The physics twin of a kinematic tree: its MuJoCo model, the plant of many arms, a robot standing.

:func:`tree_mjcf` writes a :class:`~pyclik.robot.tree.KinematicTree` as MJCF: one body per
joint, nested as the joints are, at the joint's placement in its parent (so MuJoCo's body
poses are the tree's forward kinematics to rounding), the joint's axis, kind and position
limits (written, not enforced: the twin measures how far the servos pass them, as
:mod:`pyclik.sim.mujoco_plant` does for a chain), and a site per frame of the tree, named
after it. :class:`~pyclik.sim.mujoco_plant.MujocoPlant` drives its joints by
name behind the same cascaded servos as a chain's.

A tree on a floating base (a humanoid standing) gets a free root body, a floor and a box
under each sole (:class:`FootContact`), the only geoms that collide;
:class:`FloatingTreePlant` is its twin: the base free, servos on every joint, and at every
physics step the floor's force on each foot, its centre of pressure and the centre of
mass recorded (:class:`ContactRecord`), which :class:`pyclik.sim.twin.StanceReport`
judges.

The bodies' mass properties are the tree's own inertials (a URDF's ``<inertial>`` tags,
merged over fixed joints as :meth:`KinematicTree.from_urdf` does); a tree without any (the
paper's humanoid, a tree of serial chains) gets the assumed ones of a chain's twin
(:func:`tree_link_inertias`), so that the humanoid tree's model is its two arms' models.

:func:`tree_physics_plant` is the physics plant the ROS simulated hardware makes of a tree
from its node parameters (``physics:=mujoco``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pyclik._validation import as_choice, as_positive, as_vector
from pyclik.errors import ConfigError, InvalidInputError, UrdfError
from pyclik.files import read_text
from pyclik.robot.tree import KinematicTree
from pyclik.robot.urdf import _parse
from pyclik.sim.mujoco_plant import (
    DEFAULT_PHYSICS_RATE_HZ,
    DEFAULT_TORQUE_LIMIT,
    GRAVITY,
    JOINT_TYPES,
    URDF_ARMATURE,
    CascadedServo,
    JointDynamics,
    LinkInertia,
    MujocoPlant,
    assumed_link_inertias,
    full_inertia,
    mjcf_frame,
    numbers,
)
from pyclik.typing import FloatArray

PHYSICS = ("servo", "mujoco")
"""Values of the simulated hardware's ``physics`` parameter: servo lags, or the twin."""


def body_name(joint: str) -> str:
    """The name of the body that joint ``joint`` moves in a generated model."""
    return f"{joint}_link"


def link_segments(tree: KinematicTree) -> tuple[tuple[FloatArray, ...], ...]:
    """Per joint, the vectors from its origin to what its body carries [m], in its frame.

    To each child joint's origin; a joint without children carries its farthest frame
    (a chain's tool), or nothing if all its frames sit at its origin. For a tree of serial
    chains these are each chain's links, as :func:`default_link_inertias
    <pyclik.sim.mujoco_plant.default_link_inertias>` takes them.
    """
    segments: list[tuple[FloatArray, ...]] = []
    for j in range(tree.joint_count):
        children = np.flatnonzero(tree.joint_parents == j)
        if children.size:
            segments.append(tuple(tree.joint_placements[c, :3, 3] for c in children))
            continue
        frames = tree.frame_placements[tree.frame_joints == j, :3, 3]
        reach = np.linalg.norm(frames, axis=1) if frames.size else np.zeros(0)
        far = frames[np.argmax(reach)] if reach.size and reach.max() > 0.0 else None
        segments.append(() if far is None else (far,))
    return tuple(segments)


def tree_link_inertias(tree: KinematicTree) -> tuple[LinkInertia, ...]:
    """The mass properties of each joint's body: the tree's own, or assumed ones.

    A tree with inertials (:attr:`KinematicTree.total_mass` > 0) gives each joint's body
    its mass, centre and tensor; without any, each link is :func:`default_link_inertias
    <pyclik.sim.mujoco_plant.default_link_inertias>`' actuator with a tube along each of
    its :func:`link_segments`.

    Raises:
        InvalidInputError: A tree with inertials where a moving body has none (or one
            MuJoCo cannot move: not a positive mass with a positive definite tensor),
            naming its joint.
    """
    if not tree.total_mass > 0.0:
        return assumed_link_inertias(link_segments(tree))
    links = []
    for j, joint in enumerate(tree.joint_names):
        try:
            links.append(LinkInertia(tree.body_masses[j], tree.body_coms[j], tree.body_inertias[j]))
        except InvalidInputError as exc:
            raise InvalidInputError(
                f"{tree.name}: joint {joint!r} moves a body without a usable inertial "
                f"(mass {tree.body_masses[j]:g} kg): {exc}; give its link an <inertial>"
            ) from None
    return tuple(links)


@dataclass(frozen=True)
class FootContact:
    """A foot of a standing robot: a box under a sole frame, the only geom that touches the floor.

    The box's bottom face lies in the sole frame's x-y plane, centred on its origin, so a
    sole at z = 0 (:func:`pyclik.robot.stance.place_on_ground`) rests on the floor.

    Attributes:
        frame: The sole frame, a frame of the tree.
        length: The box's size along the frame's x axis [m].
        width: Its size along the frame's y axis [m].
        thickness: Its size along the frame's z axis, above the sole [m].
    """

    frame: str
    length: float
    width: float
    thickness: float = 0.02

    def __post_init__(self) -> None:
        for name in ("length", "width", "thickness"):
            as_positive(f"FootContact.{name} [m]", getattr(self, name))

    @property
    def corners(self) -> FloatArray:
        """The bottom face's corners in the sole frame [m], (4, 3), counter-clockwise."""
        x, y = 0.5 * self.length, 0.5 * self.width
        return np.array([[x, y, 0.0], [-x, y, 0.0], [-x, -y, 0.0], [x, -y, 0.0]])


TALOS_FEET = (
    FootContact("left_sole_link", 0.21, 0.13),
    FootContact("right_sole_link", 0.21, 0.13),
)
"""Talos' feet: talos_reduced.urdf's ankles collide through meshes; the box variant of the
same robot (example-robot-data's ``talos_reduced_box.urdf``) gives each ankle a 0.21 × 0.13
× 0.02 m box centred below the ankle, over the sole frame."""

FREEJOINT = "floating_base"
"""Name of a floating tree's ``<freejoint>`` in its generated model."""

FLOOR = "floor"
"""Name of the floor plane of a floating tree's generated model (z = 0, world frame)."""

FOOT_CONTACT = {
    "condim": "3",
    "friction": "1 0.005 0.0001",
    "solref": "0.004 1",
    "solimp": "0.95 0.99 0.001",
}
"""MuJoCo contact settings of every foot box; :func:`tree_mjcf` says why these."""


def foot_geom(contact: FootContact) -> str:
    """The name of a foot's box in a generated model: ``{frame}_foot``."""
    return f"{contact.frame}_foot"


def tree_mjcf(
    tree: KinematicTree,
    inertias: Sequence[LinkInertia] | None = None,
    joints: JointDynamics | None = None,
    *,
    physics_rate_hz: float = DEFAULT_PHYSICS_RATE_HZ,
    gravity: Sequence[float] = GRAVITY,
    contacts: Sequence[FootContact] = (),
) -> str:
    """The MJCF model of ``tree`` (this module's docstring): a body per joint, a site per frame.

    Body ``{joint}_link`` (:func:`body_name`) sits at the joint's placement in its parent
    joint's body (the world body for the root's joints), written as position and unit
    quaternion with 17 significant digits. Geoms are visual only (no contacts).

    A floating tree's root body (named after :attr:`KinematicTree.root`, with the root's
    inertial) moves on a ``<freejoint>`` (:data:`FREEJOINT`) and holds the root's joints'
    bodies; the world holds a floor plane at z = 0 (:data:`FLOOR`) and, in the body of each
    contact's sole frame, a box (:class:`FootContact`, :func:`foot_geom`). Only foot and
    floor collide (the feet have ``contype`` 1 and ``conaffinity`` 0, the floor the
    reverse, every other geom neither), so the robot neither trips over itself nor needs
    meshes. The contacts (:data:`FOOT_CONTACT`) are those of a stiff floor under a rubber
    sole: ``condim`` 3 (normal and sliding friction; a box on a plane touches at its four
    corners, whose spread resists twisting and tipping), sliding friction 1.0, elliptic
    friction cones (MuJoCo's exact Coulomb cone; the pyramidal default lets feet creep),
    ``solref`` 0.004 s at damping ratio 1 (a contact time constant of 4 physics steps at
    1 kHz: MuJoCo's own default of 0.02 s lets 90 kg sink about 1 cm; MuJoCo raises it to
    two steps at lower rates) and ``solimp`` 0.95-0.99 over 1 mm (the contact stiffens to
    near-rigid within a millimetre of penetration). The timestep is ``1 /
    physics_rate_hz`` (1 ms by default: the servos are explicit in the step, and stiff
    contacts of a 4 ms time constant want several steps each).

    Args:
        tree: The tree.
        inertias: One per joint, default :func:`tree_link_inertias`.
        joints: Drive-train properties of every joint, default :class:`JointDynamics`,
            with armature :data:`~pyclik.sim.mujoco_plant.URDF_ARMATURE` for a tree with
            inertials of its own (as for a chain's URDF).
        physics_rate_hz: Physics rate [Hz], the model's timestep is its inverse.
        gravity: Gravity in the root's frame (a floating tree's: the world's) [m/s²], (3,).
        contacts: A floating tree's feet, each below one of its frames.

    Raises:
        InvalidInputError: The wrong number of inertias, a body without an inertial, a
            floating tree without inertials, contacts on a fixed base or on an unknown
            frame, or a bad rate or gravity.
    """
    if tree.floating_base and not tree.total_mass > 0.0:
        raise InvalidInputError(
            f"{tree.name}: a floating tree's twin moves by its bodies' masses, and it has none "
            "(no <inertial> in its URDF)"
        )
    if contacts and not tree.floating_base:
        raise InvalidInputError(
            f"contacts of {tree.name}: feet stand a floating base on the floor, and "
            f"{tree.name} is on a fixed base"
        )
    for contact in contacts:
        tree.frame_index(contact.frame)
    links = tree_link_inertias(tree) if inertias is None else tuple(inertias)
    if len(links) != tree.joint_count:
        raise InvalidInputError(
            f"inertias of {tree.name}: expected {tree.joint_count} LinkInertia, one per "
            f"joint, got {len(links)}"
        )
    own = tree.total_mass > 0.0
    drive = joints or (JointDynamics(armature=URDF_ARMATURE) if own else JointDynamics())
    timestep = 1.0 / as_positive("physics_rate_hz [Hz]", physics_rate_hz)
    g = as_vector("gravity [m/s²]", gravity, 3)

    root = ElementTree.Element("mujoco", model=tree.name)
    ElementTree.SubElement(root, "compiler", angle="radian", autolimits="true")
    option = ElementTree.SubElement(
        root, "option", timestep=f"{timestep:.17g}", integrator="implicitfast", gravity=numbers(g)
    )
    if tree.floating_base:
        option.set("cone", "elliptic")
    default = ElementTree.SubElement(root, "default")
    ElementTree.SubElement(
        default, "geom", contype="0", conaffinity="0", group="1", rgba="0.6 0.6 0.7 1"
    )
    world = ElementTree.SubElement(root, "worldbody")
    bodies: dict[int, ElementTree.Element] = {-1: world}
    if tree.floating_base:
        bodies[-1] = _floating_root(tree, world)
    segments = link_segments(tree)
    # Parents come before their children in the tree's joint order.
    for j, name in enumerate(tree.joint_names):
        position, quaternion = mjcf_frame(tree.joint_placements[j])
        body = ElementTree.SubElement(
            bodies[int(tree.joint_parents[j])],
            "body",
            name=body_name(name),
            pos=position,
            quat=quaternion,
        )
        bodies[j] = body
        joint = ElementTree.SubElement(
            body,
            "joint",
            name=name,
            type=JOINT_TYPES[tree.joint_kinds[j]],
            axis=numbers(tree.joint_axes[j]),
            armature=f"{drive.armature:.17g}",
            damping=f"{drive.damping:.17g}",
            frictionloss=f"{drive.friction:.17g}",
        )
        if np.isfinite(tree.lower[j]) and np.isfinite(tree.upper[j]):
            # Written for the model's reader, not enforced: the twin measures the overshoot.
            joint.set("range", numbers([tree.lower[j], tree.upper[j]]))
            joint.set("limited", "false")
        link = links[j]
        ElementTree.SubElement(
            body,
            "inertial",
            pos=numbers(link.center),
            mass=f"{link.mass:.17g}",
            fullinertia=numbers(full_inertia(link)),
        )
        ElementTree.SubElement(body, "geom", type="sphere", size="0.04", mass="0")
        for segment in segments[j]:
            if np.linalg.norm(segment) > 0.0:
                ElementTree.SubElement(
                    body,
                    "geom",
                    type="capsule",
                    size="0.03",
                    fromto=f"0 0 0 {numbers(segment)}",
                    mass="0",
                )
    for name, joint, placement in zip(
        tree.frame_names, tree.frame_joints, tree.frame_placements, strict=True
    ):
        position, quaternion = mjcf_frame(placement)
        ElementTree.SubElement(bodies[int(joint)], "site", name=name, pos=position, quat=quaternion)
    for contact in contacts:
        index = tree.frame_index(contact.frame)
        # The box's centre sits half its thickness above the sole, in the sole's axes.
        centre = tree.frame_placements[index] @ np.array([0, 0, 0.5 * contact.thickness, 1.0])
        _, quaternion = mjcf_frame(tree.frame_placements[index])
        size = 0.5 * np.array([contact.length, contact.width, contact.thickness])
        geom = {
            "name": foot_geom(contact),
            "type": "box",
            "size": numbers(size),
            "pos": numbers(centre[:3]),
            "quat": quaternion,
            "mass": "0",
            "contype": "1",
            "conaffinity": "0",
            "rgba": "0.3 0.3 0.3 1",
        }
        ElementTree.SubElement(
            bodies[int(tree.frame_joints[index])], "geom", {**geom, **FOOT_CONTACT}
        )
    ElementTree.indent(root)
    return ElementTree.tostring(root, encoding="unicode") + "\n"


def _floating_root(tree: KinematicTree, world: ElementTree.Element) -> ElementTree.Element:
    """A floating tree's root body on its freejoint, with the root's inertial, and the floor.

    Raises:
        InvalidInputError: The root body has no usable inertial.
    """
    ElementTree.SubElement(
        world,
        "geom",
        name=FLOOR,
        type="plane",
        size="0 0 1",
        contype="0",
        conaffinity="1",
        rgba="0.8 0.8 0.8 1",
    )
    try:
        inertia = LinkInertia(tree.body_masses[-1], tree.body_coms[-1], tree.body_inertias[-1])
    except InvalidInputError as exc:
        raise InvalidInputError(
            f"{tree.name}: the floating root {tree.root!r} has no usable inertial (mass "
            f"{tree.body_masses[-1]:g} kg): {exc}; give its link an <inertial>"
        ) from None
    body = ElementTree.SubElement(world, "body", name=tree.root)
    ElementTree.SubElement(body, "freejoint", name=FREEJOINT)
    ElementTree.SubElement(
        body,
        "inertial",
        pos=numbers(inertia.center),
        mass=f"{inertia.mass:.17g}",
        fullinertia=numbers(full_inertia(inertia)),
    )
    return body


def physics_parameters() -> dict[str, Any]:
    """The simulated hardware's parameters of ``physics:=mujoco`` alone, with their defaults."""
    return {
        "physics_rate_hz": DEFAULT_PHYSICS_RATE_HZ,
        "velocity_bandwidth": CascadedServo().velocity_bandwidth,
        "torque_limit": DEFAULT_TORQUE_LIMIT,
        "gravity_compensation": True,
        "feedforward": CascadedServo().feedforward,
        "command_period": 0.01,
    }


def tree_physics_plant(parameters: Mapping[str, Any], tree: KinematicTree) -> MujocoPlant | None:
    """The simulated hardware's plant of ``tree``: its twin for ``physics:=mujoco``, else None.

    ``parameters`` are the node's: ``physics`` (``servo`` or ``mujoco``), ``bandwidth``
    [rad/s] (the position loops'), and those of :func:`physics_parameters` (which
    ``physics:=servo`` must leave at their defaults). One model holds every joint of the
    tree, so one physics step advances them all; for the arms of an arms file, the tree is
    ``KinematicTree.from_chains(chains)`` (each arm a branch of the base, its model the
    arm's own :func:`~pyclik.sim.mujoco_plant.chain_mjcf`'s).

    Raises:
        InvalidInputError: An unknown ``physics``, a physics parameter without mujoco, a
            bad servo parameter, or a tree the twin cannot hold (a floating base).
        PyclikError: MuJoCo is not installed or rejects the model.
    """
    physics = as_choice("parameter physics", parameters["physics"], PHYSICS)
    if physics == "servo":
        given = [key for key, value in physics_parameters().items() if parameters[key] != value]
        if given:
            raise InvalidInputError(
                f"parameter {given[0]}: has no effect without physics:=mujoco (--physics mujoco)"
            )
        return None
    if not isinstance(parameters["gravity_compensation"], bool):
        raise InvalidInputError(
            "parameter gravity_compensation: expected true or false, got "
            f"{parameters['gravity_compensation']!r}"
        )
    servo = CascadedServo(
        bandwidth=float(parameters["bandwidth"]),
        velocity_bandwidth=float(parameters["velocity_bandwidth"]),
        torque_limit=float(parameters["torque_limit"]),
        gravity_compensation=parameters["gravity_compensation"],
        feedforward=str(parameters["feedforward"]),
    )
    return MujocoPlant(tree, servo=servo, physics_rate_hz=float(parameters["physics_rate_hz"]))


def urdf_effort_limits(tree: KinematicTree, urdf: str | Path) -> FloatArray:
    """The effort limit of each joint of ``tree`` in its URDF [N·m or N], (n,); inf if none.

    Args:
        tree: The tree, read from the same URDF.
        urdf: A path to the URDF file.

    Raises:
        UrdfError: The file cannot be read, or a joint of the tree is not in it.
    """
    path = Path(urdf)
    try:
        robot = _parse(read_text(path, "URDF"), str(path))
    except ConfigError as exc:
        raise UrdfError(str(exc)) from None
    joints = {str(joint.name): joint for joint in robot.joints}
    limits = np.full(tree.joint_count, np.inf)
    for j, name in enumerate(tree.joint_names):
        if name not in joints:
            raise UrdfError(f"{path}: joint {name!r} of the tree {tree.name} is not in the URDF")
        limit = joints[name].limit
        if limit is not None and limit.effort is not None and float(limit.effort) > 0.0:
            limits[j] = float(limit.effort)
    return limits


@dataclass(frozen=True, eq=False)
class ContactRecord:
    """What a floating twin measured at every physics step since its reset.

    Row ``s`` is the state at the start of physics step ``s`` and the contact forces MuJoCo
    solved in that step. Feet are in the plant's :attr:`FloatingTreePlant.feet` order.

    Attributes:
        time: The step's start [s], (S,).
        com: The centre of mass (MuJoCo's ``subtree_com`` of the root), world [m], (S, 3).
        base_height: The floating base's z, world [m], (S,).
        forces: The floor's force on each foot, summed over its contacts, world [N],
            (S, F, 3).
        centres_of_pressure: Each foot's centre of pressure on the floor, world x, y [m],
            (S, F, 2); NaN while the foot carries no load.
        sole_positions: Each sole frame's origin, world [m], (S, F, 3).
        sole_rotations: Each sole frame's axes, world, (S, F, 3, 3).
    """

    time: FloatArray
    com: FloatArray
    base_height: FloatArray
    forces: FloatArray
    centres_of_pressure: FloatArray
    sole_positions: FloatArray
    sole_rotations: FloatArray


STANDING_VELOCITY_BANDWIDTH = 25.0
"""ω_v of a standing twin's velocity loops by default [rad/s].

Measured on Talos at half-sitting, references held, 2 s at 1 kHz with the standing
feed-forward (:class:`FloatingTreePlant`): at 25 rad/s the joints stay within
0.7 mrad of their references, the soles within 0.2 mm of their start, each foot carries
over 30 % of the weight from the first step; at 50 rad/s the feet chatter for the first
0.13 s (a foot unloads), at 100 rad/s and the arm's 200 rad/s the loops of both legs,
closed through the floor, chatter on: the feet slide 4 to 7 cm."""

STANDING_SERVO = CascadedServo(
    velocity_bandwidth=STANDING_VELOCITY_BANDWIDTH, integral_ratio=0.0, torque_limit=float("inf")
)
"""A standing twin's default servos: :data:`STANDING_VELOCITY_BANDWIDTH`, no torque limit of
their own (the robot's effort limits apply), and no integral in the velocity loops: the
integrators of two legs standing on one floor wind up against each other through it (the
internal forces of a closed chain, which no joint's error shows); with the default
``integral_ratio`` 0.25 Talos rocks on its soles' edges by 0.05 rad within 3 s. The
standing feed-forward already carries the weight, so the proportional loops only correct
what it leaves."""


class FloatingTreePlant(MujocoPlant):
    """The twin of a standing robot: its base free, its feet on a floor, servos on its joints.

    The model is :func:`tree_mjcf`'s with ``contacts=feet``. Every joint is behind the same
    :class:`~pyclik.sim.mujoco_plant.CascadedServo` as on a fixed base; the base has none:
    it moves only as the feet's contacts and gravity move it. Two things differ, because the
    robot stands on its feet rather than hangs from its base:

    * ``K_v = ω_v / A_jj`` is tuned to the joint's inertia with the feet held, where ``A =
      M⁻¹ − M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁺ J M⁻¹`` (``J`` the soles' Jacobians at the reset state) is
      the inverse inertia of the robot on its feet: a standing leg's joint moves the body
      above it, not the leg below (Talos' ankle pitch: 13 kg·m² standing, 0.11 kg·m² with
      the base held; loops tuned to the latter are a hundred times too soft).
    * The bias forces fed forward are those of the robot standing on the feet the floor
      carried in the last physics step: the least-norm wrenches ``w`` on them that balance
      the base's rows, ``J_bᵀ w = (c + g)_b``, and ``c + g − Jᵀ w`` for the joints (in the
      air, ``c + g`` would have each knee hold up the shank below it, not the body above).

    The default servo is :data:`STANDING_SERVO`.

    As a :class:`~pyclik.sim.plants.Plant` it takes and returns the whole configuration
    (:attr:`measures_base`): :meth:`reset` places the base and the joints; :meth:`step`
    commands the joints' part of the reference (its base part is not commanded: nothing
    drives a free base) and measures the full ``q``, the base pose read from the freejoint
    (MuJoCo's ``[x y z qw qx qy qz]`` turned into pyclik's ``[x y z qx qy qz qw]``,
    normalised). A closed loop therefore integrates the joints' part of its ``v`` into their
    reference and takes the measured base as the reference's base
    (:func:`~pyclik.sim.stack_run.simulate_stack`).

    At every physics step it records (:meth:`contact_record`) the centre of mass, the
    base's height, the floor's force on each foot (``mj_contactForce`` summed over the
    foot's contacts, in the world frame) and its centre of pressure, and each sole's pose.

    Args:
        tree: A tree on a floating base, with inertials.
        feet: Its feet (:class:`FootContact`), e.g. :data:`TALOS_FEET`.
        joints: Drive-train properties, as :func:`tree_mjcf`.
        servo: Servo gains and limits, default :data:`STANDING_SERVO` (the legs carry the
            robot's weight: the default 40 N·m of :class:`CascadedServo` is an arm's).
        effort_limits: Each joint's effort limit [N·m or N], (n,) (e.g.
            :func:`urdf_effort_limits`); a drive's torque limit is the smaller of the
            servo's and this.
        physics_rate_hz: Physics and servo rate [Hz].

    Raises:
        InvalidInputError: A fixed base, no inertials, a foot on an unknown frame, bad
            effort limits, or the arguments :class:`MujocoPlant` refuses.
        PyclikError: MuJoCo is not installed or rejects the model.
    """

    measures_base = True
    """The plant measures a floating base: it takes and returns the whole configuration."""

    def __init__(
        self,
        tree: KinematicTree,
        feet: Sequence[FootContact],
        *,
        joints: JointDynamics | None = None,
        servo: CascadedServo | None = None,
        effort_limits: object = None,
        physics_rate_hz: float = DEFAULT_PHYSICS_RATE_HZ,
    ) -> None:
        self.feet = tuple(feet)
        self.tree = tree
        self._records: list[list[FloatArray]] = []
        # False while the base class warms the servo kernel up, before the feet are known.
        self._feet_known = False
        self._loaded = np.ones(len(self.feet), dtype=bool)
        super().__init__(
            tree,
            joints=joints,
            servo=servo or STANDING_SERVO,
            physics_rate_hz=physics_rate_hz,
        )
        if effort_limits is not None:
            efforts = as_vector(
                f"effort_limits [N·m] of {tree.name}", effort_limits, tree.joint_count
            )
            if np.any(~(efforts > 0)):
                raise InvalidInputError(
                    f"effort_limits of {tree.name}: expected positive limits [N·m], got "
                    f"{efforts.tolist()}"
                )
            self.torque_limits = np.minimum(self.torque_limits, efforts)
        mujoco = self._mujoco
        self._root_body = int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, tree.root))
        self._foot_geoms = np.array(
            [
                mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, foot_geom(foot))
                for foot in self.feet
            ]
        )
        self._sole_sites = np.array([self._id("site", foot.frame) for foot in self.feet])
        self._jacobians = np.zeros((6 * len(self.feet), self.model.nv))
        self._contact_force = np.zeros(6)
        self._feet_known = True
        self.reset(tree.neutral())

    def _check_tree(self, tree: KinematicTree) -> None:
        if not tree.floating_base:
            raise InvalidInputError(
                f"FloatingTreePlant: the tree {tree.name} is on a fixed base; its twin is "
                "MujocoPlant(tree)"
            )

    def _generated_tree_model(
        self,
        tree: KinematicTree,
        inertias: Sequence[LinkInertia] | None,
        joints: JointDynamics | None,
    ) -> str:
        return tree_mjcf(
            tree, inertias, joints, physics_rate_hz=self.physics_rate_hz, contacts=self.feet
        )

    def _set_configuration(self, q: object, name: str) -> FloatArray:
        configuration = self.robot.check_configuration(q, name)
        x, y, z, w = configuration[3:7] / np.linalg.norm(configuration[3:7])
        self.data.qpos[:7] = [*configuration[:3], w, x, y, z]
        joints: FloatArray = configuration[7:]
        self.data.qpos[self._qpos_index] = joints
        return joints

    def _joint_reference(self, reference: object) -> FloatArray:
        joints: FloatArray = self.robot.check_configuration(reference, "reference")[7:]
        return joints

    def _servo_inertia(
        self, mass_matrix: FloatArray
    ) -> tuple[FloatArray, Callable[[FloatArray], FloatArray]]:
        """The joints' inertia standing on every foot, as a drive's auto-tuning measures it.

        A standing leg's joint moves the body above it, not the leg below: at Talos'
        half-sitting the ankle pitch sees 13 kg·m² standing, 0.11 kg·m² with the base held,
        and velocity loops tuned to the latter are a hundred times too soft to hold the
        robot up. With the feet held (their sole frames' Jacobians ``J``), the inverse
        inertia is ``A = M⁻¹ − M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁺ J M⁻¹``; each joint's inertia is
        ``1 / A_jj`` and the loops' coupling that of the joints' block of ``A``.
        """
        if not self._feet_known:
            return super()._servo_inertia(mass_matrix)
        inverse = np.linalg.inv(mass_matrix)
        held = self._sole_jacobians().copy()
        reach = inverse @ held.T
        constrained = inverse - reach @ np.linalg.pinv(held @ reach) @ reach.T
        block = constrained[np.ix_(self._dof_index, self._dof_index)]
        diagonal: FloatArray = 1.0 / np.diag(block)

        def mobility(torques: FloatArray) -> FloatArray:
            accelerations: FloatArray = block @ torques
            return accelerations

        return diagonal, mobility

    def reset(self, q0: FloatArray) -> FloatArray:
        """Place the base and the joints at ``q0`` at rest; forget the records."""
        # Until the first step's contacts are known, every foot is taken to carry load.
        self._loaded = np.ones(len(self.feet), dtype=bool)
        q = super().reset(q0)
        self._records = []
        return q

    @property
    def configuration(self) -> FloatArray:
        """The measured ``q``: the base's position and unit quaternion (x, y, z, w), the joints."""
        qpos = self.data.qpos
        w, x, y, z = qpos[3:7] / np.linalg.norm(qpos[3:7])
        return np.concatenate([qpos[:3], [x, y, z, w], qpos[self._qpos_index]])

    def _sole_jacobians(self) -> FloatArray:
        """The soles' frame Jacobians at the state, ``[ṗ; ω]`` in the world, (6 F, nv)."""
        mujoco, model, data = self._mujoco, self.model, self.data
        jacobian = self._jacobians
        for f, site in enumerate(self._sole_sites):
            mujoco.mj_jacSite(
                model, data, jacobian[6 * f : 6 * f + 3], jacobian[6 * f + 3 : 6 * f + 6], int(site)
            )
        return jacobian

    def _bias_forces(self) -> FloatArray:
        """The bias forces of the robot standing on its loaded feet [N·m], (nv,).

        ``qfrc_bias`` (``c + g``) is what holds a robot up in the air; standing, the floor
        carries the weight through the feet, and a knee holds the body above it instead of
        the shank below. The floor's wrenches ``w`` on the feet the floor carried in the last
        physics step are the least-norm ones that balance the base's rows, ``J_bᵀ w =
        (c + g)_b``; the joints get ``c + g − Jᵀ w``. The feed-forward is then static
        balance, and the servo loops only correct what it leaves.
        """
        bias: FloatArray = self.data.qfrc_bias
        if not self._feet_known or not self._loaded.any():
            return bias
        jacobian = self._sole_jacobians()
        rows = np.repeat(self._loaded, 6)
        carried = jacobian[rows]
        wrenches = np.linalg.lstsq(carried[:, :6].T, bias[:6], rcond=None)[0]
        standing: FloatArray = bias - carried.T @ wrenches
        return standing

    def _after_physics_step(self) -> None:
        if not self._feet_known:
            return
        mujoco, model, data = self._mujoco, self.model, self.data
        feet = len(self.feet)
        forces = np.zeros((feet, 3))
        moments = np.zeros((feet, 2))
        contacts = data.contact
        for i in range(data.ncon):
            geoms = contacts.geom[i]
            # The contact frame's normal points from geom1 to geom2: the force pushes geom2.
            for sign, geom in ((1.0, geoms[1]), (-1.0, geoms[0])):
                hits = np.flatnonzero(self._foot_geoms == geom)
                if hits.size:
                    mujoco.mj_contactForce(model, data, i, self._contact_force)
                    frame = contacts.frame[i].reshape(3, 3)
                    force = sign * (frame.T @ self._contact_force[:3])
                    forces[hits[0]] += force
                    moments[hits[0]] += force[2] * contacts.pos[i][:2]
        loaded = forces[:, 2] > 0.0
        self._loaded = loaded
        pressure = np.full((feet, 2), np.nan)
        pressure[loaded] = moments[loaded] / forces[loaded, 2:3]
        self._records.append(
            [
                np.array([data.time - self.timestep]),
                data.subtree_com[self._root_body].copy(),
                data.qpos[2:3].copy(),
                forces,
                pressure,
                data.site_xpos[self._sole_sites].copy(),
                data.site_xmat[self._sole_sites].reshape(feet, 3, 3).copy(),
            ]
        )

    def contact_record(self) -> ContactRecord:
        """Every physics step's record since :meth:`reset` (:class:`ContactRecord`)."""
        feet = len(self.feet)
        shapes = ((), (3,), (), (feet, 3), (feet, 2), (feet, 3), (feet, 3, 3))
        columns = [
            np.array([row[c] for row in self._records]).reshape(len(self._records), *shape)
            for c, shape in enumerate(shapes)
        ]
        return ContactRecord(*columns)
