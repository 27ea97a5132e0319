"""End to end over real DDS: the paper's ellipse on one arm, long motions, and errors at launch."""

import contextlib
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from pyclik import ClikController, FirstOrderServoPlant, humanoid_arm, simulate
from pyclik.paper import GAINS_KP2, ellipse_trajectory, motion_path_defaults
from pyclik.ros.arms import load_arms
from pyclik.ros.loop import EndedRun, LoopSettings, OuterLoop, loop_timing
from pyclik.sim.runlog import read_run_csv
from pyclik.sim.simulation import SimulationResult
from pyclik.trajectory.motion import load_motion
from ros_e2e import (
    PYCLIK,
    TEST_STALE_TIMEOUT,
    TRACKING_TOLERANCE,
    Launcher,
    laps,
    launched,
    ros_environment,
    run_motion,
    settled,
    show,
    summary,
)


@pytest.fixture(scope="module")
def ellipse_run(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[SimulationResult, str, list[list[float]]]:
    """The paper's ellipse on the right arm, run once over DDS; the CSV log and the output.

    The default arms: the compiled SNS step, position before orientation.
    """
    folder = tmp_path_factory.mktemp("ellipse")
    with launched(folder) as ros:
        _, controller = run_motion(ros, "paper_ellipse.yaml")
        controller.wait_for(r"finished paper_ellipse\.yaml after", timeout=60.0)
    run = read_run_csv(folder / "runs" / "paper_ellipse_right.csv")
    return run, controller.text(), summary(folder, "paper_ellipse_right")["late_states"]


def test_paper_ellipse_is_tracked(
    ellipse_run: tuple[SimulationResult, str, list[list[float]]], capsys: pytest.CaptureFixture[str]
) -> None:
    run, output, late_states = ellipse_run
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
    # Judged where neither the controller nor the simulated hardware was held late by
    # this shared machine: a held sim-hw leaves the arm where it was meanwhile.
    judged = settled(run.time, late_states)
    settled_error = float(np.max(run.position_error[judged]))
    show(
        capsys,
        f"max normalised position error over DDS {error * 1e3:.3f} mm, "
        f"{settled_error * 1e3:.3f} mm over {np.count_nonzero(judged)} settled cycles of "
        f"{judged.size} (tolerance {TRACKING_TOLERANCE * 1e3:g} mm); simulated "
        f"{simulated.position_error_max * 1e3:.3f} mm",
    )
    assert np.count_nonzero(judged) > 500
    assert settled_error < TRACKING_TOLERANCE
    assert f"right max position error {error * 1e3:.3f} mm" in output


def test_hard_solver_runs_compiled_and_never_needs_the_clamp(
    ellipse_run: tuple[SimulationResult, str, list[list[float]]], capsys: pytest.CaptureFixture[str]
) -> None:
    run, output, _ = ellipse_run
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
    ellipse_run: tuple[SimulationResult, str, list[list[float]]], capsys: pytest.CaptureFixture[str]
) -> None:
    run, output, _ = ellipse_run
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
        f"holding {delay * 1e3:.0f} ms after the last joint state "
        f"(timeout {TEST_STALE_TIMEOUT:g} s)",
    )
    assert delay < TEST_STALE_TIMEOUT + 0.5
    # The report (errors, the CSV) is written beside the control cycle, so it comes after.
    controller.wait_for(
        r"aborted: no valid joint state for \d\.\d+ s \(timeout 1 s; not counting the "
        r"node's own delay of 0\.\d+ s\) paper_ellipse\.yaml "
        r"after .*; log ",
        timeout=10.0,
    )
    partial = read_run_csv(ros.folder / "runs" / "paper_ellipse_right.csv")
    assert 1.0 < partial.time[-1] < 5.0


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
        judged = settled(run.time, summary(folder, f"laps_{seconds}s_right")["late_states"])
        error = float(np.max(run.position_error[judged]))
        show(
            capsys,
            f"{seconds} s motion: loop period mean {mean * 1e3:.3f} ms, p99 jitter "
            f"{jitter * 1e3:.3f} ms; max normalised position error {error * 1e3:.3f} mm over "
            f"{np.count_nonzero(judged)} settled cycles of {judged.size} (at exact periods "
            f"{expected_errors[seconds] * 1e3:.3f} mm)",
        )
        assert np.count_nonzero(judged) > 0.5 * judged.size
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
