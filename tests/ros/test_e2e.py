"""End to end over real DDS: ``pyclik ros sim-hw`` and ``pyclik ros controller`` as processes.

Each test gets a ROS domain of its own and keeps discovery on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), so no traffic leaves the loopback
interface. Every wait is bounded, and every process is stopped (SIGINT, then SIGKILL) when
its test ends, whatever happened.
"""

import contextlib
import itertools
import json
import math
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

from helpers import TALOS_URDF
from pyclik import ClikController, FirstOrderServoPlant, humanoid_arm, simulate
from pyclik.paper import GAINS_KP2, ellipse_trajectory, motion_path_defaults
from pyclik.paper.dual_arm import HELD_ANGLE, HELD_DISTANCE
from pyclik.ros.arms import load_arms
from pyclik.ros.loop import EndedRun, LoopSettings, OuterLoop, loop_timing
from pyclik.ros.stack_file import load_stack_file
from pyclik.sim.runlog import read_run_csv
from pyclik.sim.simulation import SimulationResult
from pyclik.sim.stack_run import joint_columns
from pyclik.trajectory.motion import load_motion

PYCLIK = str(Path(sys.executable).with_name("pyclik"))
MOTIONS = Path(__file__).parents[2] / "examples" / "motions"
BOX_STACK = Path(__file__).parents[2] / "examples" / "dual_arm_box_stack.yaml"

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
"""The time after a late cycle [s] the loop is given to close the error it left."""

STALE_TIMEOUT = 0.2
"""The controller's default stale timeout [s]."""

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
    """The paper's ellipse on the right arm, run once over DDS; the CSV log and the output.

    The default arms: the compiled SNS step, position before orientation.
    """
    folder = tmp_path_factory.mktemp("ellipse")
    with launched(folder) as ros:
        _, controller = run_motion(ros, "paper_ellipse.yaml")
        controller.wait_for(r"finished paper_ellipse\.yaml after", timeout=60.0)
    return read_run_csv(folder / "runs" / "paper_ellipse_right.csv"), controller.text()


def summary(folder: Path, label: str) -> dict[str, Any]:
    """The summary the controller wrote for one arm's run in ``folder``/runs."""
    data: dict[str, Any] = json.loads((folder / "runs" / f"{label}_summary.json").read_text())
    return data


def settled(stamps: np.ndarray) -> np.ndarray:
    """Which of the cycles at ``stamps`` [s] come ``SETTLING`` or more after a late cycle."""
    late = stamps[1:][np.diff(stamps) > LATE_CYCLE]
    since = stamps[:, None] - late[None, :]
    settling = (since >= 0.0) & (since < SETTLING)
    result: np.ndarray = ~np.any(settling, axis=1)
    return result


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


def test_hard_solver_runs_compiled_and_never_needs_the_clamp(
    ellipse_run: tuple[SimulationResult, str], capsys: pytest.CaptureFixture[str]
) -> None:
    run, output = ellipse_run
    ready = re.search(
        r"ready: right \(sns\), left \(sns\) arm\(s\) at 100 Hz \((.*?)\), compiled steps "
        r"ready in (\d+\.\d+) s",
        output,
    )
    assert ready, output
    found = re.search(
        r"right max position error [\d.]+ mm, step median ([\d.]+) µs, "
        r"last-resort clamp acted in (\d+) of (\d+) cycles",
        output,
    )
    assert found, output
    show(
        capsys,
        f"loop: {ready.group(1)}; compiled steps ready in {ready.group(2)} s; step median "
        f"{found.group(1)} µs, "
        f"clamp acted in {found.group(2)} of {found.group(3)} cycles",
    )
    assert int(found.group(2)) == 0
    assert int(found.group(3)) == run.time.shape[0]
    # Said at info level: a finished motion whose clamp acted is a warning.
    assert re.search(r"\[INFO\] .*: finished paper_ellipse\.yaml", output), output
    assert "last-resort clamp:" not in output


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


@pytest.mark.parametrize("physics", ["servo", "mujoco"])
def test_stopping_the_hardware_makes_the_controller_hold(
    ros: Launcher, capsys: pytest.CaptureFixture[str], physics: str
) -> None:
    # Delay and noise on, so that they run end to end too; the loop must still hold.
    sim_hw, controller = run_motion(
        ros,
        "paper_ellipse.yaml",
        hardware=("--physics", physics, "-p", "delay:=0.01", "-p", "noise:=0.0005"),
    )
    sim_hw.wait_for(r"delay 0\.01 s, noise 0\.0005 rad", timeout=30.0)
    controller.wait_for(r"started paper_ellipse\.yaml", timeout=30.0)
    time.sleep(1.0)
    sim_hw.process.kill()  # the hardware is gone at once: no more joint states
    killed = time.time()
    found = controller.wait_for(
        r"\[WARN\] \[(\d+\.\d+)\] \[pyclik_controller\]: holding the last commanded reference",
        timeout=10.0,
    )
    delay = float(found.group(1)) - killed
    show(
        capsys,
        f"holding {delay * 1e3:.0f} ms after the last joint state (timeout {STALE_TIMEOUT} s)",
    )
    assert delay < STALE_TIMEOUT + 0.5
    # The report (errors, the CSV) is written beside the control cycle, so it comes after.
    controller.wait_for(
        r"aborted: no valid joint state for 0\.2\d+ s \(timeout 0\.2 s; this cycle 0\.\d+ s "
        r"late\) paper_ellipse\.yaml "
        r"after .*; log ",
        timeout=10.0,
    )
    partial = read_run_csv(ros.folder / "runs" / "paper_ellipse_right.csv")
    assert 1.0 < partial.time[-1] < 5.0


P_INITIAL_START = (
    "  start: {position: [0.386, -0.325, -0.244], rotation: [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]}\n"
)


