"""The stress suite: random closed-loop SNS runs in batch, and what every one of them must keep.

A front end (it takes the paper's arm, which the core library may not import). Each run
drives the paper's right arm (:func:`pyclik.paper.humanoid_arm` kinematics, Table I)
with random limits, start, target, gains and period through :func:`simulate_batch` (the fused
compiled SNS step), and is checked for:

- **position**: a run that starts inside its limits never has a sample past one by more
  than :data:`TOLERANCE` [rad]; a joint that starts outside never moves further out (the
  excess never grows by more than :data:`TOLERANCE` from one sample to the next);
- **velocity**: no ``|θ̇_j|`` above ``v_max,j`` by more than :data:`TOLERANCE` [rad/s];
- **acceleration**: where ``a_max`` is set, no ``|θ̇_k − θ̇_k−1|/dt`` above it by more than
  :data:`TOLERANCE` [rad/s²] at any step k computed with every joint inside its position
  limits at samples k − 1 and k (θ̇_−1 = 0: a start inside is checked from the first
  step). That is every step of a run that starts inside. A run that starts outside is
  checked from the step after it is back inside: before, the box puts position first
  (:mod:`pyclik.control.bounds`), so the joints return at up to ``v_max`` and the step
  back inside may have to brake harder than ``a_max``. From a sample inside reached by a
  command of the box, braking keeps the box consistent step after step, so acceleration
  never has to yield again;
- **finite**: no run returns a non-finite θ̇;
- **reported**: a run ends *tracking*, or with a *report* from the solver. Tracking: the
  final errors are under :data:`TRACKING_POSITION` and :data:`TRACKING_ANGLE` for the tasks
  it has, or every task is met exactly over the last tenth of the steps (no report) and the
  error of each task not yet under its tolerance contracts there at least at half the
  designed rate of eq. (6):
  ``e_final <= e_max · ((1 + |1 − K_p dt|)/2)^(W − 1)``, ``e_max`` the largest error of
  the W samples of that tenth, where the target is held (a slow gain still converging).
  Report: a level scaled below 1, dropped, or damped (SNS's adaptive λ² > 0: the level is
  near a singularity and not met exactly) in the last :data:`REPORT_WINDOW` of steps. A
  trajectory beyond the arm's reach is refused before any command (``UnreachableError``),
  which counts as reported: its runs are not simulated.

**Behind a lagging plant.** Every other run of each group runs a second time behind a
random plant that lags its reference: a first-order servo of :data:`SERVO_BANDWIDTHS`, half
of them after a transport delay of 1 to :data:`MAX_DELAY_STEPS` periods. The box is taken at
the reference, so what is commanded (the reference and its rate of change) is checked for
the position, velocity and acceleration properties exactly as above, the measured joints
for position too; whether such a run tracks is the plant's matter (a slow servo under a
high gain oscillates), so these runs are not classified as tracking or reported.

**In groups.** The runs are drawn in groups, each at one random period, from a stream of
its own (:func:`stress_group`): a group is one compiled batch that depends on the seed and
its index alone, so the groups can go out over a Ray cluster (``--cluster local`` or
``--cluster HOST:PORT``, :mod:`pyclik.cluster`) with the same counts, bit for bit.

Run ``python -m pyclik.stress --runs 10000`` (``make stress``) for the summary table, which
is written into the checkout's ``docs/benchmarks.md``, section ``stress`` (``--no-write``:
printed only).
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.cluster import EXTRA, ChunkProgress, Executor, LocalExecutor, executor_for
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability, Objective
from pyclik.errors import PyclikError, UnreachableError
from pyclik.geometry.rotations import so3_exp
from pyclik.output import ProgressBar
from pyclik.paper.humanoid import humanoid_arm
from pyclik.paper.parameters import ellipse_trajectory
from pyclik.paper.runs import ExperimentSettings, hard_runs
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.batch import KERNEL_MIN_RUNS, BatchMetrics, simulate_batch
from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant, Plant
from pyclik.sim.verdict import Verdict, tenth
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.sampling import check_reachable, sample_times, series_bytes
from pyclik.trajectory.timing import time_scaling
from pyclik.typing import FloatArray

TOLERANCE = 1e-9
"""Largest excess over a position [rad], velocity [rad/s] or acceleration [rad/s²] limit."""

TRACKING_POSITION = 1e-3
"""A run tracks when its final normalised position error is at most this [m]."""

TRACKING_ANGLE = 1e-2
"""... and, where orientation is a task, its final geodesic angle error at most this [rad]."""

REPORT_WINDOW = 0.1
"""Fraction of the last steps in which a scaled or dropped level counts as a report."""

STEPS = 300
"""Control steps per run."""

GROUPS = 10
"""Groups of runs sharing one random period dt (``simulate_batch`` shares it)."""

TRAJECTORIES_PER_GROUP = 40
"""Random trajectories per group, each shared by the group's runs that draw it."""

