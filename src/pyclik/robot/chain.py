"""Kinematic model: a serial chain of revolute and prismatic joints.

A chain is stored in the form URDF uses: for each joint a fixed placement (the homogeneous
transform from the previous joint's frame, or the base, to this joint's frame at
``q = 0``) followed by the joint's motion along a unit axis of that frame (a rotation by
``q_j`` [rad] for a revolute joint, a translation by ``q_j`` [m] for a prismatic one), and
finally a fixed tool transform. DH tables are converted into that form on construction;
:mod:`pyclik.robot.urdf` reads URDF files into it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from pyclik._validation import as_array, as_choice, as_vector
from pyclik.errors import InvalidInputError
from pyclik.typing import BoolArray, FloatArray


def rot_x(angle: float) -> FloatArray:
    """Homogeneous rotation about x by ``angle`` [rad], shape (4, 4)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(angle: float) -> FloatArray:
    """Homogeneous rotation about z by ``angle`` [rad], shape (4, 4)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def translation(x: float, y: float, z: float) -> FloatArray:
    """Homogeneous translation by ``(x, y, z)`` [m], shape (4, 4)."""
    transform = np.eye(4)
    transform[:3, 3] = (x, y, z)
    return transform


@dataclass(frozen=True)
class DHRow:
    """One row of a Denavit–Hartenberg table for a revolute joint.

    The joint angle in the table is ``θ_i = q_i + theta_offset``.

    Attributes:
        a: Link length [m] (``a_{i-1}`` in modified DH, ``a_i`` in standard DH).
        alpha: Link twist [rad] (``α_{i-1}`` in modified DH, ``α_i`` in standard DH).
        d: Link offset along the joint axis [m].
        theta_offset: Constant added to the joint variable [rad].
    """

    a: float
    alpha: float
    d: float
    theta_offset: float = 0.0


_UNBOUNDED = float("inf")

DH_CONVENTIONS = ("modified", "standard")
"""Names accepted by :meth:`SerialChain.from_dh`."""

REVOLUTE = "revolute"
PRISMATIC = "prismatic"
JOINT_KINDS = (REVOLUTE, PRISMATIC)
"""Joint kinds of a chain: a rotation [rad] or a translation [m] along the joint's axis."""


@dataclass(frozen=True, eq=False)
class LinkVisual:
    """A mesh a URDF draws with one link of a chain: plain data, nothing loaded.

    The 3-D view loads the file (trimesh) and poses it from the chain's own forward
    kinematics: at ``frames[frame] @ origin``, where ``frames`` are the joint frames of
    :func:`~pyclik.robot.kinematics.forward_kinematics_kernel` and ``frame = -1`` is the
    chain's base frame.

    Attributes:
        link: The URDF link the mesh belongs to.
        frame: Index of the chain frame the link moves with (-1: the base frame).
        origin: That frame to the mesh's frame, (4, 4) [m].
        mesh: The mesh file, resolved to a path on this machine where found (``package://``
            and relative names), else as the URDF gives it.
        found: Whether ``mesh`` names an existing file.
        scale: The URDF's ``<mesh scale>`` per axis.
        colour: The URDF's material colour, RGBA in [0, 1], or None (the file's own).
    """

    link: str
    frame: int
    origin: FloatArray
    mesh: str
    found: bool
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    colour: tuple[float, float, float, float] | None = None


