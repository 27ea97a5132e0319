"""Compiled kinematics of a :class:`~pyclik.robot.tree.KinematicTree`: plain arrays in and out.

These kernels are the per-step hot path: they do no checking, allocate nothing, take frame
indices (never names) and write into arrays the caller owns, so a compiled stack kernel can
call them once per task per step with no Python in between. The tree's Python API
(:meth:`~pyclik.robot.tree.KinematicTree.frame_pose` and the others) checks its input and
calls them; :mod:`pyclik.robot.tree_reference` computes the same quantities in plain numpy,
to be read and to hold these to.

Data layout (the tree's ``kernel_*`` arrays), for ``n`` one-degree-of-freedom joints and
``m`` frames:

- ``joint_parents`` (n,) int64: the parent joint of each joint, -1 for the root body;
  parents come before their children (``joint_parents[j] < j``);
- ``joint_placements`` (n, 4, 4): the parent joint's frame (after its motion) to this
  joint's frame at zero motion;
- ``joint_axes`` (n, 4): the unit axis in the joint's own frame, and 1.0 in column 3 for a
  prismatic joint (0.0 for a revolute or continuous one);
- ``frame_joints`` (m,) int64 and ``frame_placements`` (m, 4, 4): the joint each frame
  moves with (-1: the root body) and the frame's fixed pose in that joint's frame;
- ``body_masses`` (n + 1,) [kg] and ``body_coms`` (n + 1, 3) [m]: the mass moving with
  each joint and its centre in the joint's frame; entry ``n`` is the root body's.

The one pass (:func:`forward_pass`) writes ``joint_poses`` (n + 1, 4, 4), the world pose
of each joint after its motion with the root body's pose last, and ``frame_poses`` (m, 4, 4).
Because the root body is entry ``n``, index -1 reads it: a parent or frame joint of -1 needs
no special case.

Configuration and velocity: ``q`` (n_q,), ``v`` (n_v,). With a fixed base ``n_q = n_v = n``.
With a floating base (``floating``) they follow Pinocchio's free-flyer: ``q = [x, y, z, qx,
qy, qz, qw, joints…]`` (the root body's position [m] and unit quaternion in the world) and
``v = [linear, angular, joint rates…]``, the root body's twist in its own frame (its
origin's velocity [m/s] and its angular velocity [rad/s], both in the root body's axes).

Jacobians are those of Pinocchio's ``LOCAL_WORLD_ALIGNED``, as the serial chain's
:func:`~pyclik.robot.kinematics.jacobian_kernel`: ``J v = [ṗ; ω]``, the velocity of the
frame's origin and its angular velocity, both in the world frame, linear rows first.
"""

from __future__ import annotations

import math

import numpy as np

from pyclik._jit import inline_jit, jit, no_allocation_jit
from pyclik.typing import FloatArray, IntArray

BASE_CONFIGURATION = 7
"""Entries of ``q`` a floating base takes: position [m], then a quaternion (x, y, z, w)."""

BASE_VELOCITY = 6
"""Entries of ``v`` a floating base takes: linear [m/s], then angular [rad/s] velocity."""


@inline_jit
def _compose(first: FloatArray, second: FloatArray, out: FloatArray) -> None:
    """``out = first @ second`` for two rigid transforms; ``out`` is neither of them."""
    for a in range(3):
        for b in range(4):
            value = first[a, 0] * second[0, b] + first[a, 1] * second[1, b]
            value += first[a, 2] * second[2, b]
            out[a, b] = value + (first[a, 3] if b == 3 else 0.0)
    out[3, 0] = out[3, 1] = out[3, 2] = 0.0
    out[3, 3] = 1.0