DT_RANGE = (1e-3, 2e-2)
"""Control periods [s], drawn log-uniform."""

GAIN_DT_RANGE = (1e-2, 4.0)
"""K_p·dt, drawn log-uniform: from slow to past 2, where the discrete error loop diverges."""

PRIORITIES: tuple[tuple[str, ...], ...] = (("position", "orientation"), ("pose",), ("position",))
"""The task stacks drawn from."""

SERVO_BANDWIDTHS = (2.0, 50.0)
"""Bandwidths ω_b of the lagging runs' servos [rad/s], drawn log-uniform."""

MAX_DELAY_STEPS = 5
"""Longest transport delay of a lagging run [control periods]."""


def stretched_elbow(chain: SerialChain) -> float:
    """q4 [rad] that stretches the arm (elbow straight: the outer workspace boundary).

    The distance of the tool from the first joint, with the other joints at 0, is largest
    there; found by golden-section search on [−π, 0] (unimodal on this S-R-S arm).
    """
    origin = chain.first_joint_position

    def distance(q4: float) -> float:
        q = np.zeros(chain.dof)
        q[3] = q4
        return float(np.linalg.norm(forward_kinematics(chain, q).position - origin))

    low, high = -math.pi, 0.0
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(80):
        a, b = high - ratio * (high - low), low + ratio * (high - low)
        if distance(a) > distance(b):
            high = b
        else:
            low = a
    return 0.5 * (low + high)


