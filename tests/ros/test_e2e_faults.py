"""End to end over real DDS: bad data and lost feedback, dual-arm and URDF arms, --exit-after."""

import math
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from helpers import TALOS_URDF
from pyclik.ros.arms import load_arms
from pyclik.sim.runlog import read_run_csv
from ros_e2e import (
    MOTIONS,
    TEST_STALE_TIMEOUT,
    TRACKING_TOLERANCE,
    Client,
    Launcher,
    Node,
    laps,
    run_motion,
    show,
    summary,
)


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
    controller = ros.start("controller", "ros", "controller", "--log-dir", str(ros.folder / "runs"))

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
    # About a second of motion, then the bad states until the timeout, which runs from the
    # last good state's receipt: the relay in this client may have held it back a little.
    assert 0.5 + TEST_STALE_TIMEOUT < run.time[-1] < 5.0 + TEST_STALE_TIMEOUT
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
