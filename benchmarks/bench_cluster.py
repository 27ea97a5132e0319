"""The stress suite's groups over Ray against the plain local batch, in one run.

Three ways to run the same chunks (groups of :func:`pyclik.stress.stress_group`, seeded
runs of 300 steps each, in compiled batches):

- **local batch**: one group after the other in this process, each batch on every core
  (numba's threads), what ``python -m pyclik.stress`` does without ``--cluster``;
- **Ray, 1 worker** and **Ray, 2 workers**: ``--cluster local`` with one or two CPUs, a
  chunk per task, its batch on one thread.

Each way first runs one chunk per worker untimed, so that the workers have loaded the
compiled kernels from numba's cache (its time is reported: what a sweep pays once per
worker). Throughput is arm-steps per second of wall time. Ray's overhead per chunk is
the wall time the workers were held beyond the chunks' own compute, measured inside each
task, per chunk and as a percentage of a chunk: ``(wall × workers − Σ compute) / chunks``;
it is given for the chunks of the throughput runs and for chunks a tenth their size, to
show where it stops being small. From the 2-worker figures, the wall time of a sweep of
10⁸ runs on 100 such nodes follows on paper.

Each way runs three rounds (``--rounds``) and the table shows the round of median wall
time. Run ``python benchmarks/bench_cluster.py`` (``make bench-cluster``; ``--chunks 2
--chunk-runs 4 --steps 20 --rounds 1 --no-write`` for a smoke test); the table is written into
``docs/benchmarks.md``, section ``bench_cluster``. The machine is shared: the load average
is in the heading, and a loaded machine scales worse than 2×.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.cluster import Executor, LocalExecutor, RayExecutor
from pyclik.stress import STEPS, GroupTally, stress_group, suite_chunks

SWEEP_RUNS = 100_000_000
"""Runs of the sweep estimated on paper."""

SWEEP_NODES = 100
"""Nodes of that sweep, each like this machine."""


def timed_group(seed: int, group: int, size: int, steps: int) -> tuple[GroupTally, float]:
    """:func:`stress_group` and its own compute time [s], measured where it runs."""
    started = time.perf_counter()
    tally = stress_group(seed, group, size, steps)
    return tally, time.perf_counter() - started


@dataclass(frozen=True)
class Measured:
    """One way of running the chunks.

    Attributes:
        label: How they ran.
        workers: Chunks that run at once (the local batch: 1, on every core).
        chunks: Chunks timed.
        chunk_runs: Runs per chunk.
        arm_steps: Arm-steps simulated in the timed chunks.
        wall: Wall time of the timed chunks [s].
        compute: Their own compute, summed [s].
        warm_up: Wall time of the untimed first chunk per worker [s].
    """

    label: str
    workers: int
    chunks: int
    chunk_runs: int
    arm_steps: int
    wall: float
    compute: float
    warm_up: float

    @property
    def throughput(self) -> float:
        """Arm-steps per second of wall time."""
        return self.arm_steps / self.wall

    @property
    def overhead_per_chunk(self) -> float:
        """Wall time the workers were held beyond the chunks' compute, per chunk [s]."""
        return (self.wall * self.workers - self.compute) / self.chunks

    @property
    def overhead_share(self) -> float:
        """:attr:`overhead_per_chunk` as a fraction of a chunk's mean compute."""
        return self.overhead_per_chunk / (self.compute / self.chunks)


def measure(
    label: str, executor: Executor, workers: int, chunks: int, chunk_runs: int, steps: int
) -> Measured:
    """Warm ``workers`` up with a chunk each, then time ``chunks`` chunks of ``chunk_runs``."""
    tic = time.perf_counter()
    executor.map(timed_group, suite_chunks(workers * 2, seed=1, steps=steps, groups=workers))
    warm_up = time.perf_counter() - tic
    work = suite_chunks(chunks * chunk_runs, seed=0, steps=steps, groups=chunks)
    tic = time.perf_counter()
    results = executor.map(timed_group, work)
    wall = time.perf_counter() - tic
    return Measured(
        label,
        workers,
        chunks,
        chunk_runs,
        sum(tally.counts["steps"] for tally, _ in results),
        wall,
        sum(compute for _, compute in results),
        warm_up,
    )