@dataclass(frozen=True)
class StressReport:
    """What the stress suite found; every ``*_violations`` must be 0.

    Attributes:
        runs: Runs drawn.
        refused: Runs whose trajectory leaves the reach, refused before any command.
        steps: Arm-steps simulated.
        position_violations: Runs past a position limit (from inside) or moving further out.
        velocity_violations: Runs with a speed over its limit.
        acceleration_violations: Runs with an acceleration over its limit at a step
            computed inside the limits (module docstring).
        non_finite: Runs that returned a non-finite θ̇.
        silent: Runs that end neither tracking nor with a report.
        tracking: Runs that end within the tracking tolerances.
        converging: Runs that end tracking by contraction: outside the tolerances, every
            task met exactly, the error falling at least at half the designed rate.
        reported: Runs that end with a report (scaled, dropped or damped level), and not
            within the tolerances.
        damped_at_end: Of those, runs whose report includes a damped level.
        scaled: Runs with some step scaled below 1.
        dropped: Runs with some step that dropped a level.
        lagged: Runs run again behind a lagging plant (module docstring), checked for the
            limits (counted in the ``*_violations`` and ``non_finite``), not in ``runs``.
        outside_starts: Runs started outside their limits.
        acceleration_yielded: Of those with an acceleration limit, runs that exceeded it
            on the way back inside (the box's order: position first).
        verdicts: Runs per verdict of :func:`pyclik.sim.verdict.judge` (tracked,
            limited, degraded, diverged, stalled), for information: the verdicts judge the
            whole run against fixed tolerances, the properties above judge what the solver
            did.
        batch_time: Wall time in ``simulate_batch`` [s].
        wall_time: Wall time of the whole suite, drawing included [s].
    """

    runs: int
    refused: int
    steps: int
    position_violations: int
    velocity_violations: int
    acceleration_violations: int
    non_finite: int
    silent: int
    tracking: int
    converging: int
    reported: int
    damped_at_end: int
    scaled: int
    dropped: int
    lagged: int
    outside_starts: int
    acceleration_yielded: int
    verdicts: dict[str, int]
    batch_time: float
    wall_time: float

    @property
    def violations(self) -> int:
        """Runs that broke a property, summed over the properties."""
        return (
            self.position_violations
            + self.velocity_violations
            + self.acceleration_violations
            + self.non_finite
            + self.silent
        )

    @property
    def arm_steps_per_second(self) -> float:
        """Throughput of the batch [arm-steps/s]."""
        return self.steps / self.batch_time

    def table(self) -> str:
        """The summary as a Markdown table."""
        rows = [
            ("runs (refused: beyond reach)", f"{self.runs:,} ({self.refused:,})"),
            ("arm-steps", f"{self.steps:,}"),
            ("position violations", f"{self.position_violations}"),
            ("velocity violations", f"{self.velocity_violations}"),
            ("acceleration violations", f"{self.acceleration_violations}"),
            ("non-finite θ̇", f"{self.non_finite}"),
            ("silent (neither tracking nor reported)", f"{self.silent}"),
            (
                "end tracking: within tolerance / converging",
                f"{self.tracking:,} / {self.converging:,}",
            ),
            (
                "end reported (of which a damped level)",
                f"{self.reported:,} ({self.damped_at_end:,})",
            ),
            ("scaled (some level < 1) / dropped", f"{self.scaled:,} / {self.dropped:,}"),
            ("runs again behind a lagging plant", f"{self.lagged:,}"),
            (
                "starts outside (acceleration yields)",
                f"{self.outside_starts:,} ({self.acceleration_yielded:,})",
            ),
            (
                "verdicts: " + " / ".join(self.verdicts),
                " / ".join(f"{count:,}" for count in self.verdicts.values()),
            ),
            ("wall time: batch / total", f"{self.batch_time:.1f} s / {self.wall_time:.1f} s"),
            ("throughput", f"{self.arm_steps_per_second:,.0f} arm-steps/s"),
        ]
        lines = ["| property | value |", "|---|---|"]
        lines += [f"| {name} | {value} |" for name, value in rows]
        return "\n".join(lines)


def log_uniform(rng: np.random.Generator, bounds: tuple[float, float], size: int) -> FloatArray:
    """``size`` draws whose logarithm is uniform between those of ``bounds`` (both > 0)."""
    low, high = np.log10(bounds[0]), np.log10(bounds[1])
    result: FloatArray = 10.0 ** rng.uniform(low, high, size)
    return result


def _random_chain(rng: np.random.Generator, arm: SerialChain) -> SerialChain:
    """The arm with random limits: narrow (1 mrad) to full turns, some joints unlimited.

    Half the chains get wide limits around 0 (π to 2π rad), so that some targets are
    reachable inside them and the suite sees runs that track as well as scaled ones.
    """
    n = arm.dof
    wide = rng.random() < 0.5
    centre = rng.uniform(-0.3, 0.3, n) if wide else rng.uniform(-1.5, 1.5, n)
    width = log_uniform(rng, (math.pi, 2.0 * math.pi) if wide else (1e-3, 2.0 * math.pi), n)
    free = rng.random(n) < 0.1
    lower = np.where(free, -np.inf, centre - width / 2.0)
    upper = np.where(free, np.inf, centre + width / 2.0)
    return arm.with_limits(
        lower=lower, upper=upper, velocity_limits=log_uniform(rng, (0.2, 5.0), n)
    )


