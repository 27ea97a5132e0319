"""A kinematic tree's run, read for the view: its model rebuilt, its CSV read into a track.

A tree run (``pyclik simulate --config TREEFILE``, :func:`~pyclik.sim.stack_run.simulate_stack`'s
CSV, or a ROS controller's log of the same columns) holds the tree's joints, not the tree.
The tree is rebuilt from the simulation file of tasks: the one given (``--config`` of
``pyclik view`` and ``pyclik animate``), else the one the run folder's ``metrics.json``
records (its settings, read as if from the file's recorded absolute path, so that a URDF
named relative to the file is found from wherever the view runs). The run's joints must be
the tree's, in its order; if not, one line names the joints that differ.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pyclik.errors import ConfigError
from pyclik.files import package_file, read_text
from pyclik.limits.support_polygon import SupportPolygon
from pyclik.robot.chain import LinkVisual
from pyclik.robot.collision import CollisionModel
from pyclik.robot.tree import KinematicTree
from pyclik.robot.urdf import _parse, _visuals
from pyclik.sim.stack_run import POSE_COLUMNS, StackRun, joint_columns
from pyclik.stack.stack import Stack
from pyclik.tasks.frame import FrameTask
from pyclik.tasks.relative_frame import RelativeFrameTask
from pyclik.trajectory.obstacles import Scene
from pyclik.view.scene import (
    FrameGoal,
    Ground,
    TreeModel,
    TreeTrack,
    desired_from_columns,
    pose_matrices,
)

TREE_MARK = "level0_residual"
"""A column every tree run has and no arm's run has."""


def is_tree_run(path: Path) -> bool:
    """Whether the CSV ``path``'s header names a tree run's columns (:data:`TREE_MARK`)."""
    try:
        with path.open("rb") as handle:
            header = handle.readline(1 << 20).decode("utf-8", errors="replace")
    except OSError:
        return False
    return TREE_MARK in header.strip().split(",")


def tree_model(
    stack: Stack,
    urdf: Path | None = None,
    collision: CollisionModel | None = None,
    scene: Scene | None = None,
) -> TreeModel:
    """The model the view draws of ``stack``'s tree: its frame tasks, ``urdf``'s meshes, its ground.

    The stack's contacts (its constraints that are frame tasks) are frame goals drawn as
    contacts (:attr:`FrameGoal.contact`); with contacts or a support polygon the tree
    stands on a :func:`ground`.

    Args:
        stack: The tasks on the tree.
        urdf: The URDF the tree was read from, for its links' meshes; None for none.
        collision: The links' collision shapes to draw; None for none.
        scene: The obstacles to draw; None for none.

    Raises:
        UrdfError: The URDF cannot be read.
    """
    # In the order of the run's pose columns (StackLayout.pose_tasks): the goals read them.
    goals = tuple(
        FrameGoal(task.name, task.frame, contact=task in stack.constraints)
        if isinstance(task, FrameTask)
        else FrameGoal(task.name, task.frame_b, task.frame_a)
        for task in stack.tasks
        if isinstance(task, FrameTask | RelativeFrameTask)
    )
    tree = stack.tree
    visuals = () if urdf is None else tree_visuals(urdf, tree)
    return TreeModel(tree, goals, visuals, ground(stack), collision, scene)


def ground(stack: Stack) -> Ground | None:
    """The floor and support polygon of ``stack``; None if it has no contact and no polygon.

    The floor is at the lowest contact's target; with none, at z = 0. The polygon is the
    stack's :class:`~pyclik.limits.SupportPolygon` limit (the first, if several).
    """
    heights = [task.target[2, 3] for task in stack.constraints if isinstance(task, FrameTask)]
    polygons = [limit for limit in stack.limits if isinstance(limit, SupportPolygon)]
    if not heights and not polygons:
        return None
    height = float(min(heights, default=0.0))
    if not polygons:
        return Ground(height)
    polygon = polygons[0]
    return Ground(height, polygon.vertices, polygon.normals, polygon.offsets, polygon.margin)


def tree_visuals(urdf: Path, tree: KinematicTree) -> tuple[LinkVisual, ...]:
    """The ``<visual>`` meshes of the URDF's links that are frames of ``tree``.

    Each is on its link's frame (:attr:`TreeModel.visuals`); nothing is loaded.

    Raises:
        UrdfError: The URDF cannot be read.
    """
    robot = _parse(read_text(urdf, "URDF"), str(urdf))
    frames = set(tree.frame_names)
    return tuple(
        visual
        for link in robot.links
        if link.name in frames
        for visual in _visuals(robot, link, tree.frame_index(link.name), np.eye(4), urdf.parent)
    )


def model_from_settings(settings: dict[str, Any], source: str) -> TreeModel:
    """The :class:`TreeModel` of a tree's simulation settings, as if read from ``source``.

    With the settings' collision shapes and obstacles (a ``scene`` file found relative to
    ``source``).

    Raises:
        ConfigError: The settings are wrong (naming ``source`` and the key).
    """
    from pyclik.config import build_tree_simulation

    setup = build_tree_simulation(settings, source)
    return tree_model(setup.stack, urdf_of(settings, source), setup.collision, setup.scene)


