"""Runs as CSV: record a run cycle by cycle, and read a CSV back into a result.

A run of the ROS controller node is recorded into the same
:class:`~pyclik.sim.simulation.SimulationResult` a simulation returns and written by the same
:meth:`~pyclik.sim.simulation.SimulationResult.write_csv`, so ``pyclik plot RUN.csv`` draws a
hardware run and a simulation with the same figures, side by side.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from pyclik.control.controller import StepResult
from pyclik.errors import ConfigError
from pyclik.geometry.rotations import so3_exp_many, so3_log_many
from pyclik.robot.chain import SerialChain
from pyclik.sim.simulation import SimulationResult
from pyclik.trajectory.pose import TrajectorySample
from pyclik.typing import FloatArray

_JOINT_SUFFIX = "_reference_rad"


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

    Args:
        path: The file.
        chain: The arm, for its position and velocity limits (the file has none); without
            it the limits are unbounded, so the limit metrics count nothing.

    Returns:
        The run, labelled with the file's stem.

    Raises:
        ConfigError: The file is missing, has no rows, lacks a column or holds a value
            that is not a number; the message names the file and the column or row.
    """
    try:
        with Path(path).open(newline="") as handle:
            rows = list(csv.reader(handle))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the file ({exc.strerror})") from exc
    if len(rows) < 2:
        raise ConfigError(f"{path}: expected a header and at least one row, got {len(rows)} lines")
    header, body = rows[0], rows[1:]
    try:
        table = np.array(body, dtype=np.float64)
    except ValueError as exc:
        raise ConfigError(f"{path}: expected numbers in every row ({exc})") from exc
    if table.ndim != 2 or table.shape[1] != len(header):
        raise ConfigError(f"{path}: expected {len(header)} values in every row")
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
    objectives = [name for name in header if name.startswith("objective")]
    desired_rotations = rotations("desired")
    actual_rotations = rotations("actual")
    n = len(names)
    return SimulationResult(
        label=Path(path).stem,
        joint_names=names,
        lower=chain.lower if chain else np.full(n, -np.inf),
        upper=chain.upper if chain else np.full(n, np.inf),
        velocity_limits=chain.velocity_limits if chain else np.full(n, np.inf),
        time=columns("time_s")[:, 0],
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