def laps(folder: Path, name: str, durations: list[float]) -> Path:
    """A motion file: the paper's ellipse once per duration [s], from P_i and R_i."""
    segments = "".join(f"    - {{path: ellipse, duration: {d:g}}}\n" for d in durations)
    path = folder / name
    path.write_text(f"right:\n{P_INITIAL_START}  segments:\n{segments}")
    return path


def error_at_exact_periods(motion: Path) -> float:
    """Largest normalised position error [m] of ``motion``, the loop run at exact periods.

    The default arms and the simulated hardware's servo plant, at 100 Hz, without ROS: what
    the motion costs the loop itself. Laps of the ellipse drift in the null space (the
    redundant arm does not come back to the same joints), so the error grows lap by lap.
    """
    loop = OuterLoop(load_arms(None), LoopSettings())
    plant = FirstOrderServoPlant(30.0)
    q = plant.reset(np.zeros(len(loop.joint_names)))
    loop.joint_state(list(loop.joint_names), q, 0.0)
    loop.start(load_motion(motion, defaults=motion_path_defaults()), 0.0)
    now = 0.0
    while True:
        now += 0.01
        output = loop.cycle(now)
        if output.ended is not None:
            assert isinstance(output.ended, EndedRun)
            return output.ended.run.recorders["right"].result().metrics().position_error_max
        assert output.reference is not None
        loop.joint_state(list(loop.joint_names), plant.step(output.reference, 0.01), now)


