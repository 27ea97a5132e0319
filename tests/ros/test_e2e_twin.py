"""End to end over real DDS on the physics twin (MuJoCo): the ellipse, efforts, the dual-arm box."""

import re
from typing import Any

import numpy as np
import pytest

from pyclik.paper import ellipse_trajectory
from pyclik.paper.dual_arm import HELD_ANGLE
from pyclik.ros.arms import load_arms
from pyclik.ros.stack_file import load_stack_file
from pyclik.sim.runlog import read_run_csv
from pyclik.sim.stack_run import joint_columns
from ros_e2e import (
    BOX_STACK,
    TRACKING_TOLERANCE,
    Client,
    Launcher,
    longest_hold,
    run_motion,
    run_stack_on_twin,
    settled,
    show,
    summary,
)

STALL_PERIOD = 0.05
"""Longest loop period [s] (5 × the nominal 10 ms) with which the twin's margin is judged."""

TWIN_HELD = 0.15
"""Longest time [s] the twin or the loop may be held for the dual-arm box to be judged.

Held longer, the twin steps the held time at once on its return, and its servos chase the
references at their torque limit. With two busy processes beside it, holds of 60 ms left
the run tracked, its overshoot 0.24 mrad (2026-12-25); CI held sim-hw about 0.4 s.
"""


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
    assert 0.0 < peak < 40.0
    # The twin calibrated the margin at the loop's period: a machine that stalls the loop
    # (two busy processes beside it) lets the arm drift, then the catch-up accelerates the
    # other joints hard, whose coupling pushes θ1 further (0.41 mrad after stalls of up to
    # 131 ms, 2026-12-14). So the goal is asserted whenever it held or the loop kept its
    # period; only a run that stalled and missed it is skipped, naming the stall. The
    # distance is judged on the cycles that came on time (``settled``): a late one takes a
    # reference further along the path (4.3 mm with cycles up to 50 ms apart, 2026-12-25).
    numbers = summary(ros.folder, "paper_ellipse_right")
    judged = settled(run.time, numbers["late_states"])
    assert np.count_nonzero(judged) > 500
    assert np.max(run.position_error[judged]) < TRACKING_TOLERANCE
    offsets = np.linalg.norm(run.desired_positions - run.actual_positions, axis=1)
    distance = float(np.max(offsets[judged]))
    held = distance < 2e-3 and 0.0 <= lowest <= highest <= 0.05
    stall = longest_hold(run.time, numbers)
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


TWIN_GRIP_DISTANCE = 1e-3
"""Largest relative position error [m] of the box's grip on the physics twin: 1 mm.

Measured on the 2-core machine (2026-12-24): 0.37 to 0.39 mm over three runs (two with two
busy processes beside them), and 0.38 to 0.56 mm over five runs with the motion started at
the first joint state (``--motion``), at 0.07 s, as the box sets off along the ellipse at
its full speed and the twin's servos lag each arm by its own dynamics; at the end the grip
is within 0.02 mm (HELD_DISTANCE is 0.1 mm). A grip that is not solved with the box leaves
centimetres.
"""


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
    sim_hw, controller, status = run_stack_on_twin(ros, stack, "dual_arm_box.yaml")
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
    assert numbers["clamp_cycles"] == 0
    # The margin was calibrated at the loop's period: where this shared machine held the
    # twin or the loop longer than TWIN_HELD, only the limits above are asserted.
    time = rows[:, columns.index("time_s")]
    stall = longest_hold(time, numbers)
    if stall > TWIN_HELD:
        pytest.skip(
            f"the loop or the twin stalled for {stall * 1e3:.0f} ms: {found.group(1)}; the "
            f"largest overshoot {past[worst] * 1e3:.4f} mrad, peak torque {peak.max():.2f} N·m"
        )
    assert np.all(past < 1e-3)
    assert np.all(peak > 0.0)
    assert np.all(peak < 40.0)  # the servos' torque limit: never saturated
    # Without the margin the run is degraded by design, the servos taking θ1 past its
    # limits; with two busy processes beside it the grip came 2.33 mm off at t = 9 s (the
    # box 11.3 mm, the peak torque 31 N·m; 2026-12-25). It is still solved with the box: a
    # grip that is not misses by centimetres.
    grip_bound = TWIN_GRIP_DISTANCE if margin == "file" else 10 * TWIN_GRIP_DISTANCE
    assert grip["position_error_max_m"] <= grip_bound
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