def _random_start(rng: np.random.Generator, chain: SerialChain, stretch: float) -> FloatArray:
    """Inside the limits, outside some of them, or with the elbow straight (singular)."""
    low = np.where(np.isfinite(chain.lower), chain.lower, -math.pi)
    high = np.where(np.isfinite(chain.upper), chain.upper, math.pi)
    q: FloatArray = rng.uniform(low, high)
    kind = rng.random()
    if kind < 0.25:
        out = rng.random(chain.dof) < 0.4
        side = rng.random(chain.dof) < 0.5
        beyond = rng.uniform(0.0, 0.5, chain.dof)
        q = np.where(out & side, high + beyond, np.where(out, low - beyond, q))
    elif kind < 0.5:
        q[3] = stretch
    return q


def _random_pose(
    rng: np.random.Generator, arm: SerialChain, kind: str, stretch: float
) -> tuple[FloatArray, FloatArray]:
    """A target ``(p, R)``: reachable, stretched (singular), inside the inner hole, or beyond."""
    q = rng.uniform(-1.5, 1.5, arm.dof)
    if kind == "stretched":
        q[3] = stretch
    pose = forward_kinematics(arm, q)
    origin = arm.first_joint_position
    if kind in ("hole", "beyond"):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        # The hole: nearer the shoulder than the folded arm reaches; beyond: past the reach.
        distance = rng.uniform(0.0, 0.1) if kind == "hole" else arm.reach * rng.uniform(1.01, 1.5)
        return origin + distance * direction, pose.rotation
    return pose.position, pose.rotation


def _random_trajectory(
    rng: np.random.Generator, arm: SerialChain, stretch: float, duration: float
) -> PoseTrajectory:
    """A line between two random targets with a geodesic turn, then held."""
    kinds = ("reachable", "reachable", "stretched", "hole", "beyond")
    start = _random_pose(rng, arm, "reachable", stretch)
    end = _random_pose(rng, arm, kinds[int(rng.integers(len(kinds)))], stretch)
    rotation = end[1] if rng.random() < 0.5 else start[1] @ so3_exp(rng.normal(size=3))
    return PoseTrajectory(
        path=LinePath(start[0], end[0]),
        orientation=GeodesicRotation(start[1], rotation),
        timing=time_scaling("quintic" if rng.random() < 0.5 else "linear", duration),
    )


def _random_controller(rng: np.random.Generator, chain: SerialChain, dt: float) -> ClikController:
    gains = np.repeat(log_uniform(rng, GAIN_DT_RANGE, 2) / dt, 3)
    objectives: list[Objective] = []
    pick = rng.random()
    if pick < 0.2:
        objectives.append(Manipulability(float(log_uniform(rng, (1e-2, 10.0), 1)[0])))
    elif pick < 0.4 and np.all(np.isfinite(chain.lower)) and np.all(np.isfinite(chain.upper)):
        gain = float(log_uniform(rng, (1e-4, 1e-1), 1)[0])
        objectives.append(JointLimitAvoidance.from_chain(chain, gain))
    return ClikController(
        chain,
        solver="sns",
        gains=gains,
        damping_sq=float(log_uniform(rng, (1e-6, 1e-1), 1)[0]),
        objectives=objectives,
        priorities=PRIORITIES[int(rng.integers(len(PRIORITIES)))],
        acceleration_limit=(
            float(log_uniform(rng, (1.0, 300.0), 1)[0]) if rng.random() < 0.5 else None
        ),
        damping_threshold=float(log_uniform(rng, (1e-3, 1e-1), 1)[0]),
    )


GROUP_RUNS = 1_000
"""Most runs in one group: a larger suite draws more groups (:func:`suite_groups`)."""


TALLIES = (
    "refused",
    "steps",
    "position",
    "velocity",
    "acceleration",
    "finite",
    "silent",
    "tracking",
    "scaled",
    "dropped",
    "converging",
    "reported",
    "damped",
    "outside",
    "yielded",
    "lagged",
)
"""The keys of :attr:`GroupTally.counts`."""