@inline_jit
def _move_along_axis(pose: FloatArray, axis: FloatArray, value: float) -> None:
    """Follow ``pose`` by its joint's motion in place: ``value`` [rad or m] along ``axis``.

    A prismatic joint (``axis[3] != 0``) slides the origin along the world axis; any other
    turns the rotation columns by Rodrigues' ``R = c I + s [u]× + (1 − c) u uᵀ``.
    """
    x, y, z = axis[0], axis[1], axis[2]
    if axis[3] != 0.0:
        for a in range(3):
            pose[a, 3] += value * (pose[a, 0] * x + pose[a, 1] * y + pose[a, 2] * z)
        return
    c, s = math.cos(value), math.sin(value)
    t = 1.0 - c
    r00, r01, r02 = c + x * x * t, x * y * t - z * s, x * z * t + y * s
    r10, r11, r12 = y * x * t + z * s, c + y * y * t, y * z * t - x * s
    r20, r21, r22 = z * x * t - y * s, z * y * t + x * s, c + z * z * t
    for a in range(3):
        p0, p1, p2 = pose[a, 0], pose[a, 1], pose[a, 2]
        pose[a, 0] = p0 * r00 + p1 * r10 + p2 * r20
        pose[a, 1] = p0 * r01 + p1 * r11 + p2 * r21
        pose[a, 2] = p0 * r02 + p1 * r12 + p2 * r22