def median_round(
    label: str,
    executor: Executor,
    workers: int,
    chunks: int,
    chunk_runs: int,
    steps: int,
    rounds: int,
) -> tuple[Measured, list[float]]:
    """:func:`measure` ``rounds`` times; the round of median wall time, and every round's [s].

    On a shared machine one round can be slowed by other work; the median is what a
    sweep of many chunks sees. The warm-up is the first round's: only that one loads the
    kernels.
    """
    measured = [measure(label, executor, workers, chunks, chunk_runs, steps) for _ in range(rounds)]
    by_wall = sorted(measured, key=lambda row: row.wall)
    median = replace(by_wall[len(by_wall) // 2], warm_up=measured[0].warm_up)
    return median, [row.wall for row in by_wall]


def table(rows: Sequence[Measured]) -> str:
    """Throughput and overhead of each way, against the local batch and one Ray worker."""
    local = rows[0]
    one = next(row for row in rows if row.label == "Ray, 1 worker")
    lines = [
        "| run | chunks × runs | wall [s] | arm-steps/s | vs local | vs 1 worker "
        "| Ray overhead per chunk | first chunk per worker [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        overhead = (
            "—"
            if row is local
            else f"{row.overhead_per_chunk * 1e3:.1f} ms ({row.overhead_share:.1%})"
        )
        lines.append(
            f"| {row.label} | {row.chunks} × {row.chunk_runs} | {row.wall:.2f} "
            f"| {row.throughput:,.0f} | {row.throughput / local.throughput:.2f}× "
            f"| {row.throughput / one.throughput:.2f}× | {overhead} | {row.warm_up:.1f} |"
        )
    return "\n".join(lines)


def sweep_estimate(two: Measured, steps: int) -> str:
    """The wall time of :data:`SWEEP_RUNS` runs on :data:`SWEEP_NODES` nodes like this one."""
    runs_per_second = two.chunks * two.chunk_runs / two.wall
    seconds = SWEEP_RUNS / (SWEEP_NODES * runs_per_second)
    chunk_seconds = two.wall * two.workers / two.chunks
    chunks = SWEEP_RUNS // two.chunk_runs
    rate = SWEEP_NODES * two.workers / chunk_seconds
    return (
        f"On paper: {SWEEP_RUNS:.0e} runs of {steps} steps on {SWEEP_NODES} nodes like this "
        f"one, each at the 2-worker rate measured here ({runs_per_second:,.0f} runs/s), take "
        f"{seconds / 3600:.1f} h of wall time: {chunks:,} chunks of {two.chunk_runs} runs, "
        f"{rate:,.0f} chunks/s for the one driver to hand out and gather (its cost per "
        "chunk is within the overhead above), plus each worker's first chunk."
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Measure the three ways and write the table; 0."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--chunks", type=int, default=16, help="chunks timed per way (16)")
    parser.add_argument("--chunk-runs", type=int, default=100, help="runs per chunk (100)")
    parser.add_argument("--steps", type=int, default=STEPS, help=f"steps per run ({STEPS})")
    parser.add_argument(
        "--rounds", type=int, default=3, help="rounds per way; the table shows the median (3)"
    )
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(
        args, "bench_cluster", "python benchmarks/bench_cluster.py", argv, packages=("ray",)
    )
    chunks, size, steps, rounds = args.chunks, args.chunk_runs, args.steps, args.rounds
    small = max(size // 10, 1)
    rows: list[Measured] = []
    walls: dict[str, list[float]] = {}

    def add(label: str, executor: Executor, workers: int, chunk_runs: int) -> None:
        row, walls[label] = median_round(
            label, executor, workers, chunks, chunk_runs, steps, rounds
        )
        rows.append(row)

    add("local batch", LocalExecutor(), 1, size)
    with RayExecutor(cpus=1) as executor:
        add("Ray, 1 worker", executor, 1, size)
        add("Ray, 1 worker, small chunks", executor, 1, small)
    with RayExecutor(cpus=2) as executor:
        add("Ray, 2 workers", executor, 2, size)
    two = rows[-1]
    load = os.getloadavg()
    spread = "; ".join(
        f"{label} " + ", ".join(f"{wall:.2f}" for wall in label_walls)
        for label, label_walls in walls.items()
    )
    body = (
        f"{table(rows)}\n\nEach row is the median of {rounds} rounds; their wall times [s]: "
        f"{spread}.\n\n{sweep_estimate(two, steps)} Load average now {load[0]:.1f} "
        f"(5 min: {load[1]:.1f}) on {os.cpu_count()} cores: where other work runs beside "
        "it, 2 workers scale by less than 2×."
    )
    section.publish(body, f"Chunks of {size} runs × {steps} steps (small: {small} runs).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
