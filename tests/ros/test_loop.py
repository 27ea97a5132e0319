import json
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from helpers import TALOS_URDF
from pyclik import ClikController, DelayedPlant, FirstOrderServoPlant, humanoid_arm
from pyclik.control.compiled import packed_hard_step
from pyclik.errors import InvalidInputError, SafetyError, UnreachableError
from pyclik.paper import GAINS_KP2
from pyclik.robot.kinematics import forward_kinematics
from pyclik.ros.arms import build_arms, load_arms
from pyclik.ros.loop import LoopSettings, OuterLoop, loop_timing
from pyclik.sim.plants import Plant
from pyclik.sim.runlog import read_run_csv
from pyclik.trajectory.motion import Motion, load_motion, parse_motion
from pyclik.typing import FloatArray

EXAMPLES = Path(__file__).parents[2] / "examples" / "motions"
RATE = 100.0
DT = 1.0 / RATE


def make_loop(tmp_path: Path | None = None, stale_timeout: float = 0.2) -> OuterLoop:
    arms = {side: ClikController(humanoid_arm(side), gains=GAINS_KP2) for side in ("right", "left")}
    settings = LoopSettings(stale_timeout=stale_timeout, log_dir=tmp_path)
    return OuterLoop(arms, settings)


def summary(folder: Path, label: str) -> dict[str, Any]:
    """The summary a report wrote for one arm's run."""
    data: dict[str, Any] = json.loads((folder / f"{label}_summary.json").read_text())
    return data


def feed(loop: OuterLoop, q: FloatArray, now: float) -> None:
    loop.joint_state(list(loop.joint_names), q, now)


def run_with_servo(
    loop: OuterLoop, seconds: float, start: float = 0.0, plant: Plant | None = None
) -> list[str]:
    """Close the loop through a plant (a 30 rad/s servo) at exact periods; return the status."""
    plant = plant or FirstOrderServoPlant(30.0)
    assert loop.measured is not None
    plant.reset(loop.measured)
    events = []
    for k in range(round(seconds * RATE)):
        now = start + (k + 1) * DT
        output = loop.cycle(now)
        events += output.events + output.warnings
        if output.ended is not None:
            events.append(output.ended.report())
        assert output.reference is not None
        feed(loop, plant.step(output.reference, DT), now)
    return events


def test_no_command_before_a_valid_joint_state() -> None:
    loop = make_loop()
    assert loop.cycle(0.0).reference is None
    with pytest.raises(SafetyError, match=r"missing joint\(s\) joint14"):
        loop.joint_state(list(loop.joint_names[:-1]), np.zeros(13), 0.0)
    assert loop.cycle(0.01).reference is None
    feed(loop, np.zeros(14), 0.02)
    np.testing.assert_array_equal(loop.cycle(0.03).reference, np.zeros(14))


def test_paper_ellipse_is_tracked_and_logged(tmp_path: Path) -> None:
    loop = make_loop(tmp_path)
    feed(loop, np.zeros(14), 0.0)
    motion = load_motion(EXAMPLES / "paper_ellipse.yaml")
    assert loop.start(motion, 0.0) == "started paper_ellipse.yaml: right arm(s), 10 s"
    events = run_with_servo(loop, 10.05)
    assert len(events) == 1
    assert events[0].startswith("finished paper_ellipse.yaml after 10.00 s; right max position")
    assert loop.run is None
    result = read_run_csv(tmp_path / "paper_ellipse_right.csv")
    assert result.time.shape[0] == 1001  # t = 0 to 10 s, as in a simulation
    assert result.time[0] == 0.0
    # A simulation of the same loop gives 0.55 mm: the loop adds no error of its own.
    assert result.metrics().position_error_max < 0.7e-3
    mean, jitter = loop_timing(result.time, RATE)
    assert mean == pytest.approx(DT)
    assert jitter < 1e-9
    assert f"{result.metrics().position_error_max * 1e3:.3f} mm" in events[0]
    # The left arm was not in the motion: its reference never moved.
    assert loop.reference is not None
    np.testing.assert_array_equal(loop.reference[7:], 0.0)


