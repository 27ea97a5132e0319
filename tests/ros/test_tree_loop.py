"""The outer loop over one tree (pyclik.ros.tree_loop), its stack file and motions; no ROS."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from pyclik.errors import ConfigError, InvalidInputError, PyclikError, SafetyError, UnreachableError
from pyclik.limits import CollisionLimit
from pyclik.paper.dual_arm import HELD_ANGLE, HELD_DISTANCE
from pyclik.robot.configuration import Configuration
from pyclik.robot.kinematics import Pose
from pyclik.ros.loop import LoopSettings
from pyclik.ros.stack_file import StackFile, build_stack_file, load_stack_file
from pyclik.ros.tree_loop import TreeLoop, frame_reach
from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant, Plant
from pyclik.sim.stack_run import joint_columns, simulate_stack_to_csv
from pyclik.tasks.frame import FrameRows, pose_error
from pyclik.tasks.relative_frame import RelativeFrameTask
from pyclik.trajectory.motion import Motion, load_motion, parse_motion
from pyclik.typing import FloatArray

EXAMPLES = Path(__file__).parents[2] / "examples"
STACK = EXAMPLES / "dual_arm_box_stack.yaml"
MOTION = EXAMPLES / "motions" / "dual_arm_box.yaml"
RATE = 100.0
DT = 1.0 / RATE
LIMIT_TOLERANCE = 1e-12
"""Round-off a commanded reference may pass a limit by [rad]."""

R_I = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
"""The box's rotation at q = 0 (the paper's R_i)."""


def stack_data(**robot: object) -> dict[str, object]:
    """The dual-arm box's stack file as parsed, its robot section updated by ``robot``."""
    import yaml

    data: dict[str, object] = yaml.safe_load(STACK.read_text())
    data["robot"] = {**data["robot"], **robot}  # type: ignore[dict-item]
    return data


def make_loop(stack: StackFile | None = None, log_dir: Path | None = None) -> TreeLoop:
    return TreeLoop(stack or load_stack_file(STACK), LoopSettings(log_dir=log_dir))


def tree_motion(loop: TreeLoop, text: str, name: str = "motion.yaml") -> Motion:
    import yaml

    from pyclik.files import LineLoader

    data = yaml.load(text, Loader=LineLoader)  # LineLoader is a safe loader
    return parse_motion(data, name, tasks=loop.stack_file.motion_tasks)


def feed(loop: TreeLoop, q: FloatArray, now: float) -> None:
    loop.joint_state(list(loop.joint_names), q, now)


def run(loop: TreeLoop, plant: Plant, seconds: float) -> tuple[list[str], list[str], FloatArray]:
    """Close the loop through ``plant`` at exact periods from the last measurement.

    Returns the status lines, the reports and every commanded reference, (K, n).
    """
    assert loop.measured is not None
    q = plant.reset(loop.measured)
    lines: list[str] = []
    reports: list[str] = []
    references = []
    now = 0.0
    for k in range(round(seconds * RATE)):
        now = (k + 1) * DT
        feed(loop, q, now - DT)
        output = loop.cycle(now)
        lines += output.events + output.warnings
        if output.ended is not None:
            reports.append(output.ended.report())
        assert output.reference is not None
        references.append(output.reference)
        q = plant.step(output.reference, DT)
    return lines, reports, np.array(references)


def started(loop: TreeLoop, motion: Motion | None = None) -> TreeLoop:
    feed(loop, np.zeros(14), 0.0)
    loop.start(motion or load_motion(MOTION, tasks=loop.stack_file.motion_tasks), 0.0)
    return loop


