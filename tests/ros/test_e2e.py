"""End to end over real DDS: ``pyclik ros sim-hw`` and ``pyclik ros controller`` as processes.

Each test gets a ROS domain of its own and keeps discovery on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), so no traffic leaves the loopback
interface. Every wait is bounded, and every process is stopped (SIGINT, then SIGKILL) when
its test ends, whatever happened.
"""

import contextlib
import itertools
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pyclik import ClikController, FirstOrderServoPlant, humanoid_arm, simulate
from pyclik.paper import GAINS_KP2, ellipse_trajectory
from pyclik.ros.loop import loop_timing
from pyclik.sim.runlog import read_run_csv
from pyclik.sim.simulation import SimulationResult

PYCLIK = str(Path(sys.executable).with_name("pyclik"))
MOTIONS = Path(__file__).parents[2] / "examples" / "motions"

TRACKING_TOLERANCE = 4e-3
"""Largest normalised position error [m] accepted over DDS with the 30 rad/s servo plant.

Measured on the 2-core machine (2026-12-13): 0.61 to 0.91 mm over seven runs (the same
loop simulated at exact periods: 0.58 mm). The margin is for a loaded machine: a cycle
that comes 0.1 s late leaves the servo without a new reference for that long, about 2 mm
behind on this path. A wrong joint mapping or a lost feed-forward term gives centimetres.
"""

STALE_TIMEOUT = 0.2
"""The controller's default stale timeout [s]."""

_DOMAINS = itertools.count()


def ros_environment() -> dict[str, str]:
    """The environment of one test: a fresh domain, discovery on this machine only."""
    env = os.environ.copy()
    for name in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS"):
        env.pop(name, None)
    env.update(
        ROS_DOMAIN_ID=str(1 + (os.getpid() + next(_DOMAINS)) % 100),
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


@contextlib.contextmanager
def launched(folder: Path) -> Iterator[Launcher]:
    launcher = Launcher(folder)
    try:
        yield launcher
    finally:
        launcher.stop_all()


@pytest.fixture
def ros(tmp_path: Path) -> Iterator[Launcher]:
    with launched(tmp_path) as launcher:
        yield launcher


@pytest.fixture(scope="module")
def ellipse_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[SimulationResult, str]:
    """The paper's ellipse on the right arm, run once over DDS; the CSV log and the output."""
    folder = tmp_path_factory.mktemp("ellipse")
    with launched(folder) as ros:
        _, controller = run_motion(ros, "paper_ellipse.yaml")
        controller.wait_for(r"finished paper_ellipse\.yaml after", timeout=60.0)
    return read_run_csv(folder / "runs" / "paper_ellipse_right.csv"), controller.text()


def show(capsys: pytest.CaptureFixture[str], line: str) -> None:
    """Print a measured number in the test run's output, captured or not."""
    with capsys.disabled():
        print(f"\n  {line}", end="")


def test_paper_ellipse_is_tracked(
    ellipse_run: tuple[SimulationResult, str], capsys: pytest.CaptureFixture[str]
) -> None:
    run, output = ellipse_run
    assert run.time[-1] >= 10.0
    assert run.time.shape[0] > 900
    # The desired pose is the paper's ellipse sampled at the measured cycle times.
    paper = ellipse_trajectory()
    expected = np.array([paper.sample(float(t)).position for t in run.time])
    np.testing.assert_allclose(run.desired_positions, expected, atol=1e-12)
    simulated = simulate(
        ClikController(humanoid_arm("right"), gains=GAINS_KP2),
        paper,
        plant=FirstOrderServoPlant(30.0),
    ).metrics()
    error = run.metrics().position_error_max
    show(
        capsys,
        f"max normalised position error over DDS {error * 1e3:.3f} mm (tolerance "
        f"{TRACKING_TOLERANCE * 1e3:g} mm); simulated {simulated.position_error_max * 1e3:.3f} mm",
    )
    assert error < TRACKING_TOLERANCE
    assert f"right max position error {error * 1e3:.3f} mm" in output


def test_loop_rate(
    ellipse_run: tuple[SimulationResult, str], capsys: pytest.CaptureFixture[str]
) -> None:
    run, output = ellipse_run
    mean, jitter = loop_timing(run.time, 100.0)
    show(capsys, f"loop period mean {mean * 1e3:.3f} ms, p99 jitter {jitter * 1e3:.3f} ms")
    assert "loop period mean" in output
    # Sanity only: the machine is shared, so no tight bound on time.
    assert 0.008 < mean < 0.015
    assert jitter < 0.025


def test_stopping_the_hardware_makes_the_controller_hold(
    ros: Launcher, capsys: pytest.CaptureFixture[str]
) -> None:
    # Delay and noise on, so that they run end to end too; the loop must still hold.
    sim_hw, controller = run_motion(
        ros, "paper_ellipse.yaml", hardware=("-p", "delay:=0.01", "-p", "noise:=0.0005")
    )
    sim_hw.wait_for(r"delay 0\.01 s, noise 0\.0005 rad", timeout=30.0)
    controller.wait_for(r"started paper_ellipse\.yaml", timeout=30.0)
    time.sleep(1.0)
    sim_hw.process.kill()  # the hardware is gone at once: no more joint states
    killed = time.time()
    found = controller.wait_for(
        r"\[WARN\] \[(\d+\.\d+)\] \[pyclik_controller\]: holding the last measured position",
        timeout=10.0,
    )
    delay = float(found.group(1)) - killed
    show(
        capsys,
        f"holding {delay * 1e3:.0f} ms after the last joint state (timeout {STALE_TIMEOUT} s)",
    )
    assert delay < STALE_TIMEOUT + 0.5
    assert re.search(
        r"aborted: no valid joint state for 0\.2\d+ s \(timeout 0\.2 s\)", controller.text()
    )
    partial = read_run_csv(ros.folder / "runs" / "paper_ellipse_right.csv")
    assert 1.0 < partial.time[-1] < 5.0


BAD_SPLINE = "right:\n  start: current\n  segments:\n    - {path: spline, duration: 2}\n"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["controller", "--motion", "{bad}"],
            "{bad}: line 4: right.segments[0].path: expected one of line, ellipse, circle, "
            "waypoints; got 'spline'",
        ),
        (
            ["controller", "-p", "command_interface:=velocity"],
            "parameter command_interface: expected one of position, trajectory; got 'velocity'",
        ),
        (["controller", "-p", "stale_timeout:=-1"], "stale_timeout [s]: expected a positive"),
        (["sim-hw", "-p", "rate_hz:=abc"], "parameter rate_hz: expected a number, got 'abc'"),
    ],
)
def test_errors_at_launch_end_the_node(tmp_path: Path, args: list[str], message: str) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_SPLINE)
    finished = subprocess.run(
        [PYCLIK, "ros", *(arg.format(bad=bad) for arg in args)],
        env=ros_environment(),
        capture_output=True,
        text=True,
        timeout=60.0,
        check=False,
    )
    assert finished.returncode == 2
    assert f"pyclik: error: {message.format(bad=bad)}" in finished.stderr