def test_stale_feedback_aborts_and_holds_the_last_command_without_a_step(
    tmp_path: Path,
) -> None:
    loop = make_loop(tmp_path, stale_timeout=0.1)
    feed(loop, np.zeros(14), 0.0)
    loop.start(load_motion(EXAMPLES / "paper_ellipse.yaml"), 0.0)
    run_with_servo(loop, 1.0)
    assert loop.measured is not None
    last = loop.measured.copy()
    # The feedback stops: cycles go on from the frozen measurement until the timeout.
    sent = [loop.cycle(1.005 + k * DT).reference for k in range(10)]
    output = loop.cycle(1.105)
    reason = (
        "no valid joint state for 0.105 s (timeout 0.1 s; not counting the node's own delay "
        "of 0.000 s)"
    )
    assert output.warnings == [f"holding the last commanded reference: {reason}"]
    assert output.ended is not None
    assert re.match(
        rf"aborted: {re.escape(reason)} paper_ellipse\.yaml after 1\.0\d s; right",
        output.ended.report(),
    )
    assert sent[-1] is not None
    assert not np.allclose(sent[-1], last)  # the reference leads the frozen measurement
    np.testing.assert_array_equal(output.reference, sent[-1])  # the first held command
    assert loop.run is None
    assert (tmp_path / "paper_ellipse_right.csv").exists()  # the partial run is kept
    assert loop.cycle(1.2).warnings == []  # said once
    np.testing.assert_array_equal(loop.cycle(1.3).reference, sent[-1])
    with pytest.raises(SafetyError, match=r"dual_arm\.yaml: no valid joint state for 0\.3 s"):
        loop.start(load_motion(EXAMPLES / "dual_arm.yaml"), 1.3)
    feed(loop, last, 1.4)
    assert loop.cycle(1.41).events == ["joint states are back; holding until the next motion"]


def test_feedback_age_is_from_its_receipt_not_its_processing() -> None:
    loop = make_loop(stale_timeout=0.1)
    feed(loop, np.zeros(14), 0.0)
    # Processed at 0.5 s, received at 0.35 s: 0.15 s old at 0.5 s, so stale.
    feed(loop, np.zeros(14), 0.35)
    held = loop.cycle(0.5).warnings
    assert held[0].startswith(
        "holding the last commanded reference: no valid joint state for 0.150"
    )
    feed(loop, np.zeros(14), 0.45)
    assert loop.cycle(0.5).events == ["joint states are back; holding until the next motion"]


def test_the_nodes_own_delays_do_not_count_as_feedback_age() -> None:
    loop = make_loop(stale_timeout=0.1)
    feed(loop, np.zeros(14), 0.0)
    for k in range(1, 6):
        assert loop.cycle(k * DT).warnings == []
    # The node did not run from 0.05 to 0.35 s: nor did its middleware threads, and the
    # states that queued meanwhile may come only after the next cycles.
    for k in range(5):
        assert loop.cycle(0.35 + k * DT).warnings == []
    feed(loop, np.zeros(14), 0.363)  # a state that queued during the delay: all is well
    for k in range(1, 6):
        assert loop.cycle(0.39 + k * DT).warnings == []
    # The feedback is lost now, and the node is late once more (0.05 s at 0.50 s): the
    # timeout counts only the time the node ran, so the loss is seen at 0.52 s, not 0.47 s.
    for k in range(2):
        assert loop.cycle(0.50 + k * DT).warnings == []
    assert loop.cycle(0.52).warnings == [
        "holding the last commanded reference: no valid joint state for 0.157 s "
        "(timeout 0.1 s; not counting the node's own delay of 0.050 s)"
    ]