def test_dual_arm_box_is_carried_in_one_solve_over_every_joint(tmp_path: Path) -> None:
    loop = make_loop(log_dir=tmp_path)
    feed(loop, np.zeros(14), 0.0)
    motion = load_motion(MOTION, tasks=loop.stack_file.motion_tasks)
    assert loop.start(motion, 0.0) == (
        "started dual_arm_box.yaml: box following segments, grip held on 14 joints of "
        "humanoid_upper_body, 10 s"
    )
    lines, reports, references = run(loop, FirstOrderServoPlant(30.0), 10.05)
    [report] = reports
    assert report.startswith("finished dual_arm_box.yaml after 10.00 s: tracked; box position")
    assert "level 0 (box, grip) scale min 1 (met)" in report
    # Both arms move: one solve over the 14 joints, not one arm held.
    travel = np.ptp(references, axis=0)
    assert np.all(travel[1:7] > 1e-3)
    assert np.all(travel[8:] > 1e-3)
    tree = loop.tree
    assert np.all(references >= tree.lower - LIMIT_TOLERANCE)
    assert np.all(references <= tree.upper + LIMIT_TOLERANCE)
    assert np.max(np.abs(np.diff(references, axis=0))) <= 1.0 * DT + 1e-12
    numbers = json.loads((tmp_path / "dual_arm_box_tree_summary.json").read_text())
    assert numbers["outcome"] == "finished"
    assert numbers["clamp_cycles"] == 0
    assert numbers["verdict"]["verdict"] == "tracked"
    grip = numbers["tasks"]["grip"]
    assert grip["position_error_max_m"] <= HELD_DISTANCE
    assert grip["angle_error_max_rad"] <= HELD_ANGLE
    assert any("joint1 saturated" in line for line in lines)


def test_the_log_has_the_columns_of_a_simulated_tree_run(tmp_path: Path) -> None:
    loop = started(make_loop(log_dir=tmp_path))
    run(loop, FirstOrderServoPlant(30.0), 10.05)
    logged = (tmp_path / "dual_arm_box_tree.csv").read_text().splitlines()
    simulated = tmp_path / "simulated.csv"
    simulate_stack_to_csv(loop.stack, simulated, duration=0.05)
    assert logged[0] == simulated.read_text().splitlines()[0]
    assert len(logged) == 1 + 1001
    rows = np.loadtxt(tmp_path / "dual_arm_box_tree.csv", delimiter=",", skiprows=1)
    assert np.all(np.isfinite(rows))


def test_references_keep_the_limits_behind_a_slow_delayed_plant() -> None:
    loop = started(make_loop())
    plant = DelayedPlant(FirstOrderServoPlant(5.0), 5)
    _, reports, references = run(loop, plant, 10.05)
    tree = loop.tree
    assert np.all(references >= tree.lower - LIMIT_TOLERANCE)
    assert np.all(references <= tree.upper + LIMIT_TOLERANCE)
    assert np.max(np.abs(np.diff(references, axis=0))) <= 1.0 * DT + 1e-12
    assert "last-resort clamp acted in 0 of 1001 cycles" in reports[0]


def test_stale_feedback_aborts_and_holds_the_last_command() -> None:
    loop = started(make_loop())
    for k in range(1, 51):
        feed(loop, np.zeros(14), k * DT - DT)
        loop.cycle(k * DT)
    # The joint states stop; timely cycles go on until the feedback is stale.
    k, last, held = 51, None, None
    while held is None or not held.warnings:
        last = None if held is None else held.reference
        held = loop.cycle(k * DT)
        k += 1
    # The last joint state came at 0.49 s; the first cycle past the 0.2 s timeout holds.
    assert 0.2 <= (k - 1) * DT - 0.49 <= 0.21 + 1e-9
    assert last is not None
    assert np.ptp(last) > 0.0
    assert held.reference is not None
    np.testing.assert_array_equal(held.reference, last)
    assert held.warnings[0].startswith("holding the last commanded reference: no valid joint")
    assert held.ended is not None
    assert held.ended.outcome.startswith("aborted: no valid joint state")
    assert not held.ended.succeeded
    assert held.ended.report().startswith("aborted: no valid joint state for 0.2")
    assert loop.run is None
    np.testing.assert_array_equal(loop.cycle(k * DT).reference, last)


