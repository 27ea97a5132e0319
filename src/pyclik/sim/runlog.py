"""Runs as CSV: record a run cycle by cycle, and read a CSV back into a result.

A run of the ROS controller node is recorded into the same
:class:`~pyclik.sim.simulation.SimulationResult` a simulation returns and written by the same
:meth:`~pyclik.sim.simulation.SimulationResult.write_csv`, so ``pyclik plot RUN.csv`` draws a
hardware run and a simulation with the same figures, side by side.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from pyclik.control.controller import StepResult
from pyclik.errors import ConfigError
from pyclik.files import brief, read_text
from pyclik.geometry.rotations import so3_exp_many, so3_log_many
from pyclik.robot.chain import SerialChain
from pyclik.sim.simulation import SimulationResult
from pyclik.trajectory.pose import TrajectorySample
from pyclik.typing import FloatArray

_JOINT_SUFFIX = "_reference_rad"

MAX_LINE_BYTES = 1 << 16
"""Longest line of a run CSV [bytes]: a row of a 100-joint arm has about 8 kB, so a longer
line is not a run's; it is refused before it is held whole."""

ROWS_PER_BLOCK = 4096
"""Rows of a run CSV converted to numbers at once: only this many rows are held as text."""


class RunRecorder:
    """Collects one row per control cycle and returns them as a result.

    Args:
        chain: The arm; names and limits go into the result.
        label: Name of the run.
    """

    def __init__(self, chain: SerialChain, label: str) -> None:
        self.chain = chain
        self.label = label
        self._rows: list[tuple[float, FloatArray, FloatArray, FloatArray]] = []
        self._desired: list[TrajectorySample] = []
        self._steps: list[StepResult] = []

    def __len__(self) -> int:
        return len(self._rows)

    def append(
        self,
        time: float,
        q: FloatArray,
        reference: FloatArray,
        velocity: FloatArray,
        desired: TrajectorySample,
        step: StepResult,
    ) -> None:
        """Record one cycle.

        Args:
            time: Time since the motion started [s].
            q: Measured joint positions [rad], (n,).
            reference: Joint reference published this cycle [rad], (n,).
            velocity: Joint velocity applied this cycle, after the limits [rad/s], (n,).
            desired: The desired pose and twist at ``time``.
            step: The CLIK step at ``q``.
        """
        self._rows.append((time, q.copy(), reference.copy(), velocity.copy()))
        self._desired.append(desired)
        self._steps.append(step)

    def result(self) -> SimulationResult:
        """The rows so far as a result (at least one row must have been recorded)."""
        time, q, reference, velocity = (
            np.array(column) for column in zip(*self._rows, strict=True)
        )
        steps = self._steps
        return SimulationResult(
            label=self.label,
            joint_names=self.chain.joint_names,
            lower=self.chain.lower,
            upper=self.chain.upper,
            velocity_limits=self.chain.velocity_limits,
            time=time,
            joint_positions=q,
            joint_references=reference,
            joint_velocities=velocity,
            desired_positions=np.array([sample.position for sample in self._desired]),
            desired_rotations=np.array([sample.rotation for sample in self._desired]),
            actual_positions=np.array([step.position for step in steps]),
            actual_rotations=np.array([step.rotation for step in steps]),
            orientation_errors=np.array([step.orientation_error for step in steps]),
            manipulability=np.array([step.manipulability for step in steps]),
            min_singular_values=np.array([step.min_singular_value for step in steps]),
            objective_values=np.array([step.objective_values for step in steps]).reshape(
                len(steps), -1
            ),
        )


def read_run_csv(path: Path, chain: SerialChain | None = None) -> SimulationResult:
    """Read a CSV written by :meth:`~pyclik.sim.simulation.SimulationResult.write_csv`.

    The file is read a block of rows at a time, so what it costs is its numbers (8 bytes
    each), not its text. Every problem is refused with the line it is on: a line that is
    not UTF-8 or longer than :data:`MAX_LINE_BYTES`, a column named twice, a row of the
    wrong length, a value that is not a finite number, a ``time_s`` that does not
    increase (a run's samples are in time order, and the view and the animation look
    samples up by time).

    Args:
        path: The file.
        chain: The arm, for its position and velocity limits (the file has none); without
            it the limits are unbounded, so the limit metrics count nothing.

    Returns:
        The run, labelled with the file's stem.

    Raises:
        ConfigError: The file is missing or malformed; the message names the file and the
            line, column or row.
    """
    path = Path(path)
    header, table = _read_table(path)
    column = {name: index for index, name in enumerate(header)}

    def columns(*names: str) -> FloatArray:
        missing = [name for name in names if name not in column]
        if missing:
            raise ConfigError(f"{path}: expected the column(s) {', '.join(missing)}")
        result: FloatArray = table[:, [column[name] for name in names]]
        return result

    def rotations(which: str) -> FloatArray:
        rotvecs = columns(*(f"{which}_rotvec_{axis}_rad" for axis in "xyz"))
        return so3_exp_many(rotvecs)

    names = tuple(name[: -len(_JOINT_SUFFIX)] for name in header if name.endswith(_JOINT_SUFFIX))
    if chain is not None and chain.joint_names != names:
        raise ConfigError(
            f"{path}: expected the joints of {chain.name} ({', '.join(chain.joint_names)}), "
            f"got {', '.join(names) or 'none'}"
        )
    time = columns("time_s")[:, 0]
    backwards = np.flatnonzero(np.diff(time) <= 0.0)
    if backwards.size:
        row = int(backwards[0]) + 1
        raise ConfigError(
            f"{path}: line {row + 2}: 'time_s': expected a time after the previous row's "
            f"{float(time[row - 1])!r} s, got {float(time[row])!r} s (rows go in time order)"
        )
    objectives = [name for name in header if name.startswith("objective")]
    desired_rotations = rotations("desired")
    actual_rotations = rotations("actual")
    n = len(names)
    return SimulationResult(
        label=path.stem,
        joint_names=names,
        lower=chain.lower if chain else np.full(n, -np.inf),
        upper=chain.upper if chain else np.full(n, np.inf),
        velocity_limits=chain.velocity_limits if chain else np.full(n, np.inf),
        time=time,
        joint_positions=columns(*(f"{name}_rad" for name in names)),
        joint_references=columns(*(f"{name}_reference_rad" for name in names)),
        joint_velocities=columns(*(f"{name}_velocity_rad_s" for name in names)),
        desired_positions=columns(*(f"desired_{axis}_m" for axis in "xyz")),
        desired_rotations=desired_rotations,
        actual_positions=columns(*(f"actual_{axis}_m" for axis in "xyz")),
        actual_rotations=actual_rotations,
        # rotation_error's log(R_d Rᵀ), row by row.
        orientation_errors=so3_log_many(desired_rotations @ actual_rotations.transpose(0, 2, 1)),
        manipulability=columns("manipulability")[:, 0],
        min_singular_values=columns("min_singular_value")[:, 0],
        objective_values=columns(*objectives),
    )