def test_a_cycle_without_a_new_state_steps_from_the_last_one_advanced_by_the_references(
    tmp_path: Path,
) -> None:
    # An ideal arm (θ = its reference) that reports every cycle, and one that reports every
    # tenth: the estimate is exact for it, so both command the same references. From the
    # stale state itself the second's references would run ahead along the path.
    loops = {"every": make_loop(tmp_path / "every"), "tenth": make_loop(tmp_path / "tenth")}
    sent: dict[str, list[FloatArray]] = {name: [] for name in loops}
    for loop in loops.values():
        feed(loop, np.zeros(14), 0.0)
        loop.start(load_motion(EXAMPLES / "paper_ellipse.yaml"), 0.0)
    reports = []
    for k in range(1010):
        now = (k + 1) * DT
        for name, loop in loops.items():
            output = loop.cycle(now)
            assert output.reference is not None
            sent[name].append(output.reference)
            if output.ended is not None:
                reports.append(output.ended.report())
            if name == "every" or k % 10 == 9:
                feed(loop, output.reference, now)
    np.testing.assert_allclose(sent["tenth"], sent["every"], rtol=0.0, atol=1e-12)
    assert "; joint states up to 10 ms old; log " in reports[0]
    assert re.search(
        r"; joint states up to 100 ms old \(\d+ cycles stepped from a state older than 2 "
        r"periods, advanced by the references since\); log ",
        reports[1],
    ), reports[1]
    every, tenth = (summary(tmp_path / name, "paper_ellipse_right") for name in loops)
    assert every["state_age_max_s"] == pytest.approx(DT)
    assert every["late_states"] == []
    assert tenth["state_age_max_s"] == pytest.approx(0.1)
    assert len(tenth["late_states"]) == 100


def test_prepared_motion_is_checked_again_when_it_begins() -> None:
    loop = make_loop()
    feed(loop, np.zeros(14), 0.0)
    prepared = loop.prepare(load_motion(EXAMPLES / "dual_arm.yaml"), np.zeros(14))
    q = np.zeros(14)
    q[1] = 0.2  # the right arm moved after the motion was prepared
    feed(loop, q, 0.01)
    with pytest.raises(SafetyError, match=r"^humanoid_right_arm: the motion's start .* m is "):
        loop.begin(prepared, 0.02)
    assert loop.run is None
    feed(loop, np.zeros(14), 0.03)
    assert loop.begin(prepared, 0.04).startswith("started dual_arm.yaml: right, left arm(s), 8 s")
    with pytest.raises(SafetyError, match=r"^.*dual_arm\.yaml: dual_arm\.yaml is running"):
        loop.begin(prepared, 0.05)


def test_rejected_feedback_does_not_count_as_fresh() -> None:
    loop = make_loop(stale_timeout=0.1)
    feed(loop, np.zeros(14), 0.0)
    q = np.zeros(14)
    q[3] = np.nan
    with pytest.raises(SafetyError, match="joint4 = nan rad rejected"):
        feed(loop, q, 0.05)
    assert loop.cycle(0.15).warnings[0].startswith("holding the last commanded reference")


def test_motion_far_from_the_measured_pose_is_refused() -> None:
    loop = make_loop()
    q = np.zeros(14)
    q[1] = 0.2
    feed(loop, q, 0.0)
    with pytest.raises(SafetyError, match=r"^humanoid_right_arm: the motion's start"):
        loop.start(load_motion(EXAMPLES / "paper_ellipse.yaml"), 0.0)
    assert loop.run is None
    # 'start: current' starts anywhere.
    loop.start(load_motion(EXAMPLES / "dual_arm.yaml"), 0.0)
    with pytest.raises(SafetyError, match=r"dual_arm\.yaml: dual_arm\.yaml is running"):
        loop.start(load_motion(EXAMPLES / "dual_arm.yaml"), 0.0)


