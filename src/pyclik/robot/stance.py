"""A standing start: a robot's named reference configuration, placed on the ground.

:func:`reference_configuration` reads a configuration an SRDF names (a ``<group_state>``,
such as Talos' ``half_sitting``) into a tree's ``q``; :func:`place_on_ground` then moves a
floating base straight up or down until the lowest sole touches the ground, so that a
physics twin starts standing rather than falling onto or sinking into its floor, and with
``level`` first moves the joints so that the soles lie flat (a reference posture need not
have them so: Talos' half-sitting tilts each sole by 1.7 mrad).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pyclik._validation import as_scalar
from pyclik.errors import ConfigError, InvalidInputError, UrdfError
from pyclik.files import read_text
from pyclik.geometry.rotations import rotation_error, so3_exp
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray


def reference_configuration(
    tree: KinematicTree, srdf_path: str | Path, name: str = "half_sitting"
) -> FloatArray:
    """The configuration of ``tree`` that the SRDF's ``<group_state name=...>`` gives.

    Each ``<joint name=... value=...>`` of the state sets that joint of the tree; a joint
    the state leaves out keeps its neutral value (0). An entry of seven numbers is the
    floating base's pose ``x y z qx qy qz qw`` (Pinocchio's ``root_joint``): a floating
    tree takes it (its quaternion normalised), a fixed one ignores it.

    Args:
        tree: The tree whose ``q`` the state fills.
        srdf_path: The SRDF file.
        name: The group state's name.

    Returns:
        ``q``, (n_q,).

    Raises:
        UrdfError: The file cannot be read or is not an SRDF document, or an entry's value
            is not a number (or seven), naming the file and line.
        InvalidInputError: No state of that name, or a joint the tree does not have,
            naming the file, the line and the joint.
    """
    path = Path(srdf_path)
    root = _srdf_root(path)
    states = [state for state in root.iter("group_state") if state.get("name") == name]
    if not states:
        known = sorted({str(state.get("name")) for state in root.iter("group_state")})
        raise InvalidInputError(
            f"{path}: no <group_state name={name!r}> (states: {', '.join(known) or 'none'})"
        )
    q = tree.neutral()
    offset = tree.n_q - tree.joint_count
    for entry in states[0].iter("joint"):
        joint = str(entry.get("name"))
        where = f"{path}:{entry.sourceline}: joint {joint!r} of state {name!r}"
        try:
            values = [float(word) for word in str(entry.get("value", "")).split()]
        except ValueError:
            values = []
        if len(values) == 7:
            if tree.floating_base:
                pose = np.array(values)
                pose[3:] /= np.linalg.norm(pose[3:]) or 1.0
                q[:7] = pose
            continue
        if len(values) != 1 or not np.isfinite(values[0]):
            raise UrdfError(
                f"{where}: expected a finite number (or the base's 7) as value, got "
                f"{entry.get('value')!r}"
            )
        if joint not in tree.joint_names:
            raise InvalidInputError(
                f"{where}: the tree {tree.name} has no joint of that name "
                f"({len(tree.joint_names)} joints, e.g. {', '.join(tree.joint_names[:4])})"
            )
        q[offset + tree.joint_index(joint)] = values[0]
    return tree.check_configuration(q, f"state {name!r} of {path}")


def _srdf_root(path: Path) -> Any:
    """The parsed SRDF's ``<robot>`` element (lxml, no entities, no DTD, no network)."""
    from lxml import etree

    try:
        text = read_text(path, "SRDF")
    except ConfigError as exc:
        raise UrdfError(str(exc)) from None
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, remove_comments=True
    )
    try:
        root = etree.fromstring(text.encode("utf-8"), parser)
    except etree.XMLSyntaxError as exc:
        raise UrdfError(f"{path}: malformed XML ({exc})") from None
    if root.tag != "robot":
        raise UrdfError(f"{path}: expected an SRDF <robot> document, got <{root.tag}>")
    return root