@dataclass(frozen=True, eq=False)
class SerialChain:
    """A serial chain of revolute and prismatic joints with joint limits.

    Build it with :meth:`from_dh` (modified or standard DH), :meth:`from_urdf`, or directly
    from placements and axes. Arrays are read-only after construction. Units of a joint's
    position, limits and speed are those of its kind: [rad], [rad/s] for a revolute joint,
    [m], [m/s] for a prismatic one.

    Attributes:
        name: Chain name, used in messages.
        joint_names: One name per joint.
        placements: Fixed transform before each joint, shape (n, 4, 4); the first one
            already includes the base transform.
        axes: Unit axis of each joint in its own frame, shape (n, 3).
        tool: Fixed transform from the last joint frame to the tool frame, shape (4, 4).
        lower: Lower position limits [rad or m], shape (n,); ``-inf`` where unlimited.
        upper: Upper position limits [rad or m], shape (n,); ``+inf`` where unlimited.
        velocity_limits: Joint speed limits [rad/s or m/s], shape (n,); ``+inf`` where
            unlimited.
        joint_kinds: :data:`REVOLUTE` or :data:`PRISMATIC` per joint.
        visuals: The meshes a URDF gives the chain's links (empty for other chains).
    """

    name: str
    joint_names: tuple[str, ...]
    placements: FloatArray
    axes: FloatArray
    tool: FloatArray
    lower: FloatArray
    upper: FloatArray
    velocity_limits: FloatArray
    dh_rows: tuple[DHRow, ...] | None = field(default=None, repr=False)
    joint_kinds: tuple[str, ...] = ()
    visuals: tuple[LinkVisual, ...] = field(default=(), repr=False)

    @classmethod
    def from_placements(
        cls,
        name: str,
        placements: Sequence[FloatArray] | FloatArray,
        axes: Sequence[Sequence[float]] | FloatArray,
        tool: FloatArray | None = None,
        *,
        joint_names: Sequence[str] | None = None,
        lower: Sequence[float] | FloatArray | None = None,
        upper: Sequence[float] | FloatArray | None = None,
        velocity_limits: Sequence[float] | FloatArray | None = None,
        dh_rows: Sequence[DHRow] | None = None,
        joint_kinds: Sequence[str] | None = None,
        visuals: Sequence[LinkVisual] = (),
    ) -> SerialChain:
        """Build a chain from per-joint placements and axes, checking every input.

        Args:
            name: Chain name.
            placements: Fixed transform before each joint, shape (n, 4, 4).
            axes: Axis of each joint in its frame, shape (n, 3); normalised here.
            tool: Transform from the last joint frame to the tool [m], default identity.
            joint_names: Default ``joint1 … jointn``.
            lower: Lower position limits [rad or m], default unlimited.
            upper: Upper position limits [rad or m], default unlimited.
            velocity_limits: Speed limits [rad/s or m/s], default unlimited.
            dh_rows: The DH table the chain came from, kept for reference.
            joint_kinds: :data:`REVOLUTE` or :data:`PRISMATIC` per joint, default all
                revolute.
            visuals: Meshes drawn with the links (:class:`LinkVisual`), for the 3-D view.

        Raises:
            InvalidInputError: On a wrong shape, a non-finite value, a zero axis, a
                non-rigid transform, ``lower > upper``, a non-positive speed limit or an
                unknown joint kind.
        """
        stacked = as_array(f"{name}.placements", placements, (None, 4, 4))
        n = stacked.shape[0]
        if n == 0:
            raise InvalidInputError(f"{name}.placements: expected at least one joint, got 0")
        for index, placement in enumerate(stacked):
            check_rigid(f"{name}.placements[{index}]", placement)
        axis_array = as_array(f"{name}.axes", axes, (n, 3))
        norms = np.linalg.norm(axis_array, axis=1)
        if np.any(norms < 1e-9):
            raise InvalidInputError(
                f"{name}.axes: expected non-zero axes, got a zero axis at joint "
                f"{int(np.argmin(norms)) + 1}"
            )
        axis_array = axis_array / norms[:, None]
        tool_array = np.eye(4) if tool is None else as_array(f"{name}.tool", tool, (4, 4))
        check_rigid(f"{name}.tool", tool_array)
        names = tuple(joint_names) if joint_names is not None else _default_names(n)
        if len(names) != n or len(set(names)) != n:
            raise InvalidInputError(
                f"{name}.joint_names: expected {n} distinct names, got {list(names)}"
            )
        lower_array, upper_array, speed_array = joint_limits(
            name, names, lower, upper, velocity_limits
        )
        for visual in visuals:
            if not -1 <= visual.frame < n:
                raise InvalidInputError(
                    f"{name}.visuals: expected the mesh of link {visual.link!r} on a frame "
                    f"from -1 (the base) to {n - 1}, got {visual.frame}"
                )
        kinds = tuple(joint_kinds) if joint_kinds is not None else (REVOLUTE,) * n
        if len(kinds) != n or any(kind not in JOINT_KINDS for kind in kinds):
            raise InvalidInputError(
                f"{name}.joint_kinds: expected {n} of {', '.join(JOINT_KINDS)}, got {list(kinds)}"
            )
        for array in (stacked, axis_array, tool_array, lower_array, upper_array, speed_array):
            array.setflags(write=False)
        return cls(
            name=name,
            joint_names=names,
            placements=stacked,
            axes=axis_array,
            tool=tool_array,
            lower=lower_array,
            upper=upper_array,
            velocity_limits=speed_array,
            dh_rows=tuple(dh_rows) if dh_rows is not None else None,
            joint_kinds=kinds,
            visuals=tuple(visuals),
        )

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        base: str,
        tip: str,
        tool: FloatArray | None = None,
        name: str | None = None,
    ) -> SerialChain:
        """The chain of a URDF file from link ``base`` to link ``tip``.

        See :func:`pyclik.robot.urdf.chain_from_urdf` (needs the ``urdf`` extra).
        """
        from pyclik.robot.urdf import chain_from_urdf

        return chain_from_urdf(path, base=base, tip=tip, tool=tool, name=name)

    @classmethod
    def from_urdf_string(
        cls,
        text: str,
        *,
        base: str,
        tip: str,
        tool: FloatArray | None = None,
        name: str | None = None,
    ) -> SerialChain:
        """The chain of a URDF document from link ``base`` to link ``tip``.

        See :func:`pyclik.robot.urdf.chain_from_urdf_string` (needs the ``urdf`` extra).
        """
        from pyclik.robot.urdf import chain_from_urdf_string

        return chain_from_urdf_string(text, base=base, tip=tip, tool=tool, name=name)

    @classmethod
    def from_dh(
        cls,
        name: str,
        rows: Sequence[DHRow],
        *,
        convention: str = "modified",
        base: FloatArray | None = None,
        tool: FloatArray | None = None,
        joint_names: Sequence[str] | None = None,
        lower: Sequence[float] | FloatArray | None = None,
        upper: Sequence[float] | FloatArray | None = None,
        velocity_limits: Sequence[float] | FloatArray | None = None,
    ) -> SerialChain:
        """Build a chain from a Denavit–Hartenberg table.

        ``"modified"`` (Craig's convention, the paper's Table I): link transform
        ``T(i−1, i) = RotX(α_{i−1}) TransX(a_{i−1}) RotZ(θ_i) TransZ(d_i)``. ``RotZ`` and
        ``TransZ`` commute, so each link is the fixed placement
        ``RotX(α) TransX(a) TransZ(d) RotZ(theta_offset)`` followed by a rotation about z.

        ``"standard"``: link transform ``A_i = RotZ(θ_i) TransZ(d_i) TransX(a_i) RotX(α_i)``.
        The joint rotation comes first, so the fixed part of link i becomes the placement of
        joint i + 1 and the last link's fixed part joins the tool transform.

        Args:
            name: Chain name.
            rows: One :class:`DHRow` per joint, base to tool.
            convention: ``"modified"`` or ``"standard"``.
            base: Transform from the world to frame 0, default identity.
            tool: Transform from the last DH frame to the tool, default identity.
            joint_names: Default ``joint1 … jointn``.
            lower: Lower position limits [rad].
            upper: Upper position limits [rad].
            velocity_limits: Speed limits [rad/s].

        Raises:
            InvalidInputError: On an unknown convention or any invalid input.
        """
        checked = _check_rows(name, rows)
        base_transform = np.eye(4) if base is None else as_array(f"{name}.base", base, (4, 4))
        tool_transform = np.eye(4) if tool is None else as_array(f"{name}.tool", tool, (4, 4))
        if as_choice("convention", convention, DH_CONVENTIONS) == "modified":
            placements = [
                rot_x(row.alpha) @ translation(row.a, 0.0, row.d) @ rot_z(row.theta_offset)
                for row in checked
            ]
            placements[0] = base_transform @ placements[0]
        else:
            links = [
                rot_z(row.theta_offset) @ translation(row.a, 0.0, row.d) @ rot_x(row.alpha)
                for row in checked
            ]
            placements = [base_transform, *links[:-1]]
            tool_transform = links[-1] @ tool_transform
        return cls.from_placements(
            name,
            placements,
            np.tile([0.0, 0.0, 1.0], (len(placements), 1)),
            tool_transform,
            joint_names=joint_names,
            lower=lower,
            upper=upper,
            velocity_limits=velocity_limits,
            dh_rows=rows,
        )

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @cached_property
    def prismatic(self) -> BoolArray:
        """Whether each joint is prismatic, (n,), read-only."""
        mask = np.array([kind == PRISMATIC for kind in self.joint_kinds], dtype=bool)
        mask.setflags(write=False)
        return mask

    @cached_property
    def kernel_axes(self) -> FloatArray:
        """The axes with each joint's kind, as the kinematics kernels take them, (n, 4).

        Columns 0–2 are :attr:`axes`, column 3 is 1.0 for a prismatic joint and 0.0 for a
        revolute one: one array carries both through every compiled kernel.
        """
        packed = np.ascontiguousarray(np.column_stack([self.axes, self.prismatic]))
        packed.setflags(write=False)
        return packed

    @property
    def first_joint_position(self) -> FloatArray:
        """Origin of the first joint's placement in the base frame [m], (3,).

        No revolute joint moves it; a prismatic first joint slides the chain from it.
        """
        result: FloatArray = self.placements[0][:3, 3].copy()
        return result

    @property
    def reach(self) -> float:
        """Upper bound on the tool's distance from :attr:`first_joint_position` [m].

        A revolute joint rotates about an axis through its own origin, so the origins are
        linked by fixed-length offsets, and a prismatic joint adds at most its largest
        travel ``max(|lower|, |upper|)``: the sum bounds the distance (infinite for an
        unlimited prismatic joint). Any target farther away is unreachable in every
        configuration.
        """
        offsets = [*self.placements[1:, :3, 3], self.tool[:3, 3]]
        travel = np.maximum(np.abs(self.lower), np.abs(self.upper))[self.prismatic]
        return float(sum(np.linalg.norm(offset) for offset in offsets) + np.sum(travel))

    def with_limits(
        self,
        *,
        lower: Sequence[float] | FloatArray | None = None,
        upper: Sequence[float] | FloatArray | None = None,
        velocity_limits: Sequence[float] | FloatArray | None = None,
    ) -> SerialChain:
        """Return a copy with some limits replaced; omitted ones are kept."""
        return SerialChain.from_placements(
            self.name,
            self.placements,
            self.axes,
            self.tool,
            joint_names=self.joint_names,
            lower=self.lower if lower is None else lower,
            upper=self.upper if upper is None else upper,
            velocity_limits=self.velocity_limits if velocity_limits is None else velocity_limits,
            dh_rows=self.dh_rows,
            joint_kinds=self.joint_kinds,
            visuals=self.visuals,
        )

    def random_configurations(self, count: int, rng: np.random.Generator) -> FloatArray:
        """``count`` configurations drawn uniformly within the limits, (count, n).

        An unlimited revolute joint (a URDF ``continuous`` one) is drawn in [−π, π], which
        covers all its poses; IK seeds and validation samples are drawn this way.

        Raises:
            InvalidInputError: A prismatic joint without limits, which has no range to draw in.
        """
        unlimited = ~(np.isfinite(self.lower) & np.isfinite(self.upper))
        if np.any(unlimited & self.prismatic):
            j = int(np.argmax(unlimited & self.prismatic))
            raise InvalidInputError(
                f"{self.name}: expected finite limits [m] on prismatic joint "
                f"{self.joint_names[j]} to draw configurations in, got "
                f"[{self.lower[j]}, {self.upper[j]}]"
            )
        low = np.where(unlimited, -np.pi, self.lower)
        high = np.where(unlimited, np.pi, self.upper)
        samples: FloatArray = rng.uniform(low, high, size=(count, self.dof))
        return samples

    def check_configuration(self, q: object, name: str = "q") -> FloatArray:
        """Return ``q`` as a finite float vector of length :attr:`dof`, or raise.

        Raises:
            InvalidInputError: Wrong length or non-finite entries; the message names the chain.
        """
        unit = "[rad or m]" if PRISMATIC in self.joint_kinds else "[rad]"
        return as_vector(f"{name} (joint positions of {self.name}) {unit}", q, self.dof)