class Client:
    """An rclpy node in this process, with an executor of its own context."""

    def __init__(self, node: Any, executor: Any) -> None:
        self.node = node
        self.executor = executor

    def spin_until(
        self, done: Callable[[], bool], timeout: float, every: Callable[[], Any]
    ) -> bool:
        """Call ``every`` and spin until ``done()`` or ``timeout`` [s]; return ``done()``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not done():
            every()
            self.executor.spin_once(timeout_sec=0.02)
        return done()


@pytest.fixture
def client(ros: Launcher, monkeypatch: pytest.MonkeyPatch) -> Iterator[Client]:
    """A client node in the launcher's domain."""
    for name in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS"):
        monkeypatch.delenv(name, raising=False)
    for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
        monkeypatch.setenv(name, ros.env[name])
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.context.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node: Any = rclpy.create_node("pyclik_test_client", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield Client(node, executor)
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def test_missing_joints_and_a_malformed_motion_get_clear_errors(
    ros: Launcher, client: Client, tmp_path: Path
) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    controller = ros.start("controller", "ros", "controller")
    controller.wait_for("ready:", timeout=30.0)
    status: list[str] = []
    commands: list[list[float]] = []
    history = QoSProfile(depth=50, durability=DurabilityPolicy.TRANSIENT_LOCAL)  # type: ignore[no-untyped-call]
    client.node.create_subscription(
        String, "/pyclik_controller/status", lambda m: status.append(m.data), history
    )
    client.node.create_subscription(
        Float64MultiArray,
        "/forward_position_controller/commands",
        lambda m: commands.append(list(m.data)),
        10,
    )
    states = client.node.create_publisher(JointState, "/joint_states", 10)
    start = client.node.create_publisher(String, "/pyclik_controller/start_motion", 10)
    names = [f"joint{j}" for j in range(1, 15)]

    def publish(joints: list[str]) -> Callable[[], None]:
        return lambda: states.publish(JointState(name=joints, position=[0.0] * len(joints)))

    def said(text: str) -> Callable[[], bool]:
        return lambda: any(text in line for line in status)

    missing = "joint state rejected: joint state: missing joint(s) joint14; expected all of joint1"
    assert client.spin_until(said(missing), 20.0, publish(names[:-1])), status
    assert commands == []  # no command without a complete joint state
    assert missing in controller.text()

    assert client.spin_until(lambda: len(commands) > 5, 10.0, publish(names)), status
    assert all(command == [0.0] * 14 for command in commands)

    bad = tmp_path / "bad.yaml"
    bad.write_text("left:\n  start: here\n  segments: []\n")
    expected = f"motion refused: {bad}: line 2: left.start: expected 'current' or a mapping"

    def publish_and_start() -> None:
        publish(names)()
        start.publish(String(data=str(bad)))

    assert client.spin_until(said(expected), 10.0, publish_and_start), status


def test_dual_arm_motion_moves_both_arms(ros: Launcher, capsys: pytest.CaptureFixture[str]) -> None:
    # The trajectory form of the commands, so that both forms run end to end.
    _, controller = run_motion(ros, "dual_arm.yaml", "-p", "command_interface:=trajectory")
    controller.wait_for(r"commands on /joint_trajectory_controller/joint_trajectory", 30.0)
    controller.wait_for(r"finished dual_arm\.yaml after", timeout=60.0)
    for side in ("right", "left"):
        run = read_run_csv(ros.folder / "runs" / f"dual_arm_{side}.csv")
        at_3s = int(np.argmin(np.abs(run.time - 3.0)))
        assert run.actual_positions[0, 0] == pytest.approx(0.386, abs=1e-6)
        assert run.actual_positions[at_3s, 0] == pytest.approx(0.346, abs=3e-3)
        assert np.ptp(run.joint_positions, axis=0).max() > 0.05
        error = run.metrics().position_error_max
        show(capsys, f"{side} arm: max normalised position error {error * 1e3:.3f} mm")
        assert error < TRACKING_TOLERANCE