def place_on_ground(
    tree: KinematicTree,
    q: object,
    soles: Sequence[str],
    height: float = 0.0,
    *,
    level: bool = False,
) -> FloatArray:
    """``q`` with the floating base moved vertically so that the lowest sole is at ``height``.

    Without ``level`` only the base's z changes: the joints stay, so the feet keep their
    shape and the robot its posture. With ``level`` the joints first lay each sole flat (its
    z axis the floor's normal) where it stands, its yaw kept: a sole tilted on a flat floor
    stands on an edge, and a contact held at its start would ask the floor for that tilt.

    Args:
        tree: A tree on a floating base.
        q: Its configuration, (n_q,).
        soles: Frames of the tree whose origins may touch the ground (the soles), their z
            axes the soles' normals.
        height: The ground's height [m], world frame.
        level: Whether to lay the soles flat first.

    Returns:
        The moved configuration, (n_q,).

    Raises:
        InvalidInputError: A fixed base, no soles, a frame the tree does not have, a bad
            ``q`` or ``height``, or (``level``) soles the joints cannot lay flat.
    """
    if not tree.floating_base:
        raise InvalidInputError(
            f"place_on_ground: the tree {tree.name} is on a fixed base; only a floating base "
            "can be moved onto the ground"
        )
    if not soles:
        raise InvalidInputError("place_on_ground: expected at least one sole frame, got none")
    indices = [tree.frame_index(sole) for sole in soles]
    ground = as_scalar("height [m]", height)
    placed = tree.check_configuration(q).copy()
    if level:
        placed = _levelled(tree, placed, indices, soles)
    frames = tree.forward_kinematics(placed)[1]
    lowest = min(float(frames[i, 2, 3]) for i in indices)
    # q[2] is the base's z in the world: it shifts every frame's z by as much.
    placed[2] += ground - lowest
    return placed


LEVEL_TOLERANCE = 1e-12
"""How close to flat :func:`place_on_ground` lays each sole [rad], and to where it stood [m]."""

LEVEL_ITERATIONS = 20
"""Newton steps :func:`place_on_ground` takes at most to lay the soles flat."""


def _levelled(
    tree: KinematicTree, q: FloatArray, indices: Sequence[int], soles: Sequence[str]
) -> FloatArray:
    """``q`` with the joints moved so each sole lies flat where it stands, its yaw kept.

    Newton's method on the soles' poses with the joints only (the base stays): each sole's
    target is its own position and the rotation about the world's z of its yaw. For a
    standing posture the legs are what move, by about the tilt (Talos: the ankles' roll).

    Raises:
        InvalidInputError: The joints cannot lay the soles flat (a leg at a singularity or
            out of reach).
    """
    frames = tree.forward_kinematics(q)[1]
    targets = []
    for i in indices:
        pose = frames[i]
        yaw = float(np.arctan2(pose[1, 0], pose[0, 0]))
        targets.append((pose[:3, 3].copy(), so3_exp(np.array([0.0, 0.0, yaw]))))
    moved = q.copy()
    joints = slice(tree.joint_offset, tree.n_v)
    for _ in range(LEVEL_ITERATIONS):
        at = Configuration(tree, moved)
        errors = []
        for sole, (position, rotation) in zip(soles, targets, strict=True):
            pose = at.frame_pose(sole)
            errors.append(
                np.concatenate([position - pose[:3, 3], rotation_error(rotation, pose[:3, :3])])
            )
        error = np.concatenate(errors)
        if np.max(np.abs(error)) < LEVEL_TOLERANCE:
            return moved
        jacobian = np.vstack([at.frame_jacobian(sole)[:, joints] for sole in soles])
        step = np.zeros(tree.n_v)
        step[joints] = np.linalg.lstsq(jacobian, error, rcond=None)[0]
        moved = tree.integrate(moved, step)
    raise InvalidInputError(
        f"place_on_ground: the joints cannot lay the soles {list(soles)} flat where they "
        f"stand (still {np.max(np.abs(error)):.3g} off after {LEVEL_ITERATIONS} steps)"
    )
