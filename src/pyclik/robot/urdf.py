"""URDF import: the serial chain between two links of a URDF document.

yourdfpy (the ``urdf`` extra) parses the document; no mesh is loaded and no scene graph is
built, so a URDF whose ``package://`` meshes are not installed reads as well as one whose
are. The chain is walked from the tip link up to the base link:

- ``fixed`` joints are folded into the placement of the next moving joint (or the tool);
- ``revolute`` joints keep their ``<limit>`` lower, upper [rad] and velocity [rad/s];
- ``continuous`` joints are revolute with unlimited position, and keep their velocity limit;
- ``prismatic`` joints keep their limits in [m] and [m/s];
- ``mimic``, ``floating`` and ``planar`` joints, an unknown link, and a tip that is not
  below the base raise :class:`~pyclik.errors.UrdfError` naming the joint or link.

A joint without a velocity in its ``<limit>`` is unlimited in speed; soft limits
(``<safety_controller>``), dynamics and calibration are not used.

Before yourdfpy reads the document, all of it is checked in one place (:data:`NUMBERS`,
:data:`REQUIRED`): every number of a link, joint or material (origins, axes, limits,
inertias, shapes, mesh scales, colours) has its count of numbers, finite but for a limit's
``inf``; every attribute without a default is there; each geometry holds one shape; and
every joint's parent and child are declared links. Each problem is a
:class:`~pyclik.errors.UrdfError` naming the line and the link, joint or material.

The ``<visual>`` meshes of the links from the base to the tip are kept as plain
:class:`~pyclik.robot.chain.LinkVisual` references (file, placement on the chain's frames,
scale, colour) for the 3-D view; nothing is loaded here. A ``package://NAME/…`` file is
looked for in the folders above the URDF named NAME or holding a NAME folder, then under
``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH``; a relative one next to the URDF. Boxes,
cylinders and spheres are not kept (the view draws such links as its own links).
"""

from __future__ import annotations

import io
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from pyclik.errors import InvalidInputError, UrdfError
from pyclik.files import brief, read_text
from pyclik.robot.chain import PRISMATIC, REVOLUTE, LinkVisual, SerialChain
from pyclik.typing import FloatArray

MOVING_JOINTS = {"revolute": REVOLUTE, "continuous": REVOLUTE, "prismatic": PRISMATIC}
"""URDF joint types a chain models, and the chain's kind for each."""

UNSUPPORTED_JOINTS = ("floating", "planar")
"""URDF joint types with more than one degree of freedom, which a serial chain cannot hold."""

NUMBERS: dict[str, dict[str, tuple[int, ...]]] = {
    "origin": {"xyz": (3,), "rpy": (3,)},
    "axis": {"xyz": (3,)},
    "limit": dict.fromkeys(("lower", "upper", "velocity", "effort"), (1,)),
    "dynamics": dict.fromkeys(("damping", "friction"), (1,)),
    "mimic": dict.fromkeys(("multiplier", "offset"), (1,)),
    "calibration": dict.fromkeys(("rising", "falling"), (1,)),
    "safety_controller": dict.fromkeys(
        ("soft_lower_limit", "soft_upper_limit", "k_position", "k_velocity"), (1,)
    ),
    "mass": {"value": (1,)},
    "inertia": dict.fromkeys(("ixx", "ixy", "ixz", "iyy", "iyz", "izz"), (1,)),
    "box": {"size": (3,)},
    "cylinder": dict.fromkeys(("radius", "length"), (1,)),
    "sphere": {"radius": (1,)},
    "mesh": {"scale": (1, 3)},
    "color": {"rgba": (4,)},
}
"""Per URDF element, the attributes read as numbers and how many numbers each may hold
(space-separated; a mesh's scale is one factor for all axes or one per axis)."""

UNBOUNDED = frozenset({"limit"})
"""Elements whose numbers may be infinite (a limit of ``inf`` is no limit); all others must
be finite."""

REQUIRED: dict[str, tuple[str, ...]] = {
    "robot": ("name",),
    "link": ("name",),
    "joint": ("name",),
    "parent": ("link",),
    "child": ("link",),
    "mesh": ("filename",),
    "box": ("size",),
    "cylinder": ("radius", "length"),
    "sphere": ("radius",),
}
"""Per URDF element, the attributes it must have (they have no default)."""

SHAPES = ("box", "cylinder", "sphere", "mesh")
"""The shapes a ``<geometry>`` holds exactly one of."""


