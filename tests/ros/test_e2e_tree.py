"""End to end over real DDS: the dual-arm box as one tree stack, and the tree drawn live."""

import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from pyclik.paper.dual_arm import HELD_ANGLE, HELD_DISTANCE
from pyclik.ros.stack_file import load_stack_file
from pyclik.sim.stack_run import joint_columns
from pyclik.sim.verdict import TRACKED_DISTANCE
from ros_e2e import (
    BOX_STACK,
    MOTIONS,
    TRACKING_TOLERANCE,
    Client,
    Launcher,
    settled,
    show,
    summary,
)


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
    # Tracked, or degraded only where this shared machine held the controller or the
    # simulated hardware: CI once held sim-hw about 0.4 s, and the box came 19.7 mm off as
    # it caught up. The tracking is judged below on the settled cycles.
    found = controller.wait_for(
        r"\[INFO\] .*finished dual_arm_box\.yaml after 10\.\d\d s: (tracked|degraded; task "
        r"'box': position error up to [\d.]+ m at t = ([\d.]+) s \(tracked: ≤ 0\.01 m\)); "
        r"(.*); log ",
        10.0,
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
    final = numbers["final_errors"]
    time = rows[:, columns.index("time_s")]
    errors = {name: rows[:, columns.index(name)] for name in columns[1:5]}
    judged = settled(time, numbers["late_states"])
    box, grip, grip_angle = (
        float(np.max(errors[name][judged]))
        for name in ("box position_m", "grip position_m", "grip angle_rad")
    )
    show(
        capsys,
        f"dual-arm box over DDS on servo, over {np.sum(judged)} settled cycles of "
        f"{numbers['cycles']}: grip held within {grip * 1e3:.4f} mm and {grip_angle * 1e3:.4f} "
        f"mrad (final {final['grip position'] * 1e3:.4f} mm); box within {box * 1e3:.3f} mm of "
        f"the ellipse; longest gap between cycles {np.max(np.diff(time)) * 1e3:.0f} ms; clamp "
        f"{numbers['clamp_cycles']}; {found.group(1)}; {found.group(3)}",
    )
    assert np.sum(judged) > 500
    if found.group(2) is not None:
        # A degraded run's worst error came while the loop closed what a stall left.
        assert not judged[np.argmin(np.abs(time - float(found.group(2))))], found.group(0)
    assert box <= TRACKED_DISTANCE
    assert grip <= HELD_DISTANCE
    assert grip_angle <= HELD_ANGLE
    assert numbers["clamp_cycles"] == 0
    assert numbers["limit_violation_samples"] == 0
    assert numbers["velocity_violation_samples"] == 0
    assert not any("last-resort clamp:" in line for line in status), status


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
        "--log-dir",
        str(ros.folder / "runs"),
    )
    url = controller.wait_for(r"view at (http://\S+)", 120.0)[1]
    with urllib.request.urlopen(url, timeout=30.0) as response:
        assert b"<html" in response.read(4096).lower()

    def said(text: str) -> Callable[[], bool]:
        return lambda: any(text in line for line in status)

    assert client.spin_until(said("finished dual_arm_box.yaml"), 90.0, lambda: None), status

    # Idle again: the actual pose goes on, the desired pose and the error stop. The status
    # is another topic, which can overtake the motion's last poses: they are counted once
    # 20 idle cycles have come.
    def idle_cycles(count: int) -> bool:
        idle = len(topics["actual_pose"]) + count
        return client.spin_until(lambda: len(topics["actual_pose"]) >= idle, 10.0, lambda: None)

    assert idle_cycles(20)
    moving = len(topics["desired_pose"]), len(topics["tracking_error"])
    assert idle_cycles(20)
    assert (len(topics["desired_pose"]), len(topics["tracking_error"])) == moving
    controller.stop()
    text = controller.text()
    drawn = re.search(r"pyclik controller: view: (\d+) scene updates", text)
    assert drawn, text
    # At 40 updates per second over the 10 s motion, a few hundred; a view fed nothing, none.
    assert int(drawn[1]) >= 20, text
    desired = np.array([[m.pose.position.y, m.pose.position.z] for m in topics["desired_pose"]])
    errors = np.array([m.data for m in topics["tracking_error"]])
    stamps = np.array(
        [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in topics["desired_pose"]]
    )
    # Each cycle of the motion publishes both; a loaded machine can match this client's
    # subscriptions a few cycles apart as the motion starts (20 cycles once), so the two
    # are paired from the motion's last cycle back.
    paired = min(len(desired), len(errors))
    assert paired > 500
    position_errors = np.linalg.norm(errors[-paired:, :3], axis=1)
    stamps = stamps[-paired:]
    # Where sim-hw was held, the controller's summary has the spans it stepped from late
    # joint states, in motion time; the stamps are on the clock the motion's time counts
    # on, offset by its start. (This client's own /joint_states would show gaps of its
    # own: at sim-hw's 500 Hz a loaded client loses states from a full queue.)
    numbers = summary(ros.folder, "dual_arm_box_tree")
    log = ros.folder / "runs" / "dual_arm_box_tree.csv"
    motion_end = float(np.loadtxt(log, delimiter=",", skiprows=1, usecols=0)[-1])
    late_states = np.reshape(numbers["late_states"], (-1, 2)) + (stamps[-1] - motion_end)
    judged = settled(stamps, late_states)
    show(
        capsys,
        f"tree live view: {drawn[1]} scene updates; ~/box topics: "
        f"{len(topics['actual_pose'])} actual, {len(desired)} desired poses, largest error "
        f"{np.max(position_errors[judged]) * 1e3:.3f} mm over {np.sum(judged)} settled cycles "
        f"({np.max(position_errors) * 1e3:.3f} mm over all; longest gap "
        f"{np.max(np.diff(stamps)) * 1e3:.0f} ms between cycles, joint states up to "
        f"{numbers['state_age_max_s'] * 1e3:.0f} ms old)",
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
    assert errors.shape[1] == 6
    # Most of the motion is judged, and the loop has closed the error after every late cycle.
    assert np.sum(judged) > 500
    assert 0.0 < np.max(position_errors[judged]) < TRACKING_TOLERANCE + 1e-3
