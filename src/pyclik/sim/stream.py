"""A long run streamed to disk: the compiled loop in chunks, metrics on the fly.

:func:`simulate_to_csv` runs the loop of :func:`pyclik.sim.simulation.simulate` through the
kernel of :func:`pyclik.sim.batch.simulate_batch`, :data:`CHUNK_STEPS` steps at a time,
carrying θ, the reference and the last θ̇ from chunk to chunk. Each chunk's desired poses
are sampled on whole arrays (:meth:`~pyclik.trajectory.pose.PoseTrajectory.sample_many`),
its rows are appended to the CSV and its :class:`~pyclik.sim.simulation.RunSummary` merged
into the run's; only every ``stride``-th row is kept, for the figure. Memory is bounded by
the chunk, whatever the run's length: 600 s at 1 kHz is 600,001 rows and 470 MB of CSV. So
the run's size is checked by the chunk (:func:`~pyclik.trajectory.sampling.check_memory`),
not by its length, and its times are made chunk by chunk, never for the whole run at once;
what bounds its length is the disk, checked before the first step
(:func:`~pyclik.trajectory.sampling.check_disk`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pyclik.control.compiled import DIAGNOSTICS_SIZE, pack_hard_settings, pack_settings
from pyclik.control.controller import ClikController
from pyclik.errors import NumericalError
from pyclik.robot.chain import SerialChain
from pyclik.sim.batch import (
    Summary,
    fresh_summary,
    plant_model,
    recorded_result,
    run_steps,
    writable_kinematics,
)
from pyclik.sim.checks import check_run
from pyclik.sim.plants import IdealPlant, Plant
from pyclik.sim.simulation import (
    DEFAULT_RATE_HZ,
    Metrics,
    RunSummary,
    SimulationResult,
    named_scales,
    scaled_levels,
    write_csv_header,
    write_csv_rows,
)
from pyclik.sim.verdict import RunVerdict, divergence_speeds, judge, tenth
from pyclik.trajectory.pose import PoseTrajectory
from pyclik.trajectory.sampling import (
    CSV_BYTES_PER_VALUE,
    check_disk,
    check_memory,
    check_reachable,
    chunk_times,
    sample_count,
    series_bytes,
)
from pyclik.typing import FloatArray

CHUNK_STEPS = 10_000
"""Steps per chunk: 10,000 rows of the series are about 4 MB."""

FIGURE_SAMPLES = 20_000
"""At most this many rows are kept for the figure (every ``stride``-th of a longer run)."""


@dataclass(frozen=True, eq=False)
class StreamedRun:
    """What :func:`simulate_to_csv` keeps of a run.

    Attributes:
        summary: Sums and extremes over every sample, for :attr:`metrics` and :attr:`verdict`.
        preview: Every ``stride``-th sample, for the figure (the whole run when stride is 1).
        stride: Samples between two rows of ``preview``.
        samples: Samples of the whole run.
    """

    summary: RunSummary
    preview: SimulationResult
    stride: int
    samples: int

    @property
    def metrics(self) -> Metrics:
        """The run's :class:`~pyclik.sim.simulation.Metrics`, over every sample."""
        return self.summary.metrics()

    @property
    def verdict(self) -> RunVerdict:
        """The run's verdict (:mod:`pyclik.sim.verdict`), over every sample."""
        return judge(self.summary.evidence())


