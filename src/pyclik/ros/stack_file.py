"""A stack file for the ROS nodes: one kinematic tree, its tasks in levels, its limits, one solver.

Both nodes read the same file (``pyclik ros controller --stack FILE`` and ``pyclik ros
sim-hw --stack FILE``, the parameter ``stack_file``), so the joints the controller commands
are the joints the simulated hardware reports: every joint of the tree, in the tree's
order, in one ``/joint_states`` and one command vector, and the controller solves every
task on every joint in one step (:class:`~pyclik.stack.compiled.CompiledStack`).

The format is a tree's simulation file (docs/formats/tasks.md,
:func:`pyclik.config.build_tree_simulation`) with what the simulator alone reads left out,
since a running robot gives it instead; each is refused with one line naming the key:

- ``simulation:`` (rate, plant, start, time, label): the controller runs at its
  ``rate_hz``, the plant is whatever answers on ``/joint_states`` (``pyclik ros sim-hw``),
  the start is the measured state and the time the motion's;
- a task's ``trajectory:`` and ``target:``: a motion file gives each task's motion or
  target when it starts (:mod:`pyclik.trajectory.motion`), apart from the controller (the
  paper's Section VI); a task the motion does not name holds its value measured at the
  start.

``robot.limit_margin: RAD`` (default 0) has the controller plan that far inside the tree's
position limits, as a tree's simulation file does; the run is judged by the robot's own
limits (:attr:`StackFile.robot`), which the servos may pass by their overshoot inside the
margin. ``pyclik twin --config FILE --start current`` on the tree's simulation file
measures the room the physics twin's servos need
(:attr:`~pyclik.sim.twin.TreePhysics.suggested_limit_margin`); ``auto``, which calibrates
on a simulated run, is refused here.

The solver is ``sns`` (the default: the levels in priority order, inside the box of the
joints' position, velocity and acceleration limits taken at the commanded reference) or
``qp`` (the levels weighed, inside the same box); the soft ``dls`` and ``pinv`` have no
compiled step and are refused, as is a floating base, which no servo moves.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pyclik.config import AUTO_MARGIN, build_tree_simulation
from pyclik.errors import ConfigError
from pyclik.files import Section, read_yaml
from pyclik.robot.chain import REVOLUTE, SerialChain
from pyclik.robot.tree import CONTINUOUS, KinematicTree
from pyclik.stack.compiled import COMPILED_SOLVERS
from pyclik.stack.stack import Stack
from pyclik.trajectory.motion import MotionTask
from pyclik.view.tree_run import urdf_of

SIMULATOR_ONLY = "simulation"
"""The simulation file's section the nodes refuse: a running robot gives what it says."""

MOTION_KEYS = ("trajectory", "target")
"""A task's keys the nodes refuse: a motion file gives them."""


@dataclass(frozen=True, eq=False)
class StackFile:
    """A stack file as the nodes run it.

    Attributes:
        source: The file, for messages.
        stack: The tasks and limits on the tree, checked.
        solver: ``"sns"`` or ``"qp"``.
        urdf: The URDF the tree was read from (``robot.urdf``, relative to the file), for
            the view's meshes; None for a builtin tree.
        judged: The tree with the robot's own position limits, which the run is judged by
            (:attr:`robot`); the stack's tree has them ``limit_margin`` inside.
        limit_margin: How far inside the robot's position limits the stack plans [rad].
    """

    source: str
    stack: Stack
    solver: str
    urdf: Path | None = None
    judged: KinematicTree | None = None
    limit_margin: float = 0.0

    @property
    def tree(self) -> KinematicTree:
        """The tree the stack is on, with the limits it plans inside."""
        return self.stack.tree

    @property
    def robot(self) -> KinematicTree:
        """The tree with the robot's own position limits, which the run is judged by."""
        return self.stack.tree if self.judged is None else self.judged

    @property
    def motion_tasks(self) -> dict[str, MotionTask]:
        """Each task's kind and rows by its name, in stack order, for its motion files."""
        return {task.name: MotionTask(task.kind, task.rows) for task in self.stack.tasks}


def build_stack_file(data: object, source: str = "<stack>") -> StackFile:
    """A :class:`StackFile` from a parsed file (see the module docstring).

    Raises:
        ConfigError: Naming ``source``, the key and what was expected.
    """
    top = Section(data, source, "")
    if top.has(SIMULATOR_ONLY):
        raise top.error(
            "is the simulator's (pyclik simulate --config): the controller runs at its "
            "rate_hz, the hardware answering on /joint_states is the plant, and the motion "
            "file gives the start and time; remove the section",
            SIMULATOR_ONLY,
        )
    robot = top.raw("robot")
    if isinstance(robot, dict) and robot.get("limit_margin") == AUTO_MARGIN:
        raise top.error(
            f"{AUTO_MARGIN} calibrates the margin on a simulated run, which the ROS nodes do "
            "not make: expected the margin [rad] (pyclik twin --config FILE --start current "
            "measures it on the tree's simulation file)",
            "robot.limit_margin",
        )
    levels = top.raw("tasks")
    for k, level in enumerate(levels if isinstance(levels, list) else []):
        many = isinstance(level, list)
        for i, task in enumerate(level if many else [level]):
            given = [key for key in MOTION_KEYS if isinstance(task, dict) and key in task]
            if given:
                where = f"tasks[{k}]" + (f"[{i}]" if many else "")
                raise top.error(
                    "is given by the motion file when the motion starts (a task the motion "
                    "does not name holds its value measured then); remove it here",
                    f"{where}.{given[0]}",
                )
    # The simulator's section is refused above; its one key the tree's reader requires
    # without a trajectory (a simulated time) stands in for it and is never read.
    parsed: dict[str, Any] = {**top.data, SIMULATOR_ONLY: {"time": 1.0}}
    setup = build_tree_simulation(parsed, source)
    if setup.solver not in COMPILED_SOLVERS:
        raise ConfigError(
            f"{source}: solver.kind: expected one of {', '.join(COMPILED_SOLVERS)} (the "
            f"controller's compiled step), got {setup.solver!r}"
        )
    if setup.stack.tree.floating_base:
        raise ConfigError(
            f"{source}: robot.floating_base: the ROS nodes command joints, and no servo "
            "moves a floating base; expected a fixed base"
        )
    return StackFile(
        source,
        setup.stack,
        setup.solver,
        urdf_of(top.data, source),
        setup.judged,
        setup.limit_margin,
    )


def load_stack_file(path: Path) -> StackFile:
    """Read a stack file (see the module docstring)."""
    return build_stack_file(read_yaml(Path(path)), str(path))


def joint_set(tree: KinematicTree) -> SerialChain:
    """The tree's joints as one chain: names, kinds, position and speed limits.

    What a plant of joints and the last-resort limiter read
    (:class:`~pyclik.control.safety.CommandLimiter`); the placements are the identity and
    are not the tree's kinematics.

    A continuous joint is a revolute one without limits, which it keeps.
    """
    return SerialChain.from_placements(
        tree.name,
        np.repeat(np.eye(4)[None], tree.joint_count, axis=0),
        np.asarray(tree.joint_axes),
        joint_names=list(tree.joint_names),
        lower=np.asarray(tree.lower),
        upper=np.asarray(tree.upper),
        velocity_limits=np.asarray(tree.velocity_limits),
        joint_kinds=[REVOLUTE if kind == CONTINUOUS else kind for kind in tree.joint_kinds],
    )
