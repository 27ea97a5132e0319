"""The humanoid upper body of the paper: two 7-DOF S-R-S arms from Table I (modified DH).

Link lengths follow docs/paper.md: Table II's ``P_i = (0.386, −0.325, −0.244)`` equals the
right-arm tool position at ``q = 0``, ``(l3 + l4, −l1, −l2)``, which fixes ``l1``, ``l2``
and ``l3 + l4``; the split of ``l3 + l4`` is not printed and defaults to 0.236 / 0.150 m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from pyclik._validation import as_choice, as_positive
from pyclik.robot.chain import DHRow, SerialChain

if TYPE_CHECKING:
    from pyclik.robot.collision import Shape
    from pyclik.robot.tree import KinematicTree

Side = Literal["right", "left"]
SIDES: tuple[Side, ...] = ("right", "left")

HALF_PI = np.pi / 2


@dataclass(frozen=True)
class HumanoidDimensions:
    """Link lengths of the humanoid arm [m], shared by both arms.

    Attributes:
        l1: Shoulder offset from the torso centre along the base z axis [m].
        l2: Upper-arm length (shoulder centre to elbow) [m].
        l3: Forearm length (elbow to wrist centre) [m].
        l4: Wrist centre to tool point [m].
    """

    l1: float = 0.325
    l2: float = 0.244
    l3: float = 0.236
    l4: float = 0.150

    def __post_init__(self) -> None:
        for name in ("l1", "l2", "l3", "l4"):
            as_positive(f"HumanoidDimensions.{name} [m]", getattr(self, name))


def humanoid_arm_dh(side: Side, dimensions: HumanoidDimensions | None = None) -> list[DHRow]:
    """Return Table I for one arm: right is joints 1–7, left is joints 8–14.

    The two tables differ only in the sign of the first offset: ``d1 = +l1`` (right),
    ``d8 = −l1`` (left).
    """
    dims = dimensions or HumanoidDimensions()
    sign = 1.0 if as_choice("side", side, SIDES) == "right" else -1.0
    return [
        DHRow(a=0.0, alpha=HALF_PI, d=sign * dims.l1, theta_offset=HALF_PI),
        DHRow(a=0.0, alpha=HALF_PI, d=0.0, theta_offset=-HALF_PI),
        DHRow(a=0.0, alpha=HALF_PI, d=dims.l2, theta_offset=HALF_PI),
        DHRow(a=0.0, alpha=-HALF_PI, d=0.0, theta_offset=-HALF_PI),
        DHRow(a=0.0, alpha=-HALF_PI, d=dims.l3, theta_offset=0.0),
        DHRow(a=0.0, alpha=HALF_PI, d=0.0, theta_offset=0.0),
        DHRow(a=0.0, alpha=-HALF_PI, d=dims.l4, theta_offset=0.0),
    ]


def humanoid_arm(side: Side = "right", dimensions: HumanoidDimensions | None = None) -> SerialChain:
    """Build one arm of the paper's humanoid, with no joint limits (none are printed).

    Args:
        side: ``"right"`` (joints 1–7) or ``"left"`` (joints 8–14).
        dimensions: Link lengths, default :class:`HumanoidDimensions`.
    """
    first = 1 if side == "right" else 8
    return SerialChain.from_dh(
        f"humanoid_{side}_arm",
        humanoid_arm_dh(side, dimensions),
        convention="modified",
        joint_names=[f"joint{first + i}" for i in range(7)],
    )


@dataclass(frozen=True)
class HumanoidUpperBody:
    """Both arms of the humanoid, in one shared base frame (the torso).

    Attributes:
        right: Right arm, joints 1–7.
        left: Left arm, joints 8–14.
    """

    right: SerialChain
    left: SerialChain

    def arm(self, side: Side) -> SerialChain:
        """Return the arm on ``side``."""
        return self.right if side == "right" else self.left


def humanoid_upper_body(dimensions: HumanoidDimensions | None = None) -> HumanoidUpperBody:
    """Build both arms of the paper's humanoid upper body."""
    return HumanoidUpperBody(
        right=humanoid_arm("right", dimensions), left=humanoid_arm("left", dimensions)
    )


