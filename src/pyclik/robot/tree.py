"""A kinematic tree: the joints, frames and inertials that tasks and limits read.

A :class:`KinematicTree` holds one-degree-of-freedom joints (revolute, continuous,
prismatic) in a tree below a root body, which is either fixed to the world or a floating
base; named frames on them (every link of a URDF, the tools of serial chains, and any
frame added with :meth:`KinematicTree.with_frame`); and the bodies' inertials, for the
centre of mass. Build it with :meth:`KinematicTree.from_urdf` or
:meth:`KinematicTree.from_chains`; the paper's humanoid is
:func:`pyclik.paper.humanoid.humanoid_tree`.

Configuration ``q`` (:attr:`~KinematicTree.n_q`,) and velocity ``v``
(:attr:`~KinematicTree.n_v`,) follow Pinocchio's convention. With a fixed base both hold
one entry per joint, in the tree's joint order. With a floating base ``q = [x, y, z, qx,
qy, qz, qw, joints…]`` (the root body's position [m] and unit quaternion in the world) and
``v = [vx, vy, vz, ωx, ωy, ωz, joint rates…]`` (the root body's linear [m/s] and angular
[rad/s] velocity, both in the root body's own axes). A continuous joint takes one angle
[rad] in ``q``, where Pinocchio stores its cosine and sine.

Jacobians are Pinocchio's ``LOCAL_WORLD_ALIGNED`` ones: ``J v = [ṗ; ω]``, a frame
origin's velocity and the frame's angular velocity in the world frame, linear rows first.
The methods check their input and run the compiled kernels of
:mod:`pyclik.robot.tree_kernels`; a compiled caller uses the ``kernel_*`` arrays and the
frame indices of :meth:`KinematicTree.frame_index` with those kernels directly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from pyclik._validation import as_array, as_vector
from pyclik.errors import InvalidInputError, UrdfError
from pyclik.files import read_text
from pyclik.geometry.rotations import skew
from pyclik.robot import tree_kernels as kernels
from pyclik.robot.chain import PRISMATIC, REVOLUTE, SerialChain, check_rigid, joint_limits
from pyclik.robot.urdf import _limits, _parse
from pyclik.typing import FloatArray, IntArray

CONTINUOUS = "continuous"
TREE_JOINT_KINDS = (REVOLUTE, CONTINUOUS, PRISMATIC)
"""Joint kinds of a tree: a rotation [rad] (a continuous joint has no position limits) or a
translation [m] along the joint's axis."""

QUATERNION_TOLERANCE = 1e-6
"""Largest accepted ``|‖quaternion‖ − 1|`` of a floating base's orientation in ``q``."""

_URDF_KINDS = {"revolute": REVOLUTE, "continuous": CONTINUOUS, "prismatic": PRISMATIC}


