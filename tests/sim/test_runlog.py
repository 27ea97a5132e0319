import re
from collections.abc import Callable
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
    with pytest.raises(ConfigError, match=r"text\.csv: line 2: 'x': expected a finite number"):
        read_run_csv(text)
    short = tmp_path / "short.csv"
    short.write_text("time_s,joint1_reference_rad\n0,1\n")
    with pytest.raises(ConfigError, match=r"short.csv: expected the column\(s\) desired_rotvec_x"):
        read_run_csv(short)
    run.write_csv(tmp_path / "run.csv")
    with pytest.raises(ConfigError, match="expected the joints of humanoid_left_arm"):
        read_run_csv(tmp_path / "run.csv", humanoid_arm("left"))


def _replace_field(line: bytes, column: int, value: bytes) -> bytes:
    fields = line.split(b",")
    fields[column] = value
    return b",".join(fields)


def _swap_header_name(lines: list[bytes]) -> list[bytes]:
    names = lines[0].split(b",")
    names[2] = names[1]
    return [b",".join(names), *lines[1:]]


# Each takes the lines of a valid run CSV (no line ends) and breaks one thing.
HOSTILE_RUNS: dict[str, tuple[Callable[[list[bytes]], list[bytes]], str]] = {
    "a byte that is not UTF-8": (
        lambda lines: [*lines[:11], b"\xff" + lines[11], *lines[12:]],
        r"line 12: expected UTF-8 text, got byte 0xff at column 1",
    ),
    "a 200 kB field": (
        lambda lines: [*lines[:11], _replace_field(lines[11], 3, b"1" * 200_000), *lines[12:]],
        r"line 12: longer than 65,536 bytes",
    ),
    "a NaN": (
        lambda lines: [*lines[:11], _replace_field(lines[11], 20, b"nan"), *lines[12:]],
        r"line 12: 'joint1_reference_rad': expected a finite number, got 'nan'",
    ),
    "a row of infinities": (
        lambda lines: [*lines[:11], b",".join([b"inf"] * len(lines[0].split(b","))), *lines[12:]],
        r"line 12: 'time_s': expected a finite number, got 'inf'",
    ),
    "a constant time": (
        lambda lines: [lines[0], *(_replace_field(line, 0, b"1") for line in lines[1:])],
        r"line 3: 'time_s': expected a time after the previous row's 1.0 s, got 1.0 s",
    ),
    "a repeated row": (
        lambda lines: [*lines[:11], lines[10], *lines[11:]],
        r"line 12: 'time_s': expected a time after the previous row's 0.09 s, got 0.09 s",
    ),
    "reversed rows": (
        lambda lines: [lines[0], *reversed(lines[1:])],
        r"line 3: 'time_s': expected a time after the previous row's 2.0 s, got 1.99 s",
    ),
    "a column named twice": (
        _swap_header_name,
        r"line 1: the column 'desired_x_m' is named twice",
    ),
    "the header twice": (
        lambda lines: [lines[0], *lines],
        r"line 2: 'time_s': expected a finite number, got 'time_s'",
    ),
    "a short row": (
        lambda lines: [*lines[:11], b"1,2,3", *lines[12:]],
        r"line 12: expected 40 values, as the header names, got 3",
    ),
    "a blank line": (
        lambda lines: [*lines[:11], b"", *lines[11:]],
        r"line 12: expected 40 values, as the header names, got 1",
    ),
}


def write_hostile_run(path: Path, run: SimulationResult, case: str) -> None:
    """``run``'s CSV at ``path``, broken as :data:`HOSTILE_RUNS` ``[case]`` says."""
    run.write_csv(path)
    lines = path.read_bytes().splitlines()
    path.write_bytes(b"\n".join(HOSTILE_RUNS[case][0](lines)) + b"\n")


@pytest.mark.parametrize("case", HOSTILE_RUNS)
def test_a_broken_run_file_is_refused_with_its_line(
    case: str, tmp_path: Path, run: SimulationResult
) -> None:
    path = tmp_path / "broken.csv"
    write_hostile_run(path, run, case)
    with pytest.raises(
        ConfigError, match=rf"^{re.escape(str(path))}: {HOSTILE_RUNS[case][1]}"
    ) as caught:
        read_run_csv(path)
    assert "\n" not in str(caught.value)


def test_a_file_without_line_ends_is_read_a_line_at_most(tmp_path: Path) -> None:
    # 64 MB and no line end: refused once the first 64 kB are read, not held whole.
    path = tmp_path / "one_line.csv"
    with path.open("wb") as handle:
        handle.truncate(64 << 20)
    with pytest.raises(ConfigError, match="line 1: longer than 65,536 bytes"):
        read_run_csv(path)


def test_a_long_run_is_read_in_blocks_back_to_the_same_numbers(tmp_path: Path) -> None:
    from pyclik.sim.runlog import ROWS_PER_BLOCK

    controller = ClikController(ARM, gains=GAINS_KP2)
    long_run = simulate(controller, ellipse_trajectory(duration=10.0), rate_hz=1000.0)
    assert long_run.time.shape[0] > 2 * ROWS_PER_BLOCK
    long_run.write_csv(tmp_path / "long.csv")
    assert_same(long_run, read_run_csv(tmp_path / "long.csv", ARM))


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (b'{\n  "configuration": {\n    "settings": {"model": ', "line 3, column 27: malformed"),
        (b'{"verdict": "tracked"}', "configuration.settings: expected the mapping"),
        (b'{"configuration": {"settings": 3}}', r"configuration.settings: .* got int 3"),
        (b"[1, 2]", "configuration.settings: expected the mapping"),
        (b"[" * 100_000, "the file is nested too deeply"),
        (b'{"a": "\xff"}', "expected UTF-8 text"),
    ],
)
def test_a_broken_metrics_file_is_refused_with_its_line(
    text: bytes, expected: str, tmp_path: Path
) -> None:
    from pyclik.sim.runlog import read_run_settings

    path = tmp_path / "metrics.json"
    path.write_bytes(text)
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(path))}: {expected}"):
        read_run_settings(path)


def test_the_settings_of_a_metrics_file(tmp_path: Path) -> None:
    from pyclik.sim.runlog import read_run_settings

    path = tmp_path / "metrics.json"
    path.write_text('{"configuration": {"settings": {"trajectory": {"duration": 2.0}}}}')
    assert read_run_settings(path) == {"trajectory": {"duration": 2.0}}