def test_a_motion_sent_while_one_runs_is_refused_as_running_before_its_start_is_checked() -> None:
    loop = make_loop()
    feed(loop, np.zeros(14), 0.0)
    loop.start(load_motion(EXAMPLES / "dual_arm.yaml"), 0.0)
    q = np.zeros(14)
    q[1] = 0.2  # far from the second motion's start: refused for that when idle
    feed(loop, q, 0.01)
    with pytest.raises(SafetyError, match=r"paper_ellipse\.yaml: dual_arm\.yaml is running"):
        loop.prepare(load_motion(EXAMPLES / "paper_ellipse.yaml"), q)
    with pytest.raises(SafetyError, match=r"paper_ellipse\.yaml: dual_arm\.yaml is running"):
        loop.check_idle("paper_ellipse.yaml")
    loop.stop("interrupted")
    with pytest.raises(SafetyError, match=r"the motion's start"):
        loop.prepare(load_motion(EXAMPLES / "paper_ellipse.yaml"), q)


def test_unconfigured_arm_and_unreachable_motion_are_refused() -> None:
    arms = {"right": ClikController(humanoid_arm("right"), gains=GAINS_KP2)}
    loop = OuterLoop(arms, LoopSettings())
    loop.joint_state([f"joint{j}" for j in range(1, 8)], np.zeros(7), 0.0)
    with pytest.raises(SafetyError, match=r"arm\(s\) left not configured \(configured: right\)"):
        loop.start(load_motion(EXAMPLES / "dual_arm.yaml"), 0.0)
    far = parse_motion(
        {
            "right": {
                "start": "current",
                "segments": [{"goal": {"position": [1, 0, 0]}, "duration": 1}],
            }
        }
    )
    with pytest.raises(UnreachableError):
        loop.start(far, 0.0)


def segment_motion(duration: float) -> Motion:
    """The right arm 2 cm along x from where it is, in ``duration`` [s]."""
    goal = forward_kinematics(humanoid_arm("right"), np.zeros(7)).position + np.array(
        [0.02, 0.0, 0.0]
    )
    segment = {"path": "line", "goal": {"position": goal.tolist()}, "duration": duration}
    return parse_motion({"right": {"start": "current", "segments": [segment]}}, "long.yaml")


@pytest.mark.parametrize(
    ("duration", "message"),
    [
        (
            1e12,
            r"long\.yaml: 1e\+12 s at 100 Hz: 100,000,000,000,001 samples would hold "
            r"[\d.]+ PB in memory at once",
        ),
        (0.005, r"one sample, at t = 0; expected at least two"),
    ],
)
def test_a_motion_that_cannot_be_recorded_is_refused_and_the_running_one_goes_on(
    tmp_path: Path, duration: float, message: str
) -> None:
    loop = make_loop(tmp_path)
    feed(loop, np.zeros(14), 0.0)
    loop.start(load_motion(EXAMPLES / "paper_ellipse.yaml"), 0.0)
    run_with_servo(loop, 4.0)
    assert loop.measured is not None
    # As the node does: prepared beside the cycles, on a copy of the measurement. While a
    # motion runs, any other is refused as running, before its own checks.
    with pytest.raises(SafetyError, match=r"paper_ellipse\.yaml is running"):
        loop.prepare(segment_motion(duration), loop.measured.copy())
    events = run_with_servo(loop, 6.05, start=4.0)
    assert events[-1].startswith("finished paper_ellipse.yaml after 10.00 s")
    assert read_run_csv(tmp_path / "paper_ellipse_right.csv").time.shape[0] == 1001
    # Idle, the motion is refused for its size; one that fits runs.
    with pytest.raises(InvalidInputError, match=message):
        loop.prepare(segment_motion(duration), loop.measured.copy())
    assert loop.start(segment_motion(1.0), 10.1).startswith("started long.yaml")