def suite_groups(runs: int) -> int:
    """Groups of a suite of ``runs``: :data:`GROUPS`, or more of at most :data:`GROUP_RUNS`."""
    return max(GROUPS, math.ceil(runs / GROUP_RUNS))


@dataclass(frozen=True)
class GroupTally:
    """What one group of the suite found, to be summed over the groups.

    Attributes:
        counts: Runs per property (:func:`_check`'s keys), refused runs and arm-steps.
        verdicts: Runs per verdict.
        batch_time: Wall time in ``simulate_batch`` [s].
    """

    counts: dict[str, int]
    verdicts: dict[str, int]
    batch_time: float


@functools.cache
def _stress_arm() -> tuple[SerialChain, float]:
    """The paper's right arm and the q4 [rad] that stretches it, once per process."""
    arm = humanoid_arm("right")
    return arm, stretched_elbow(arm)


def stress_group(seed: int, group: int, size: int, steps: int = STEPS) -> GroupTally:
    """Draw group ``group`` of the suite of ``seed`` (``size`` runs), simulate and check it.

    The group's draws come from a stream of its own, ``(seed, group)``, and its lagging
    plants from ``(seed, group, 1)``: a group is the same wherever and in whatever order
    it runs, which is what lets the groups go out over a cluster (:mod:`pyclik.cluster`).

    Args:
        seed: Seed of the suite.
        group: Index of the group in the suite.
        size: Runs in the group, all at one random period dt.
        steps: Control steps per run.
    """
    arm, stretch = _stress_arm()
    rng = np.random.default_rng([seed, group])
    plant_rng = np.random.default_rng([seed, group, 1])
    counts = dict.fromkeys(TALLIES, 0)
    verdicts = dict.fromkeys((str(v) for v in Verdict), 0)
    batch_time = 0.0
    dt = float(log_uniform(rng, DT_RANGE, 1)[0])
    duration = (steps - 0.5) * dt
    trajectories = [
        _random_trajectory(rng, arm, stretch, 0.6 * duration) for _ in range(TRAJECTORIES_PER_GROUP)
    ]
    times = sample_times(duration, 1.0 / dt, series_bytes(0), "stress")
    reachable = []
    for trajectory in trajectories:
        try:
            check_reachable(arm, times, trajectory.sample_many(times).positions)
            reachable.append(True)
        except UnreachableError:
            reachable.append(False)
    chosen = rng.integers(len(trajectories), size=size)
    kept = [i for i in chosen if reachable[i]]
    counts["refused"] += size - len(kept)
    if not kept:
        return GroupTally(counts, verdicts, batch_time)
    chains = [_random_chain(rng, arm) for _ in kept]
    starts = np.array([_random_start(rng, chain, stretch) for chain in chains])
    controllers = [_random_controller(rng, chain, dt) for chain in chains]
    tic = time.perf_counter()
    batch = simulate_batch(
        controllers,
        [trajectories[i] for i in kept],
        starts,
        rate_hz=1.0 / dt,
        duration=duration,
        checks=False,  # random settings, bad ones on purpose
    )
    batch_time += time.perf_counter() - tic
    _check(batch.metrics, controllers, starts, batch.time.size, dt, counts)
    for verdict in batch.verdicts:
        verdicts[str(verdict.verdict)] += 1
    counts["steps"] += len(kept) * batch.time.size
    again = slice(0, None, 2)
    tic = time.perf_counter()
    lagged = simulate_batch(
        controllers[again],
        [trajectories[i] for i in kept[again]],
        starts[again],
        plants=_lagging_plants(plant_rng, len(controllers[again])),
        rate_hz=1.0 / dt,
        duration=duration,
        checks=False,
    )
    batch_time += time.perf_counter() - tic
    _check_limits(lagged.metrics, controllers[again], starts[again], counts)
    counts["lagged"] += len(controllers[again])
    counts["steps"] += len(controllers[again]) * lagged.time.size
    return GroupTally(counts, verdicts, batch_time)