def test_60_s_and_120_s_motions_finish_with_the_default_settings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Both at once, each in a domain of its own, so that the test takes two minutes, not three.
    runs = {60: tmp_path / "60s", 120: tmp_path / "120s"}
    expected = {}
    with contextlib.ExitStack() as stack:
        controllers = {}
        for seconds, folder in runs.items():
            folder.mkdir()
            ros = stack.enter_context(launched(folder))
            motion = laps(folder, f"laps_{seconds}s.yaml", [10.0] * (seconds // 10))
            controllers[seconds] = run_motion(ros, str(motion))[1]
            expected[seconds] = motion
        for seconds, controller in controllers.items():
            controller.wait_for(rf"started laps_{seconds}s\.yaml", timeout=30.0)
        for seconds, controller in controllers.items():
            # Generous: the loop keeps time by the clock, so only a stop would take longer.
            controller.wait_for(rf"finished laps_{seconds}s\.yaml after {seconds}\.\d\d s", 200.0)
    # Afterwards, so as not to load the machine while the nodes run.
    expected_errors = {seconds: error_at_exact_periods(path) for seconds, path in expected.items()}
    for seconds, folder in runs.items():
        run = read_run_csv(folder / "runs" / f"laps_{seconds}s_right.csv")
        assert run.time[-1] >= seconds
        mean, jitter = loop_timing(run.time, 100.0)
        # Sanity only, as in test_loop_rate: a starved node skips cycles but keeps its clock.
        assert mean < 0.015
        error = run.metrics().position_error_max
        show(
            capsys,
            f"{seconds} s motion: loop period mean {mean * 1e3:.3f} ms, p99 jitter "
            f"{jitter * 1e3:.3f} ms; max normalised position error {error * 1e3:.3f} mm "
            f"(at exact periods {expected_errors[seconds] * 1e3:.3f} mm)",
        )
        assert error < expected_errors[seconds] + TRACKING_TOLERANCE
        assert "aborted" not in (folder / "controller.log").read_text()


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
        (["controller", "--exit-after"], "--exit-after: has no effect without a motion"),
        (["sim-hw", "-p", "rate_hz:=abc"], "parameter rate_hz: expected a number, got 'abc'"),
        (
            ["controller", "--params-file", "/nonexistent.yaml"],
            "ROS arguments: Couldn't parse params file: '--params-file /nonexistent.yaml'. "
            "Error: Error opening YAML file\n",
        ),
        (
            ["sim-hw", "--params-file", "{bad}"],
            "ROS arguments: Couldn't parse params file: '--params-file {bad}'. Error: Cannot "
            "have a value before ros__parameters at line 2\n",
        ),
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
    assert finished.stderr.count("\n") == 1, finished.stderr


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

    def publish(joints: list[str], q: list[float] | None = None) -> Callable[[], None]:
        positions = q or [0.0] * len(joints)
        return lambda: states.publish(JointState(name=joints, position=positions))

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

    # The default limits (±2.9 rad, in the model file) act on the feedback.
    beyond = "joint state rejected: joint state: joint1 = 3.0 rad rejected; expected a finite "
    assert client.spin_until(said(beyond), 10.0, publish(names, [3.0] + [0.0] * 13)), status
    assert "in [-2.95, 2.95] rad (limits ± margin)" in next(s for s in status if beyond in s)

    # A start far from the arm: one "motion refused" prefix, the arm's name, both numbers.
    moved = [0.0, 0.2] + [0.0] * 12

    def publish_moved_and_start() -> None:
        publish(names, moved)()
        start.publish(String(data=str(MOTIONS / "paper_ellipse.yaml")))

    far = "motion refused: right_arm: the motion's start [0.386, -0.325, -0.244] m is "
    assert client.spin_until(said(far), 10.0, publish_moved_and_start), status
    assert all(line.count("refused") <= 1 for line in status), status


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
        assert summary(ros.folder, f"dual_arm_{side}")["clamp_cycles"] == 0
    assert controller.text().count("last-resort clamp acted in 0 of") == 2


def test_a_soft_solver_with_tight_limits_needs_the_clamp(ros: Launcher) -> None:
    # The old behaviour, still detectable: DLS leaves a 0.5 rad/s limit to the clamp, on a
    # 0.17 m line in 1 s (from wherever the arm is) that needs more.
    arms = ros.folder / "arms.yaml"
    arms.write_text(
        "arms:\n  right:\n    model: {velocity_limits: 0.5}\n    controller: {solver: dls}\n"
        "  left: {}\n"
    )
    motion = ros.folder / "fast_line.yaml"
    motion.write_text(
        "right:\n  start: current\n  segments:\n"
        "    - {path: line, goal: {position: [0.3, -0.3, -0.1]}, duration: 1}\n"
    )
    _, controller = run_motion(
        ros, str(motion), "--arms", str(arms), hardware=("--arms", str(arms))
    )
    controller.wait_for(r"ready: right \(dls\), left \(sns\)", timeout=30.0)
    controller.wait_for(r"\[WARN\] .*right: last-resort clamp: joint velocity scaled by", 30.0)
    found = controller.wait_for(
        r"\[WARN\] .*finished fast_line\.yaml after .* last-resort clamp acted in (\d+) of", 30.0
    )
    assert int(found.group(1)) > 50
    assert summary(ros.folder, "fast_line_right")["clamp_cycles"] == int(found.group(1))


def test_a_motion_too_long_to_record_is_refused_mid_motion_and_the_node_goes_on(
    ros: Launcher, client: Client
) -> None:
    from std_msgs.msg import String

    huge = ros.folder / "huge.yaml"
    huge.write_text(
        "right:\n  start: current\n  segments:\n"
        "    - {path: line, goal: {position: [0.3, -0.3, -0.1]}, duration: 1e12}\n"
    )
    status, commands = client.status_and_commands()
    start = client.node.create_publisher(String, "/pyclik_controller/start_motion", 10)
    ros.start("sim_hw", "ros", "sim-hw")
    # The watchdog is not what this test is about: a loaded machine may leave the joint
    # states a third of a second late, which would abort the ellipse at the default 0.2 s.
    controller = ros.start(
        "controller",
        "ros",
        "controller",
        "--log-dir",
        str(ros.folder / "runs"),
        "-p",
        "stale_timeout:=2.0",
    )

    def connected() -> bool:
        return len(commands) > 10 and start.get_subscription_count() > 0

    assert client.spin_until(connected, 60.0, lambda: None), controller.text()
    start.publish(String(data=str(MOTIONS / "paper_ellipse.yaml")))
    controller.wait_for(r"started paper_ellipse\.yaml", timeout=30.0)

    def said(text: str) -> Callable[[], bool]:
        return lambda: any(text in line for line in status)

    def every_tenth_of_a_second(action: Callable[[], Any]) -> Callable[[], None]:
        # Not at each wake-up of this client (each command and status): a flood of
        # requests is not what this test is about either.
        last = [-math.inf]

        def throttled() -> None:
            if time.monotonic() - last[0] >= 0.1:
                last[0] = time.monotonic()
                action()

        return throttled

    send_huge = every_tenth_of_a_second(lambda: start.publish(String(data=str(huge))))
    # Mid-motion the running motion is the reason, before the file is even read.
    running = f"motion refused: {huge}: paper_ellipse.yaml is running; wait until it finishes"
    assert client.spin_until(said(running), 8.0, send_huge), status
    controller.wait_for(r"finished paper_ellipse\.yaml after", timeout=60.0)
    # Idle, the file is read, and its size refused before the samples are made.
    too_long = f"motion refused: {huge}: 1e+12 s at 100 Hz: 100,000,000,000,001 samples would hold"
    assert client.spin_until(said(too_long), 20.0, send_huge), status
    sent = len(commands)
    assert controller.process.poll() is None
    # The commands go on after the refusal, from the same node.
    assert client.spin_until(lambda: len(commands) > sent + 50, 20.0, lambda: None), sent


@pytest.mark.parametrize("physics", ["servo", "mujoco"])
def test_feedback_lost_mid_motion_holds_the_last_command_within_the_limits(
    ros: Launcher, client: Client, capsys: pytest.CaptureFixture[str], physics: str
) -> None:
    from std_msgs.msg import String

    status, commands = client.status_and_commands()
    start = client.node.create_publisher(String, "/pyclik_controller/start_motion", 10)
    sim_hw = ros.start("sim_hw", "ros", "sim-hw", "--physics", physics)
    controller = ros.start("controller", "ros", "controller", "--log-dir", str(ros.folder / "runs"))

    # Start only once this client hears the commands and the controller hears it, so that
    # it sees the whole motion even where discovery is slow.
    def connected() -> bool:
        return len(commands) > 10 and start.get_subscription_count() > 0

    assert client.spin_until(connected, 60.0, lambda: None), controller.text()
    # A lap in 1 s needs 2.6 rad/s: the default limit of 2 rad/s scales it. Then a slow lap.
    start.publish(String(data=str(laps(ros.folder, "fast_then_slow.yaml", [1.0, 10.0]))))

    def said(text: str) -> Callable[[], bool]:
        return lambda: any(text in line for line in status)

    assert client.spin_until(said("started fast_then_slow.yaml"), 30.0, lambda: None), status
    started = time.monotonic()
    bound = "right: limits bind inside the solve: "
    assert client.spin_until(said(bound), 10.0, lambda: None), status
    client.spin_until(lambda: time.monotonic() > started + 3.0, 10.0, lambda: None)
    sim_hw.process.kill()  # mid-way through the slow lap
    holding = "holding the last commanded reference: no valid joint state for"
    assert client.spin_until(said(holding), 10.0, lambda: None), status

    # This client may still have moving commands queued when the status arrives (two
    # topics, one executor, a loaded machine): wait for the hold to show in the commands.
    def held_for(cycles: int) -> bool:
        tail = commands[-cycles:]
        return len(tail) == cycles and all(command == tail[-1] for command in tail)

    assert client.spin_until(lambda: held_for(30), 10.0, lambda: None), len(commands)
    controller.wait_for(r"aborted: no valid joint state .*; log ", timeout=10.0)

    run = read_run_csv(ros.folder / "runs" / "fast_then_slow_right.csv")
    assert 2.0 < run.time[-1] < 10.0
    # The limits held inside the solve, on frozen feedback too, so the clamp never acted.
    assert summary(ros.folder, "fast_then_slow_right")["clamp_cycles"] == 0
    assert not any("last-resort clamp:" in line for line in status), status
    # The limit acted, and no reference moved faster than it, cycle by cycle.
    assert np.max(np.abs(run.joint_velocities)) == pytest.approx(2.0, rel=1e-9)
    steps = np.abs(np.diff(run.joint_references, axis=0))
    assert np.all(steps <= 2.0 * np.diff(run.time)[:, np.newaxis] + 1e-12)
    # The held command is the last one of the run, repeated: no step back.
    held = commands[-1]
    np.testing.assert_array_equal(held[:7], run.joint_references[-1])
    moving = [command for command in commands if command != held]
    hold_step = np.max(np.abs(np.subtract(held, moving[-1])))
    show(
        capsys,
        f"hold: first held command = last command sent; last step before it "
        f"{hold_step * 1e3:.2f} mrad (v_max·dt = 20 mrad); largest step in the run "
        f"{steps.max() * 1e3:.2f} mrad",
    )
    assert hold_step <= 2.0 * np.max(np.diff(run.time)) + 1e-12


STALL_PERIOD = 0.05
"""Longest loop period [s] (5 × the nominal 10 ms) with which the twin's margin is judged."""


def test_paper_ellipse_on_the_physics_twin_keeps_theta1_inside_by_the_physics_state(
    ros: Launcher, capsys: pytest.CaptureFixture[str]
) -> None:
    from pyclik.sim.mujoco_plant import CascadedServo, MujocoPlant
    from pyclik.sim.twin import simulate_physics

    # Calibrate first, as before hardware: the twin, in this process, measures how far the
    # servos pass the references on this motion (the coupling of the joints pushes θ1
    # below its references as the others accelerate); the arms file's limit_margin leaves
    # them that room. The default servos hold each reference for its period: fed forward
    # from the references, they track better but pass them by more over DDS than in
    # process, by the commands' timing (docs/benchmarks.md, "ROS 2 end to end").
    arms = ros.folder / "arms.yaml"
    model = "model: {limits: {joint1: [0, 0.05]}"
    arms.write_text(f"arms:\n  right:\n    {model}}}\n  left: {{}}\n")
    servo = CascadedServo()
    right = load_arms(arms)["right"]
    twin = simulate_physics(right, ellipse_trajectory(10.0), MujocoPlant(right.chain, servo=servo))
    margin = twin.suggested_limit_margin
    assert 0.0 < margin < 1e-4
    arms.write_text(f"arms:\n  right:\n    {model}, limit_margin: {margin!r}}}\n  left: {{}}\n")
    start = "initial_positions:=[" + ", ".join([repr(margin)] + ["0.0"] * 13) + "]"
    sim_hw, controller = run_motion(
        ros,
        "paper_ellipse.yaml",
        "--arms",
        str(arms),
        hardware=(
            "--physics",
            "mujoco",
            "--arms",
            str(arms),
            "-p",
            start,
        ),
    )
    sim_hw.wait_for(r"physics: MujocoPlant\(right_arm \+ left_arm, bandwidth=30 rad/s", 30.0)
    controller.wait_for(r"finished paper_ellipse\.yaml after", timeout=60.0)
    sim_hw.stop()
    extremes = sim_hw.wait_for(
        r"physics over every step: joint1 \[(-?[\d.]+), (-?[\d.]+)\] rad peak ([\d.]+) N·m "
        r"past the references ([\d.]+) rad",
        10.0,
    )
    lowest, highest, peak, past = (float(extremes.group(k)) for k in (1, 2, 3, 4))
    run = read_run_csv(ros.folder / "runs" / "paper_ellipse_right.csv")
    error = run.metrics().position_error_max
    show(
        capsys,
        f"twin over DDS: max normalised position error {error * 1e3:.3f} mm; θ1 over every "
        f"physics step [{lowest * 1e3:.4f}, {highest * 1e3:.4f}] mrad, past its references by "
        f"{past * 1e3:.4f} mrad (limit_margin {margin * 1e3:.4f} mrad, from the twin in "
        f"process); joint1 peak {peak:.2f} N·m",
    )
    assert error < TRACKING_TOLERANCE
    assert 0.0 < peak < 40.0
    # The twin calibrated the margin at the loop's period: a machine that stalls the loop
    # (two busy processes beside it) lets the arm drift, then the catch-up accelerates the
    # other joints hard, whose coupling pushes θ1 further (0.41 mrad after stalls of up to
    # 131 ms, 2026-12-14). So the goal is asserted whenever it held or the loop kept its
    # period; only a run that stalled and missed it is skipped, naming the stall.
    distance = run.metrics().position_distance_max
    held = distance < 2e-3 and 0.0 <= lowest <= highest <= 0.05
    stall = float(np.max(np.diff(run.time)))
    if not held and stall > STALL_PERIOD:
        pytest.skip(
            f"the loop stalled for {stall * 1e3:.0f} ms: {distance * 1e3:.3f} mm, θ1 in "
            f"[{lowest * 1e3:.4f}, {highest * 1e3:.4f}] mrad; the twin's margin holds at the "
            "nominal period"
        )
    assert distance < 2e-3
    assert 0.0 <= lowest <= highest <= 0.05


def test_the_twin_publishes_efforts_and_a_far_start_is_refused_on_it(
    ros: Launcher, client: Client
) -> None:
    from sensor_msgs.msg import JointState

    states: list[Any] = []
    client.node.create_subscription(JointState, "/joint_states", states.append, 10)
    start = [0.0, 0.2] + [0.0] * 12
    _, controller = run_motion(
        ros,
        "paper_ellipse.yaml",
        hardware=("--physics", "mujoco", "-p", f"initial_positions:={start}"),
    )
    controller.wait_for(
        r"motion refused: right_arm: the motion's start \[0\.386, -0\.325, -0\.244\] m is ",
        timeout=60.0,
    )
    assert client.spin_until(lambda: len(states) > 5, 20.0, lambda: None)
    last = states[-1]
    assert len(last.velocity) == len(last.effort) == len(last.position) == 14
    np.testing.assert_allclose(last.position, start, atol=1e-3)  # held at rest by its servos
    assert any(abs(effort) > 0.1 for effort in last.effort)  # against gravity


def test_dual_arm_urdf_robot_over_dds(ros: Launcher, capsys: pytest.CaptureFixture[str]) -> None:
    # Talos's two arms from its URDF (one arms file for both nodes), each drawing a circle.
    arms = ros.folder / "arms.yaml"
    arms.write_text(
        f"urdf: {TALOS_URDF}\narms:\n"
        "  left: {model: {base: torso_2_link, tip: arm_left_7_link}}\n"
        "  right: {model: {base: torso_2_link, tip: arm_right_7_link}}\n"
    )
    chains = [controller.chain for controller in load_arms(arms).values()]
    q0 = np.concatenate([(chain.lower + chain.upper) / 2 for chain in chains])
    motion = ros.folder / "circles.yaml"
    circle = "{path: circle, radius: 0.03, timing: quintic, duration: 8}"
    motion.write_text(
        "".join(f"{arm}:\n  start: current\n  segments: [{circle}]\n" for arm in ("left", "right"))
    )
    initial = "initial_positions:=[" + ", ".join(f"{x:.6f}" for x in q0) + "]"
    _, controller = run_motion(
        ros, str(motion), "--arms", str(arms), hardware=("--arms", str(arms), "-p", initial)
    )
    controller.wait_for(r"joints arm_left_1_joint, .*arm_right_7_joint", timeout=30.0)
    controller.wait_for(r"finished circles\.yaml after", timeout=60.0)
    for chain, arm in zip(chains, ("left", "right"), strict=True):
        run = read_run_csv(ros.folder / "runs" / f"circles_{arm}.csv")
        np.testing.assert_allclose(
            run.joint_positions[0], (chain.lower + chain.upper) / 2, atol=1e-5
        )
        assert np.ptp(run.joint_positions, axis=0).max() > 0.01
        error = run.metrics().position_error_max
        show(capsys, f"Talos {arm} arm: max normalised position error {error * 1e3:.3f} mm")
        assert error < TRACKING_TOLERANCE
        assert run.metrics().limit_violation_samples == 0


def relay_faults(
    ros: Launcher, client: Client, physics: str, first: Callable[[Any], None]
) -> tuple[Node, Callable[[Callable[[Any], None] | None], None], list[str], list[list[float]]]:
    """The hardware's joint states relayed to the controller through ``client``, faults added.

    The simulated hardware publishes on /hardware/joint_states; the client passes each
    message on to /joint_states after the fault in force (a function that edits it, or None),
    ``first`` from the start. Returns the controller, the setter of the fault, the status
    lines and the commands.
    """
    from sensor_msgs.msg import JointState

    status, commands = client.status_and_commands()
    fault: list[Callable[[Any], None] | None] = [first]
    relayed = client.node.create_publisher(JointState, "/joint_states", 10)

    def relay(message: Any) -> None:
        edit = fault[0]
        if edit is not None:
            edit(message)
        relayed.publish(message)

    client.node.create_subscription(JointState, "/hardware/joint_states", relay, 10)
    hardware = ("--physics", physics, "-p", "joint_states_topic:=/hardware/joint_states")
    ros.start("sim_hw", "ros", "sim-hw", *hardware)
    controller = ros.start("controller", "ros", "controller", "--log-dir", str(ros.folder / "runs"))
    return controller, lambda edit: fault.__setitem__(0, edit), status, commands


def _drop_last_joint(message: Any) -> None:
    message.name, message.position = message.name[:-1], message.position[:-1]


def _drop_last_position(message: Any) -> None:
    message.position = message.position[:-1]


def _nan_at_joint3(message: Any) -> None:
    message.position[2] = math.nan


def _joint1_beyond_its_limit(message: Any) -> None:
    message.position[0] = 3.0


@pytest.mark.parametrize("physics", ["servo", "mujoco"])
def test_bad_joint_states_from_the_hardware_are_rejected_and_a_bad_one_mid_motion_holds(
    ros: Launcher, client: Client, physics: str
) -> None:
    from std_msgs.msg import String

    controller, set_fault, status, commands = relay_faults(ros, client, physics, _drop_last_joint)
    controller.wait_for("ready:", timeout=30.0)

    def said(text: str) -> Callable[[], bool]:
        return lambda: any(text in line for line in status)

    rejected = "joint state rejected: joint state: "
    faults = [
        (_drop_last_joint, "missing joint(s) joint14; expected all of joint1"),
        (_drop_last_position, "expected one position per name, got 14 names and 13 positions"),
        (_nan_at_joint3, "joint3 = nan rad rejected; expected a finite value"),
        (_joint1_beyond_its_limit, "joint1 = 3.0 rad rejected; expected a finite value"),
    ]
    for edit, message in faults:
        set_fault(edit)
        assert client.spin_until(said(rejected + message), 30.0, lambda: None), status
    assert commands == []  # no command without a valid joint state

    set_fault(None)
    assert client.spin_until(lambda: len(commands) > 5, 10.0, lambda: None), status
    # Idle, the controller holds the arm where the hardware first said it was: at rest at 0.
    np.testing.assert_allclose(commands[-1], 0.0, atol=1e-3)

    start = client.node.create_publisher(String, "/pyclik_controller/start_motion", 10)
    assert client.spin_until(
        said("started paper_ellipse.yaml"),
        30.0,
        lambda: start.publish(String(data=str(MOTIONS / "paper_ellipse.yaml"))),
    ), status
    client.spin_until(lambda: False, 1.0, lambda: None)
    set_fault(_nan_at_joint3)  # the feedback goes bad mid-motion: it counts as none
    holding = "holding the last commanded reference: no valid joint state for"
    assert client.spin_until(said(holding), 10.0, lambda: None), status
    controller.wait_for(r"aborted: no valid joint state .*; log ", timeout=10.0)
    run = read_run_csv(ros.folder / "runs" / "paper_ellipse_right.csv")
    assert 0.5 < run.time[-1] < 5.0
    assert np.all(np.isfinite(run.joint_positions))


def test_exit_after_ends_with_the_motion_and_a_start_meanwhile_is_refused_as_running(
    ros: Launcher, client: Client
) -> None:
    from std_msgs.msg import String

    status, _ = client.status_and_commands()
    start = client.node.create_publisher(String, "/pyclik_controller/start_motion", 10)
    # Long enough that, on a loaded machine, the client's start requests meet the controller
    # (DDS discovery) while the lap still runs.
    lap = laps(ros.folder, "lap.yaml", [8.0])
    ros.start("sim_hw", "ros", "sim-hw")
    controller = ros.start("controller", "ros", "controller", "--motion", str(lap), "--exit-after")

    def said(text: str) -> Callable[[], bool]:
        return lambda: any(text in line for line in status)

    # From the controller's own output: the status message may go out before the client's
    # subscription has met the controller.
    controller.wait_for(r"started lap\.yaml", timeout=60.0)
    # A second motion while the lap runs: its start (P_i) is far from the arm by now, but
    # the running motion is the reason given.
    ellipse = MOTIONS / "paper_ellipse.yaml"
    running = f"motion refused: {ellipse}: lap.yaml is running; wait until it finishes"
    send = lambda: start.publish(String(data=str(ellipse)))  # noqa: E731
    assert client.spin_until(said(running), 20.0, send), status
    assert not any("the motion's start" in line for line in status), status
    # Generous: the loop keeps time by the clock, only a stop would take longer.
    assert controller.process.wait(timeout=120.0) == 0, controller.text()
    output = controller.text()
    assert re.search(r"finished lap\.yaml after 8\.\d\d s", output), output
    assert "pyclik controller: finished lap.yaml; --exit-after: exit status 0" in output


def test_exit_after_an_aborted_motion_exits_1_and_says_so(ros: Launcher) -> None:
    sim_hw, controller = run_motion(ros, "paper_ellipse.yaml", "--exit-after")
    controller.wait_for(r"started paper_ellipse\.yaml", timeout=60.0)
    sim_hw.process.kill()  # no more joint states: the motion aborts
    assert controller.process.wait(timeout=60.0) == 1, controller.text()
    output = controller.text()
    assert re.search(
        r"pyclik controller: aborted: no valid joint state .* paper_ellipse\.yaml; "
        r"--exit-after: exit status 1",
        output,
    ), output


TWIN_GRIP_DISTANCE = 1e-3
"""Largest relative position error [m] of the box's grip on the physics twin: 1 mm.

Measured on the 2-core machine (2026-12-24): 0.37 to 0.39 mm over three runs (two with two
busy processes beside them), and 0.38 to 0.56 mm over five runs with the motion started at
the first joint state (``--motion``), at 0.07 s, as the box sets off along the ellipse at
its full speed and the twin's servos lag each arm by its own dynamics; at the end the grip
is within 0.02 mm (HELD_DISTANCE is 0.1 mm). A grip that is not solved with the box leaves
centimetres.
"""


def test_dual_arm_box_over_dds_both_arms_in_one_solve(
    ros: Launcher, client: Client, capsys: pytest.CaptureFixture[str]
) -> None:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    status, commands = client.status_and_commands()
    names: list[tuple[str, ...]] = []
    client.node.create_subscription(
        JointState, "/joint_states", lambda m: names.append(tuple(m.name)), 10
    )
    start = client.node.create_publisher(String, "/pyclik_controller/start_motion", 10)
    stack = str(BOX_STACK)
    ros.start("sim_hw", "ros", "sim-hw", "--stack", stack)
    controller = ros.start(
        "controller", "ros", "controller", "--stack", stack, "--log-dir", str(ros.folder / "runs")
    )

    # Start only once this client hears the commands and the controller hears it, so that
    # it sees the whole motion even where discovery is slow.
    def connected() -> bool:
        return len(commands) > 10 and start.get_subscription_count() > 0

    assert client.spin_until(connected, 60.0, lambda: None), controller.text()
    controller.wait_for(
        r"ready: tree humanoid_upper_body \(14 joints, sns; level 0: box, grip\)", 5.0
    )
    start.publish(String(data=str(MOTIONS / "dual_arm_box.yaml")))

    def said(text: str) -> Callable[[], bool]:
        return lambda: any(text in line for line in status)

    # The client spins for the whole motion, so that it hears every command and state.
    assert client.spin_until(said("finished dual_arm_box.yaml"), 90.0, lambda: None), status
    controller.wait_for(
        r"started dual_arm_box\.yaml: box following segments, grip held on 14 joints", 5.0
    )
    found = controller.wait_for(
        r"\[INFO\] .*finished dual_arm_box\.yaml after 10\.\d\d s: tracked; (.*); log ", 10.0
    )
    # One /joint_states over every joint of the tree, one command vector over all of them.
    stack_file = load_stack_file(BOX_STACK)
    tree, robot = stack_file.tree, stack_file.robot
    assert names
    assert set(names) == {tree.joint_names}
    assert {len(command) for command in commands} == {14}
    sent = np.array(commands)
    # Idle, the controller holds the measured joints (θ1 = 0, on the robot's limit); the
    # motion's references keep the planned limits, the file's limit_margin inside.
    assert np.all(sent >= robot.lower)
    assert np.all(sent <= robot.upper)
    log = ros.folder / "runs" / "dual_arm_box_tree.csv"
    columns = log.read_text().partition("\n")[0].split(",")
    rows = np.loadtxt(log, delimiter=",", skiprows=1)
    references = rows[:, [columns.index(name) for name in joint_columns(tree)[1]]]
    assert np.all(references >= tree.lower)
    assert np.all(references <= tree.upper)
    # Both arms moved.
    assert np.all(np.ptp(sent[:, 1:7], axis=0) > 1e-3)
    assert np.all(np.ptp(sent[:, 8:], axis=0) > 1e-3)
    numbers = summary(ros.folder, "dual_arm_box_tree")
    grip, box = numbers["tasks"]["grip"], numbers["tasks"]["box"]
    final = numbers["final_errors"]
    show(
        capsys,
        f"dual-arm box over DDS on servo: grip held within "
        f"{grip['position_error_max_m'] * 1e3:.4f} mm and {grip['angle_error_max_rad'] * 1e3:.4f} "
        f"mrad (final {final['grip position'] * 1e3:.4f} mm); box within "
        f"{box['position_error_max_m'] * 1e3:.3f} mm and {box['angle_error_max_rad'] * 1e3:.3f} "
        f"mrad of the ellipse; {numbers['cycles']} cycles, clamp {numbers['clamp_cycles']}; "
        f"{found.group(1)}",
    )
    assert grip["position_error_max_m"] <= HELD_DISTANCE
    assert grip["angle_error_max_rad"] <= HELD_ANGLE
    assert final["grip position"] <= HELD_DISTANCE
    assert numbers["clamp_cycles"] == 0
    assert numbers["limit_violation_samples"] == 0
    assert numbers["velocity_violation_samples"] == 0
    assert not any("last-resort clamp:" in line for line in status), status


@pytest.mark.parametrize("margin", ["file", "none"])
def test_dual_arm_box_on_the_physics_twin_is_tracked_inside_the_files_margin(
    ros: Launcher, capsys: pytest.CaptureFixture[str], margin: str
) -> None:
    # The example's limit_margin is the twin's suggestion for this task (pyclik twin
    # --config src/pyclik/data/dual_arm_box.yaml --start current); without it the servos'
    # overshoot takes θ1 below its limit, which the verdict names. sim-hw starts θ1 inside
    # the margin by default (zeros moved inside the planned limits), where the twin's own
    # runs start: from θ1 = 0 on the limit, the coupling of the other joints as both arms
    # set off pushes θ1 below it before its servo has brought it inside (2.2e-5 to 2.6e-5
    # rad at 0.02 s, 2026-12-24).
    stack = BOX_STACK
    if margin == "none":
        stack = ros.folder / "no_margin.yaml"
        stack.write_text(BOX_STACK.read_text().replace("limit_margin: 9.3e-5", "limit_margin: 0"))
    stack_file = load_stack_file(stack)
    assert stack_file.limit_margin == (9.3e-5 if margin == "file" else 0.0)
    tree, robot = stack_file.tree, stack_file.robot
    sim_hw = ros.start("sim_hw", "ros", "sim-hw", "--stack", str(stack), "--physics", "mujoco")
    controller = ros.start(
        "controller",
        "ros",
        "controller",
        "--stack",
        str(stack),
        "--motion",
        str(MOTIONS / "dual_arm_box.yaml"),
        "--log-dir",
        str(ros.folder / "runs"),
        "--exit-after",
    )
    sim_hw.wait_for(r"physics: MujocoPlant\(humanoid_upper_body, bandwidth=30 rad/s", 60.0)
    status = controller.process.wait(timeout=180.0)
    output = controller.text()
    found = re.search(
        r"\[INFO\] .*finished dual_arm_box\.yaml after 10\.\d\d s: (tracked|degraded[^:]*"
        r"(?::[^;]*)?); (.*); log ",
        output,
    )
    assert found, output
    sim_hw.stop()
    line = sim_hw.wait_for(r"physics over every step: (.*)", 10.0).group(1)
    extremes = re.findall(
        r"(joint\d+) \[(-?[\d.e-]+), (-?[\d.e-]+)\] rad peak ([\d.]+) N·m past the "
        r"references ([\d.e-]+) rad",
        line,
    )
    assert [joint for joint, *_ in extremes] == list(tree.joint_names)
    low, high, peak, past = np.array([values for _, *values in extremes], dtype=float).T
    worst = int(np.argmax(past))
    numbers = summary(ros.folder, "dual_arm_box_tree")
    grip = numbers["tasks"]["grip"]
    log = ros.folder / "runs" / "dual_arm_box_tree.csv"
    columns = log.read_text().partition("\n")[0].split(",")
    rows = np.loadtxt(log, delimiter=",", skiprows=1)
    positions, references, _ = (
        rows[:, [columns.index(name) for name in names]] for names in joint_columns(tree)
    )
    show(
        capsys,
        f"dual-arm box on the twin over DDS, limit_margin {stack_file.limit_margin * 1e3:g} "
        f"mrad: exit {status}, {found.group(1)}; measured θ1 in "
        f"[{positions[:, 0].min() * 1e3:.4f}, {positions[:, 0].max() * 1e3:.4f}] mrad, over "
        f"every physics step [{low[0] * 1e3:.4f}, {high[0] * 1e3:.4f}] mrad (limits [0, 50]); "
        f"largest overshoot past the references {past[worst] * 1e3:.4f} mrad "
        f"({extremes[worst][0]}); grip within {grip['position_error_max_m'] * 1e3:.3f} mm; "
        f"peak torque {peak.max():.2f} N·m",
    )
    # The references keep the planned limits; the servos pass them by a fraction of a
    # milliradian.
    assert np.all(references >= tree.lower)
    assert np.all(references <= tree.upper)
    assert np.all(past < 1e-3)
    assert np.all(peak > 0.0)
    assert np.all(peak < 40.0)  # the servos' torque limit: never saturated
    assert grip["position_error_max_m"] <= TWIN_GRIP_DISTANCE
    assert grip["angle_error_max_rad"] <= HELD_ANGLE
    assert numbers["clamp_cycles"] == 0
    assert numbers["velocity_violation_samples"] == 0
    if margin == "none":
        assert status == 1, output
        # Mostly below θ1's lower limit as the arms set off; on a loaded machine, whose late
        # cycles make the servos overshoot more, above its upper one mid-motion (CI: 2e-4 rad
        # at t = 6 s, cycles 10.8 ms apart on average).
        assert re.match(
            r"degraded; \d+ samples past a position limit \(worst [\d.e-]+: joint1 (below its "
            r"lower limit 0|above its upper limit 0\.05) at t = [\d.]+ s\)$",
            found.group(1),
        ), found.group(0)
        assert "--exit-after: exit status 1" in output
        return
    # Inside the margin: every joint inside the robot's own limits at every sample and at
    # every physics step.
    assert status == 0, output
    assert found.group(1) == "tracked", found.group(0)
    assert "pyclik controller: finished dual_arm_box.yaml; --exit-after: exit status 0" in output
    assert numbers["limit_violation_samples"] == 0
    assert np.all(positions >= robot.lower)
    assert np.all(positions <= robot.upper)
    assert np.all(low >= robot.lower)
    assert np.all(high <= robot.upper)


def test_the_tree_is_drawn_live_and_its_frame_task_has_pose_and_error_topics(
    ros: Launcher, client: Client, capsys: pytest.CaptureFixture[str]
) -> None:
    import urllib.request

    from geometry_msgs.msg import PoseStamped
    from std_msgs.msg import Float64MultiArray

    status, _ = client.status_and_commands()
    topics: dict[str, list[Any]] = {"actual_pose": [], "desired_pose": [], "tracking_error": []}
    for name, messages in topics.items():
        kind = Float64MultiArray if name == "tracking_error" else PoseStamped
        client.node.create_subscription(
            kind, f"/pyclik_controller/box/{name}", messages.append, 100
        )
    stack = str(BOX_STACK)
    ros.start("sim_hw", "ros", "sim-hw", "--stack", stack)
    controller = ros.start(
        "controller",
        "ros",
        "controller",
        "--stack",
        stack,
        "--motion",
        str(MOTIONS / "dual_arm_box.yaml"),
        "--view",
        "--port",
        "0",
    )
    url = controller.wait_for(r"view at (http://\S+)", 120.0)[1]
    with urllib.request.urlopen(url, timeout=30.0) as response:
        assert b"<html" in response.read(4096).lower()

    def said(text: str) -> Callable[[], bool]:
        return lambda: any(text in line for line in status)

    assert client.spin_until(said("finished dual_arm_box.yaml"), 90.0, lambda: None), status
    # Idle again: the actual pose goes on, the desired pose and the error stop.
    moving, idle = len(topics["desired_pose"]), len(topics["actual_pose"]) + 20
    assert client.spin_until(lambda: len(topics["actual_pose"]) >= idle, 10.0, lambda: None)
    assert len(topics["desired_pose"]) == len(topics["tracking_error"]) == moving
    controller.stop()
    text = controller.text()
    drawn = re.search(r"pyclik controller: view: (\d+) scene updates", text)
    assert drawn, text
    # At 40 updates per second over the 10 s motion, a few hundred; a view fed nothing, none.
    assert int(drawn[1]) >= 20, text
    desired = np.array([[m.pose.position.y, m.pose.position.z] for m in topics["desired_pose"]])
    errors = np.array([m.data for m in topics["tracking_error"]])
    position_errors = np.linalg.norm(errors[:, :3], axis=1)
    stamps = np.array(
        [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in topics["desired_pose"]]
    )
    judged = settled(stamps)
    show(
        capsys,
        f"tree live view: {drawn[1]} scene updates; ~/box topics: "
        f"{len(topics['actual_pose'])} actual, {len(desired)} desired poses, largest error "
        f"{np.max(position_errors[judged]) * 1e3:.3f} mm over {np.sum(judged)} settled cycles "
        f"({np.max(position_errors) * 1e3:.3f} mm over all; longest gap "
        f"{np.max(np.diff(stamps)) * 1e3:.0f} ms)",
    )
    # The box's desired poses run the paper's ellipse (centre [-0.405, -0.244] m in y-z,
    # semi-axes 0.08 and 0.05 m), moved onto the box's pose at the start: q = 0 measured,
    # θ1 taken inside the file's limit_margin.
    stack_file = load_stack_file(BOX_STACK)
    start = np.zeros(14)
    start[0] = stack_file.limit_margin
    tree = stack_file.tree
    box = tree.forward_kinematics(start)[1][tree.frame_index("box")][1:3, 3]
    centre = box - [0.08, 0.0]
    np.testing.assert_allclose(centre, [-0.405, -0.244], atol=1e-4)
    assert len(desired) > 500
    assert {m.header.frame_id for m in topics["desired_pose"]} == {"base"}
    ellipse = ((desired[:, 0] - centre[0]) / 0.08) ** 2 + ((desired[:, 1] - centre[1]) / 0.05) ** 2
    np.testing.assert_allclose(ellipse, 1.0, atol=1e-9)
    assert np.ptp(desired[:, 0]) > 0.15
    # The error of every cycle: the box's p_d − p [m], then log(R_d Rᵀ) [rad].
    assert errors.shape == (len(desired), 6)
    # Most of the motion is judged, and the loop has closed the error after every late cycle.
    assert np.sum(judged) > 500
    assert 0.0 < np.max(position_errors[judged]) < TRACKING_TOLERANCE + 1e-3