def chain_from_urdf(
    path: str | Path,
    *,
    base: str,
    tip: str,
    tool: FloatArray | None = None,
    name: str | None = None,
) -> SerialChain:
    """The chain of the URDF file ``path`` from link ``base`` to link ``tip``.

    Args:
        path: The URDF file (at most :data:`pyclik.files.MAX_FILE_BYTES`).
        base: The link whose frame is the chain's base frame.
        tip: The link whose frame, times ``tool``, is the chain's tool frame.
        tool: A fixed transform from the tip link's frame to the tool [m], default identity.
        name: The chain's name, default ``tip``.

    Raises:
        UrdfError: An unreadable or malformed file, an unknown link, a tip not below the
            base, no moving joint between them, or a joint that cannot be modelled.
    """
    source = str(path)
    robot = _parse(read_text(Path(path), "URDF"), source)
    return _chain(robot, source, base, tip, tool, name, Path(path).resolve().parent)


def chain_from_urdf_string(
    text: str,
    *,
    base: str,
    tip: str,
    tool: FloatArray | None = None,
    name: str | None = None,
    source: str = "<URDF string>",
) -> SerialChain:
    """The chain of the URDF document ``text``; as :func:`chain_from_urdf`.

    Args:
        text: The URDF document.
        base: The base link.
        tip: The tip link.
        tool: Tip link frame to tool [m], default identity.
        name: The chain's name, default ``tip``.
        source: What the messages call the document; its ``package://`` meshes are looked
            for under ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH``, its relative ones in
            the working folder.
    """
    return _chain(_parse(text, source), source, base, tip, tool, name, Path.cwd())


def _parse(text: str, source: str) -> Any:
    """The document's yourdfpy ``Robot``, after a strict XML check of our own."""
    try:
        import yourdfpy
        from lxml import etree
    except ImportError as exc:
        raise UrdfError(
            f"{source}: reading a URDF needs yourdfpy; install it with pip install 'pyclik[urdf]'"
        ) from exc
    data = text.encode("utf-8")
    # yourdfpy falls back to a recovering parser on broken XML (and only logs it), which
    # could drop joints silently: refuse the document here instead. No DTD is loaded or
    # allowed, so no entity can expand or reach outside the document.
    # Comments are dropped as yourdfpy drops them, so that the check below sees its tree.
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, load_dtd=False, remove_comments=True
    )
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise UrdfError(f"{source}: malformed XML ({exc})") from exc
    if root.getroottree().docinfo.doctype:
        raise UrdfError(f"{source}: expected a URDF without a DOCTYPE, got one")
    if root.tag != "robot":
        raise UrdfError(f"{source}: expected a <robot> document, got <{root.tag}>")
    _check_document(root, source)
    try:
        model = yourdfpy.URDF.load(
            io.BytesIO(data),
            build_scene_graph=False,
            build_collision_scene_graph=False,
            load_meshes=False,
            load_collision_meshes=False,
        )
    except (AttributeError, KeyError, TypeError, ValueError) as exc:
        raise UrdfError(f"{source}: malformed URDF ({type(exc).__name__}: {exc})") from exc
    return model.robot


def _check_document(root: Any, source: str) -> None:
    """Refuse what yourdfpy would fail on or misread, naming the link, joint or material.

    Every element of :data:`NUMBERS` in a link, joint or material has the right count of
    numbers, finite unless :data:`UNBOUNDED`; every element of :data:`REQUIRED` has its
    attributes; a geometry holds one of :data:`SHAPES`; the links and joints have unique
    names, and every joint names a declared parent and child link.
    """
    _check_element(root, source, "<robot>")
    declared: dict[str, set[str]] = {"link": set(), "joint": set()}
    for owner in root.iterchildren("link", "joint", "material"):
        name = owner.get("name")
        label = f"<{owner.tag}>" if name is None else f"{owner.tag} {name!r}"
        for element in owner.iter():
            _check_element(element, source, label)
        if owner.tag in declared:
            if name in declared[owner.tag]:
                raise UrdfError(f"{source}: line {owner.sourceline}: {label}: declared twice")
            declared[owner.tag].add(name)
    for joint in root.iterchildren("joint"):
        for end in ("parent", "child"):
            link = joint.find(end).get("link")
            if link not in declared["link"]:
                raise UrdfError(
                    f"{source}: line {joint.sourceline}: joint {joint.get('name')!r}: its {end} "
                    f"link {link!r} is not declared (no <link name={link!r}>)"
                )


