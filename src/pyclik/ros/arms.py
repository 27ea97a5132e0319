"""Which arms the ROS nodes drive, with their models and controllers, from one YAML file.

Both nodes read the same file, so the joints the controller commands are the joints the
simulated hardware reports. Format (every key optional; the default is both arms of the
paper's humanoid, from its model file, with the default controller)::

    arms:
      right:
        model: {limits: {joint1: [0, 0.05]}}   # the shipped model file, θ1's range changed
        controller: {solver: dls, gains: kp2, objectives: [{type: manipulability, beta: 10}]}
      left:
        model: {file: robot.yaml, chain: left_arm}   # velocity_limit per joint lives here

The ``model`` and ``controller`` sections are those of a simulation file
(:func:`pyclik.config.build_simulation`), with one default changed: the controller is the
hard-limit solver, ``{solver: sns, tasks: [position, orientation], gains: kp2}``, which
keeps every command inside the arm's position and velocity limits (and an
``acceleration_limit`` if given) by construction, position before orientation where both
cannot be met. ``solver: dls`` or ``pinv`` (default ``tasks: [pose]``) is the soft CLIK of
the paper, whose commands the node's last-resort limiter clamps. ``solver: qp`` (default
``tasks: [position, orientation]`` too, with ``task_weights``) weighs the levels instead of
ordering them, inside the same box.

A URDF robot's arms come from its URDF (:meth:`pyclik.SerialChain.from_urdf`), named once
for every arm or in an arm's model, relative to this file; the arms may then have any name
and share a base (the two arms of a humanoid)::

    urdf: talos_reduced.urdf
    arms:
      left: {model: {base: torso_2_link, tip: arm_left_7_link, velocity_limits: 1.0}}
      right: {model: {base: torso_2_link, tip: arm_right_7_link}}

A model without ``file``, ``builtin`` or ``urdf`` is the shipped model file of the paper's humanoid
(:data:`pyclik.config.BUILTIN_MODEL`), whose position and velocity limits (a choice, given
there) make the limits act by default; ``builtin: humanoid`` (or ``dimensions``) builds the
arm in code, as the paper's experiments do, without limits (the default solver is then
the prioritised solve in an unbounded box). A builtin model defaults to the arm's own side
and a model file to the chain ``<arm>_arm``. Commands list the joints arm by arm, in the
order of this file.

A model's ``limit_margin`` [rad] (default 0) has the controller plan that far inside the
arm's position limits, leaving its servos room to pass the references (``model:
{limits: {joint1: [0, 0.05]}, limit_margin: 3e-5}``); ``pyclik twin`` measures how much
room the physics twin's servos need (:attr:`pyclik.sim.twin.PhysicsRun.suggested_limit_margin`),
as does ``pyclik simulate --plant mujoco --limit-margin auto`` on a run of its own. An arms
file takes the number: ``auto``, which calibrates on a simulated run, is refused here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pyclik.config import AUTO_MARGIN, BUILTIN_MODEL, build_simulation
from pyclik.control.controller import ClikController
from pyclik.files import Section, read_yaml
from pyclik.paper.humanoid import SIDES

DEFAULT_SOLVER = "sns"
"""The arms file's default solver: limits hold inside the step, not by clamping after it."""

DEFAULT_TASKS = ("position", "orientation")
"""The default solver's priority levels: the tool's position before its orientation."""


def build_arms(data: object, source: str = "<arms>") -> dict[str, ClikController]:
    """One controller per arm from a parsed arms file (see the module docstring).

    Raises:
        ConfigError: Naming ``source``, the arm, the key and what was expected; a stack
            file's ``tasks`` (:mod:`pyclik.ros.stack_file`) is refused with a pointer to it.
    """
    top = Section(data, source, "")
    if top.has("tasks"):
        raise top.error(
            "is a stack file's (one tree, every joint in one solve): give the file as "
            "stack_file (--stack), not arms_file (--arms)",
            "tasks",
        )
    urdf = top.text("urdf") if top.has("urdf") else None
    arms = top.section("arms")
    top.finish()
    names = list(arms.data) or list(SIDES)
    controllers = {}
    for name in names:
        spec = arms.section(str(name))
        model: dict[str, Any] = dict(spec.section("model").data)
        if urdf is not None and not {"file", "builtin", "dimensions", "urdf"} & set(model):
            model["urdf"] = urdf
        if name not in SIDES and not {"file", "urdf"} & set(model):
            raise arms.error(
                f"expected an arm of {', '.join(SIDES)} (or a model from a file or URDF), "
                f"got {name!r}"
            )
        if not {"file", "builtin", "dimensions", "urdf"} & set(model):
            model["file"] = str(BUILTIN_MODEL)
        for key in ("file", "urdf"):
            if isinstance(model.get(key), str):  # relative to this file, not to the arm's key
                model[key] = str(Path(source).parent / model[key])
        if "urdf" in model:
            model.setdefault("name", str(name))
        elif "file" in model:
            model.setdefault("chain", f"{name}_arm")
        else:
            model.setdefault("arm", name)
        if model.get("limit_margin") == AUTO_MARGIN:
            raise spec.error(
                f"{AUTO_MARGIN} calibrates the margin on a simulated run, which the ROS nodes "
                "do not make: expected the margin [rad] (pyclik simulate --plant mujoco "
                "--limit-margin auto, or pyclik twin, measures it)",
                "model.limit_margin",
            )
        control = spec.section("controller")
        controller: dict[str, Any] = dict(control.data)
        solver = controller.setdefault("solver", DEFAULT_SOLVER)
        if solver in ("sns", "qp"):
            controller.setdefault("tasks", list(DEFAULT_TASKS))
        spec.finish()
        setup = build_simulation(
            {"model": model, "controller": controller}, f"{source}: arms.{name}"
        )
        controllers[str(name)] = setup.controller
    arms.finish()
    return controllers


def load_arms(path: Path | None) -> dict[str, ClikController]:
    """Read an arms file, or the default (both humanoid arms) when ``path`` is ``None``."""
    if path is None:
        return build_arms({})
    return build_arms(read_yaml(Path(path)), str(path))
