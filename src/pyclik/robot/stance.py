"""Standing starts: a robot's named reference configuration, and its soles put on the ground.

A humanoid's whole-body run starts standing: its joints at a reference posture (an SRDF's
``group_state``, such as Talos's ``half_sitting``) and its floating base placed so that the
soles touch the ground. :func:`reference_configuration` reads the posture,
:func:`place_on_ground` lowers or raises the base until the lowest sole is at the ground's
height.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from pyclik.errors import ConfigError, InvalidInputError
from pyclik.files import read_text
from pyclik.robot.tree import KinematicTree
from pyclik.typing import FloatArray

ROOT_JOINT = "root_joint"
"""The SRDF's name of the floating base's joint (Pinocchio's free-flyer): x y z qx qy qz qw."""


def reference_configuration(
    tree: KinematicTree, srdf_path: str | Path, name: str = "half_sitting"
) -> FloatArray:
    """The configuration ``name`` of the SRDF ``srdf_path`` (its ``group_state``), (n_q,).

    The SRDF's joints the tree lacks are skipped (an SRDF serves the robot's full and
    reduced models alike); the tree's joints it does not name stay at 0. A floating base
    takes ``root_joint``'s seven values, else stays at the origin.

    Raises:
        ConfigError: An unreadable or malformed SRDF, no ``group_state`` ``name``, or a
            value that is not a number (or not seven of them for the base); the message
            names the file.
    """
    source = str(srdf_path)
    try:
        document = ElementTree.fromstring(read_text(Path(srdf_path), "SRDF"))
    except ElementTree.ParseError as exc:
        raise ConfigError(f"{source}: not a well-formed SRDF ({exc})") from None
    states = [state for state in document.iter("group_state") if state.get("name") == name]
    if not states:
        known = sorted({str(state.get("name")) for state in document.iter("group_state")})
        raise ConfigError(f"{source}: no group_state {name!r} (it has {known})")
    q = tree.neutral()
    offset = tree.n_q - tree.joint_count
    for joint in states[0].iter("joint"):
        joint_name = str(joint.get("name"))
        text = str(joint.get("value", ""))
        try:
            values = [float(part) for part in text.split()]
        except ValueError:
            raise ConfigError(
                f"{source}: group_state {name!r}: joint {joint_name!r}: expected numbers, "
                f"got {text!r}"
            ) from None
        if joint_name == ROOT_JOINT:
            if not tree.floating_base:
                continue
            if len(values) != 7:
                raise ConfigError(
                    f"{source}: group_state {name!r}: {ROOT_JOINT}: expected 7 values "
                    f"(x y z qx qy qz qw), got {len(values)}"
                )
            q[:7] = values
            q[3:7] /= np.linalg.norm(q[3:7])
        elif joint_name in tree.joint_names and len(values) == 1:
            q[offset + tree.joint_index(joint_name)] = values[0]
        elif joint_name in tree.joint_names:
            raise ConfigError(
                f"{source}: group_state {name!r}: joint {joint_name!r}: expected one value, "
                f"got {len(values)}"
            )
    return q


def place_on_ground(
    tree: KinematicTree, q: object, soles: Sequence[str], height: float = 0.0
) -> FloatArray:
    """``q`` with the floating base moved vertically so that the lowest sole is at ``height``.

    Args:
        tree: A tree with a floating base.
        q: Its configuration (n_q,).
        soles: The sole frames that stand on the ground.
        height: The ground's height in the world [m].

    Raises:
        InvalidInputError: A tree without a floating base, no sole, or a frame the tree
            lacks (the message names it).
    """
    placed = tree.check_configuration(q, "q")
    if not tree.floating_base:
        raise InvalidInputError(
            f"{tree.name}: place_on_ground moves the floating base; this tree has none"
        )
    if not soles:
        raise InvalidInputError(f"{tree.name}: place_on_ground: expected at least one sole")
    lowest = min(float(tree.frame_pose(placed, sole)[2, 3]) for sole in soles)
    placed[2] += height - lowest
    return placed