def test_a_level_the_limits_cannot_meet_is_reported_and_fails_the_run() -> None:
    loop = make_loop(build_stack_file(stack_data(velocity_limits=0.02), "slow.yaml"))
    lines, reports, _ = run(started(loop), FirstOrderServoPlant(30.0), 10.05)
    assert any("task scales 0." in line for line in lines)
    assert "finished dual_arm_box.yaml after 10.00 s: degraded" in reports[0]
    assert re.search(
        r"level 0 \(box, grip\) could not be met: dropped \(scale 0\) by the "
        r"limits at t = \d",
        reports[0],
    )
    assert "scale min 0 (could not be met)" in reports[0]
    assert "above a velocity limit" not in reports[0]


def test_a_run_that_did_not_track_does_not_succeed() -> None:
    loop = make_loop(build_stack_file(stack_data(velocity_limits=0.02), "slow.yaml"))
    feed(loop, np.zeros(14), 0.0)
    loop.start(load_motion(MOTION, tasks=loop.stack_file.motion_tasks), 0.0)
    for k in range(1, 1003):
        feed(loop, np.zeros(14), k * DT - DT)
        ended = loop.cycle(k * DT).ended
        if ended is not None:
            break
    assert ended is not None
    assert ended.finished
    ended.report()
    assert not ended.succeeded


OUT_OF_REACH = """
box:
  start: current
  segments: [{path: ellipse, center: [0.386, -0.405, -0.244], semi_axes: [0.08, 2.0],
              duration: 10}]
"""

FAR_START = f"""
box:
  start: {{position: [0.386, -0.325, -0.144], rotation: {R_I}}}
  segments: [{{path: line, goal: {{position: [0.386, -0.325, -0.2]}}, duration: 2}}]
"""

TARGETS_ONLY = """
grip: {target: current}
"""


@pytest.mark.parametrize(
    ("text", "error", "message"),
    [
        (
            OUT_OF_REACH,
            UnreachableError,
            r"^trajectory: the desired position .* m from the first joint that moves frame "
            r"'box' of humanoid_upper_body, beyond its reach of",
        ),
        (
            FAR_START,
            SafetyError,
            r"^task 'box': the motion's start \[0.386, -0.325, -0.144\] m is 0.1000 m and "
            r"0.0000 rad from the measured frame 'box' pose",
        ),
        (TARGETS_ONLY, SafetyError, r"^motion.yaml: no task follows segments"),
    ],
    ids=["out of reach", "start far from the measured pose", "no duration"],
)
def test_a_bad_motion_is_refused_before_it_starts_with_one_line(
    text: str, error: type[PyclikError], message: str
) -> None:
    loop = make_loop()
    feed(loop, np.zeros(14), 0.0)
    with pytest.raises(error, match=message) as raised:
        loop.start(tree_motion(loop, text), 0.0)
    assert "\n" not in str(raised.value)
    assert loop.run is None


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "nose: {target: current}",
            r"line 1: nose: unknown task 'nose'; expected one of .*box, grip",
        ),
        (
            "grip: {start: current, segments: [{path: line, goal: {position: [0, 0, 0]}, "
            "duration: 1}]}",
            r"line 1: grip.segments: task 'grip' is a relative_frame task, which cannot follow",
        ),
        ("grip: {}", r"grip: expected a target \(current or a fixed value\)"),
        ("grip: {target: [1, 2, 3]}", r"grip.target: expected 'current' or a mapping"),
        (
            "box: {target: current, start: current, segments: [{path: line, goal: "
            "{position: [0, 0, 0]}, duration: 1}]}",
            r"box.target: expected start and segments or a target, got both",
        ),
    ],
    ids=["unknown task", "segments on a relative task", "no target", "bad target", "both"],
)
def test_a_bad_tree_motion_file_is_refused_on_load_with_one_line(text: str, message: str) -> None:
    loop = make_loop()
    with pytest.raises(ConfigError, match=message) as raised:
        tree_motion(loop, text)
    assert "\n" not in str(raised.value)