def test_dual_arm_motion_moves_both_arms(tmp_path: Path) -> None:
    loop = make_loop(tmp_path)
    feed(loop, np.zeros(14), 0.0)
    loop.start(load_motion(EXAMPLES / "dual_arm.yaml"), 0.0)
    events = run_with_servo(loop, 8.05)
    assert "right max position error" in events[-1]
    assert "left max position error" in events[-1]
    for side in ("right", "left"):
        run = read_run_csv(tmp_path / f"dual_arm_{side}.csv")
        at_3s = int(np.argmin(np.abs(run.time - 3.0)))
        assert run.actual_positions[at_3s, 0] == pytest.approx(0.346, abs=2e-3)
        assert run.metrics().position_error_max < 2e-3


def test_velocity_limits_hold_on_every_command(tmp_path: Path) -> None:
    slow = humanoid_arm("right").with_limits(velocity_limits=np.full(7, 0.05))
    loop = OuterLoop(
        {"right": ClikController(slow, gains=GAINS_KP2)}, LoopSettings(log_dir=tmp_path)
    )
    loop.joint_state(list(slow.joint_names), np.zeros(7), 0.0)
    loop.start(load_motion(EXAMPLES / "paper_ellipse.yaml"), 0.0)
    events = run_with_servo(loop, 3.0)
    scaled = [line for line in events if "scaled" in line]
    assert len(scaled) == 1
    assert scaled[0].startswith("right: last-resort clamp: joint velocity scaled by 0.")
    # The soft solver leaves the limits to the clamp, which acts nearly every cycle.
    (line,) = loop.stop("stopped")
    clamps = summary(tmp_path, "paper_ellipse_right")["clamp_cycles"]
    assert clamps > 200
    assert re.search(rf"right .* last-resort clamp acted in {clamps} of 30\d cycles", line)
    run = read_run_csv(tmp_path / "paper_ellipse_right.csv")
    assert np.max(np.abs(run.joint_velocities)) == pytest.approx(0.05, rel=1e-9)
    # Scaled, not clipped per joint, the tool stays near the path but falls behind in time.
    assert run.metrics().position_error_max > 5e-3


def test_position_limits_hold_and_are_reported_once(tmp_path: Path) -> None:
    lower = np.full(7, -np.inf)
    lower[1] = -0.01  # the ellipse drives joint 2 to -0.75 rad
    arm = humanoid_arm("right").with_limits(lower=lower)
    loop = OuterLoop(
        {"right": ClikController(arm, gains=GAINS_KP2)}, LoopSettings(log_dir=tmp_path)
    )
    loop.joint_state(list(arm.joint_names), np.zeros(7), 0.0)
    loop.start(load_motion(EXAMPLES / "paper_ellipse.yaml"), 0.0)
    events = run_with_servo(loop, 2.0)
    held = "right: last-resort clamp: joint2 reference held at its position limit"
    assert sum(line.startswith(held) for line in events) == 1
    loop.stop("stopped")
    assert summary(tmp_path, "paper_ellipse_right")["clamp_cycles"] > 0
    run = read_run_csv(tmp_path / "paper_ellipse_right.csv")
    assert np.min(run.joint_references[:, 1]) == -0.01
    assert np.min(run.joint_positions[:, 1]) >= -0.01


def test_loop_timing() -> None:
    mean, jitter = loop_timing(np.arange(11, dtype=np.float64) * 0.012, 100.0)
    assert mean == pytest.approx(0.012)
    assert jitter == pytest.approx(0.002)
    mean, jitter = loop_timing(np.cumsum([0.0] + [0.01, 0.014] * 5, dtype=np.float64), 100.0)
    assert mean == pytest.approx(0.012)
    assert jitter == pytest.approx(0.004)


@pytest.mark.parametrize(
    ("motion", "arms"), [("paper_ellipse", ("right",)), ("dual_arm", ("right", "left"))]
)
def test_hard_solver_on_the_default_arms_never_needs_the_clamp(
    tmp_path: Path, motion: str, arms: tuple[str, ...]
) -> None:
    loop = OuterLoop(load_arms(None), LoopSettings(log_dir=tmp_path))
    assert {c.solver for c in loop.controllers.values()} == {"sns"}
    feed(loop, np.zeros(14), 0.0)
    loop.start(load_motion(EXAMPLES / f"{motion}.yaml"), 0.0)
    events = run_with_servo(loop, 10.05)
    for arm in arms:
        assert summary(tmp_path, f"{motion}_{arm}")["clamp_cycles"] == 0
        assert f"{arm} max position error" in events[-1]
        assert read_run_csv(tmp_path / f"{motion}_{arm}.csv").metrics().position_error_max < 2e-3
    assert events[-1].count("last-resort clamp acted in 0 of") == len(arms)