@dataclass(frozen=True, eq=False)
class KinematicTree:
    """One-degree-of-freedom joints in a tree, named frames on them, and the bodies' inertials.

    Joints come in an order where each joint's parent comes before it (depth first from
    the root; for a URDF a link's child joints by name, as Pinocchio orders them); ``q``
    and ``v`` follow that order after the floating base's entries. Arrays are read-only.
    Units of a joint's position, limits and speed are those of its kind: [rad], [rad/s]
    for a revolute or continuous joint, [m], [m/s] for a prismatic one.

    Attributes:
        name: The tree's name, used in messages.
        root: The root body's name (the root link of a URDF, the shared base of chains).
        floating_base: Whether the root body moves freely (Pinocchio's free-flyer).
        joint_names: One name per joint.
        joint_kinds: One of :data:`TREE_JOINT_KINDS` per joint.
        joint_parents: Each joint's parent joint, -1 for the root body, (n,).
        joint_placements: Parent joint's frame (after its motion) to the joint's frame at
            zero motion, (n, 4, 4) [m].
        joint_axes: Unit axis of each joint in its own frame, (n, 3).
        lower: Lower position limits [rad or m], (n,); ``-inf`` where unlimited.
        upper: Upper position limits [rad or m], (n,); ``+inf`` where unlimited.
        velocity_limits: Speed limits [rad/s or m/s], (n,); ``+inf`` where unlimited.
        frame_names: One name per frame.
        frame_joints: The joint each frame moves with, -1 for the root body, (m,).
        frame_placements: Each frame's pose in its joint's frame, (m, 4, 4) [m].
        body_masses: The mass moving with each joint, the root body's last, (n + 1,) [kg].
        body_coms: Each body's centre of mass in its joint's frame, (n + 1, 3) [m].
        body_inertias: Each body's rotational inertia about its centre of mass, in its
            joint's axes, (n + 1, 3, 3) [kg m²].
    """

    name: str
    root: str
    floating_base: bool
    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]
    joint_parents: IntArray
    joint_placements: FloatArray
    joint_axes: FloatArray
    lower: FloatArray
    upper: FloatArray
    velocity_limits: FloatArray
    frame_names: tuple[str, ...]
    frame_joints: IntArray
    frame_placements: FloatArray
    body_masses: FloatArray
    body_coms: FloatArray
    body_inertias: FloatArray
    _frame_indices: dict[str, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for array in (
            self.joint_parents,
            self.joint_placements,
            self.joint_axes,
            self.lower,
            self.upper,
            self.velocity_limits,
            self.frame_joints,
            self.frame_placements,
            self.body_masses,
            self.body_coms,
            self.body_inertias,
        ):
            array.setflags(write=False)
        object.__setattr__(
            self, "_frame_indices", {name: i for i, name in enumerate(self.frame_names)}
        )

    @classmethod
    def from_urdf(
        cls,
        urdf: str | Path,
        *,
        root: str | None = None,
        floating_base: bool = False,
        name: str | None = None,
    ) -> KinematicTree:
        """The tree of a URDF, whole or below link ``root``.

        Every link below the root (the root included) becomes a frame of the same name;
        ``fixed`` joints are merged into those frames' placements, and their links'
        inertials into the body of the moving joint they hang from. ``revolute``,
        ``continuous`` and ``prismatic`` joints keep their ``<limit>`` as the serial-chain
        import reads it (:mod:`pyclik.robot.urdf`).

        Args:
            urdf: A URDF file, or a URDF document (a string starting with ``<``).
            root: The link whose subtree to take, default the URDF's root link. Its frame
                is the world (or, with ``floating_base``, the floating body's frame).
            floating_base: Whether the root link moves freely (six more entries of ``v``).
            name: The tree's name, default the ``<robot>``'s name.

        Raises:
            UrdfError: An unreadable or malformed document, an unknown root link, a link
                with two parents, or a joint the tree cannot hold (mimic, floating, planar,
                unknown), named with its joint.
        """
        if isinstance(urdf, str) and urdf.lstrip().startswith("<"):
            source, text = "<URDF string>", urdf
        else:
            source, text = str(urdf), read_text(Path(urdf), "URDF")
        robot = _parse(text, source)
        return _UrdfReader(robot, source).tree(root, floating_base, name)

    @classmethod
    def from_chains(
        cls,
        chains: Sequence[SerialChain],
        *,
        name: str = "tree",
        base: str = "base",
        tool_frames: Sequence[str] | None = None,
    ) -> KinematicTree:
        """A tree of serial chains on one fixed base, each chain a branch from the base.

        Each chain's placements are already relative to the shared base frame (its first
        placement holds the chain's base transform). The frames are the base, one per
        joint named after it (the joint's frame after its motion), and each chain's tool.

        Args:
            chains: The chains, in the order their joints take in ``q``.
            name: The tree's name.
            base: The base frame's name.
            tool_frames: One name per chain for its tool frame, default the chain's name.

        Raises:
            InvalidInputError: No chain, or two joints or frames of one name.
        """
        if len(chains) == 0:
            raise InvalidInputError(f"{name}: expected at least one chain, got none")
        tools = tuple(chain.name for chain in chains) if tool_frames is None else tuple(tool_frames)
        if len(tools) != len(chains):
            raise InvalidInputError(
                f"{name}.tool_frames: expected {len(chains)} names, one per chain, got "
                f"{list(tools)}"
            )
        builder = _Builder(name, base)
        builder.add_frame(base, -1, np.eye(4))
        for chain, tool in zip(chains, tools, strict=True):
            parent = -1
            for j in range(chain.dof):
                parent = builder.add_joint(
                    chain.joint_names[j],
                    chain.joint_kinds[j],
                    parent,
                    chain.placements[j],
                    chain.axes[j],
                    (chain.lower[j], chain.upper[j], chain.velocity_limits[j]),
                )
                builder.add_frame(chain.joint_names[j], parent, np.eye(4))
            builder.add_frame(tool, parent, chain.tool)
        return builder.tree(floating_base=False)

    # -- sizes and lookups ---------------------------------------------------------------

    @property
    def joint_count(self) -> int:
        """Number of one-degree-of-freedom joints (the floating base not counted)."""
        return len(self.joint_names)

    @property
    def n_q(self) -> int:
        """Size of a configuration ``q``: the joints, plus 7 for a floating base."""
        return self.joint_count + (kernels.BASE_CONFIGURATION if self.floating_base else 0)

    @property
    def n_v(self) -> int:
        """Size of a velocity ``v`` and a Jacobian's columns: the joints, plus 6 if floating."""
        return self.joint_count + (kernels.BASE_VELOCITY if self.floating_base else 0)

    @property
    def joint_offset(self) -> int:
        """Index in ``v`` of the first joint's rate: 6 with a floating base, else 0."""
        return kernels.BASE_VELOCITY if self.floating_base else 0

    @cached_property
    def kernel_axes(self) -> FloatArray:
        """The axes with each joint's kind as the kernels take them, (n, 4).

        Columns 0–2 are :attr:`joint_axes`, column 3 is 1.0 for a prismatic joint.
        """
        prismatic = [kind == PRISMATIC for kind in self.joint_kinds]
        packed = np.ascontiguousarray(
            np.column_stack([self.joint_axes, np.array(prismatic, dtype=np.float64)])
        )
        packed.setflags(write=False)
        return packed

    @cached_property
    def total_mass(self) -> float:
        """The mass that moves with ``q`` [kg]: every body, the root's only when floating."""
        moving = self.body_masses if self.floating_base else self.body_masses[:-1]
        return float(np.sum(moving))

    def check_mass(self) -> None:
        """Raise unless the moving bodies have mass: the centre of mass needs it.

        The one guard of everything that needs the centre of mass (the tree's and a
        :class:`~pyclik.robot.configuration.Configuration`'s, a CoM task). A tree without
        mass is whole for kinematics, a floating base's too (poses, Jacobians,
        :meth:`integrate`), so only those call it.

        Raises:
            InvalidInputError: The moving bodies' masses sum to 0 kg; the message names the
                tree and, for a floating base, that it needs the bodies' inertias.
        """
        if self.total_mass > 0.0:
            return
        if self.floating_base:
            raise InvalidInputError(
                f"tree {self.name!r}: a floating base needs the bodies' inertias for the centre "
                "of mass; its total mass is 0 kg (no <inertial> with a mass in its URDF)"
            )
        raise InvalidInputError(
            f"tree {self.name!r} has no centre of mass: its moving bodies have no mass (no "
            "<inertial> in the URDF, or a tree of serial chains)"
        )

    def frame_index(self, frame: str) -> int:
        """The index of frame ``frame`` in :attr:`frame_names`, as the kernels take it.

        Raises:
            InvalidInputError: No frame has that name; the message names it.
        """
        index = self._frame_indices.get(frame) if isinstance(frame, str) else None
        if index is None:
            known = ", ".join(self.frame_names[:12]) + (", …" if len(self.frame_names) > 12 else "")
            raise InvalidInputError(f"{self.name}: unknown frame {frame!r} (frames: {known})")
        return index

    def joint_index(self, joint: str) -> int:
        """Index of ``joint`` in :attr:`joint_names`; its rate is ``v[joint_offset + index]``.

        Raises:
            InvalidInputError: No joint has that name; the message names it.
        """
        if joint not in self.joint_names:
            known = ", ".join(self.joint_names[:12]) + (", …" if self.joint_count > 12 else "")
            raise InvalidInputError(f"{self.name}: unknown joint {joint!r} (joints: {known})")
        return self.joint_names.index(joint)

    def with_frame(self, name: str, parent: str, placement: object) -> KinematicTree:
        """A copy with one more frame, fixed at ``placement`` in frame ``parent`` (a tool).

        Args:
            name: The new frame's name.
            parent: The frame it is fixed to.
            placement: Its pose in ``parent``, (4, 4) rigid [m].

        Raises:
            InvalidInputError: A name already taken, an unknown parent, or a placement that
                is not a rigid transform.
        """
        if name in self._frame_indices:
            raise InvalidInputError(f"{self.name}: frame {name!r} exists already")
        index = self.frame_index(parent)
        offset = as_array(f"{self.name}: placement of frame {name!r}", placement, (4, 4))
        check_rigid(f"{self.name}: placement of frame {name!r}", offset)
        return replace(
            self,
            frame_names=(*self.frame_names, name),
            frame_joints=np.append(self.frame_joints, self.frame_joints[index]),
            frame_placements=np.concatenate(
                [self.frame_placements, (self.frame_placements[index] @ offset)[None]]
            ),
        )

    def with_limits(
        self,
        *,
        lower: Sequence[float] | FloatArray | None = None,
        upper: Sequence[float] | FloatArray | None = None,
        velocity_limits: Sequence[float] | FloatArray | None = None,
    ) -> KinematicTree:
        """A copy with some joint limits replaced (one value per joint); omitted ones kept.

        Raises:
            InvalidInputError: Not one number per joint, ``lower > upper`` (naming the
                joint), or a speed limit that is not positive.
        """
        checked = joint_limits(
            self.name,
            self.joint_names,
            self.lower if lower is None else lower,
            self.upper if upper is None else upper,
            self.velocity_limits if velocity_limits is None else velocity_limits,
        )
        return replace(self, lower=checked[0], upper=checked[1], velocity_limits=checked[2])

    # -- configurations ------------------------------------------------------------------

    def check_configuration(self, q: object, name: str = "q") -> FloatArray:
        """Return ``q`` as a finite float vector of length :attr:`n_q`, or raise.

        Raises:
            InvalidInputError: Wrong length, a non-finite entry, or a floating base's
                quaternion that is not of unit norm; the message names the tree.
        """
        what = f"{name} (configuration of {self.name}, n_q = {self.n_q})"
        vector = as_vector(what, q, self.n_q)
        if self.floating_base:
            norm = float(np.linalg.norm(vector[3:7]))
            if abs(norm - 1.0) > QUATERNION_TOLERANCE:
                raise InvalidInputError(
                    f"{what}: expected a unit quaternion (qx, qy, qz, qw) in q[3:7], got norm "
                    f"{norm:.9g}"
                )
        return vector

    def check_velocity(self, v: object, name: str = "v") -> FloatArray:
        """Return ``v`` as a finite float vector of length :attr:`n_v`, or raise."""
        return as_vector(f"{name} (velocity of {self.name}, n_v = {self.n_v})", v, self.n_v)

    def neutral(self) -> FloatArray:
        """Every joint at 0 and a floating base at the origin with the identity rotation."""
        q = np.zeros(self.n_q)
        if self.floating_base:
            q[6] = 1.0
        return q

    def random_configurations(self, count: int, rng: np.random.Generator) -> FloatArray:
        """``count`` configurations drawn within the joint limits, (count, n_q).

        A joint without position limits (a continuous one) is drawn in [−π, π]; a floating
        base at a position in [−1, 1]³ m with a uniformly random orientation.

        Raises:
            InvalidInputError: A prismatic joint without limits, which has no range to draw in.
        """
        unlimited = ~(np.isfinite(self.lower) & np.isfinite(self.upper))
        for j in np.flatnonzero(unlimited):
            if self.joint_kinds[j] == PRISMATIC:
                raise InvalidInputError(
                    f"{self.name}: expected finite limits [m] on prismatic joint "
                    f"{self.joint_names[j]} to draw configurations in, got "
                    f"[{self.lower[j]}, {self.upper[j]}]"
                )
        joints = rng.uniform(
            np.where(unlimited, -np.pi, self.lower),
            np.where(unlimited, np.pi, self.upper),
            size=(count, self.joint_count),
        )
        if not self.floating_base:
            return joints
        quaternions = rng.normal(size=(count, 4))
        quaternions /= np.linalg.norm(quaternions, axis=1, keepdims=True)
        samples: FloatArray = np.hstack([rng.uniform(-1.0, 1.0, (count, 3)), quaternions, joints])
        return samples

    def integrate(self, q: object, v: object) -> FloatArray:
        """The configuration reached from ``q`` moving at ``v`` for unit time, ``q ⊕ v``.

        Joints add their rates; a floating base follows its body twist on SE(3), ``T ←
        T exp(v_base)``, as Pinocchio's ``integrate``.
        """
        start = self.check_configuration(q)
        velocity = self.check_velocity(v)
        offset = self.n_q - self.joint_count
        result = start.copy()
        result[offset:] += velocity[self.joint_offset :]
        if self.floating_base:
            result[:7] = _integrate_base(start[:7], velocity[:6])
        return result

    # -- kinematics ----------------------------------------------------------------------

    def forward_kinematics(self, q: object) -> tuple[FloatArray, FloatArray]:
        """One pass at ``q``: ``(joint_poses, frame_poses)``, (n + 1, 4, 4) and (m, 4, 4).

        ``joint_poses`` holds each joint's world pose after its motion, the root body's
        last; ``frame_poses`` each frame's world pose, in :attr:`frame_names` order.
        """
        configuration = self.check_configuration(q)
        joint_poses, frame_poses = kernels.pass_buffers(self.joint_count, len(self.frame_names))
        kernels.forward_pass(
            configuration,
            self.floating_base,
            self.joint_parents,
            self.joint_placements,
            self.kernel_axes,
            self.frame_joints,
            self.frame_placements,
            joint_poses,
            frame_poses,
        )
        return joint_poses, frame_poses

    def frame_pose(self, q: object, frame: str) -> FloatArray:
        """The world pose of ``frame`` at ``q``, (4, 4) [m]."""
        index = self.frame_index(frame)
        pose: FloatArray = self.forward_kinematics(q)[1][index]
        return pose

    def frame_jacobian(self, q: object, frame: str) -> FloatArray:
        """The geometric Jacobian of ``frame`` at ``q`` in the world frame, (6, n_v).

        ``J v = [ṗ; ω]``: the frame origin's velocity [m/s] and its angular velocity
        [rad/s], in the world frame (Pinocchio's ``LOCAL_WORLD_ALIGNED``).
        """
        index = self.frame_index(frame)
        joint_poses, frame_poses = self.forward_kinematics(q)
        jacobian = np.empty((6, self.n_v))
        kernels.frame_jacobian(
            index,
            self.floating_base,
            self.joint_parents,
            self.kernel_axes,
            self.frame_joints,
            joint_poses,
            frame_poses,
            jacobian,
        )
        return jacobian

    def relative_pose(self, q: object, frame_a: str, frame_b: str) -> FloatArray:
        """The pose of ``frame_b`` in ``frame_a`` at ``q``, ``T_A⁻¹ T_B``, (4, 4) [m]."""
        a, b = self.frame_index(frame_a), self.frame_index(frame_b)
        pose = np.empty((4, 4))
        kernels.relative_pose(a, b, self.forward_kinematics(q)[1], pose)
        return pose

    def relative_jacobian(self, q: object, frame_a: str, frame_b: str) -> FloatArray:
        """The Jacobian of ``frame_b`` relative to ``frame_a``, in ``frame_a``, (6, n_v).

        ``J v = [ṗ_AB; ω_AB]`` with ``(p_AB, R_AB)`` the :meth:`relative_pose` and ``Ṙ_AB =
        [ω_AB]× R_AB``: B's motion as seen from A, in A's axes (see
        :func:`pyclik.robot.tree_kernels.relative_jacobian`).
        """
        a, b = self.frame_index(frame_a), self.frame_index(frame_b)
        joint_poses, frame_poses = self.forward_kinematics(q)
        jacobian = np.empty((6, self.n_v))
        kernels.relative_jacobian(
            a,
            b,
            self.floating_base,
            self.joint_parents,
            self.kernel_axes,
            self.frame_joints,
            joint_poses,
            frame_poses,
            jacobian,
        )
        return jacobian

    def center_of_mass(self, q: object) -> FloatArray:
        """The centre of mass of the moving bodies at ``q``, world frame, (3,) [m].

        Raises:
            InvalidInputError: The tree has no moving mass (:meth:`check_mass`).
        """
        self.check_mass()
        joint_poses, _ = self.forward_kinematics(q)
        com = np.empty(3)
        kernels.center_of_mass(
            self.floating_base, self.body_masses, self.body_coms, joint_poses, com
        )
        return com

    def com_jacobian(self, q: object) -> FloatArray:
        """The Jacobian of :meth:`center_of_mass`, ``ċ = J v``, world frame, (3, n_v).

        Raises:
            InvalidInputError: The tree has no moving mass (:meth:`check_mass`).
        """
        self.check_mass()
        joint_poses, _ = self.forward_kinematics(q)
        jacobian = np.empty((3, self.n_v))
        kernels.com_jacobian(
            self.floating_base,
            self.joint_parents,
            self.kernel_axes,
            self.body_masses,
            self.body_coms,
            joint_poses,
            jacobian,
            np.empty(self.joint_count),
        )
        return jacobian


def _integrate_base(pose: FloatArray, twist: FloatArray) -> FloatArray:
    """``[p, quaternion]`` moved by the body twist ``(ν, ω)`` for unit time on SE(3).

    ``exp`` of the twist is ``(V(ω) ν, exp(ω))`` with ``V = I + (1 − cos θ)/θ² [ω]× +
    (θ − sin θ)/θ³ [ω]×²`` (Lynch & Park, *Modern Robotics*, eq. 3.88).
    """
    linear, angular = twist[:3], twist[3:]
    theta = float(np.linalg.norm(angular))
    cross = skew(angular)
    if theta < 1e-4:
        a, b = 0.5 - theta**2 / 24.0, 1.0 / 6.0 - theta**2 / 120.0
    else:
        a, b = (1.0 - np.cos(theta)) / theta**2, (theta - np.sin(theta)) / theta**3
    shift = (np.eye(3) + a * cross + b * cross @ cross) @ linear
    frame = np.empty((4, 4))
    kernels.base_pose(pose, frame)
    half = 0.5 * theta
    axis_part = angular * (np.sin(half) / theta if theta > 0.0 else 0.5)
    x, y, z, w = pose[3:7]
    dx, dy, dz = axis_part
    dw = np.cos(half)
    quaternion = np.array(
        [
            w * dx + x * dw + y * dz - z * dy,
            w * dy - x * dz + y * dw + z * dx,
            w * dz + x * dy - y * dx + z * dw,
            w * dw - x * dx - y * dy - z * dz,
        ]
    )
    result = np.empty(7)
    result[:3] = pose[:3] + frame[:3, :3] @ shift
    result[3:] = quaternion / np.linalg.norm(quaternion)
    return result


class _Builder:
    """Collects joints, frames and inertials depth first, then freezes them into a tree."""

    def __init__(self, name: str, root: str) -> None:
        self.name = name
        self.root = root
        self.joints: list[tuple[str, str, int, FloatArray, FloatArray, tuple[float, ...]]] = []
        self.frames: list[tuple[str, int, FloatArray]] = []
        # Per body (joint index, -1 for the root): (mass [kg], first moment [kg m],
        # second moment about the joint origin [kg m²]), which add up over merged links.
        self.moments: dict[int, tuple[float, FloatArray, FloatArray]] = {}

    def add_joint(
        self,
        name: str,
        kind: str,
        parent: int,
        placement: FloatArray,
        axis: FloatArray,
        limits: tuple[float, float, float],
    ) -> int:
        """Append a joint below joint ``parent`` and return its index."""
        self.joints.append((name, kind, parent, placement, axis, limits))
        return len(self.joints) - 1

    def add_frame(self, name: str, joint: int, placement: FloatArray) -> None:
        """Append a frame fixed at ``placement`` in joint ``joint``'s frame."""
        self.frames.append((name, joint, placement))

    def add_inertial(
        self, joint: int, mass: float, com: FloatArray, rotation: FloatArray, inertia: FloatArray
    ) -> None:
        """Add a link's inertial to joint ``joint``'s body.

        Args:
            joint: The body's joint, -1 for the root body.
            mass: The link's mass [kg].
            com: Its centre of mass in the joint's frame [m].
            rotation: Its inertia axes in the joint's frame.
            inertia: Its rotational inertia about the centre of mass, in its axes [kg m²].
        """
        # Second moment about the joint origin: R I Rᵀ + m (|c|² E − c cᵀ) (parallel axes).
        second = rotation @ inertia @ rotation.T + mass * (
            np.dot(com, com) * np.eye(3) - np.outer(com, com)
        )
        old_mass, old_first, old_second = self.moments.get(
            joint, (0.0, np.zeros(3), np.zeros((3, 3)))
        )
        self.moments[joint] = (old_mass + mass, old_first + mass * com, old_second + second)

    def tree(self, floating_base: bool) -> KinematicTree:
        """The tree, after checking that joint and frame names are distinct."""
        n = len(self.joints)
        for kind, names in (
            ("joint", [joint[0] for joint in self.joints]),
            ("frame", [frame[0] for frame in self.frames]),
        ):
            seen: set[str] = set()
            for item in names:
                if item in seen:
                    raise InvalidInputError(f"{self.name}: two {kind}s are named {item!r}")
                seen.add(item)
        masses = np.zeros(n + 1)
        coms = np.zeros((n + 1, 3))
        inertias = np.zeros((n + 1, 3, 3))
        for joint, (mass, first, second) in self.moments.items():
            if mass <= 0.0:
                continue
            com = first / mass
            masses[joint], coms[joint] = mass, com
            inertias[joint] = second - mass * (np.dot(com, com) * np.eye(3) - np.outer(com, com))
        axes = np.array([joint[4] for joint in self.joints], dtype=np.float64).reshape(n, 3)
        limits = np.array([joint[5] for joint in self.joints], dtype=np.float64).reshape(n, 3)
        return KinematicTree(
            name=self.name,
            root=self.root,
            floating_base=floating_base,
            joint_names=tuple(joint[0] for joint in self.joints),
            joint_kinds=tuple(joint[1] for joint in self.joints),
            joint_parents=np.array([joint[2] for joint in self.joints], dtype=np.int64),
            joint_placements=np.array(
                [joint[3] for joint in self.joints], dtype=np.float64
            ).reshape(n, 4, 4),
            joint_axes=axes / np.linalg.norm(axes, axis=1, keepdims=True),
            lower=np.ascontiguousarray(limits[:, 0]),
            upper=np.ascontiguousarray(limits[:, 1]),
            velocity_limits=np.ascontiguousarray(limits[:, 2]),
            frame_names=tuple(frame[0] for frame in self.frames),
            frame_joints=np.array([frame[1] for frame in self.frames], dtype=np.int64),
            frame_placements=np.array(
                [frame[2] for frame in self.frames], dtype=np.float64
            ).reshape(-1, 4, 4),
            body_masses=masses,
            body_coms=coms,
            body_inertias=inertias,
        )


class _UrdfReader:
    """Walks a parsed URDF depth first from a root link into a :class:`_Builder`."""

    def __init__(self, robot: Any, source: str) -> None:
        self.robot = robot
        self.source = source
        self.links = {link.name: link for link in robot.links}
        self.children: dict[str, list[Any]] = {name: [] for name in self.links}
        parent_joint: dict[str, Any] = {}
        for joint in robot.joints:
            if joint.child in parent_joint:
                raise UrdfError(
                    f"{source}: link {joint.child!r} is the child of joints "
                    f"{parent_joint[joint.child].name!r} and {joint.name!r}; a URDF is a tree"
                )
            parent_joint[joint.child] = joint
            self.children.setdefault(joint.parent, []).append(joint)
        for joints in self.children.values():
            joints.sort(key=lambda joint: str(joint.name))
        self.roots = [name for name in self.links if name not in parent_joint]

    def tree(self, root: str | None, floating_base: bool, name: str | None) -> KinematicTree:
        """The tree below ``root`` (default the URDF's root link)."""
        if root is None:
            if len(self.roots) != 1:
                raise UrdfError(
                    f"{self.source}: expected one root link, got {len(self.roots)}: "
                    f"{', '.join(self.roots[:12])}; pick one with root="
                )
            root = self.roots[0]
        elif root not in self.links:
            known = ", ".join(sorted(self.links)[:12]) + (", …" if len(self.links) > 12 else "")
            raise UrdfError(
                f"{self.source}: root link {root!r} is not in the URDF (links: {known})"
            )
        builder = _Builder(name or str(self.robot.name), root)
        self._add_link(builder, root, -1, np.eye(4))
        # Depth first, a link's child joints sorted by name: the order of Pinocchio's URDF
        # parser (urdfdom keeps joints in a map by name), so that q and v are Pinocchio's.
        pending = [(joint, -1, np.eye(4)) for joint in reversed(self.children[root])]
        while pending:
            joint, parent, offset = pending.pop()
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
            placement = offset @ origin
            if joint.type == "fixed":
                body, link_offset = parent, placement
            else:
                body = builder.add_joint(*self._joint(joint, parent, placement))
                link_offset = np.eye(4)
            self._add_link(builder, joint.child, body, link_offset)
            pending += [
                (child, body, link_offset) for child in reversed(self.children[joint.child])
            ]
        return builder.tree(floating_base)

    def _joint(
        self, joint: Any, parent: int, placement: FloatArray
    ) -> tuple[str, str, int, FloatArray, FloatArray, tuple[float, float, float]]:
        where = f"{self.source}: joint {joint.name!r}"
        if joint.type in ("floating", "planar"):
            raise UrdfError(
                f"{where}: expected a revolute, continuous, prismatic or fixed joint, got a "
                f"{joint.type} joint, which has more than one degree of freedom (a free root "
                "link is floating_base=True)"
            )
        if joint.type not in _URDF_KINDS:
            raise UrdfError(f"{where}: unknown joint type {joint.type!r}")
        if joint.mimic is not None:
            raise UrdfError(
                f"{where}: mimics joint {joint.mimic.joint!r}; pyclik does not model mimic "
                "joints (drop the <mimic> to make it a joint of its own)"
            )
        axis = np.array([1.0, 0.0, 0.0]) if joint.axis is None else np.asarray(joint.axis, float)
        if not np.linalg.norm(axis) > 1e-9:
            raise UrdfError(f"{where}: expected a non-zero <axis>, got {axis.tolist()}")
        return (
            str(joint.name),
            _URDF_KINDS[joint.type],
            parent,
            placement,
            axis,
            _limits(joint, where),
        )

    def _add_link(self, builder: _Builder, link: str, body: int, offset: FloatArray) -> None:
        builder.add_frame(link, body, offset)
        inertial = self.links[link].inertial
        if inertial is None or inertial.mass is None:
            return
        mass = float(inertial.mass)
        if not mass >= 0.0:
            raise UrdfError(f"{self.source}: link {link!r}: expected a mass >= 0, got {mass}")
        origin = np.eye(4) if inertial.origin is None else np.asarray(inertial.origin, dtype=float)
        inertia = (
            np.zeros((3, 3)) if inertial.inertia is None else np.asarray(inertial.inertia, float)
        )
        pose = offset @ origin
        builder.add_inertial(body, mass, pose[:3, 3], pose[:3, :3], inertia)