def _check_element(element: Any, source: str, label: str) -> None:
    """One element of a link, joint or material (see :func:`_check_document`)."""

    def refuse(problem: str) -> UrdfError:
        return UrdfError(f"{source}: line {element.sourceline}: {label}: {problem}")

    tag = element.tag
    for attribute in REQUIRED.get(tag, ()):
        if element.get(attribute) is None:
            # The label already names a robot, link or joint; the others are inside one.
            place = "" if tag in ("robot", "link", "joint") else f"<{tag}>: "
            raise refuse(f"{place}expected a {attribute}, got none")
    for attribute, counts in NUMBERS.get(tag, {}).items():
        text = element.get(attribute)
        if text is not None and not _numbers_fit(text, counts, tag in UNBOUNDED):
            finite = "" if tag in UNBOUNDED else "finite "
            wanted = (
                f"a {finite}number"
                if counts == (1,)
                else f"{' or '.join(map(str, counts))} {finite}numbers"
            )
            raise refuse(f"<{tag}> {attribute}: expected {wanted}, got {brief(text)}")
    if tag == "joint":
        for end in ("parent", "child"):
            if element.find(end) is None:
                raise refuse(f'expected a <{end} link="…"/>, got none')
    if tag in ("visual", "collision") and element.find("geometry") is None:
        raise refuse(f"<{tag}>: expected a <geometry>, got none")
    if tag == "geometry":
        shapes = [child.tag for child in element]
        if len(shapes) != 1 or shapes[0] not in SHAPES:
            got = ", ".join(f"<{shape}>" for shape in shapes) or "none"
            raise refuse(
                f"<geometry>: expected one {', '.join(SHAPES[:-1])} or {SHAPES[-1]}, got {got}"
            )


def _numbers_fit(text: str, counts: tuple[int, ...], unbounded: bool) -> bool:
    """Whether ``text`` holds one of ``counts`` numbers: none NaN, infinite if ``unbounded``."""
    try:
        values = [float(part) for part in text.split()]
    except ValueError:
        return False
    return len(values) in counts and all(
        math.isfinite(value) or (unbounded and not math.isnan(value)) for value in values
    )


def _path_to(robot: Any, source: str, base: str, tip: str) -> list[Any]:
    """The joints from ``base`` down to ``tip``, base first."""
    links = {link.name for link in robot.links}
    for role, link in (("base", base), ("tip", tip)):
        if link not in links:
            known = ", ".join(sorted(links)[:12]) + (", …" if len(links) > 12 else "")
            raise UrdfError(f"{source}: {role} link {link!r} is not in the URDF (links: {known})")
    parent_joint: dict[str, Any] = {}
    for joint in robot.joints:
        if joint.child in parent_joint:
            raise UrdfError(
                f"{source}: link {joint.child!r} is the child of joints "
                f"{parent_joint[joint.child].name!r} and {joint.name!r}; a URDF is a tree"
            )
        parent_joint[joint.child] = joint
    path: list[Any] = []
    link = tip
    while link != base:
        if link not in parent_joint:
            raise UrdfError(
                f"{source}: tip link {tip!r} is not below base link {base!r}: going up from "
                f"{tip!r} ends at the root link {link!r} without meeting {base!r}"
            )
        if len(path) == len(robot.joints):
            raise UrdfError(f"{source}: the joints above link {tip!r} form a loop")
        joint = parent_joint[link]
        path.append(joint)
        link = joint.parent
    return path[::-1]


def _chain(
    robot: Any,
    source: str,
    base: str,
    tip: str,
    tool: FloatArray | None,
    name: str | None,
    folder: Path,
) -> SerialChain:
    path = _path_to(robot, source, base, tip)
    links = {link.name: link for link in robot.links}
    visuals = _visuals(robot, links[base], -1, np.eye(4), folder)
    placements: list[FloatArray] = []
    axes: list[FloatArray] = []
    names: list[str] = []
    kinds: list[str] = []
    lower: list[float] = []
    upper: list[float] = []
    speeds: list[float] = []
    pending = np.eye(4)
    for joint in path:
        origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
        if joint.type == "fixed":
            pending = pending @ origin
            visuals += _visuals(robot, links[joint.child], len(placements) - 1, pending, folder)
            continue
        where = f"{source}: joint {joint.name!r}"
        if joint.type in UNSUPPORTED_JOINTS:
            raise UrdfError(
                f"{where}: expected a revolute, continuous, prismatic or fixed joint, got a "
                f"{joint.type} joint, which has more than one degree of freedom"
            )
        if joint.type not in MOVING_JOINTS:
            raise UrdfError(f"{where}: unknown joint type {joint.type!r}")
        if joint.mimic is not None:
            raise UrdfError(
                f"{where}: mimics joint {joint.mimic.joint!r}; pyclik does not model mimic "
                "joints (pick a tip above it, or drop the <mimic>)"
            )
        low, high, speed = _limits(joint, where)
        placements.append(pending @ origin)
        pending = np.eye(4)
        axes.append(np.asarray(joint.axis, dtype=float))
        names.append(str(joint.name))
        kinds.append(MOVING_JOINTS[joint.type])
        lower.append(low)
        upper.append(high)
        speeds.append(speed)
        visuals += _visuals(robot, links[joint.child], len(placements) - 1, np.eye(4), folder)
    if not placements:
        raise UrdfError(
            f"{source}: expected at least one moving joint between link {base!r} and link "
            f"{tip!r}, got only fixed joints"
        )
    try:
        return SerialChain.from_placements(
            name or tip,
            placements,
            np.array(axes),
            pending if tool is None else pending @ tool,
            joint_names=names,
            lower=lower,
            upper=upper,
            velocity_limits=speeds,
            joint_kinds=kinds,
            visuals=visuals,
        )
    except InvalidInputError as exc:
        raise UrdfError(f"{source}: chain {base!r} → {tip!r}: {exc}") from exc