def test_hard_solver_keeps_tight_limits_inside_the_solve(tmp_path: Path) -> None:
    # Joint 2 would go to -0.75 rad on the ellipse and the joints need up to 0.3 rad/s.
    data = {
        "arms": {
            "right": {
                "model": {"limits": {"joint2": [-0.01, 2.9]}, "velocity_limits": 0.1},
                "controller": {"acceleration_limit": 2.0},
            }
        }
    }
    arm = build_arms(data)["right"]
    loop = OuterLoop({"right": arm}, LoopSettings(log_dir=tmp_path))
    feed(loop, np.zeros(7), 0.0)
    loop.start(load_motion(EXAMPLES / "paper_ellipse.yaml"), 0.0)
    events = run_with_servo(loop, 10.05)
    bound = [line for line in events if "inside the solve" in line]
    assert len(bound) == 1
    assert bound[0].startswith("right: limits bind inside the solve: ")
    assert not any("last-resort clamp:" in line for line in events)
    # The box is taken at the commanded reference, which the servo lags: from the measured
    # joints it would let the reference past the limit, and the clamp would act.
    assert summary(tmp_path, "paper_ellipse_right")["clamp_cycles"] == 0
    run = read_run_csv(tmp_path / "paper_ellipse_right.csv")
    assert np.min(run.joint_references[:, 1]) >= -0.01 - 1e-12
    assert np.max(np.abs(run.joint_velocities)) <= 0.1 * (1 + 1e-9)
    accelerations = np.abs(np.diff(run.joint_velocities, axis=0)) / DT
    assert np.max(accelerations) <= 2.0 * (1 + 1e-6)


@pytest.mark.parametrize(
    "plant",
    [
        FirstOrderServoPlant(5.0),
        FirstOrderServoPlant(2.0),
        DelayedPlant(FirstOrderServoPlant(20.0), 4),
    ],
    ids=["servo 5 rad/s", "servo 2 rad/s", "servo 20 rad/s after 4 periods"],
)
def test_references_keep_the_limits_behind_a_slow_or_delayed_arm(
    tmp_path: Path, plant: Plant
) -> None:
    # The simulate scenario of a reliability review, over the outer loop: θ1 in
    # [0, 0.05] rad, |θ̇| <= 1 rad/s, |θ̈| <= 5 rad/s², the arm well behind its references.
    data = {
        "arms": {
            "right": {
                "model": {"limits": {"joint1": [0.0, 0.05]}, "velocity_limits": 1.0},
                "controller": {
                    "acceleration_limit": 5.0,
                },
            }
        }
    }
    loop = OuterLoop({"right": build_arms(data)["right"]}, LoopSettings(log_dir=tmp_path))
    feed(loop, np.zeros(7), 0.0)
    loop.start(load_motion(EXAMPLES / "paper_ellipse.yaml"), 0.0)
    events = run_with_servo(loop, 10.05, plant=plant)
    assert not any("last-resort clamp:" in line for line in events)
    run = read_run_csv(tmp_path / "paper_ellipse_right.csv")
    assert np.max(np.abs(run.joint_references - run.joint_positions)) > 1e-3  # it does lag
    assert np.min(run.joint_references[:, 0]) >= -1e-12
    assert np.max(run.joint_references[:, 0]) <= 0.05 + 1e-12
    assert np.max(run.joint_references[:, 0]) >= 0.05 - 1e-6  # the limit is reached
    assert np.max(np.abs(run.joint_velocities)) <= 1.0 + 1e-12
    accelerations = np.abs(np.diff(run.joint_velocities, axis=0)) / DT
    assert np.max(accelerations) <= 5.0 * (1 + 1e-6)


