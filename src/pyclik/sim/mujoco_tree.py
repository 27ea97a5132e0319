"""The physics twin of a kinematic tree: its MuJoCo model, and the plant of many arms.

:func:`tree_mjcf` writes a :class:`~pyclik.robot.tree.KinematicTree` on a fixed base as
MJCF: one body per joint, nested as the joints are, at the joint's placement in its parent
(so MuJoCo's body poses are the tree's forward kinematics to rounding), the joint's axis,
kind and position limits (written, not enforced: the twin measures how far the servos
pass them, as :mod:`pyclik.sim.mujoco_plant` does for a chain), and a site per frame of the
tree, named after it. :class:`~pyclik.sim.mujoco_plant.MujocoPlant` drives its joints by
name behind the same cascaded servos as a chain's.

The bodies' mass properties are the tree's own inertials (a URDF's ``<inertial>`` tags,
merged over fixed joints as :meth:`KinematicTree.from_urdf` does); a tree without any (the
paper's humanoid, a tree of serial chains) gets the assumed ones of a chain's twin
(:func:`tree_link_inertias`), so that the humanoid tree's model is its two arms' models.

:func:`tree_physics_plant` is the physics plant the ROS simulated hardware makes of a tree
from its node parameters (``physics:=mujoco``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pyclik._validation import as_choice, as_positive, as_vector
from pyclik.errors import InvalidInputError
from pyclik.robot.tree import KinematicTree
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
    check_fixed_base,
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


def tree_mjcf(
    tree: KinematicTree,
    inertias: Sequence[LinkInertia] | None = None,
    joints: JointDynamics | None = None,
    *,
    physics_rate_hz: float = DEFAULT_PHYSICS_RATE_HZ,
    gravity: Sequence[float] = GRAVITY,
) -> str:
    """The MJCF model of ``tree`` (this module's docstring): a body per joint, a site per frame.

    Body ``{joint}_link`` (:func:`body_name`) sits at the joint's placement in its parent
    joint's body (the world body for the root's joints), written as position and unit
    quaternion with 17 significant digits. Geoms are visual only (no contacts).

    Args:
        tree: The tree, on a fixed base.
        inertias: One per joint, default :func:`tree_link_inertias`.
        joints: Drive-train properties of every joint, default :class:`JointDynamics`,
            with armature :data:`~pyclik.sim.mujoco_plant.URDF_ARMATURE` for a tree with
            inertials of its own (as for a chain's URDF).
        physics_rate_hz: Physics rate [Hz], the model's timestep is its inverse.
        gravity: Gravity in the root's frame [m/s²], (3,).

    Raises:
        InvalidInputError: A floating base, the wrong number of inertias, a body without
            an inertial, or a bad rate or gravity.
    """
    check_fixed_base(tree)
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
    ElementTree.SubElement(
        root, "option", timestep=f"{timestep:.17g}", integrator="implicitfast", gravity=numbers(g)
    )
    default = ElementTree.SubElement(root, "default")
    ElementTree.SubElement(
        default, "geom", contype="0", conaffinity="0", group="1", rgba="0.6 0.6 0.7 1"
    )
    world = ElementTree.SubElement(root, "worldbody")
    bodies: dict[int, ElementTree.Element] = {-1: world}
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
    ElementTree.indent(root)
    return ElementTree.tostring(root, encoding="unicode") + "\n"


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