def _limits(joint: Any, where: str) -> tuple[float, float, float]:
    """``(lower, upper, velocity)`` of a moving joint from its ``<limit>``."""
    limit = joint.limit
    if joint.type == "continuous":
        speed = None if limit is None else limit.velocity
        return -np.inf, np.inf, np.inf if speed is None else float(speed)
    if limit is None:
        raise UrdfError(f"{where}: a {joint.type} joint needs a <limit>, got none")
    # The URDF specification's defaults for a <limit> without lower or upper.
    low = 0.0 if limit.lower is None else float(limit.lower)
    high = 0.0 if limit.upper is None else float(limit.upper)
    speed = np.inf if limit.velocity is None else float(limit.velocity)
    if not low <= high:
        raise UrdfError(f"{where}: expected lower <= upper in its <limit>, got {low} > {high}")
    if not speed > 0.0:
        raise UrdfError(f"{where}: expected a positive velocity in its <limit>, got {speed}")
    return low, high, speed


def _visuals(
    robot: Any, link: Any, frame: int, offset: FloatArray, folder: Path
) -> list[LinkVisual]:
    """The mesh visuals of ``link``, which sits at ``offset`` on chain frame ``frame``."""
    colours = {m.name: m.color for m in robot.materials if m.color is not None}
    visuals = []
    for visual in link.visuals:
        mesh = visual.geometry.mesh if visual.geometry is not None else None
        if mesh is None:
            continue
        origin = np.eye(4) if visual.origin is None else np.asarray(visual.origin, dtype=float)
        scale = np.ones(3) if mesh.scale is None else np.broadcast_to(mesh.scale, 3)
        material = visual.material
        colour = None
        if material is not None:
            colour = material.color if material.color is not None else colours.get(material.name)
        path, found = _mesh_file(str(mesh.filename), folder)
        visuals.append(
            LinkVisual(
                link=str(link.name),
                frame=frame,
                origin=offset @ origin,
                mesh=path,
                found=found,
                scale=(float(scale[0]), float(scale[1]), float(scale[2])),
                colour=None if colour is None else _rgba(colour.rgba),
            )
        )
    return visuals


def _mesh_file(name: str, folder: Path) -> tuple[str, bool]:
    """``name`` of a URDF in ``folder`` as a file on this machine, and whether it exists."""
    if name.startswith("package://"):
        package, _, rest = name.removeprefix("package://").partition("/")
        candidates = [root / rest for root in _package_folders(package, folder)]
    else:
        path = Path(name.removeprefix("file://"))
        candidates = [path if path.is_absolute() else folder / path]
    for candidate in candidates:
        if candidate.is_file():
            return str(candidate.resolve()), True
    return name, False


def _package_folders(package: str, folder: Path) -> list[Path]:
    """Where the files of ROS package ``package`` may be, nearest first.

    A URDF usually sits inside its description package (``NAME/urdf/robot.urdf``) or
    beside it; installed packages are under ``ROS_PACKAGE_PATH`` (ROS 1) or
    ``AMENT_PREFIX_PATH``'s ``share`` folders (ROS 2). A candidate is only used where it
    holds the file asked for.
    """
    above = [folder, *folder.parents]
    found = [p for p in above if p.name == package] + [p / package for p in above]
    for root in filter(None, os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep)):
        found += [Path(root), Path(root) / package]
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        found.append(Path(prefix) / "share" / package)
    return found


def _rgba(values: Any) -> tuple[float, float, float, float]:
    red, green, blue, alpha = (float(value) for value in values)
    return red, green, blue, alpha