HUMANOID_BASE = "torso"
"""The humanoid tree's base frame: the torso, the frame of Table I's base."""

HUMANOID_TOOLS: dict[Side, str] = {"right": "right_tool", "left": "left_tool"}
"""The humanoid tree's tool frame of each arm."""


def humanoid_tree(dimensions: HumanoidDimensions | None = None) -> KinematicTree:
    """Both arms of the paper's humanoid as one tree on the torso: 14 joints, one ``q``.

    ``q`` holds the right arm's joints 1–7, then the left arm's 8–14. The frames are
    :data:`HUMANOID_BASE`, one per joint (``joint1`` … ``joint14``, the joint's frame after
    its motion) and the tools :data:`HUMANOID_TOOLS`; each arm's kinematics are those of
    :func:`humanoid_arm`. No inertials are printed, so the tree has no centre of mass.

    Args:
        dimensions: Link lengths, default :class:`HumanoidDimensions`.
    """
    # Imported here so that the arms alone load no compiled kernels.
    from pyclik.robot.tree import KinematicTree

    body = humanoid_upper_body(dimensions)
    return KinematicTree.from_chains(
        [body.right, body.left],
        name="humanoid_upper_body",
        base=HUMANOID_BASE,
        tool_frames=[HUMANOID_TOOLS["right"], HUMANOID_TOOLS["left"]],
    )


HUMANOID_RADII = {"upper_arm": 0.05, "forearm": 0.045, "hand": 0.04}
"""Radii of the humanoid's link capsules [m]: pyclik's choice, the paper gives none.

Plausible for an adult-sized arm: about 10, 9 and 8 cm across upper arm, forearm and hand.
"""

HUMANOID_TORSO_HALF_EXTENTS = (0.10, 0.20, 0.25)
"""Half size of the humanoid's torso box along the torso frame's x (forward), y (across)
and z (up) [m]: pyclik's choice, 20 cm deep and 40 cm wide, so that it clears the upper
arms hanging from the shoulders 2·l1 = 65 cm apart."""

HUMANOID_TORSO_TOP = 0.05
"""Height of the torso box's top above the shoulders' axis [m] (pyclik's choice)."""


def humanoid_shapes(dimensions: HumanoidDimensions | None = None) -> dict[str, tuple[Shape, ...]]:
    """Collision shapes of :func:`humanoid_tree`, per frame: a capsule per arm link, a torso box.

    The capsules follow the arm's segments of Table I: the upper arm from the shoulder
    centre to the elbow (``l2``, on frame ``joint3``, whose origin is the elbow and whose
    z axis points to the shoulder's opposite), the forearm from the elbow to the wrist
    centre (``l3``, on ``joint5``) and the hand from the wrist centre to the tool point
    (``l4``, on ``joint7``); the left arm's on ``joint10``, ``joint12``, ``joint14``. The
    radii (:data:`HUMANOID_RADII`) and the torso box (:data:`HUMANOID_TORSO_HALF_EXTENTS`,
    its top :data:`HUMANOID_TORSO_TOP` above the shoulders) are pyclik's choices.

    Args:
        dimensions: Link lengths, default :class:`HumanoidDimensions`.
    """
    from pyclik.robot.collision import Box, Capsule

    dims = dimensions or HumanoidDimensions()
    half = np.array(HUMANOID_TORSO_HALF_EXTENTS)
    torso = Box(np.array([0.0, 0.0, HUMANOID_TORSO_TOP - half[2]]), np.eye(3), half)
    shapes: dict[str, tuple[Shape, ...]] = {HUMANOID_BASE: (torso,)}
    segments = (("upper_arm", 3, dims.l2), ("forearm", 5, dims.l3), ("hand", 7, dims.l4))
    for first in (0, 7):
        for part, joint, length in segments:
            shapes[f"joint{first + joint}"] = (
                Capsule(np.array([0.0, 0.0, -length]), np.zeros(3), HUMANOID_RADII[part]),
            )
    return shapes