def test_warm_up_compiles_the_steps_and_changes_nothing() -> None:
    loop = OuterLoop(load_arms(None), LoopSettings())
    seconds = loop.warm_up()
    assert seconds > 0.0
    assert packed_hard_step.signatures  # type: ignore[attr-defined]  # numba's dispatcher
    assert loop.measured is None
    assert loop.reference is None
    assert loop.run is None
    assert loop.cycle(0.0).reference is None


def test_the_qp_of_an_arms_file_keeps_tight_limits_inside_the_solve(tmp_path: Path) -> None:
    data = {
        "arms": {
            "right": {
                "model": {"limits": {"joint2": [-0.01, 2.9]}, "velocity_limits": 0.1},
                "controller": {"solver": "qp", "task_weights": [1.0, 0.01]},
            }
        }
    }
    arm = build_arms(data, "arms.yaml")["right"]
    assert arm.solver == "qp"
    assert arm.priorities == ("position", "orientation")
    loop = OuterLoop({"right": arm}, LoopSettings(log_dir=tmp_path))
    feed(loop, np.zeros(7), 0.0)
    loop.start(load_motion(EXAMPLES / "paper_ellipse.yaml"), 0.0)
    events = run_with_servo(loop, 10.05)
    assert not any("last-resort clamp:" in line for line in events)
    run = read_run_csv(tmp_path / "paper_ellipse_right.csv")
    assert np.min(run.joint_references[:, 1]) >= -0.01 - 1e-12
    assert np.max(np.abs(run.joint_velocities)) <= 0.1 * (1 + 1e-9)


def test_dual_arm_urdf_robot_is_driven_as_the_humanoid(tmp_path: Path) -> None:
    # Talos's two arms from its URDF, sharing the torso: a circle and a line at once.
    shutil.copy(TALOS_URDF, tmp_path / "talos.urdf")
    arms_file = tmp_path / "arms.yaml"
    arms_file.write_text(
        "urdf: talos.urdf\narms:\n"
        "  left: {model: {base: torso_2_link, tip: arm_left_7_link, velocity_limits: 1.0}}\n"
        "  right: {model: {base: torso_2_link, tip: arm_right_7_link, velocity_limits: 1.0}}\n"
    )
    arms = load_arms(arms_file)
    loop = OuterLoop(arms, LoopSettings(log_dir=tmp_path))
    q0 = {arm: (c.chain.lower + c.chain.upper) / 2 for arm, c in arms.items()}
    feed(loop, np.concatenate([q0["left"], q0["right"]]), 0.0)
    left_tool = forward_kinematics(arms["left"].chain, q0["left"]).position
    goal = (left_tool + np.array([0.03, 0.0, -0.02])).tolist()
    motion = parse_motion(
        {
            "left": {
                "start": "current",
                "segments": [
                    {"path": "line", "goal": {"position": goal}, "timing": "quintic", "duration": 3}
                ],
            },
            "right": {
                "start": "current",
                "segments": [
                    {"path": "circle", "radius": 0.03, "timing": "quintic", "duration": 3}
                ],
            },
        },
        "talos_motion.yaml",
        arms=arms,
    )
    loop.start(motion, 0.0)
    events = run_with_servo(loop, 3.05)
    assert "left max position error" in events[-1]
    assert "right max position error" in events[-1]
    for arm in ("left", "right"):
        run = read_run_csv(tmp_path / f"talos_motion_{arm}.csv")
        assert run.metrics().position_error_max < 2e-3
        assert run.metrics().limit_violation_samples == 0
    left_run = read_run_csv(tmp_path / "talos_motion_left.csv")
    np.testing.assert_allclose(left_run.actual_positions[-1], goal, atol=2e-3)