def _read_table(path: Path) -> tuple[list[str], FloatArray]:
    """The header and the rows, as numbers, of a run CSV (see :func:`read_run_csv`).

    Row ``r`` (from 0) is on line ``r + 2``: pyclik writes one row a line, numbers unquoted.
    """
    try:
        handle = path.open("rb")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the file ({exc.strerror})") from exc
    with handle:
        lines = _lines(path, handle)
        first = next(lines, None)
        if first is None:
            raise ConfigError(f"{path}: expected a header and at least one row, got an empty file")
        header = next(csv.reader([first[1].removeprefix("\ufeff")]), [])
        seen: set[str] = set()
        for name in header:
            if name in seen:
                raise ConfigError(f"{path}: line 1: the column {brief(name)} is named twice")
            seen.add(name)
        blocks: list[FloatArray] = []
        block: list[list[str]] = []
        numbers: list[int] = []
        for number, text in lines:
            row = text.rstrip("\r\n").split(",")
            if len(row) != len(header):
                raise ConfigError(
                    f"{path}: line {number}: expected {len(header)} values, as the header "
                    f"names, got {len(row)}"
                )
            block.append(row)
            numbers.append(number)
            if len(block) == ROWS_PER_BLOCK:
                blocks.append(_numbers(path, header, block, numbers))
                block, numbers = [], []
        if block:
            blocks.append(_numbers(path, header, block, numbers))
    if not blocks:
        raise ConfigError(f"{path}: expected a header and at least one row, got the header only")
    return header, np.concatenate(blocks)


def _lines(path: Path, handle: BinaryIO) -> Iterator[tuple[int, str]]:
    """The lines of ``handle`` as text, with their numbers (from 1).

    Each is read up to :data:`MAX_LINE_BYTES`, so that a file without line ends is never
    held whole.
    """
    for number, raw in enumerate(iter(lambda: handle.readline(MAX_LINE_BYTES + 1), b""), 1):
        if len(raw) > MAX_LINE_BYTES:
            raise ConfigError(
                f"{path}: line {number}: longer than {MAX_LINE_BYTES:,} bytes, which no run's "
                "line is"
            )
        try:
            yield number, raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(
                f"{path}: line {number}: expected UTF-8 text, got byte 0x{raw[exc.start]:02x} "
                f"at column {exc.start + 1}"
            ) from exc


def _numbers(
    path: Path, header: list[str], rows: list[list[str]], numbers: list[int]
) -> FloatArray:
    """``rows`` (on lines ``numbers``) as finite numbers, or an error naming the first bad one."""
    try:
        block = np.array(rows, dtype=np.float64)
        if np.isfinite(block).all():
            return block
    except ValueError:
        pass
    # numpy converts text with Python's float, so the first entry it refused is found so.
    number, name, text = next(
        (number, name, text)
        for row, number in zip(rows, numbers, strict=True)
        for name, text in zip(header, row, strict=True)
        if not _is_finite_number(text)
    )
    raise ConfigError(
        f"{path}: line {number}: {brief(name)}: expected a finite number, got {brief(text.strip())}"
    )


def _is_finite_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def read_run_settings(path: Path) -> dict[str, Any]:
    """The settings of a ``pyclik simulate`` run, from its ``metrics.json``.

    ``configuration.settings`` of the record: the simulation file's sections and the flags,
    which :func:`pyclik.config.build_simulation` turns back into the run's arm.

    Raises:
        ConfigError: The file cannot be read, is not JSON (with its line and column), or
            is not a ``pyclik simulate`` record; the message names the file.
    """
    text = read_text(Path(path), "JSON")
    try:
        record = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"{path}: line {exc.lineno}, column {exc.colno}: malformed JSON ({exc.msg})"
        ) from exc
    except RecursionError as exc:
        raise ConfigError(f"{path}: the file is nested too deeply to read") from exc
    configuration = record.get("configuration") if isinstance(record, dict) else None
    settings = configuration.get("settings") if isinstance(configuration, dict) else None
    if not isinstance(settings, dict):
        given = "none" if settings is None else f"{type(settings).__name__} {brief(settings)}"
        raise ConfigError(
            f"{path}: configuration.settings: expected the mapping of settings a pyclik "
            f"simulate run records, got {given}"
        )
    return settings