def suite_chunks(
    runs: int, seed: int = 0, *, steps: int = STEPS, groups: int | None = None
) -> list[tuple[int, int, int, int]]:
    """The arguments of :func:`stress_group` for each group of a suite, in group order.

    Args:
        runs: Number of runs, split evenly over the groups.
        seed: Seed of the random draws.
        steps: Control steps per run.
        groups: Number of groups; default :func:`suite_groups`.
    """
    count = suite_groups(runs) if groups is None else groups
    sizes = np.full(count, runs // count) + (np.arange(count) < runs % count)
    return [(seed, group, int(size), steps) for group, size in enumerate(sizes)]


def stress_suite(
    runs: int,
    seed: int = 0,
    *,
    steps: int = STEPS,
    groups: int | None = None,
    executor: Executor | None = None,
    progress: ChunkProgress | None = None,
) -> StressReport:
    """Draw ``runs`` random runs (module docstring), simulate them in batch and check them.

    The runs are split evenly over ``groups`` groups, each at one random period and
    drawn from its own stream (:func:`stress_group`), and the groups go to ``executor``
    as its chunks: the report is the same, bit for bit, in this process or over a cluster.

    Args:
        runs: Number of runs.
        seed: Seed of the random draws.
        steps: Control steps per run.
        groups: Number of groups (random periods dt); default :func:`suite_groups`.
        executor: Where the groups run (:mod:`pyclik.cluster`); default this process.
        progress: Called with (groups done, groups) as each group finishes.
    """
    started = time.perf_counter()
    chunks = suite_chunks(runs, seed, steps=steps, groups=groups)
    tallies = (executor or LocalExecutor()).map(stress_group, chunks, progress=progress)
    counts = dict.fromkeys(TALLIES, 0)
    verdicts = dict.fromkeys((str(v) for v in Verdict), 0)
    for tally in tallies:
        for key, value in tally.counts.items():
            counts[key] += value
        for key, value in tally.verdicts.items():
            verdicts[key] += value
    return StressReport(
        runs=runs,
        refused=counts["refused"],
        steps=counts["steps"],
        position_violations=counts["position"],
        velocity_violations=counts["velocity"],
        acceleration_violations=counts["acceleration"],
        non_finite=counts["finite"],
        silent=counts["silent"],
        tracking=counts["tracking"],
        converging=counts["converging"],
        reported=counts["reported"],
        damped_at_end=counts["damped"],
        scaled=counts["scaled"],
        dropped=counts["dropped"],
        lagged=counts["lagged"],
        outside_starts=counts["outside"],
        acceleration_yielded=counts["yielded"],
        verdicts=verdicts,
        batch_time=sum(tally.batch_time for tally in tallies),
        wall_time=time.perf_counter() - started,
    )


def contracts(
    final: FloatArray, late_max: FloatArray, gain_dt: FloatArray, window: int
) -> npt.NDArray[np.bool_]:
    """Whether errors fall at least at half the designed rate of eq. (6) over a window.

    Under ``J θ̇ = K_p e`` met exactly, with the target held, the error of the sampled loop
    is multiplied by ``|1 − K_p dt|`` each step. Half that rate, ``(1 + |1 − K_p dt|)/2``,
    leaves room for the curvature of the kinematics; it is 1 or more from ``K_p dt >= 2``,
    where the loop cannot contract.

    Args:
        final: The errors at the last sample, (N,).
        late_max: The largest errors over the window's samples, (N,).
        gain_dt: K_p·dt of each run, (N,).
        window: Samples in the window, W.
    """
    rate = 0.5 * (1.0 + np.abs(1.0 - gain_dt))
    result: npt.NDArray[np.bool_] = (rate < 1.0) & (final <= late_max * rate ** (window - 1))
    return result


def _check(
    metrics: BatchMetrics,
    controllers: Sequence[ClikController],
    starts: FloatArray,
    steps: int,
    dt: float,
    counts: dict[str, int],
) -> None:
    """Add one batch's runs to ``counts``, property by property (module docstring)."""
    _check_limits(metrics, controllers, starts, counts)
    oriented = np.array(
        ["position" not in c.priorities or len(c.priorities) > 1 for c in controllers]
    )
    # NaN marks a run whose θ̇ became non-finite; ``diverged_at`` also marks runs that only
    # fell behind a target moving out of reach (the verdict's "error grew"), which are
    # judged by the other properties like any run.
    finite = ~np.isnan(metrics.final_position_error)
    tracking = (metrics.final_position_error <= TRACKING_POSITION) & (
        ~oriented | (metrics.final_angle_error <= TRACKING_ANGLE)
    )
    window_start = steps - math.ceil(REPORT_WINDOW * steps)
    damped = metrics.last_damped_step >= window_start
    reported = (metrics.last_scaled_step >= window_start) | damped
    gains = np.array([c.gains for c in controllers])
    window = tenth(steps)
    # Each task within its tolerance or contracting; not all within: converging.
    position_settles = (metrics.final_position_error <= TRACKING_POSITION) | contracts(
        math.sqrt(3.0) * metrics.final_position_error,
        metrics.late_distance_max,
        gains[:, 0] * dt,
        window,
    )
    angle_settles = (
        ~oriented
        | (metrics.final_angle_error <= TRACKING_ANGLE)
        | contracts(metrics.final_angle_error, metrics.late_angle_max, gains[:, 3] * dt, window)
    )
    converging = position_settles & angle_settles & ~tracking & ~reported
    counts["silent"] += int(np.count_nonzero(finite & ~tracking & ~converging & ~reported))
    counts["tracking"] += int(np.count_nonzero(finite & tracking))
    counts["converging"] += int(np.count_nonzero(finite & converging))
    counts["reported"] += int(np.count_nonzero(finite & ~tracking & reported))
    counts["damped"] += int(np.count_nonzero(finite & ~tracking & damped))
    counts["scaled"] += int(np.count_nonzero(metrics.scaled_steps > 0))
    counts["dropped"] += int(np.count_nonzero(metrics.dropped_steps > 0))
    lower = np.array([c.chain.lower for c in controllers])
    upper = np.array([c.chain.upper for c in controllers])
    inside = np.all((starts >= lower) & (starts <= upper), axis=1)
    limited = np.array([c.acceleration_limit is not None for c in controllers])
    accelerated = metrics.worst_acceleration_excess > TOLERANCE
    counts["outside"] += int(np.count_nonzero(~inside))
    counts["yielded"] += int(np.count_nonzero(~inside & limited & accelerated))


def _check_limits(
    metrics: BatchMetrics,
    controllers: Sequence[ClikController],
    starts: FloatArray,
    counts: dict[str, int],
) -> None:
    """Add one batch's limit properties and non-finite runs to ``counts`` (module docstring).

    The batch's excesses are of the measured joints and of the references both
    (:class:`~pyclik.sim.batch.BatchMetrics`), so a lagging plant's commands are checked.
    """
    lower = np.array([c.chain.lower for c in controllers])
    upper = np.array([c.chain.upper for c in controllers])
    inside = np.all((starts >= lower) & (starts <= upper), axis=1)
    limited = np.array([c.acceleration_limit is not None for c in controllers])
    finite = ~np.isnan(metrics.final_position_error)
    past = inside & (metrics.worst_limit_excess > TOLERANCE)
    further_out = metrics.worst_excess_growth > TOLERANCE
    accelerated_inside = metrics.worst_inside_acceleration_excess > TOLERANCE
    counts["position"] += int(np.count_nonzero(finite & (past | further_out)))
    counts["velocity"] += int(np.count_nonzero(finite & (metrics.worst_speed_excess > TOLERANCE)))
    counts["acceleration"] += int(np.count_nonzero(finite & limited & accelerated_inside))
    counts["finite"] += int(np.count_nonzero(~finite))


def _lagging_plants(rng: np.random.Generator, count: int) -> list[Plant]:
    """Servos of :data:`SERVO_BANDWIDTHS`, half behind a delay of 1 to MAX_DELAY_STEPS."""
    plants: list[Plant] = []
    for bandwidth in log_uniform(rng, SERVO_BANDWIDTHS, count):
        servo = FirstOrderServoPlant(float(bandwidth))
        delayed = rng.random() < 0.5
        delay = int(rng.integers(1, MAX_DELAY_STEPS + 1))
        plants.append(DelayedPlant(servo, delay) if delayed else servo)
    return plants


def sns_throughput(runs: int) -> float:
    """Arm-steps/s of ``simulate_batch`` with SNS on claim 3's hard task, ``runs`` at once.

    Set 2 (the paper's ellipse, K_p2, 100 Hz, 1,001 steps) with position before
    orientation inside θ1 ∈ [0, 0.05] rad and ǀθ̇ǀ ≤ 1 rad/s: the box binds, as in
    ``pyclik reproduce``. One warm-up run first, on the same path, so compilation is not timed.
    """
    settings = ExperimentSettings()
    spec = hard_runs(settings)[0]
    trajectory = ellipse_trajectory(settings.duration)
    controllers = [spec.controller()] * runs
    # Warm up the path the timed batch takes: the threads, or the kernel from
    # KERNEL_MIN_RUNS runs on.
    warm_up_from = 1 if runs >= KERNEL_MIN_RUNS else KERNEL_MIN_RUNS
    simulate_batch(
        controllers[:1], trajectory, rate_hz=settings.rate_hz, kernel_min_runs=warm_up_from
    )
    tic = time.perf_counter()
    batch = simulate_batch(controllers, trajectory, rate_hz=settings.rate_hz)
    return runs * batch.time.size / (time.perf_counter() - tic)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pyclik.stress``: run the suite, print the table; 1 on any violation."""
    parser = argparse.ArgumentParser(prog="python -m pyclik.stress", description=__doc__)
    parser.add_argument("--runs", type=int, default=10_000, help="number of runs (10000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")
    parser.add_argument("--steps", type=int, default=STEPS, help=f"steps per run ({STEPS})")
    parser.add_argument(
        "--throughput",
        action="store_true",
        help="also time SNS batch throughput on claim 3's hard task, --runs at once",
    )
    parser.add_argument(
        "--groups",
        type=int,
        help=f"groups of runs, each at one period and one chunk of work (default: "
        f"{GROUPS}, or more of at most {GROUP_RUNS:,} runs)",
    )
    parser.add_argument(
        "--cluster",
        metavar="ADDRESS",
        help="run the groups on Ray: 'local' starts it on this machine, HOST:PORT joins a "
        f"running cluster's head ({EXTRA})",
    )
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    if args.groups is not None and args.groups < 1:
        parser.error(f"--groups: expected at least 1, got {args.groups}")
    section = open_section(args, "stress", "python -m pyclik.stress", argv)
    try:
        # Timed before the suite: after the suite's batches on threads, the prange kernel
        # of a large batch runs a few percent slower in the same process (docs/design).
        throughput = sns_throughput(args.runs) if args.throughput else None
        with executor_for(args.cluster) as executor:
            report = stress_suite(
                args.runs,
                args.seed,
                steps=args.steps,
                groups=args.groups,
                executor=executor,
                progress=ProgressBar("stress", "groups"),
            )
    except PyclikError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    summary = report.table()
    if throughput is not None:
        summary += (
            f"\n\nSNS batch, claim 3's hard task, N = {args.runs:,} × 1,001 steps: "
            f"{throughput:,.0f} arm-steps/s"
        )
    section.publish(summary, f"Exit {1 if report.violations else 0}.")
    return 1 if report.violations else 0


if __name__ == "__main__":
    raise SystemExit(main())