def test_fixed_targets_of_a_tree_motion_are_taken_when_it_begins() -> None:
    loop = make_loop()
    grip = np.eye(4)
    grip[:3, 3] = [0.0, 0.6, 0.0]
    text = MOTION.read_text().replace(
        "target: current", "target: {position: [0, 0.6, 0], rpy: [0, 0, 0]}"
    )
    started(loop, tree_motion(loop, text))
    task = loop.tasks["grip"]
    assert isinstance(task, RelativeFrameTask)
    np.testing.assert_allclose(task.target, grip, atol=1e-15)
    # The hands are 0.65 m apart at q = 0: the grip's first error is the 5 cm to close.
    feed(loop, np.zeros(14), 0.0)
    loop.cycle(DT)
    assert loop.step.last.task_errors[1][:3] == pytest.approx([0.0, -0.05, 0.0], abs=1e-9)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            {"simulation": {"rate_hz": 100}},
            r"^stack.yaml: simulation: is the simulator's \(pyclik simulate --config\)",
        ),
        ({"solver": {"kind": "dls"}}, r"^stack.yaml: solver.kind: expected one of sns, qp"),
        ({"frames": {"box": {"parent": "nose"}}}, r"^stack.yaml: .*nose"),
        (
            {"limit_margin": "auto"},
            r"^stack.yaml: robot.limit_margin: auto calibrates the margin on a simulated run, "
            r"which the ROS nodes do not make: expected the margin \[rad\] \(pyclik twin",
        ),
        (
            {"limit_margin": -1e-4},
            r"^stack.yaml: robot.limit_margin: expected a margin >= 0 \[rad\] or auto",
        ),
    ],
    ids=["simulation section", "soft solver", "frame not in the tree", "auto margin", "negative"],
)
def test_a_bad_stack_file_is_refused_with_one_line(change: dict[str, object], message: str) -> None:
    data = stack_data()
    if {"frames", "limit_margin"} & set(change):
        data["robot"] = {**data["robot"], **change}  # type: ignore[dict-item]
    else:
        data.update(change)
    with pytest.raises(ConfigError, match=message) as raised:
        build_stack_file(data, "stack.yaml")
    assert "\n" not in str(raised.value)


MARGIN = 2e-4
"""A limit margin [rad], twice what the physics twin suggests for the box (docs/guides/ros.md)."""


@pytest.mark.parametrize("theta1", [0.0, MARGIN], ids=["on the limit", "inside the margin"])
def test_a_margin_plans_inside_the_limits_and_the_run_is_judged_by_the_robots_own(
    theta1: float,
) -> None:
    stack_file = build_stack_file(stack_data(limit_margin=MARGIN), "stack.yaml")
    assert stack_file.limit_margin == MARGIN
    assert stack_file.tree.lower[0] == MARGIN
    assert stack_file.tree.upper[0] == pytest.approx(0.05 - MARGIN, abs=1e-15)
    assert stack_file.robot.lower[0] == 0.0
    assert stack_file.robot.upper[0] == 0.05
    loop = make_loop(stack_file)
    measured = np.zeros(14)
    measured[0] = theta1
    feed(loop, measured, 0.0)
    loop.start(load_motion(MOTION, tasks=loop.stack_file.motion_tasks), 0.0)
    # The box's ellipse starts at its pose at q = 0; a start a margin off is moved onto
    # the box's pose at the start, and θ1 = 0 on the robot's limit is taken onto the
    # planned one. Either missed, the first step needs θ1 below the planned limit (or the
    # box's level pinned while θ1 rises), the right arm's six other joints are singular at
    # q = 0, and SNS drops the level for good.
    lines, reports, references = run(loop, FirstOrderServoPlant(30.0), 10.05)
    [report] = reports
    assert report.startswith("finished dual_arm_box.yaml after 10.00 s: tracked;"), report
    assert "level 0 (box, grip) scale min 1 (met)" in report
    assert np.all(references >= loop.tree.lower - LIMIT_TOLERANCE)
    assert np.all(references <= loop.tree.upper + LIMIT_TOLERANCE)
    assert not any("last-resort clamp" in line for line in lines)


