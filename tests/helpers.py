"""Builders shared by several test modules."""

import importlib.util
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from xml.etree import ElementTree

import numpy as np
import pytest
from scipy.linalg import polar

from pyclik._benchmark_page import markers
from pyclik.control.controller import ClikController
from pyclik.control.objectives import Objective
from pyclik.errors import InvalidInputError
from pyclik.geometry.rotations import so3_exp
from pyclik.limits import JointBox
from pyclik.paper.humanoid import Side, humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.configuration import Configuration
from pyclik.robot.kinematics import forward_kinematics, thin_svd
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stress import stretched_elbow
from pyclik.tasks import FrameTask, JointTask, PostureTask, RelativeFrameTask
from pyclik.tasks.base import Task
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import LinearTimeScaling
from pyclik.typing import FloatArray


def limited_arm(side: Side) -> SerialChain:
    """A humanoid arm with each joint within ±2 rad and the hard runs' 1 rad/s.

    The paper prints no limits; these give the hard solvers a box to saturate against.
    """
    return humanoid_arm(side).with_limits(
        lower=np.full(7, -2.0), upper=np.full(7, 2.0), velocity_limits=np.full(7, 1.0)
    )


def random_tree(rng: np.random.Generator, floating_base: bool) -> KinematicTree:
    """A URDF of 12 random joints of every kind on random parents, with random inertials."""
    kinds = ["revolute", "continuous", "prismatic"]
    links = [
        '<link name="root"><inertial><mass value="2.0"/><origin xyz="0.1 0 0"/>'
        '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
    ]
    joints = []
    for j in range(12):
        parent = "root" if j == 0 else f"link{rng.integers(0, j)}"
        kind = "fixed" if j % 5 == 4 else kinds[j % 3]
        xyz, rpy, axis = rng.normal(size=3), rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3)
        mass = rng.uniform(0.1, 3.0)
        links.append(
            f'<link name="link{j}"><inertial><mass value="{mass}"/>'
            f'<origin xyz="{" ".join(map(str, rng.normal(size=3) * 0.1))}"/>'
            '<inertia ixx="0.1" iyy="0.2" izz="0.3" ixy="0.01" ixz="0" iyz="0"/></inertial></link>'
        )
        joints.append(
            f'<joint name="j{j}" type="{kind}"><parent link="{parent}"/><child link="link{j}"/>'
            f'<origin xyz="{" ".join(map(str, xyz))}" rpy="{" ".join(map(str, rpy))}"/>'
            f'<axis xyz="{" ".join(map(str, axis))}"/>'
            '<limit lower="-1.5" upper="1.5" velocity="2" effort="1"/></joint>'
        )
    text = f'<robot name="random">{"".join(links)}{"".join(joints)}</robot>'
    return KinematicTree.from_urdf(text, floating_base=floating_base)


def limited_humanoid_tree() -> KinematicTree:
    """Both :func:`limited_arm` on the torso, tools ``right_tool`` and ``left_tool``."""
    return KinematicTree.from_chains(
        [limited_arm("right"), limited_arm("left")],
        name="humanoid",
        base="torso",
        tool_frames=["right_tool", "left_tool"],
    )


def random_rigid(rng: np.random.Generator, translation_scale: float = 1.0) -> FloatArray:
    """A random proper rigid transform: a QR rotation with det +1 and a normal translation."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    transform = np.eye(4)
    transform[:3, :3] = q
    transform[:3, 3] = translation_scale * rng.normal(size=3)
    return transform


def evaluate(objective: Objective, q: FloatArray, jacobian: FloatArray) -> tuple[float, FloatArray]:
    """``objective.evaluate`` with the Jacobian's SVD computed here, as the controller does."""
    return objective.evaluate(q, jacobian, thin_svd(jacobian))


def nearest_rotation(matrix: FloatArray) -> FloatArray:
    """The rotation nearest to ``matrix`` (polar decomposition), as scipy computes it."""
    unitary, _ = polar(matrix)
    result: FloatArray = np.asarray(unitary, dtype=np.float64)
    assert np.linalg.det(result) > 0.0
    return result


def load_script(name: str) -> ModuleType:
    """scripts/NAME.py as a module (validate_urdf: its robots and its check with Pinocchio)."""
    script = Path(__file__).resolve().parents[1] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, script)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


VALIDATE_URDF = load_script("validate_urdf")
"""scripts/validate_urdf.py, loaded once."""

ROBOTS_FOLDER: Path = VALIDATE_URDF.robots_folder()
"""example-robot-data's robots folder (the test extra installs the wheel)."""

PANDA_URDF = ROBOTS_FOLDER / "panda_description/urdf/panda.urdf"
TALOS_URDF = ROBOTS_FOLDER / "talos_data/robots/talos_reduced.urdf"
G1_URDF = ROBOTS_FOLDER / "g1_description/urdf/g1_29dof_rev_1_0.urdf"
"""Unitree's G1 humanoid, 29 revolute joints below its pelvis: the floating-base tests'
second humanoid beside Talos (another maker, another root link, a three-joint waist)."""


def talos_without_inertials(*links: str, mass: str | None = None) -> str:
    """Talos's URDF with the ``<inertial>`` of ``links`` dropped, every link's if none named.

    With ``mass`` the inertials stay and those links' masses become ``mass`` [kg] instead.
    """
    robot = ElementTree.fromstring(TALOS_URDF.read_text())
    for link in robot.iter("link"):
        inertial = link.find("inertial")
        if inertial is None or (links and link.get("name") not in links):
            continue
        if mass is None:
            link.remove(inertial)
        else:
            inertial.find("mass").set("value", mass)  # type: ignore[union-attr]
    return ElementTree.tostring(robot, encoding="unicode")


