"""A trajectory sampled at the control rate: how many samples, what they hold, their reach.

Every run counts its samples with :func:`sample_count` and checks what it would hold with
:func:`check_memory` before it computes anything, so a duration or a rate that cannot be
computed is refused with the size it would take, not met by numpy's ``MemoryError``
half-way. What is checked is what a run holds in memory at once: a run kept whole in memory
(:func:`~pyclik.sim.simulation.simulate`, the batch, the physics twin, a ROS motion's
recording) is checked whole; a run streamed to disk in chunks
(:func:`~pyclik.sim.stream.simulate_to_csv`) holds one chunk, and is checked by the chunk,
whatever its length.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np

from pyclik._validation import as_positive
from pyclik.errors import InvalidInputError, UnreachableError
from pyclik.robot.chain import SerialChain
from pyclik.typing import FloatArray

MAX_SAMPLES = 2**53
"""Most samples of a run: past 2⁵³ the sample index k, and so ``t_k = k / rate``, is no longer
exact in float64."""

SERIES_FLOATS = 30
"""Floats per sample of a run's series besides the three per joint (θ, reference, θ̇): the
time, the desired and actual positions and rotations, the orientation error,
manipulability and σ_min."""

FALLBACK_MEMORY = 8 * 2**30
"""Physical memory [B] assumed where the system does not tell it."""


def sample_count(duration: float, rate_hz: float) -> int:
    """Number of control instants ``t_k = k / rate`` [s] with ``t_k ≤ duration``: at least two.

    A run of one sample has no step to judge: its verdict would say nothing.

    Raises:
        InvalidInputError: ``duration`` [s] or ``rate_hz`` [Hz] is not positive, they give
            fewer than two samples, or more than :data:`MAX_SAMPLES`.
    """
    rate_hz = as_positive("rate_hz [Hz]", rate_hz)
    total = as_positive("duration [s]", duration)
    product = total * rate_hz
    if not product < MAX_SAMPLES - 1:
        raise InvalidInputError(
            f"duration [s] {total:g} at rate_hz [Hz] {rate_hz:g}: {product:.3g} samples; "
            f"expected at most 2^53 (past it t = k / rate is not exact)"
        )
    # The 1e-9 absorbs rounding in total·rate (10 s · 100 Hz must give 1001 samples).
    steps = math.floor(product + 1e-9) + 1
    if steps < 2:
        raise InvalidInputError(
            f"rate_hz [Hz] {rate_hz:g} over duration [s] {total:g}: one sample, at t = 0; "
            f"expected at least two (a rate of at least {1.0 / total:.3g} Hz)"
        )
    return steps


def series_bytes(dof: int, objectives: int = 0) -> int:
    """Bytes [B] of one sample of a run's series (:class:`~pyclik.sim.simulation.SimulationResult`).

    Args:
        dof: Joints of the chain.
        objectives: Secondary objectives, one value each per sample.
    """
    return 8 * (3 * dof + SERIES_FLOATS + objectives)


def memory_budget() -> int:
    """Memory [B] a run may hold at once: half of this machine's physical memory.

    The other half is left to the rest of the process (numba, the plots) and to the machine.
    """
    try:
        physical = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):  # no sysconf (Windows), or no such name
        physical = FALLBACK_MEMORY
    return int(physical) // 2


def check_memory(what: str, samples: int, bytes_per_sample: int) -> None:
    """Refuse to hold ``samples`` of ``bytes_per_sample`` [B] each beyond :func:`memory_budget`.

    Args:
        what: The run, for the message (e.g. ``"simulate: 1e+12 s at 100 Hz"``).
        samples: Samples held at once.
        bytes_per_sample: Memory each of them takes [B], an upper estimate.

    Raises:
        InvalidInputError: Naming the samples, the memory they would take and the budget.
    """
    held = samples * bytes_per_sample
    budget = memory_budget()
    if held > budget:
        raise InvalidInputError(
            f"{what}: {samples:,} samples would hold {_size(held)} in memory at once "
            f"({_size(bytes_per_sample)} each); expected at most {_size(budget)}, half of "
            "this machine's memory"
        )


CSV_BYTES_PER_VALUE = 20
"""Bytes a number takes in a run's CSV, separator included: its shortest round-trip decimal
is up to 24 characters, 19-20 on average (600 s at 1 kHz of a 7-joint arm: 470 MB, 40
columns of 600,001 rows)."""


def check_disk(what: str, folder: Path, needed: int) -> None:
    """Refuse to write ``needed`` bytes into ``folder`` where its disk has less free.

    A streamed run holds one chunk in memory, whatever its length; what bounds it is the
    disk its CSV goes to, checked here before the first step instead of at its end.

    Args:
        what: The run, for the message.
        folder: The folder the file goes to (or the nearest existing one above it).
        needed: The bytes it would write, an estimate.

    Raises:
        InvalidInputError: Naming the size it would take and the space free.
    """
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    free = shutil.disk_usage(existing).free
    if needed > free:
        raise InvalidInputError(
            f"{what}: would write {_size(needed)} of CSV, on a disk with {_size(free)} free"
        )


def sample_times(
    duration: float, rate_hz: float, bytes_per_sample: int, what: str = "run"
) -> FloatArray:
    """Control instants ``t_k = k / rate`` [s] for every ``t_k ≤ duration``, checked to fit.

    Args:
        duration: Simulated time [s].
        rate_hz: Control rate [Hz].
        bytes_per_sample: Memory the caller holds per sample besides the time [B].
        what: The run, for the messages.

    Raises:
        InvalidInputError: As :func:`sample_count` and :func:`check_memory` do.
    """
    steps = sample_count(duration, rate_hz)
    check_memory(f"{what}: {duration:g} s at {rate_hz:g} Hz", steps, bytes_per_sample + 8)
    return chunk_times(0, steps, rate_hz)


def chunk_times(first: int, count: int, rate_hz: float) -> FloatArray:
    """``count`` control instants from ``t_first`` [s] at ``rate_hz`` [Hz], a chunk of a run.

    The same numbers as the same rows of :func:`sample_times`' array.
    """
    result: FloatArray = np.arange(first, first + count, dtype=np.float64) / rate_hz
    return result


def _size(count: float) -> str:
    """``count`` bytes in B, kB, MB, GB, TB, PB or EB, three significant digits."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if count < 1000:
            return f"{count:.3g} {unit}"
        count /= 1000
    return f"{count:.3g} EB"


def check_reachable(chain: SerialChain, times: FloatArray, positions: FloatArray) -> None:
    """Refuse a trajectory with a point beyond the chain's reach, before any command.

    Args:
        chain: The arm.
        times: t [s], (K,).
        positions: Desired positions at those times [m], (K, 3).
    """
    distances = np.linalg.norm(positions - chain.first_joint_position, axis=1)
    beyond = np.flatnonzero(distances > chain.reach + 1e-9)
    if beyond.size:
        k = beyond[0]
        raise UnreachableError(
            f"trajectory: the desired position {np.round(positions[k], 4).tolist()} m at "
            f"t = {times[k]:g} s is {distances[k]:.4f} m from the first joint of "
            f"{chain.name}, beyond its reach of {chain.reach:.4f} m"
        )