def test_a_joint_past_the_robots_limit_is_named_in_the_verdict() -> None:
    # Without a margin, θ1 measured below its limit (as the servos' overshoot leaves it)
    # degrades the run, and the verdict says which joint.
    loop = make_loop()
    feed(loop, np.zeros(14), 0.0)
    loop.start(load_motion(MOTION, tasks=loop.stack_file.motion_tasks), 0.0)
    below = np.zeros(14)
    below[0] = -2e-4
    for k in range(1, 30):
        feed(loop, below, k * DT - DT)
        loop.cycle(k * DT)
    [report] = loop.stop("interrupted")
    assert re.search(
        r"^interrupted dual_arm_box.yaml after 0.28 s: degraded; .*29 samples past a "
        r"position limit \(worst 0.0002: joint1 below its lower limit 0 at t = 0 s\)",
        report,
    ), report


def test_a_stack_file_leaves_trajectories_and_targets_to_the_motion() -> None:
    data = stack_data()
    data["tasks"][0][1]["target"] = "current"  # type: ignore[index]
    with pytest.raises(ConfigError, match=r"^stack.yaml: tasks\[0\]\[1\].target: is given by"):
        build_stack_file(data, "stack.yaml")


def test_a_task_frame_not_in_the_tree_is_refused() -> None:
    data = stack_data()
    data["tasks"][0][0]["frame"] = "nose"  # type: ignore[index]
    with pytest.raises(ConfigError, match=r"^stack.yaml: tasks\[0\]\[0\]\.frame: .*'nose'"):
        build_stack_file(data, "stack.yaml")


def test_the_reach_of_a_frame_bounds_every_configuration() -> None:
    tree = load_stack_file(STACK).tree
    reach = frame_reach(tree, "box")
    assert reach is not None
    origin, distance = reach
    rng = np.random.default_rng(3)
    far = 0.0
    for q in rng.uniform(-np.pi, np.pi, (500, 14)):
        far = max(far, float(np.linalg.norm(tree.frame_pose(q, "box")[:3, 3] - origin)))
    assert far <= distance + 1e-12
    assert far > 0.9 * distance
    assert frame_reach(tree, "torso") is None


def test_warm_up_leaves_the_loop_idle() -> None:
    loop = make_loop()
    assert loop.warm_up() >= 0.0
    assert loop.run is None
    assert loop.measured is None
    assert loop.reference is None


def test_the_qp_carries_the_box_inside_the_same_box_of_limits(tmp_path: Path) -> None:
    data = stack_data()
    data["solver"] = {"kind": "qp", "damping_sq": 0.001}
    loop = make_loop(build_stack_file(data, "qp.yaml"), log_dir=tmp_path)
    _, reports, references = run(started(loop), FirstOrderServoPlant(30.0), 10.05)
    assert reports[0].startswith("finished dual_arm_box.yaml after 10.00 s: tracked; box")
    assert "level 0 (box, grip) residual max" in reports[0]
    tree = loop.tree
    assert np.all(references >= tree.lower - LIMIT_TOLERANCE)
    assert np.all(references <= tree.upper + LIMIT_TOLERANCE)
    grip = json.loads((tmp_path / "dual_arm_box_tree_summary.json").read_text())["tasks"]["grip"]
    # The QP weighs the grip against the box (0.13 mm measured) where SNS solves both exactly.
    assert grip["position_error_max_m"] <= 3 * HELD_DISTANCE


