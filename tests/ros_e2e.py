"""Processes for the end-to-end tests over real DDS (tests/ros/test_e2e_*.py).

``pyclik ros sim-hw`` and ``pyclik ros controller`` run as processes. Each test gets a ROS
domain of its own and keeps discovery on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), so no traffic leaves the loopback
interface. Every wait is bounded, and every process is stopped (SIGINT, then SIGKILL) when
its test ends, whatever happened. The tests are split over files so that pytest-xdist
(``--dist loadfile``) runs them on both cores.
"""

import contextlib
import itertools
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

PYCLIK = str(Path(sys.executable).with_name("pyclik"))
MOTIONS = Path(__file__).parents[1] / "examples" / "motions"
BOX_STACK = Path(__file__).parents[1] / "examples" / "dual_arm_box_stack.yaml"

TRACKING_TOLERANCE = 4e-3
"""Largest normalised position error [m] accepted over DDS with the 30 rad/s servo plant.

Measured on the 2-core machine (2026-12-13): 0.61 to 0.91 mm over seven runs (the same
loop simulated at exact periods: 0.58 mm). The margin is for a loaded machine: a cycle
that comes 0.1 s late leaves the servo without a new reference for that long, about 2 mm
behind on this path. A wrong joint mapping or a lost feed-forward term gives centimetres.
"""

LATE_CYCLE = 0.03
"""A gap between two cycles [s] (three periods at 100 Hz) past which the tracking is not judged.

The trajectory is sampled at the time since a motion's first cycle, so a cycle that comes
late (a loaded machine holds the controller) takes a reference further along the path: the
error jumps, then the loop closes it at its gain. CI once held the controller about 1.7 s
at the start of the dual-arm box, and the box's error began at 13.7 mm.
"""

SETTLING = 0.5
"""The time after a late cycle [s] the loop is given to close the error it left.

After a gap of T (a late cycle, or the simulated hardware held), twice T more: the robot
is as far behind along the path, and catches up within its speed limits (a dual-arm box
held 0.4 s came back within 4 mm 0.65 s later, 2026-12-25).
"""

TEST_STALE_TIMEOUT = 1.0
"""The stale timeout [s] the tests' controllers run with, unless a test gives its own.

The controller's default, 0.2 s, is for a robot's computer. On the shared test machines a
process can go unscheduled for longer (CI once held a controller 1.7 s), and the simulated
hardware too: at 0.2 s such a pause aborts a motion whose test is about something else. The
watchdog's rule itself is tested on the loop (tests/ros/test_loop.py).
"""

_DOMAINS = itertools.count()


def fresh_domain() -> int:
    """A DDS domain no other test of this run uses at the same time, 1 to 100.

    Each pytest-xdist worker (``PYTEST_XDIST_WORKER`` gw0, gw1, ...) takes its own residue
    modulo the workers' count; within one, successive tests take successive domains, offset
    by the process id so that two runs side by side on the machine rarely meet.
    """
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
    per_worker = 100 // workers
    return 1 + worker + workers * ((os.getpid() + next(_DOMAINS)) % per_worker)


def ros_environment() -> dict[str, str]:
    """The environment of one test: a fresh domain, discovery on this machine only."""
    env = os.environ.copy()
    for name in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS"):
        env.pop(name, None)
    env.update(
        ROS_DOMAIN_ID=str(fresh_domain()),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
        RMW_IMPLEMENTATION="rmw_fastrtps_cpp",
        PYTHONUNBUFFERED="1",
    )
    return env


class Node:
    """One ``pyclik`` process, its output in a file."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        self._output = log.open("w")
        self.process = subprocess.Popen(
            [PYCLIK, *args],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=self._output,
            stderr=subprocess.STDOUT,
        )

    def text(self) -> str:
        return self.log.read_text()

    def wait_for(self, pattern: str, timeout: float) -> re.Match[str]:
        """Wait until the output matches ``pattern``; fail with the output if it does not."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = re.search(pattern, self.text())
            if found:
                return found
            if self.process.poll() is not None:
                break
            time.sleep(0.05)
        found = re.search(pattern, self.text())
        if found:
            return found
        pytest.fail(f"no {pattern!r} in {timeout:g} s from {self.log.name}:\n{self.text()}")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5.0)
        self._output.close()


