"""Collision meshes: their vertices, and the capsule that bounds them, fitted once and cached.

A link's collision mesh is reduced to one bounding capsule (:func:`bounding_capsule`), which
the distance kernels can handle at every step. Only the vertices are read, with numpy: STL
(binary and ASCII), OBJ (its ``v`` lines) and Collada (``.dae``, through pycollada, which
the ``test`` extra installs). A fit is computed once per mesh content, scale and
:data:`FIT_VERSION` and kept in a small JSON file under :func:`capsule_cache_dir`; a cache
that cannot be read or written costs only the time of fitting again.

Every problem with a mesh (missing, unreadable, empty, malformed, of an unknown format, or
a Collada file without pycollada) is a one-line :class:`~pyclik.errors.UrdfError` naming
the file; the URDF reader adds the link (:mod:`pyclik.robot.collision`).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import tempfile
from pathlib import Path

import numpy as np

from pyclik.errors import ConfigError, UrdfError
from pyclik.files import read_bytes
from pyclik.typing import FloatArray

MAX_MESH_BYTES = 64 << 20
"""Largest mesh file read [bytes] (64 MiB): collision meshes are kilobytes to a few MB."""

FIT_VERSION = 1
"""Version of :func:`bounding_capsule`, part of every cache key: a changed fit is refitted."""

MESH_FORMATS = (".stl", ".obj", ".dae")
"""The mesh file suffixes read (any case)."""

_BINARY_STL_HEADER = 84
_BINARY_STL_TRIANGLE = np.dtype(
    [("normal", "<f4", (3,)), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")]
)
_NUMBER = r"([-+0-9.eEinfINFaA]+)"
_STL_VERTEX = re.compile(rf"vertex\s+{_NUMBER}\s+{_NUMBER}\s+{_NUMBER}".encode())


def read_vertices(path: Path) -> FloatArray:
    """The vertices of the mesh file ``path``, (k, 3), in the file's units.

    Raises:
        UrdfError: Naming the file: missing or unreadable, of an unknown format, malformed,
            without vertices or with non-finite ones, or Collada without pycollada.
    """
    return _vertices(_mesh_bytes(path), path)


def _mesh_bytes(path: Path) -> bytes:
    """The content of the mesh file ``path``, of a format :func:`read_vertices` reads."""
    if path.suffix.lower() not in MESH_FORMATS:
        raise UrdfError(
            f"{path}: expected a mesh of format {', '.join(MESH_FORMATS)}, got "
            f"{path.suffix or 'no suffix'}"
        )
    try:
        return read_bytes(path, MAX_MESH_BYTES, "mesh")
    except ConfigError as exc:
        raise UrdfError(str(exc)) from exc


def _vertices(data: bytes, path: Path) -> FloatArray:
    """The vertices of ``data``, the content of mesh file ``path``, checked."""
    suffix = path.suffix.lower()
    if suffix == ".stl":
        vertices = _stl_vertices(data, path)
    elif suffix == ".obj":
        vertices = _obj_vertices(data, path)
    else:
        vertices = _collada_vertices(data, path)
    if len(vertices) == 0:
        raise UrdfError(f"{path}: the mesh has no vertices")
    if not np.all(np.isfinite(vertices)):
        raise UrdfError(f"{path}: the mesh has non-finite vertex coordinates")
    return vertices


def _stl_vertices(data: bytes, path: Path) -> FloatArray:
    """An STL's vertices: binary when its size is that of its triangle count, else ASCII.

    Exporters often begin a binary file's header with ``solid`` too, so the size decides.
    """
    if len(data) >= _BINARY_STL_HEADER:
        count = int(np.frombuffer(data, "<u4", 1, 80)[0])
        if len(data) == _BINARY_STL_HEADER + count * _BINARY_STL_TRIANGLE.itemsize:
            triangles = np.frombuffer(data, _BINARY_STL_TRIANGLE, count, _BINARY_STL_HEADER)
            return np.asarray(triangles["vertices"], dtype=np.float64).reshape(-1, 3)
    if not data.lstrip().startswith(b"solid"):
        raise UrdfError(
            f"{path}: expected a binary STL (84 + 50 bytes per triangle) or an ASCII STL "
            f"starting with 'solid', got {len(data):,} bytes of neither"
        )
    try:
        return np.array(_STL_VERTEX.findall(data), dtype=np.float64).reshape(-1, 3)
    except ValueError as exc:
        raise UrdfError(f"{path}: malformed ASCII STL vertex ({exc})") from exc


def _obj_vertices(data: bytes, path: Path) -> FloatArray:
    """An OBJ's ``v x y z [w]`` lines; faces, normals and materials are not needed."""
    rows = []
    for number, line in enumerate(data.splitlines(), start=1):
        fields = line.split()
        if not fields or fields[0] != b"v":
            continue
        try:
            rows.append([float(value) for value in fields[1:4]])
        except ValueError as exc:
            raise UrdfError(f"{path}: line {number}: malformed vertex ({exc})") from exc
        if len(rows[-1]) != 3:
            raise UrdfError(f"{path}: line {number}: expected 3 vertex coordinates")
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def _collada_vertices(data: bytes, path: Path) -> FloatArray:
    """A Collada scene's vertices with its nodes' transforms and its unit applied."""
    try:
        import collada
    except ImportError as exc:
        raise UrdfError(
            f"{path}: reading a Collada mesh needs pycollada; install it with pip install "
            "pycollada (or convert the mesh to STL)"
        ) from exc
    try:
        document = collada.Collada(io.BytesIO(data), ignore=[collada.common.DaeUnsupportedError])
        scene = document.scene
        parts = []
        if scene is not None:
            for geometry in scene.objects("geometry"):
                for primitive in geometry.primitives():
                    points = getattr(primitive, "vertex", None)
                    if points is not None:
                        parts.append(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        unit = float(getattr(document.assetInfo, "unitmeter", None) or 1.0)
    except (collada.common.DaeError, ValueError, KeyError, IndexError, AttributeError) as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UrdfError(f"{path}: malformed Collada document ({message})") from exc
    vertices: FloatArray = np.concatenate(parts) if parts else np.empty((0, 3))
    return vertices * unit


def bounding_capsule(points: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """A capsule that holds every point: its two segment ends (3,) [m] and its radius [m].

    Along each principal axis of the points (their covariance's eigenvectors) the axis line
    goes through the middle of their extent across it; the radius is the largest distance
    from that line, and each end is pulled in as far as the spherical cap still holds every
    point: a point at distance ``r`` from the axis and ``t`` along it needs an end within
    ``sqrt(R² − r²)`` of ``t``. Of the three candidates the one of least volume is kept, so
    that a flat or squat mesh gets a short capsule (a sphere where the ends meet).

    Args:
        points: The points, (k, 3), k ≥ 1, finite.
    """
    centre = points.mean(axis=0)
    _, axes = np.linalg.eigh(np.cov((points - centre).T) if len(points) > 1 else np.eye(3))
    candidates = []
    for k in range(3):
        axis = axes[:, k]
        across = axes[:, [i for i in range(3) if i != k]]
        planar = points @ across
        middle = (planar.min(axis=0) + planar.max(axis=0)) / 2.0
        along = points @ axis
        radial = np.linalg.norm(planar - middle, axis=1)
        radius = float(radial.max())
        reach = np.sqrt(np.maximum(radius**2 - radial**2, 0.0))
        low, high = float(np.min(along + reach)), float(np.max(along - reach))
        if low > high:  # every point fits in one sphere on the axis
            low = high = (low + high) / 2.0
        volume = np.pi * radius**2 * (high - low) + 4.0 / 3.0 * np.pi * radius**3
        base = across @ middle
        candidates.append((volume, base + low * axis, base + high * axis, radius))
    _, start, end, radius = min(candidates, key=lambda candidate: candidate[0])
    return start, end, radius


def capsule_cache_dir() -> Path:
    """Where fitted capsules are kept: ``$XDG_CACHE_HOME/pyclik/capsules`` (default ~/.cache)."""
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "pyclik" / "capsules"


def mesh_capsule(
    path: Path, scale: FloatArray, cache: Path | None = None
) -> tuple[FloatArray, FloatArray, float]:
    """The bounding capsule of mesh ``path`` scaled by ``scale``, in the mesh's frame.

    Looked up first in ``cache`` (default :func:`capsule_cache_dir`) under a key of the
    file's content (SHA-256), the scale and :data:`FIT_VERSION`, so an edited mesh is
    fitted again; else fitted (:func:`bounding_capsule`) and stored there when it can be.

    Args:
        path: The mesh file.
        scale: Scale factors along the mesh's axes, (3,).
        cache: The cache folder.

    Returns:
        The segment's ends (3,) [m] and the radius [m].

    Raises:
        UrdfError: The mesh cannot be read (:func:`read_vertices`).
    """
    content = _mesh_bytes(path)
    key = hashlib.sha256(
        f"fit {FIT_VERSION} scale {np.asarray(scale, float).tolist()} ".encode()
        + hashlib.sha256(content).digest()
    ).hexdigest()
    entry = (capsule_cache_dir() if cache is None else cache) / f"{key}.json"
    cached = _cached_capsule(entry)
    if cached is not None:
        return cached
    start, end, radius = bounding_capsule(_vertices(content, path) * scale)
    _store_capsule(entry, start, end, radius)
    return start, end, radius


def _cached_capsule(entry: Path) -> tuple[FloatArray, FloatArray, float] | None:
    """The capsule stored in ``entry``, or None where it is absent or damaged."""
    try:
        stored = json.loads(entry.read_text(encoding="utf-8"))
        start = np.array(stored["start"], dtype=np.float64)
        end = np.array(stored["end"], dtype=np.float64)
        radius = float(stored["radius"])
    except (OSError, ValueError, TypeError, KeyError):
        return None
    if start.shape != (3,) or end.shape != (3,) or not np.all(np.isfinite([*start, *end])):
        return None
    if not radius >= 0.0 or not np.isfinite(radius):
        return None
    return start, end, radius


def _store_capsule(entry: Path, start: FloatArray, end: FloatArray, radius: float) -> None:
    """Write the fit to ``entry`` atomically; a cache that cannot be written is skipped."""
    text = json.dumps({"start": start.tolist(), "end": end.tolist(), "radius": radius})
    try:
        entry.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(
            "w", dir=entry.parent, suffix=".tmp", delete=False, encoding="utf-8"
        ) as handle:
            handle.write(text)
        os.replace(handle.name, entry)
    except OSError:
        return