def test_each_cycle_gives_the_frame_tasks_poses_errors_and_the_views_targets() -> None:
    loop = make_loop()
    q = np.linspace(0.0, 0.3, 14)
    feed(loop, q, 0.0)
    idle = loop.cycle(0.0)
    frame_poses = loop.tree.forward_kinematics(q)[1]
    box = frame_poses[loop.tree.frame_index("box")]
    # Only the frame task has topics; the grip is relative.
    assert loop.frame_task_names == ("box",)
    assert list(idle.frames) == ["box"]
    np.testing.assert_allclose(idle.frames["box"].actual.matrix, box, atol=1e-15)
    assert idle.frames["box"].desired is None
    assert idle.frames["box"].error is None
    assert loop.desired_poses(idle) == {"box": None, "grip": None}

    loop = started(make_loop())
    paper = load_motion(MOTION, tasks=loop.stack_file.motion_tasks).arms["box"]
    feed(loop, np.full(14, 1e-3), 0.005)  # off the start: an error to solve for
    first = loop.cycle(0.01)
    part = first.frames["box"]
    assert part.desired is not None
    assert part.error is not None
    # The start: q = 0 measured, θ1 taken onto the planned limit inside the file's margin.
    start = np.zeros(14)
    start[0] = loop.stack_file.limit_margin
    np.testing.assert_array_equal(loop.planned_start(np.zeros(14)), start)
    at_start = loop.tree.forward_kinematics(start)[1]
    box = at_start[loop.tree.frame_index("box")]
    expected = paper.build(Pose(box[:3, 3], box[:3, :3])).sample(0.0)  # t = 0 at the first cycle
    np.testing.assert_allclose(part.desired.position, expected.position, atol=1e-12)
    np.testing.assert_allclose(part.desired.rotation, expected.rotation, atol=1e-12)
    # The error the step solved for: p_d − p, then log(R_d Rᵀ), at the measurement.
    error = pose_error(part.desired.matrix, part.actual.matrix, FrameRows.POSE)
    np.testing.assert_allclose(part.error, error, atol=1e-12)
    assert np.linalg.norm(error[:3]) > 1e-4
    # The view's: the box's desired pose in the world, the grip's left hand in the box.
    targets = loop.desired_poses(first)
    box_target, grip_target = targets["box"], targets["grip"]
    assert box_target is not None
    assert grip_target is not None
    np.testing.assert_allclose(box_target, part.desired.matrix, atol=1e-15)
    held = np.linalg.solve(box, at_start[loop.tree.frame_index("left_tool")])
    np.testing.assert_allclose(grip_target, held, atol=1e-12)


BOX_LINE = """
box:
  start: current
  segments: [{path: line, goal: {position: [0.386, -0.285, -0.244]}, duration: 3}]
"""
"""The box's frame 4 cm along y in 3 s, the grip held: the right hand near its start."""

BALL = {
    "obstacles": [
        {
            "name": "ball",
            "shape": {"type": "sphere", "radius": 0.03},
            "path": [
                {"time": 0.0, "position": [0.386, -0.3, 0.1]},
                {"time": 2.5, "position": [0.386, -0.3, -0.244]},
            ],
        }
    ]
}
"""A ball that comes down from 0.34 m above the right hand onto the hand's line."""

OBSTACLE_MARGIN = 0.02
"""The collision limit's margin [m] in the moving-obstacle test."""

OBSTACLE_TOLERANCE = 2e-4
"""How far below the margin a link may come to the moving ball [m].

Measured 5.5e-5 m (2026-12-24): the limit acts at the measured joints, which the 30 rad/s
servo holds behind the references while the ball comes down at 0.14 m/s. A ball frozen at
its start leaves the arm on its line, 4.8 cm inside the ball.
"""