def _default_names(n: int) -> tuple[str, ...]:
    return tuple(f"joint{i + 1}" for i in range(n))


def _check_rows(name: str, rows: Sequence[DHRow]) -> Sequence[DHRow]:
    if len(rows) == 0:
        raise InvalidInputError(f"{name}: expected at least one DH row, got none")
    for index, row in enumerate(rows):
        if not isinstance(row, DHRow):
            raise InvalidInputError(
                f"{name}: expected DHRow entries, got {type(row).__name__} at row {index + 1}"
            )
        as_vector(f"{name} DH row {index + 1}", [row.a, row.alpha, row.d, row.theta_offset], 4)
    return rows


def joint_limits(
    name: str,
    joint_names: Sequence[str],
    lower: Sequence[float] | FloatArray | None,
    upper: Sequence[float] | FloatArray | None,
    velocity_limits: Sequence[float] | FloatArray | None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Checked ``(lower, upper, velocity_limits)`` of the joints ``joint_names``; None: unlimited.

    Raises:
        InvalidInputError: Not one number per joint, ``lower > upper`` (naming the joint),
            or a speed limit that is not positive; the message starts with ``name``.
    """
    n = len(joint_names)
    lower_array = _limit_vector(f"{name}.lower", lower, n, -_UNBOUNDED)
    upper_array = _limit_vector(f"{name}.upper", upper, n, _UNBOUNDED)
    if np.any(lower_array > upper_array):
        j = int(np.argmax(lower_array > upper_array))
        raise InvalidInputError(
            f"{name}: expected lower <= upper for joint {joint_names[j]}, got "
            f"lower = {lower_array[j]}, upper = {upper_array[j]}"
        )
    speed_array = _limit_vector(f"{name}.velocity_limits", velocity_limits, n, _UNBOUNDED)
    if np.any(speed_array <= 0.0):
        raise InvalidInputError(
            f"{name}.velocity_limits: expected positive limits [rad/s or m/s], got "
            f"{speed_array.tolist()}"
        )
    return lower_array, upper_array, speed_array


def _limit_vector(
    name: str, value: Sequence[float] | FloatArray | None, n: int, default: float
) -> FloatArray:
    if value is None:
        return np.full(n, default)
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name}: expected {n} numbers, got {value!r}") from exc
    if array.shape != (n,) or np.any(np.isnan(array)):
        raise InvalidInputError(f"{name}: expected {n} numbers (±inf allowed), got {value!r}")
    return array


def check_rigid(name: str, transform: FloatArray) -> None:
    """Raise :class:`InvalidInputError` naming ``name`` unless ``transform`` is rigid.

    Rigid: an orthonormal rotation with det +1 (to 1e-9) and a last row ``[0, 0, 0, 1]``.
    """
    rotation = transform[:3, :3]
    if (
        np.max(np.abs(rotation.T @ rotation - np.eye(3))) > 1e-9
        or np.linalg.det(rotation) <= 0.0
        or np.max(np.abs(transform[3] - (0.0, 0.0, 0.0, 1.0))) > 0.0
    ):
        raise InvalidInputError(
            f"{name}: expected a rigid homogeneous transform (orthonormal rotation, "
            f"last row [0, 0, 0, 1]), got {transform.tolist()}"
        )