def urdf_of(settings: dict[str, Any], source: str) -> Path | None:
    """The URDF of checked tree settings read from ``source``, as the settings name it.

    Relative to the folder of ``source``, or in a robot-data wheel (``{package, path}``),
    as :func:`~pyclik.config.build_tree_simulation` reads it; None for a builtin tree.
    """
    robot = settings.get("robot") or {}
    urdf = robot.get("urdf") if isinstance(robot, dict) else None
    if isinstance(urdf, dict):
        return package_file(str(urdf["package"]), str(urdf["path"]))
    if not isinstance(urdf, str):
        return None
    return Path(urdf) if Path(urdf).is_absolute() else Path(source).parent / urdf


def stack_run_track(model: TreeModel, run: StackRun) -> TreeTrack:
    """The track of a finished :class:`~pyclik.sim.stack_run.StackRun` (its kept samples)."""
    series = run.series
    desired = desired_from_columns(series.poses, len(model.goals))
    return TreeTrack.from_samples(run.label, model, series.time, series.positions, desired)


def model_from_file(path: Path) -> TreeModel:
    """The :class:`TreeModel` of the tree's simulation file ``path`` (``tasks:``).

    Raises:
        ConfigError: The file is not a tree's simulation file, or is wrong.
    """
    from pyclik.config import is_tree_simulation
    from pyclik.files import read_yaml

    data = read_yaml(path)
    if not isinstance(data, dict) or not is_tree_simulation(data):
        raise ConfigError(
            f"{path}: expected a simulation file of tasks on a tree (with tasks:), got none"
        )
    return model_from_settings(data, str(path))


def model_from_metrics(metrics: Path) -> TreeModel:
    """The :class:`TreeModel` a ``pyclik simulate`` tree run's ``metrics.json`` records.

    Raises:
        ConfigError: The file is not such a record, or its settings are wrong.
    """
    from pyclik.sim.runlog import read_run_settings

    settings = read_run_settings(metrics)
    configuration = json.loads(metrics.read_text())["configuration"]
    source = configuration.get("path") or configuration.get("source") or str(metrics)
    return model_from_settings(settings, str(source))


def read_tree_run(path: Path, model: TreeModel, source: str) -> TreeTrack:
    """The track of the tree run CSV ``path``, a run of ``model``'s tree.

    Each frame task's desired pose comes from its pose columns (``{task} desired_x_m`` ...,
    :data:`~pyclik.sim.stack_run.POSE_COLUMNS`); a run without them (a log that records
    only the joints) has none drawn.

    Args:
        path: The CSV.
        model: The tree.
        source: Where the model came from, for messages.

    Raises:
        ConfigError: The file is malformed (its line and column), its times do not
            increase, or its joints are not the tree's (naming the joints that differ).
    """
    from pyclik.sim.runlog import _read_table

    header, table = _read_table(path)
    column = {name: index for index, name in enumerate(header)}
    tree = model.tree
    positions = joint_columns(tree)[0]
    run_joints = [
        name.removesuffix("_reference_rad").removesuffix("_reference_m")
        for name in header
        # A floating base's references (base_reference_x_m ...) end in their axis.
        if name.endswith(("_reference_rad", "_reference_m"))
    ]
    missing = [name for name in positions if name not in column]
    if run_joints != list(tree.joint_names) or missing:
        extra = [joint for joint in run_joints if joint not in tree.joint_names]
        absent = [name.removesuffix("_rad").removesuffix("_m") for name in missing]
        differences = []
        if extra:
            differences.append(f"not in the model: {', '.join(extra)}")
        if absent:
            differences.append(f"missing from the run: {', '.join(absent)}")
        if not differences:
            differences.append(f"in another order: {', '.join(run_joints)}")
        raise ConfigError(
            f"{path}: expected the joints of tree {tree.name!r} of {source} "
            f"({', '.join(tree.joint_names)}); {'; '.join(differences)}"
        )
    time = table[:, column["time_s"]] if "time_s" in column else None
    if time is None:
        raise ConfigError(f"{path}: expected the column time_s")
    backwards = np.flatnonzero(np.diff(time) <= 0.0)
    if backwards.size:
        raise ConfigError(
            f"{path}: line {int(backwards[0]) + 3}: 'time_s': expected a time after the "
            "previous row's (rows go in time order)"
        )
    q = table[:, [column[name] for name in positions]]
    count = time.shape[0]
    desired = np.full((count, len(model.goals), 4, 4), np.nan)
    for g, goal in enumerate(model.goals):
        names = [f"{goal.task} {suffix}" for suffix in POSE_COLUMNS[:6]]
        if all(name in column for name in names):
            desired[:, g] = pose_matrices(table[:, [column[name] for name in names]])
    return TreeTrack.from_samples(path.stem, model, time, q, desired)
