"""What the browser view and the animations draw of a run: the arm, its joints, the paths.

Both front ends (:mod:`pyclik.view.browser`, :mod:`pyclik.view.animate`) draw the same
elements from the same numbers, computed here: the arm as a polyline through its base, its
joint origins and its tool (the skeleton), each joint coloured by how close it is to a
position limit, the desired and actual tool frames, and the tool's path so far. A chain
read from a URDF also carries its links' meshes (:attr:`SerialChain.visuals`), loaded by
:func:`load_meshes` and posed by :func:`visual_poses` from pyclik's own kinematics.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pyclik.errors import ConfigError
from pyclik.robot.chain import LinkVisual, SerialChain
from pyclik.robot.kinematics import forward_kinematics_kernel
from pyclik.sim.simulation import SimulationResult
from pyclik.typing import FloatArray

if TYPE_CHECKING:
    import trimesh

NEAR_LIMIT_FRACTION = 0.1
"""A joint within this fraction of its range from a position limit is drawn as near it."""

AT_LIMIT_TOLERANCE = 1e-6
"""A joint within this distance of a limit, or past it, is drawn as at the limit [rad]."""

FREE, NEAR, AT = 0, 1, 2
"""Limit states of a joint: inside its range, near a limit, at or past a limit."""

LIMIT_COLOURS = np.array([[120, 125, 135], [250, 150, 0], [220, 20, 20]], dtype=np.uint8)
"""RGB colour of a joint in each limit state (grey, orange, red)."""

LIMIT_SIZES = np.array([1.0, 1.5, 1.9])
"""Size of a joint in each limit state, relative to a free one: joints that share an origin
(a spherical shoulder) still show the one at a limit."""

MESH_JOINT_SIZES = np.array([0.0, 2.0, 2.4])
"""Joint sizes of an arm drawn with meshes, per limit state: a free joint is not drawn (the
mesh shows it), one near or at a limit sticks out of the mesh."""

LINK_COLOUR = (40, 80, 150)
DESIRED_PATH_COLOUR = (60, 170, 90)
ACTUAL_PATH_COLOUR = (230, 120, 30)


def skeleton(chain: SerialChain, q: FloatArray) -> FloatArray:
    """Points the arm is drawn through at ``q`` [rad]: base, each joint origin, tool [m].

    The first link runs from the base frame's origin to the first joint (the fixed
    placement of joint 1; the torso-to-shoulder offset of the paper's humanoid). No checks:
    ``q`` is a row of a run or a live sample of the chain's own joints.

    Returns:
        (n + 2, 3).
    """
    frames, tool = forward_kinematics_kernel(chain.placements, chain.kernel_axes, chain.tool, q)
    points = np.empty((chain.dof + 2, 3))
    points[0] = 0.0
    points[1:-1] = frames[:, :3, 3]
    points[-1] = tool[:3, 3]
    return points


def visual_poses(chain: SerialChain, q: FloatArray) -> FloatArray:
    """World pose of each of the chain's :attr:`~SerialChain.visuals` at ``q`` [rad], (V, 4, 4).

    A visual on joint frame ``j`` sits at ``frames[j] @ origin``, one on the base frame
    (``j = -1``) at ``origin``: the view's world frame is the chain's base frame, as in
    :func:`skeleton`.
    """
    frames, _ = forward_kinematics_kernel(chain.placements, chain.kernel_axes, chain.tool, q)
    poses = np.array([v.origin for v in chain.visuals]).reshape(-1, 4, 4)
    for index, visual in enumerate(chain.visuals):
        if visual.frame >= 0:
            poses[index] = frames[visual.frame] @ visual.origin
    return poses


def load_meshes(chain: SerialChain) -> list[tuple[LinkVisual, trimesh.Trimesh]] | None:
    """The chain's visual meshes, scaled as the URDF says; None if it has none to draw.

    A mesh file that is missing or that trimesh cannot read gives a warning naming it and
    None: the arm is then drawn as links, not as a part of its meshes. So does a missing
    trimesh (the ``view`` extra's; ``pyclik animate`` runs without it).
    """
    if not chain.visuals:
        return None
    try:
        import trimesh
    except ImportError:
        warnings.warn(
            f"view: {chain.name}: cannot draw its meshes without trimesh "
            "(pip install 'pyclik[view]'); drawing the arm as links",
            stacklevel=2,
        )
        return None
    loaded = []
    for visual in chain.visuals:
        problem = "" if visual.found else "no such file"
        mesh = None
        if visual.found:
            try:
                mesh = trimesh.load(visual.mesh, force="mesh")
            # trimesh's loaders raise whatever their parsers do (pycollada's, numpy's, ...).
            except Exception as exc:
                problem = f"{type(exc).__name__}: {exc}"
        if mesh is None or not isinstance(mesh, trimesh.Trimesh) or not len(mesh.faces):
            warnings.warn(
                f"view: {chain.name}: cannot draw the mesh {visual.mesh} of link "
                f"{visual.link!r} ({problem or 'no triangles in it'}); drawing the arm as links",
                stacklevel=2,
            )
            return None
        mesh.apply_transform(np.diag([*visual.scale, 1.0]))
        loaded.append((visual, mesh))
    return loaded


def limit_states(lower: FloatArray, upper: FloatArray, q: FloatArray) -> np.ndarray:
    """:data:`FREE`, :data:`NEAR` or :data:`AT` for each joint of ``q`` [rad], shape of ``q``.

    Near means within :data:`NEAR_LIMIT_FRACTION` of the joint's range from a limit; an
    unbounded side is never near. At means within :data:`AT_LIMIT_TOLERANCE` or past.
    """
    margin = np.where(np.isfinite(upper - lower), NEAR_LIMIT_FRACTION * (upper - lower), 0.0)
    distance = np.minimum(q - lower, upper - q)
    states = np.where(distance <= margin, NEAR, FREE)
    return np.where(distance <= AT_LIMIT_TOLERANCE, AT, states).astype(np.int8)


@dataclass(frozen=True, eq=False)
class ArmTrack:
    """One arm's run, ready to draw sample by sample.

    Attributes:
        name: The arm's name in the view (the run's label).
        chain: The arm's model (its limits colour the joints).
        time: Sample times [s], (K,).
        joint_positions: θ of every sample [rad], (K, n).
        points: :func:`skeleton` of every sample [m], (K, n + 2, 3).
        states: :func:`limit_states` of every sample, (K, n).
        desired_positions: p_d [m], (K, 3).
        desired_rotations: R_d, (K, 3, 3).
        actual_positions: p [m], (K, 3).
        actual_rotations: R, (K, 3, 3).
    """

    name: str
    chain: SerialChain
    time: FloatArray
    joint_positions: FloatArray
    points: FloatArray
    states: np.ndarray
    desired_positions: FloatArray
    desired_rotations: FloatArray
    actual_positions: FloatArray
    actual_rotations: FloatArray

    @classmethod
    def from_run(cls, chain: SerialChain, run: SimulationResult) -> ArmTrack:
        """The track of ``run``, an arm of ``chain`` (its joints must be the run's).

        Raises:
            ConfigError: The run's joints are not the chain's.
        """
        if run.joint_names != chain.joint_names:
            raise ConfigError(
                f"{run.label}: expected the joints of {chain.name} "
                f"({', '.join(chain.joint_names)}), got {', '.join(run.joint_names) or 'none'}"
            )
        q = run.joint_positions
        return cls(
            name=run.label,
            chain=chain,
            time=run.time,
            joint_positions=q,
            points=np.array([skeleton(chain, row) for row in q]).reshape(len(q), -1, 3),
            states=limit_states(chain.lower, chain.upper, q),
            desired_positions=run.desired_positions,
            desired_rotations=run.desired_rotations,
            actual_positions=run.actual_positions,
            actual_rotations=run.actual_rotations,
        )

    def index(self, t: float) -> int:
        """The last sample at or before ``t`` [s] (the first before the run starts)."""
        return max(int(np.searchsorted(self.time, t, side="right")) - 1, 0)


def bounds(tracks: Sequence[ArmTrack]) -> tuple[FloatArray, float]:
    """Centre [m], (3,), and half-width [m] of a cube holding every point of ``tracks``."""
    every = np.concatenate(
        [np.concatenate([t.points.reshape(-1, 3), t.desired_positions]) for t in tracks]
    )
    # A live arm without a desired pose records NaN for it.
    every = every[np.all(np.isfinite(every), axis=1)]
    low, high = every.min(axis=0), every.max(axis=0)
    return (low + high) / 2.0, max(float(np.max(high - low)) / 2.0, 0.05)


def chain_for(
    joint_names: tuple[str, ...], models: dict[str, SerialChain], source: str
) -> SerialChain:
    """The chain of ``models`` whose joints are ``joint_names`` (the run's, in order).

    Raises:
        ConfigError: No chain has those joints; the message lists the chains.
    """
    for chain in models.values():
        if chain.joint_names == joint_names:
            return chain
    known = "; ".join(f"{name}: {', '.join(c.joint_names)}" for name, c in models.items())
    raise ConfigError(
        f"{source}: expected the joints of a chain of the model ({known}), got "
        f"{', '.join(joint_names) or 'none'}; give the robot's model file with --model"
    )


def frame_rate_stride(time: FloatArray, fps: float) -> int:
    """Samples per drawn frame so that a run of ``time`` [s] plays at about ``fps`` [1/s]."""
    steps = len(time) - 1
    frames = fps * float(time[-1] - time[0])
    # Under a frame in the whole run, one stride spans it: steps / frames would overflow for
    # an fps near zero.
    return max(1, math.floor(steps / frames) if frames > 1.0 else steps)


def run_files(path: Path) -> list[Path]:
    """The run CSVs ``path`` names: the file itself, or a folder's ``*.csv`` (sorted).

    A ``pyclik simulate`` folder holds ``timeseries.csv``; a ROS log folder one CSV per arm.

    Raises:
        ConfigError: The path does not exist or the folder holds no CSV.
    """
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise ConfigError(f"{path}: expected a run CSV or a folder of them; no such file")
    files = sorted(path.glob("*.csv"))
    if not files:
        raise ConfigError(f"{path}: expected a run CSV in the folder, found none")
    return files


def load_tracks(paths: Sequence[Path], model: Path | None = None) -> list[ArmTrack]:
    """The tracks of the run CSVs ``paths`` name (files or folders, see :func:`run_files`).

    Each run's arm is found by its joint names: in ``model`` (a model file) if given; else
    the arm of the ``pyclik simulate`` run whose folder holds the CSV (its ``metrics.json``
    keeps the settings, limits included); else a chain of the shipped humanoid model
    (:data:`pyclik.config.BUILTIN_MODEL`, whose limits are a choice, not the paper's).

    Raises:
        ConfigError: A path, a file or a model is wrong, or no chain has a run's joints.
    """
    from pyclik.config import BUILTIN_MODEL, build_simulation, load_model
    from pyclik.sim.runlog import read_run_csv, read_run_settings

    models = load_model(model if model is not None else BUILTIN_MODEL)
    tracks = []
    for path in paths:
        for file in run_files(path):
            run = read_run_csv(file)
            metrics = file.with_name("metrics.json")
            if model is None and metrics.is_file():
                settings = read_run_settings(metrics)
                chain = build_simulation(settings, str(metrics)).controller.chain
                chain = chain_for(run.joint_names, {chain.name: chain}, str(file))
            else:
                chain = chain_for(run.joint_names, models, str(file))
            tracks.append(ArmTrack.from_run(chain, run))
    return tracks