def simulate_to_csv(
    controller: ClikController,
    trajectory: PoseTrajectory,
    path: Path,
    q0: object = None,
    *,
    plant: Plant | None = None,
    rate_hz: float = DEFAULT_RATE_HZ,
    duration: float | None = None,
    label: str = "run",
    chunk_steps: int = CHUNK_STEPS,
    progress: Callable[[int, int], None] | None = None,
    on_chunk: Callable[[SimulationResult], None] | None = None,
    strict: bool = False,
    judge_by: SerialChain | None = None,
) -> StreamedRun:
    """Run ``simulate``'s loop on the compiled step and write its CSV to ``path`` as it goes.

    The file is :meth:`~pyclik.sim.simulation.SimulationResult.write_csv`'s, and the
    metrics those of ``simulate`` (to rounding), in memory bounded by ``chunk_steps``.

    Args:
        controller: The controller, any solver.
        trajectory: Desired pose and twist over time.
        path: The CSV file to write.
        q0: Initial joint positions [rad], default zeros.
        plant: :class:`IdealPlant` (default) or :class:`FirstOrderServoPlant`, either
            behind a :class:`DelayedPlant` or not.
        rate_hz: Control rate [Hz].
        duration: Simulated time [s], default the trajectory's duration.
        label: Name of the run.
        chunk_steps: Steps per chunk.
        progress: Called with (steps done, steps in all) after each chunk.
        on_chunk: Called with each chunk's samples as soon as they are computed (the live
            view of ``pyclik simulate --view``).
        strict: Refuse a run that the checks before it warn of (:mod:`pyclik.sim.checks`).
        judge_by: The chain whose position limits the run is judged, drawn and recorded
            by, where the controller plans inside them (a model's ``limit_margin``);
            default the controller's chain.

    Warns:
        PreflightWarning: For each thing the checks before the run found.

    Raises:
        InvalidInputError: On a bad ``q0``, rate, duration or plant, a chunk that would
            not fit in memory, or a CSV larger than its disk's free space.
        PreflightError: ``strict`` and a check found something; nothing ran.
        UnreachableError: A desired position lies beyond the chain's reach; nothing ran.
        NumericalError: θ̇ became non-finite.
    """
    chain = controller.chain
    q = chain.check_configuration(np.zeros(chain.dof) if q0 is None else q0, "q0")
    steps = sample_count(trajectory.duration if duration is None else duration, rate_hz)
    # A chunk's series, its desired samples, its result and its CSV text: 3.1 times the
    # series' floats at most.
    held = 4 * series_bytes(chain.dof, len(controller.objectives))
    check_memory(f"{label}: a chunk of the run", min(chunk_steps, steps), held)
    # The CSV's columns (SimulationResult.csv_header): time, two poses and their rotation
    # vectors, five errors and measures, the objectives, three per joint.
    columns = 18 + len(controller.objectives) + 3 * chain.dof
    check_disk(label, path.parent, steps * columns * CSV_BYTES_PER_VALUE)
    check_run(controller, trajectory, q, rate_hz, plant, label=label, strict=strict)
    dt = 1.0 / rate_hz

    def chunks() -> Iterator[FloatArray]:
        for first in range(0, steps, chunk_steps):
            yield chunk_times(first, min(chunk_steps, steps - first), rate_hz)

    for times in chunks():
        check_reachable(chain, times, trajectory.sample_many(times).positions)
        if times[-1] >= trajectory.duration:
            break  # past its end the trajectory holds the end pose, now checked
    decay, delay = plant_model(IdealPlant() if plant is None else plant, dt, 0)
    settings, hard = pack_settings(controller), pack_hard_settings(controller)
    kinematics = writable_kinematics(chain)
    divergence = divergence_speeds(chain.velocity_limits)
    reference, velocity = q.copy(), np.zeros(chain.dof)
    in_flight = np.tile(q, (delay, 1))
    accumulators, worst_q = fresh_summary(1)[0], np.zeros(chain.dof)
    levels = scaled_levels(controller)
    judged = chain if judge_by is None else judge_by
    stride = max(1, math.ceil(steps / FIGURE_SAMPLES))
    summary: RunSummary | None = None
    kept: list[SimulationResult] = []
    with path.open("wb") as handle:
        first = 0
        for times in chunks():
            desired = trajectory.sample_many(times)
            count = times.shape[0]
            series = (
                np.empty((count, chain.dof)),
                np.empty((count, chain.dof)),
                np.empty((count, chain.dof)),
                np.empty((count, DIAGNOSTICS_SIZE)),
            )
            run_steps(
                *kinematics,
                divergence,
                settings,
                hard,
                q,
                reference,
                velocity,
                decay,
                in_flight,
                desired.positions,
                desired.rotations,
                desired.twists,
                desired.eulers,
                dt,
                first,
                steps,
                tenth(steps),
                accumulators,
                worst_q,
                True,
                *series,
            )
            if np.isnan(accumulators[Summary.POSITION_ERROR_MAX]):
                raise NumericalError(
                    f"{label}: {chain.name} gave a non-finite joint velocity between t = "
                    f"{times[0]:g} s and t = {times[-1]:g} s"
                )
            part = recorded_result(
                controller,
                label,
                times,
                *series,  # θ, references, θ̇ and diagnostics
                desired.positions,
                desired.rotations,
                named_scales(levels, accumulators[Summary.LEVEL_SCALE_MIN :]),
            )
            part = replace(part, lower=judged.lower, upper=judged.upper)
            if first == 0:
                write_csv_header(handle, part.csv_header())
            write_csv_rows(handle, part.csv_rows())
            chunk_summary = part.summary(first, steps)
            summary = chunk_summary if summary is None else summary.merge(chunk_summary)
            kept.append(part.rows(slice((-first) % stride, None, stride)))
            if on_chunk is not None:
                on_chunk(part)
            first += count
            if progress is not None:
                progress(first, steps)
    assert summary is not None  # sample_count gives at least two samples
    return StreamedRun(summary, SimulationResult.concatenate(kept), stride, steps)