def damped_outside_start(
    curvature_compensation: bool = True,
) -> tuple[ClikController, FloatArray, PoseTrajectory]:
    """SNS from outside the limits near the stretched elbow, damped: (controller, start, line).

    The free right arm with limits ±1 rad and 2 rad/s, q1 = 1.3 rad (outside) and the elbow
    0.3 rad past straight; a 0.5 s line, gains 5, position then orientation, a_max 40 rad/s²
    and ε = 0.2, wide enough that SNS damps on most steps.
    """
    free = humanoid_arm("right")
    arm = free.with_limits(
        lower=np.full(7, -1.0), upper=np.full(7, 1.0), velocity_limits=np.full(7, 2.0)
    )
    start = np.zeros(7)
    start[0], start[3] = 1.3, stretched_elbow(free) + 0.3
    trajectory = PoseTrajectory(
        LinePath(forward_kinematics(free, start).position, np.array([0.3, -0.3, -0.3])),
        GeodesicRotation(np.eye(3), np.eye(3)),
        LinearTimeScaling(0.5),
    )
    controller = ClikController(
        arm,
        solver="sns",
        gains=5.0,
        priorities=("position", "orientation"),
        acceleration_limit=40.0,
        damping_threshold=0.2,
        curvature_compensation=curvature_compensation,
    )
    return controller, start, trajectory


def in_mount_namespace(script: str) -> list[str]:
    """A command that runs the shell ``script`` in a mount namespace of its own.

    Its mounts (a small tmpfs, a read-only bind) are seen by nobody else and vanish with it.
    As root, a plain mount namespace; for another user, one in a user namespace where it is
    root. The test is skipped where neither can be made (a container without the rights).
    """
    unshare = ["unshare", "--mount"]
    if os.geteuid() != 0:
        unshare[1:1] = ["--user", "--map-root-user"]
    probe = subprocess.run([*unshare, "true"], capture_output=True, check=False)
    if probe.returncode != 0:
        pytest.skip(f"cannot make a mount namespace: {probe.stderr.decode().strip()}")
    return [*unshare, "sh", "-c", script]


def moved(pose: FloatArray, rng: np.random.Generator, size: float) -> FloatArray:
    """``pose`` moved by a random twist of about ``size`` [m, rad]."""
    result = pose.copy()
    result[:3, 3] += size * rng.normal(size=3)
    result[:3, :3] = so3_exp(size * rng.normal(size=3)) @ pose[:3, :3]
    return result


def random_stack(tree: KinematicTree, rng: np.random.Generator, q: FloatArray) -> Stack:
    """Two or three levels of random tasks near the configuration, and the joint box."""
    at = Configuration(tree, q)
    frames = [f for f in tree.frame_names if tree.frame_joints[tree.frame_index(f)] >= 0]
    size = float(rng.uniform(0.01, 0.3))

    def frame() -> Task:
        name = str(rng.choice(frames))
        rows = str(rng.choice(["pose", "position", "orientation"]))
        return FrameTask(
            name,
            moved(at.frame_pose(name), rng, size),
            rows=rows,
            gain=rng.uniform(0.5, 5.0, 6 if rows == "pose" else 3),
            weight=float(rng.uniform(0.5, 2.0)),
        )

    def relative() -> Task:
        while True:
            a, b = (str(f) for f in rng.choice(frames, 2, replace=False))
            if tree.frame_joints[tree.frame_index(a)] != tree.frame_joints[tree.frame_index(b)]:
                break
        return RelativeFrameTask(a, b, moved(at.relative_pose(a, b), rng, size), rows="position")

    def joints() -> Task:
        chosen = [str(j) for j in rng.choice(tree.joint_names, 2, replace=False)]
        return JointTask(chosen, rng.uniform(-1.0, 1.0, 2), gain=2.0)

    while True:  # a random level may ask more rows than its joints can give: draw again
        first = [frame()] if rng.random() < 0.5 else [frame(), relative()]
        second = [joints()] if rng.random() < 0.5 else [frame()]
        levels: list[list[Task]] = [first, second]
        if rng.random() < 0.5:
            levels.append([PostureTask(tree, gain=0.5, weight=0.1)])
        try:
            return Stack(tree, levels, limits=[JointBox(acceleration_limit=30.0)])
        except InvalidInputError as exc:
            if "equality rows" not in str(exc):
                raise


def stress_table_counts(
    main: Callable[[list[str]], int], section: str, counted: str, folder: Path
) -> tuple[int, list[int]]:
    """Run a stress suite's ``main`` on 4 runs into a page in ``folder``; its exit and counts.

    The table replaces what stood between ``section``'s markers, says its runs and its exit;
    the counts are those of the rows whose names match ``counted`` (a regex), in order.
    """
    docs = folder / "page.md"
    begin, end = markers(section)
    docs.write_text(f"# Page\n\n{begin}\nold\n{end}\n")
    code = main(["--runs", "4", "--docs", str(docs)])
    text = docs.read_text()
    assert "old" not in text
    assert "| runs | 4 |" in text
    assert f"Exit {code}." in text
    return code, [int(count) for count in re.findall(rf"\| (?:{counted})[^|]*\| (\d+) \|", text)]
