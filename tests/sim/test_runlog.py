from pathlib import Path

import numpy as np
import pytest

from pyclik import ClikController, FirstOrderServoPlant, Manipulability, humanoid_arm, simulate
from pyclik.errors import ConfigError
from pyclik.paper import GAINS_KP2, ellipse_trajectory
from pyclik.sim.runlog import RunRecorder, read_run_csv
from pyclik.sim.simulation import SERIES, SimulationResult

ARM = humanoid_arm("right").with_limits(upper=[0.05] + [np.inf] * 6)


@pytest.fixture(scope="module")
def run() -> SimulationResult:
    controller = ClikController(ARM, gains=GAINS_KP2, objectives=[Manipulability(10.0)])
    return simulate(controller, ellipse_trajectory(duration=2.0), plant=FirstOrderServoPlant(30.0))


def assert_same(first: SimulationResult, second: SimulationResult) -> None:
    assert first.joint_names == second.joint_names
    for name in SERIES:
        np.testing.assert_allclose(getattr(first, name), getattr(second, name), atol=2e-15)


def test_csv_round_trip_keeps_every_series_and_metric(
    tmp_path: Path, run: SimulationResult
) -> None:
    run.write_csv(tmp_path / "run.csv")
    back = read_run_csv(tmp_path / "run.csv", ARM)
    assert back.label == "run"
    assert_same(run, back)
    mine, theirs = run.metrics(), back.metrics()
    assert mine.limit_violation_samples > 0
    assert mine.limit_violation_samples == theirs.limit_violation_samples
    assert theirs.position_error_max == pytest.approx(mine.position_error_max, rel=1e-12)
    assert theirs.euler_error_max == pytest.approx(mine.euler_error_max, rel=1e-9)


def test_without_the_chain_limits_are_unbounded(tmp_path: Path, run: SimulationResult) -> None:
    run.write_csv(tmp_path / "run.csv")
    back = read_run_csv(tmp_path / "run.csv")
    assert back.metrics().limit_violation_samples == 0
    assert np.all(np.isinf(back.upper))


def test_recorder_builds_the_same_result_as_a_simulation(run: SimulationResult) -> None:
    controller = ClikController(ARM, gains=GAINS_KP2, objectives=[Manipulability(10.0)])
    recorder = RunRecorder(ARM, "run")
    trajectory = ellipse_trajectory(duration=2.0)
    for k, t in enumerate(run.time):
        q = run.joint_positions[k]
        desired = trajectory.sample(float(t))
        step = controller.step(q, desired)
        recorder.append(float(t), q, run.joint_references[k], step.joint_velocity, desired, step)
    assert len(recorder) == run.time.shape[0]
    assert_same(run, recorder.result())


def test_bad_files_are_named(tmp_path: Path, run: SimulationResult) -> None:
    with pytest.raises(ConfigError, match="cannot read the file"):
        read_run_csv(tmp_path / "missing.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("time_s\n")
    with pytest.raises(ConfigError, match=r"empty\.csv: expected a header and at least one row"):
        read_run_csv(empty)
    text = tmp_path / "text.csv"
    text.write_text("time_s,x\n0,abc\n")
    with pytest.raises(ConfigError, match=r"text\.csv: expected numbers in every row"):
        read_run_csv(text)
    short = tmp_path / "short.csv"
    short.write_text("time_s,joint1_reference_rad\n0,1\n")
    with pytest.raises(ConfigError, match=r"short.csv: expected the column\(s\) desired_rotvec_x"):
        read_run_csv(short)
    run.write_csv(tmp_path / "run.csv")
    with pytest.raises(ConfigError, match="expected the joints of humanoid_left_arm"):
        read_run_csv(tmp_path / "run.csv", humanoid_arm("left"))