def test_a_moving_obstacle_follows_the_motions_time_and_the_hand_keeps_the_margin(
    tmp_path: Path,
) -> None:
    collision = {"limit": {"margin": OBSTACLE_MARGIN, "influence": 0.1, "gain": 10}}
    data = {**stack_data(), "collision": collision, "scene": BALL}
    avoiding = build_stack_file(data, "ball.yaml")
    [limit] = [limit for limit in avoiding.stack.limits if isinstance(limit, CollisionLimit)]
    rows = [i for i in range(limit.rows) if i >= len(limit.links)]
    logs = {}
    for name, stack in (("free", load_stack_file(STACK)), ("avoiding", avoiding)):
        loop = make_loop(stack, log_dir=tmp_path / name)
        run(started(loop, tree_motion(loop, BOX_LINE)), FirstOrderServoPlant(30.0), 3.05)
        logs[name] = tmp_path / name / "motion_tree.csv"
    # Measured once both have run: measuring moves the limit's ball.
    closest = {}
    for name, log in logs.items():
        columns = log.read_text().partition("\n")[0].split(",")
        recorded = np.loadtxt(log, delimiter=",", skiprows=1)
        positions = recorded[:, [columns.index(c) for c in joint_columns(avoiding.tree)[0]]]
        distances = []
        for t, q in zip(recorded[:, columns.index("time_s")], positions, strict=True):
            limit.update(float(t), 0.0)
            distances.append(limit.distances(Configuration(limit.model.tree, q))[rows])
        closest[name] = float(np.min(distances))
    # Without the limit the ball comes down through the arm; with it, where the ball is
    # at each cycle's time, no link comes closer than the margin (a frozen ball, at its
    # start 0.3 m above the hand, would leave the arm on its line and the ball through it).
    assert closest["free"] < 0.0
    assert closest["avoiding"] >= OBSTACLE_MARGIN - OBSTACLE_TOLERANCE, closest


def test_a_start_closer_than_the_collision_margin_is_refused_with_the_pair() -> None:
    collision = {"limit": {"margin": OBSTACLE_MARGIN, "influence": 0.1, "gain": 10}}
    free = make_loop(build_stack_file({**stack_data(), "collision": collision}))
    # The right elbow bent: a ball rests where the right hand is then, far from it at q0.
    q = np.zeros(14)
    q[3] = 1.0
    hand = free.tree.forward_kinematics(free.planned_start(q))[1]
    position = hand[free.tree.frame_index("right_tool"), :3, 3].tolist()
    scene = {"obstacles": [{**BALL["obstacles"][0], "path": [{"time": 0.0, "position": position}]}]}
    loop = make_loop(build_stack_file({**stack_data(), "collision": collision, "scene": scene}))
    feed(loop, q, 0.0)
    with pytest.raises(InvalidInputError, match=r"^collision: link .* and obstacle 'ball' start "):
        loop.prepare(tree_motion(loop, BOX_LINE), loop.measured)
    assert loop.run is None


def test_states_that_come_late_do_not_wind_the_references_into_the_collision_margin(
    tmp_path: Path,
) -> None:
    # The crossing, its hands pressing at the margin, with an ideal plant that reports
    # only every 20th cycle (0.2 s). Each cycle steps from the last state advanced by the
    # references since, which is exact here; from the stale state itself, every cycle
    # would take the same allowed approach again, and the references came 17 mm inside.
    stack = load_stack_file(EXAMPLES / "crossing_stack.yaml")
    [limit] = [limit for limit in stack.stack.limits if isinstance(limit, CollisionLimit)]
    loop = TreeLoop(stack, LoopSettings(stale_timeout=1.0, log_dir=tmp_path))
    feed(loop, np.zeros(stack.tree.joint_count), 0.0)
    loop.start(load_motion(EXAMPLES / "motions" / "crossing.yaml", tasks=stack.motion_tasks), 0.0)
    references, reports = [], []
    for k in range(410):
        now = (k + 1) * DT
        output = loop.cycle(now)
        assert output.reference is not None
        references.append(output.reference)
        if output.ended is not None:
            reports.append(output.ended.report())
        if k % 20 == 19:
            feed(loop, output.reference, now)
    closest = min(float(limit.distances(Configuration(loop.tree, q)).min()) for q in references)
    assert closest >= limit.margin - OBSTACLE_TOLERANCE, closest
    [report] = reports
    assert re.search(
        r"; joint states up to 200 ms old \(\d+ cycles stepped from a state older than 2 "
        r"periods, advanced by the references since\); log ",
        report,
    ), report
    numbers = json.loads((tmp_path / "crossing_tree_summary.json").read_text())
    assert numbers["state_age_max_s"] == pytest.approx(0.2)
    spans = numbers["late_states"]
    assert len(spans) == 20
    assert spans[1] == pytest.approx([0.19, 0.39])