@inline_jit
def base_pose(q: FloatArray, pose: FloatArray) -> None:
    """The floating base's pose from ``q[:7]``; the quaternion is normalised here."""
    norm = math.sqrt(q[3] * q[3] + q[4] * q[4] + q[5] * q[5] + q[6] * q[6])
    x, y, z, w = q[3] / norm, q[4] / norm, q[5] / norm, q[6] / norm
    pose[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    pose[0, 1] = 2.0 * (x * y - z * w)
    pose[0, 2] = 2.0 * (x * z + y * w)
    pose[1, 0] = 2.0 * (x * y + z * w)
    pose[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    pose[1, 2] = 2.0 * (y * z - x * w)
    pose[2, 0] = 2.0 * (x * z - y * w)
    pose[2, 1] = 2.0 * (y * z + x * w)
    pose[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    pose[0, 3], pose[1, 3], pose[2, 3] = q[0], q[1], q[2]
    pose[3, 0] = pose[3, 1] = pose[3, 2] = 0.0
    pose[3, 3] = 1.0


@jit
def forward_pass(
    q: FloatArray,
    floating: bool,
    joint_parents: IntArray,
    joint_placements: FloatArray,
    joint_axes: FloatArray,
    frame_joints: IntArray,
    frame_placements: FloatArray,
    joint_poses: FloatArray,
    frame_poses: FloatArray,
) -> None:
    """The world pose of every joint and every frame at ``q``, in one pass.

    Args:
        q: Configuration, (n_q,): with a floating base the base pose first (module doc).
        floating: Whether the root body is a floating base.
        joint_parents: Parent joint of each joint, -1 for the root body, (n,).
        joint_placements: Parent joint frame to joint frame at zero motion, (n, 4, 4).
        joint_axes: Unit axis and prismatic flag per joint, (n, 4).
        frame_joints: Joint each frame moves with, -1 for the root body, (m,).
        frame_placements: Each frame's pose in its joint's frame, (m, 4, 4).
        joint_poses: Output, (n + 1, 4, 4): each joint's world pose after its motion, the
            root body's last.
        frame_poses: Output, (m, 4, 4): each frame's world pose.
    """
    joint_pass(q, floating, joint_parents, joint_placements, joint_axes, joint_poses)
    for f in range(frame_joints.shape[0]):
        frame_pose(f, frame_joints, frame_placements, joint_poses, frame_poses[f])


@inline_jit
def forward_pass_of(
    q: FloatArray,
    floating: bool,
    joint_parents: IntArray,
    joint_placements: FloatArray,
    joint_axes: FloatArray,
    frame_joints: IntArray,
    frame_placements: FloatArray,
    frames: IntArray,
    joint_poses: FloatArray,
    frame_poses: FloatArray,
) -> None:
    """:func:`forward_pass` for the listed ``frames`` only (k,): the others are not written.

    For a caller that reads a few frames of many (a humanoid's step reads four of sixty,
    whose composition would cost as much as the joints'); each pose as the full pass's.
    """
    joint_pass(q, floating, joint_parents, joint_placements, joint_axes, joint_poses)
    for f in frames:
        frame_pose(f, frame_joints, frame_placements, joint_poses, frame_poses[f])


@inline_jit
def joint_pass(
    q: FloatArray,
    floating: bool,
    joint_parents: IntArray,
    joint_placements: FloatArray,
    joint_axes: FloatArray,
    joint_poses: FloatArray,
) -> None:
    """The joints' part of :func:`forward_pass`: every joint's world pose, no frame's.

    For a caller that needs a few frames only (:func:`frame_pose` each).
    """
    n = joint_parents.shape[0]
    root = joint_poses[n]
    offset = 0
    if floating:
        base_pose(q, root)
        offset = BASE_CONFIGURATION
    else:
        for a in range(4):
            for b in range(4):
                root[a, b] = 1.0 if a == b else 0.0
    for j in range(n):
        pose = joint_poses[j]
        _compose(joint_poses[joint_parents[j]], joint_placements[j], pose)
        _move_along_axis(pose, joint_axes[j], q[offset + j])


@inline_jit
def frame_pose(
    frame: int,
    frame_joints: IntArray,
    frame_placements: FloatArray,
    joint_poses: FloatArray,
    pose: FloatArray,
) -> None:
    """Frame ``frame``'s world pose from a pass's joint poses into ``pose`` (4, 4)."""
    _compose(joint_poses[frame_joints[frame]], frame_placements[frame], pose)


@inline_jit
def _joint_column(
    j: int, px: float, py: float, pz: float, joint_axes: FloatArray, joint_poses: FloatArray
) -> tuple[float, float, float, float, float, float]:
    """Joint ``j``'s column for the point ``p``: ``[z × (p − p_j); z]``, ``[z; 0]`` if prismatic.

    Siciliano et al., *Robotics*, eq. 3.30, with ``z`` the joint's axis in the world frame.
    """
    zx, zy, zz = _world_axis(j, joint_axes, joint_poses)
    if joint_axes[j, 3] != 0.0:
        return zx, zy, zz, 0.0, 0.0, 0.0
    pose = joint_poses[j]
    lx, ly, lz = px - pose[0, 3], py - pose[1, 3], pz - pose[2, 3]
    return zy * lz - zz * ly, zz * lx - zx * lz, zx * ly - zy * lx, zx, zy, zz


@inline_jit
def _world_axis(
    j: int, joint_axes: FloatArray, joint_poses: FloatArray
) -> tuple[float, float, float]:
    """Joint ``j``'s axis in the world frame, ``z = R_j u_j``."""
    pose = joint_poses[j]
    axis = joint_axes[j]
    return (
        pose[0, 0] * axis[0] + pose[0, 1] * axis[1] + pose[0, 2] * axis[2],
        pose[1, 0] * axis[0] + pose[1, 1] * axis[1] + pose[1, 2] * axis[2],
        pose[2, 0] * axis[0] + pose[2, 1] * axis[1] + pose[2, 2] * axis[2],
    )


@inline_jit
def add_point_jacobian(
    px: float,
    py: float,
    pz: float,
    joint: int,
    weight: float,
    floating: bool,
    joint_parents: IntArray,
    joint_axes: FloatArray,
    joint_poses: FloatArray,
    jacobian: FloatArray,
) -> None:
    """Add ``weight`` times the Jacobian of the point ``p`` moving with ``joint`` to ``jacobian``.

    The point's linear rows go to rows 0–2; a (6, n_v) ``jacobian`` also gets the body's
    angular rows 3–5. Only ``joint`` and its ancestors have non-zero columns. A floating
    base's columns map its body twist ``(ν, ω)`` to ``ṗ = R_b ν + (R_b ω) × (p − p_b)``
    and ``ω_world = R_b ω``.
    """
    n = joint_parents.shape[0]
    offset = BASE_VELOCITY if floating else 0
    angular = jacobian.shape[0] == 6
    j = joint
    while j >= 0:
        lx, ly, lz, ax, ay, az = _joint_column(j, px, py, pz, joint_axes, joint_poses)
        column = offset + j
        jacobian[0, column] += weight * lx
        jacobian[1, column] += weight * ly
        jacobian[2, column] += weight * lz
        if angular:
            jacobian[3, column] += weight * ax
            jacobian[4, column] += weight * ay
            jacobian[5, column] += weight * az
        j = joint_parents[j]
    if not floating:
        return
    base = joint_poses[n]
    lever = (px - base[0, 3], py - base[1, 3], pz - base[2, 3])
    for b in range(3):
        rx, ry, rz = base[0, b], base[1, b], base[2, b]
        jacobian[0, b] += weight * rx
        jacobian[1, b] += weight * ry
        jacobian[2, b] += weight * rz
        # (R_b e_b) × (p − p_b): the base turning about its own axis b.
        jacobian[0, 3 + b] += weight * (ry * lever[2] - rz * lever[1])
        jacobian[1, 3 + b] += weight * (rz * lever[0] - rx * lever[2])
        jacobian[2, 3 + b] += weight * (rx * lever[1] - ry * lever[0])
        if angular:
            jacobian[3, 3 + b] += weight * rx
            jacobian[4, 3 + b] += weight * ry
            jacobian[5, 3 + b] += weight * rz


@inline_jit
def _zero(matrix: FloatArray) -> None:
    for a in range(matrix.shape[0]):
        for b in range(matrix.shape[1]):
            matrix[a, b] = 0.0


@no_allocation_jit
def frame_jacobian(
    frame: int,
    floating: bool,
    joint_parents: IntArray,
    joint_axes: FloatArray,
    frame_joints: IntArray,
    joint_poses: FloatArray,
    frame_poses: FloatArray,
    jacobian: FloatArray,
) -> None:
    """The geometric Jacobian of ``frame`` in the world frame, from one :func:`forward_pass`.

    Args:
        frame: The frame's index.
        floating: Whether the root body is a floating base.
        joint_parents: Parent joint of each joint, (n,).
        joint_axes: Unit axis and prismatic flag per joint, (n, 4).
        frame_joints: Joint each frame moves with, (m,).
        joint_poses: The pass's joint poses, (n + 1, 4, 4).
        frame_poses: The pass's frame poses, (m, 4, 4).
        jacobian: Output, (6, n_v): ``J v = [ṗ; ω]`` of the frame, world frame.
    """
    pose = frame_poses[frame]
    _zero(jacobian)
    add_point_jacobian(
        pose[0, 3],
        pose[1, 3],
        pose[2, 3],
        frame_joints[frame],
        1.0,
        floating,
        joint_parents,
        joint_axes,
        joint_poses,
        jacobian,
    )


@no_allocation_jit
def relative_pose(frame_a: int, frame_b: int, frame_poses: FloatArray, pose: FloatArray) -> None:
    """The pose of frame B in frame A, ``T_A⁻¹ T_B``, into ``pose`` (4, 4)."""
    a = frame_poses[frame_a]
    b = frame_poses[frame_b]
    for r in range(3):
        for c in range(4):
            value = a[0, r] * b[0, c] + a[1, r] * b[1, c] + a[2, r] * b[2, c]
            if c == 3:
                value -= a[0, r] * a[0, 3] + a[1, r] * a[1, 3] + a[2, r] * a[2, 3]
            pose[r, c] = value
    pose[3, 0] = pose[3, 1] = pose[3, 2] = 0.0
    pose[3, 3] = 1.0


@no_allocation_jit
def relative_jacobian(
    frame_a: int,
    frame_b: int,
    floating: bool,
    joint_parents: IntArray,
    joint_axes: FloatArray,
    frame_joints: IntArray,
    joint_poses: FloatArray,
    frame_poses: FloatArray,
    jacobian: FloatArray,
) -> None:
    """The Jacobian of frame B relative to frame A, expressed in frame A.

    With ``T_AB = (p_AB, R_AB)`` the pose of B in A (:func:`relative_pose`), ``J v =
    [ṗ_AB; ω_AB]`` where ``Ṙ_AB = [ω_AB]× R_AB``: the velocity of B's origin and B's
    angular velocity as an observer fixed to A sees them, in A's axes. In terms of the
    world Jacobians, ``J = R_Aᵀ [J_B,v − J_A,v + [p_B − p_A]× J_A,ω; J_B,ω − J_A,ω]``.

    A joint that moves both frames moves neither relative to the other (its columns
    cancel, the floating base's too), so only the joints between them, on the path up from
    B to the frames' deepest common joint and down to A, have columns: ``+R_Aᵀ c_j`` on
    B's side and ``−R_Aᵀ c_j`` on A's, with ``c_j`` joint j's world column at B's origin.
    Parents come before their children, so the walk up both branches at once meets at
    that common joint by always stepping the larger index.

    Args:
        frame_a: Index of the frame B is seen from.
        frame_b: Index of the frame that moves.
        floating: Whether the root body is a floating base (its columns stay zero).
        joint_parents: Parent joint of each joint, (n,).
        joint_axes: Unit axis and prismatic flag per joint, (n, 4).
        frame_joints: Joint each frame moves with, (m,).
        joint_poses: The pass's joint poses, (n + 1, 4, 4).
        frame_poses: The pass's frame poses, (m, 4, 4).
        jacobian: Output, (6, n_v).
    """
    offset = BASE_VELOCITY if floating else 0
    _zero(jacobian)
    rotation = frame_poses[frame_a]
    target = frame_poses[frame_b]
    px, py, pz = target[0, 3], target[1, 3], target[2, 3]
    on_a, on_b = frame_joints[frame_a], frame_joints[frame_b]
    while on_a != on_b:
        if on_a > on_b:
            j, sign = on_a, -1.0
            on_a = joint_parents[on_a]
        else:
            j, sign = on_b, 1.0
            on_b = joint_parents[on_b]
        column = _joint_column(j, px, py, pz, joint_axes, joint_poses)
        for half in range(2):
            x, y, z = column[3 * half], column[3 * half + 1], column[3 * half + 2]
            for r in range(3):
                jacobian[3 * half + r, offset + j] = sign * (
                    rotation[0, r] * x + rotation[1, r] * y + rotation[2, r] * z
                )


@inline_jit
def _body_com(
    body: int, body_coms: FloatArray, joint_poses: FloatArray
) -> tuple[float, float, float]:
    """The world position [m] of ``body``'s centre of mass."""
    pose = joint_poses[body]
    c = body_coms[body]
    return (
        pose[0, 0] * c[0] + pose[0, 1] * c[1] + pose[0, 2] * c[2] + pose[0, 3],
        pose[1, 0] * c[0] + pose[1, 1] * c[1] + pose[1, 2] * c[2] + pose[1, 3],
        pose[2, 0] * c[0] + pose[2, 1] * c[1] + pose[2, 2] * c[2] + pose[2, 3],
    )


@inline_jit
def _moving_mass(floating: bool, body_masses: FloatArray) -> float:
    """The mass that moves with ``q`` [kg]: a fixed root body is part of the world."""
    n = body_masses.shape[0] - 1
    total = 0.0
    for body in range(n + 1 if floating else n):
        total += body_masses[body]
    return total


@no_allocation_jit
def center_of_mass(
    floating: bool,
    body_masses: FloatArray,
    body_coms: FloatArray,
    joint_poses: FloatArray,
    com: FloatArray,
) -> None:
    """The centre of mass [m] of the moving bodies, world frame, into ``com`` (3,).

    A fixed root body is part of the world and is not counted (as Pinocchio's
    ``centerOfMass``); a floating one is. NaN where the moving bodies have no mass.

    Args:
        floating: Whether the root body is a floating base.
        body_masses: Mass moving with each joint, the root body's last, (n + 1,) [kg].
        body_coms: Each body's centre of mass in its joint's frame, (n + 1, 3) [m].
        joint_poses: The pass's joint poses, (n + 1, 4, 4).
        com: Output, (3,) [m].
    """
    n = body_masses.shape[0] - 1
    total = _moving_mass(floating, body_masses)
    com[0] = com[1] = com[2] = 0.0
    for body in range(n + 1 if floating else n):
        mass = body_masses[body]
        if mass == 0.0:
            continue
        cx, cy, cz = _body_com(body, body_coms, joint_poses)
        com[0] += mass * cx
        com[1] += mass * cy
        com[2] += mass * cz
    for a in range(3):
        com[a] /= total


@no_allocation_jit
def com_jacobian(
    floating: bool,
    joint_parents: IntArray,
    joint_axes: FloatArray,
    body_masses: FloatArray,
    body_coms: FloatArray,
    joint_poses: FloatArray,
    jacobian: FloatArray,
    subtree_shares: FloatArray,
) -> None:
    """The Jacobian of :func:`center_of_mass`, ``ċ = J v``, into ``jacobian`` (3, n_v).

    The mass-weighted mean of the bodies' centre-of-mass Jacobians, ``J = Σ m_k J_k / M``,
    summed per joint over the bodies it moves (its subtree, as Pinocchio's
    ``jacobianCenterOfMass``): with ``W_j = Σ m_k / M`` and ``s_j = Σ m_k c_k / M`` over the
    subtree, joint j's column is ``z_j × (s_j − W_j p_j)``, or ``W_j z_j`` if prismatic
    (Siciliano et al., *Robotics*, eq. 3.30, summed), and the base's ``W R_b`` and ``(R_b
    e_b) × (s − W p_b)`` over every body. One pass up the tree from the leaves (children
    come after their parents): each joint's sums are whole when it is reached, and added
    to its parent's.

    Args:
        floating: Whether the root body is a floating base.
        joint_parents: Parent joint of each joint, (n,).
        joint_axes: Unit axis and prismatic flag per joint, (n, 4).
        body_masses: Mass moving with each joint, the root body's last, (n + 1,) [kg].
        body_coms: Each body's centre of mass in its joint's frame, (n + 1, 3) [m].
        joint_poses: The pass's joint poses, (n + 1, 4, 4).
        jacobian: Output, (3, n_v); joint j's column holds ``s_j`` until j is reached.
        subtree_shares: Scratch, at least (n,): each joint's ``W_j`` as it is summed.
    """
    n = body_masses.shape[0] - 1
    total = _moving_mass(floating, body_masses)
    offset = BASE_VELOCITY if floating else 0
    _zero(jacobian)
    for j in range(n):
        share = body_masses[j] / total
        cx, cy, cz = _body_com(j, body_coms, joint_poses)
        column = offset + j
        jacobian[0, column] = share * cx
        jacobian[1, column] = share * cy
        jacobian[2, column] = share * cz
        subtree_shares[j] = share
    # The root body's sums: the floating base's own mass, and every joint's subtree.
    root_share = 0.0
    rx = ry = rz = 0.0
    if floating:
        root_share = body_masses[n] / total
        cx, cy, cz = _body_com(n, body_coms, joint_poses)
        rx, ry, rz = root_share * cx, root_share * cy, root_share * cz
    for step in range(n):
        j = n - 1 - step
        column = offset + j
        share = subtree_shares[j]
        sx, sy, sz = jacobian[0, column], jacobian[1, column], jacobian[2, column]
        parent = joint_parents[j]
        if parent >= 0:
            above = offset + parent
            jacobian[0, above] += sx
            jacobian[1, above] += sy
            jacobian[2, above] += sz
            subtree_shares[parent] += share
        else:
            root_share += share
            rx, ry, rz = rx + sx, ry + sy, rz + sz
        zx, zy, zz = _world_axis(j, joint_axes, joint_poses)
        if joint_axes[j, 3] != 0.0:
            jacobian[0, column] = share * zx
            jacobian[1, column] = share * zy
            jacobian[2, column] = share * zz
            continue
        pose = joint_poses[j]
        lx, ly, lz = sx - share * pose[0, 3], sy - share * pose[1, 3], sz - share * pose[2, 3]
        jacobian[0, column] = zy * lz - zz * ly
        jacobian[1, column] = zz * lx - zx * lz
        jacobian[2, column] = zx * ly - zy * lx
    if not floating:
        return
    base = joint_poses[n]
    lx = rx - root_share * base[0, 3]
    ly = ry - root_share * base[1, 3]
    lz = rz - root_share * base[2, 3]
    for b in range(3):
        ax, ay, az = base[0, b], base[1, b], base[2, b]
        jacobian[0, b] = root_share * ax
        jacobian[1, b] = root_share * ay
        jacobian[2, b] = root_share * az
        # (R_b e_b) × (s − W p_b): the base turning about its own axis b.
        jacobian[0, 3 + b] = ay * lz - az * ly
        jacobian[1, 3 + b] = az * lx - ax * lz
        jacobian[2, 3 + b] = ax * ly - ay * lx


def pass_buffers(joints: int, frames: int) -> tuple[FloatArray, FloatArray]:
    """Empty ``(joint_poses, frame_poses)`` for :func:`forward_pass`: (n + 1, 4, 4), (m, 4, 4)."""
    return np.empty((joints + 1, 4, 4)), np.empty((frames, 4, 4))