class Launcher:
    """Starts nodes in one test's environment; :meth:`stop_all` ends them."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.env = ros_environment()
        self.nodes: list[Node] = []

    def start(self, name: str, *args: str) -> Node:
        if args[:2] == ("ros", "controller") and not any("stale_timeout:=" in a for a in args):
            args = (*args, "-p", f"stale_timeout:={TEST_STALE_TIMEOUT:g}")
        node = Node(list(args), self.env, self.folder / f"{name}.log")
        self.nodes.append(node)
        return node

    def stop_all(self) -> None:
        for node in self.nodes:
            node.stop()


def run_motion(
    ros: Launcher, motion: str, *params: str, hardware: tuple[str, ...] = ()
) -> tuple[Node, Node]:
    """Start the simulated hardware and a controller that runs ``motion``, logging to runs/.

    ``params`` go to the controller, ``hardware`` to the simulated hardware.
    """
    sim_hw = ros.start("sim_hw", "ros", "sim-hw", *hardware)
    controller = ros.start(
        "controller",
        "ros",
        "controller",
        "--motion",
        str(MOTIONS / motion),
        "--log-dir",
        str(ros.folder / "runs"),
        *params,
    )
    return sim_hw, controller


def run_stack_on_twin(ros: Launcher, stack: Path, motion: str) -> tuple[Node, Node, int]:
    """Run ``motion`` of a stack file on the physics twin, the controller to ``--exit-after``.

    Returns sim-hw (still running), the controller and the controller's exit status; the
    controller logs to runs/.
    """
    sim_hw = ros.start("sim_hw", "ros", "sim-hw", "--stack", str(stack), "--physics", "mujoco")
    controller = ros.start(
        "controller",
        "ros",
        "controller",
        "--stack",
        str(stack),
        "--motion",
        str(MOTIONS / motion),
        "--log-dir",
        str(ros.folder / "runs"),
        "--exit-after",
    )
    sim_hw.wait_for(r"physics: MujocoPlant\(humanoid_upper_body, bandwidth=30 rad/s", 60.0)
    return sim_hw, controller, controller.process.wait(timeout=180.0)


@contextlib.contextmanager
def launched(folder: Path) -> Iterator[Launcher]:
    launcher = Launcher(folder)
    try:
        yield launcher
    finally:
        launcher.stop_all()


def summary(folder: Path, label: str) -> dict[str, Any]:
    """The summary the controller wrote for one arm's run in ``folder``/runs."""
    data: dict[str, Any] = json.loads((folder / "runs" / f"{label}_summary.json").read_text())
    return data


def settled(stamps: np.ndarray, late_states: Sequence[Sequence[float]] = ()) -> np.ndarray:
    """Which of the cycles at ``stamps`` [s] have settled after every gap.

    A gap is two cycles more than ``LATE_CYCLE`` apart, or one of ``late_states``, the
    summary's spans of motion time [s] stepped from a late joint state (the simulated
    hardware was held meanwhile). The cycles in a gap of T and ``SETTLING`` plus 2 T after
    it are not judged.
    """
    gaps = np.array([*itertools.pairwise(stamps), *late_states]).reshape(-1, 2)
    begins, ends = gaps[:, 0], gaps[:, 1]
    late = ends - begins > LATE_CYCLE
    begins, ends = begins[late], ends[late]
    until = ends + SETTLING + 2.0 * (ends - begins)
    inside = (stamps[:, None] > begins[None, :]) & (stamps[:, None] < until[None, :])
    result: np.ndarray = ~np.any(inside, axis=1)
    return result


def longest_hold(stamps: np.ndarray, numbers: dict[str, Any]) -> float:
    """The longest the loop or the simulated hardware was held in a run [s].

    The largest gap between the cycles at ``stamps`` or, from the run's summary
    ``numbers``, the oldest joint state a cycle stepped from.
    """
    return max(float(np.max(np.diff(stamps))), float(numbers["state_age_max_s"]))


def show(capsys: pytest.CaptureFixture[str], line: str) -> None:
    """Print a measured number in the test run's output, captured or not."""
    with capsys.disabled():
        print(f"\n  {line}", end="")


P_INITIAL_START = (
    "  start: {position: [0.386, -0.325, -0.244], rotation: [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]}\n"
)


def laps(folder: Path, name: str, durations: list[float]) -> Path:
    """A motion file: the paper's ellipse once per duration [s], from P_i and R_i."""
    segments = "".join(f"    - {{path: ellipse, duration: {d:g}}}\n" for d in durations)
    path = folder / name
    path.write_text(f"right:\n{P_INITIAL_START}  segments:\n{segments}")
    return path


class Client:
    """An rclpy node in this process, with an executor of its own context."""

    def __init__(self, node: Any, executor: Any) -> None:
        self.node = node
        self.executor = executor

    def status_and_commands(self) -> tuple[list[str], list[list[float]]]:
        """Lists that fill with the controller's status lines and position commands."""
        from std_msgs.msg import Float64MultiArray, String

        status: list[str] = []
        commands: list[list[float]] = []
        self.node.create_subscription(
            String, "/pyclik_controller/status", lambda m: status.append(m.data), 50
        )
        self.node.create_subscription(
            Float64MultiArray,
            "/forward_position_controller/commands",
            lambda m: commands.append(list(m.data)),
            100,
        )
        return status, commands

    def spin_until(
        self, done: Callable[[], bool], timeout: float, every: Callable[[], Any]
    ) -> bool:
        """Call ``every`` and spin until ``done()`` or ``timeout`` [s]; return ``done()``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not done():
            every()
            self.executor.spin_once(timeout_sec=0.02)
        return done()
