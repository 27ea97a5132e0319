"""``pyclik twin``: Set 2 on the physics twin beside the ideal plant, and a servo sweep.

Section VI runs the CLIK outer loop on hardware whose cascaded joint servos follow its
references. This report puts the paper's Set 2 (K_p2, θ1 ∈ [0, 0.05] rad) on the MuJoCo
twin (:class:`~pyclik.sim.mujoco_plant.MujocoPlant`) and on the ideal plant of Section V:
the soft method (DLS with joint-limit avoidance) and the hard-limit one (SNS, position
before orientation), tracking, θ1 measured from the physics state at every physics step,
and the servos' peak torques; then a sweep of the position loop's bandwidth, beside the
first-order servo plant of the same bandwidth, to show where tracking breaks down.

The hard method runs behind each of the servo's feed-forward settings (holding the
references, velocity, inverse dynamics: :class:`~pyclik.sim.mujoco_plant.CascadedServo`);
the twin measures how far the physics passed the references near θ1's limits and reruns
the hard method with that ``limit_margin`` (:attr:`~pyclik.sim.twin.PhysicsRun.
suggested_limit_margin`), from a start as far inside, to show the state then stays inside.

The paper prints no masses: the twin's are
:func:`~pyclik.sim.mujoco_plant.default_link_inertias`. The report reruns the physics runs
with every mass and inertia halved and doubled, to show which numbers move with them.

``pyclik twin --config FILE`` runs a tree's file of tasks the same way
(:func:`tree_twin_rows`): on the ideal plant, on its twin, and on its twin inside the margin
the twin measured.
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pyclik._validation import as_non_negative
from pyclik.config import build_tree_simulation
from pyclik.control.controller import ClikController
from pyclik.errors import InvalidInputError
from pyclik.files import Section
from pyclik.paper import parameters
from pyclik.paper.parameters import ellipse_trajectory
from pyclik.paper.runs import (
    HARD_POSITION_FIRST,
    ExperimentSettings,
    RunSpec,
    hard_runs,
    paper_betas,
    paper_runs,
)
from pyclik.robot.chain import SerialChain
from pyclik.sim.batch import simulate_batch
from pyclik.sim.mujoco_plant import CascadedServo, LinkInertia, MujocoPlant, default_link_inertias
from pyclik.sim.plants import FirstOrderServoPlant
from pyclik.sim.simulation import SimulationResult, simulate
from pyclik.sim.stack_run import StackRun, simulate_stack
from pyclik.sim.twin import (
    MARGIN_HEADROOM,
    PhysicsRun,
    StanceReport,
    TreePhysics,
    judged_on_twin,
    simulate_physics,
    simulate_stack_physics,
)
from pyclik.sim.verdict import RunVerdict
from pyclik.trajectory.pose import PoseTrajectory
from pyclik.typing import FloatArray

Progress = Callable[[str], None]

SOFT = "set2_kp2_with"
"""Key of the soft run: DLS, K_p2, joint-limit avoidance on θ1 (Fig. 6)."""

FEEDFORWARD_ROWS = ("velocity", "inertia")
"""The servo feed-forwards the hard method also runs behind, beside the default's."""

BANDWIDTHS = (1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 30.0, 50.0, 100.0)
"""Position-loop bandwidths of the sweep [rad/s]."""

GOAL = 2e-3
"""Tracking goal of the sweep: largest distance ``‖p_d − p‖`` [m]."""

MASS_SCALES = (0.5, 2.0)
"""Factors on every mass and inertia of the sensitivity runs."""


@dataclass(frozen=True, eq=False)
class TwinRow:
    """One method on the ideal plant and on the twin.

    Attributes:
        key: Identifier in ``twin.json``.
        label: Name in the report.
        ideal: The run on the ideal plant.
        physics: The run on the twin.
    """

    key: str
    label: str
    ideal: SimulationResult
    physics: PhysicsRun


@dataclass(frozen=True)
class SweepPoint:
    """The tracking of the soft and hard methods at one servo bandwidth.

    Attributes:
        bandwidth: Position-loop bandwidth [rad/s].
        physics: Largest distance on the twin, by method key [m].
        first_order: Largest distance on the first-order servo plant, by method key [m].
        theta1_excess: How far θ1 went past its limits on the twin, by method key [rad].
    """

    bandwidth: float
    physics: dict[str, float]
    first_order: dict[str, float]
    theta1_excess: dict[str, float]


URDF_SERVO = CascadedServo(velocity_bandwidth=100.0, torque_limit=math.inf)
"""The servos of a URDF robot's twin: torque limits the URDF's efforts, ω_v = 100 rad/s.

The Panda's coupling makes its velocity loops 13× faster than ω_v (MujocoPlant refuses
200 rad/s at 1 kHz); 100 rad/s keeps them stable with room.
"""


URDF_FIRST_JOINT_LIMITS = parameters.THETA1_LIMITS
"""The range ``pyclik twin --urdf`` gives a URDF robot's first joint [rad]: Set 2's θ1."""


@dataclass(frozen=True, eq=False)
class UrdfTwin:
    """A URDF robot with its real inertias, the hard method on the twin and the ideal plant.

    Attributes:
        source: The URDF file.
        ideal: The run on the ideal plant.
        physics: The run on the twin (:func:`urdf_twin`).
        velocity_bandwidth: ω_v of its servos [rad/s].
    """

    source: str
    ideal: SimulationResult
    physics: PhysicsRun
    velocity_bandwidth: float


def urdf_twin(
    controller: ClikController,
    trajectory: PoseTrajectory,
    q0: FloatArray,
    urdf: Path,
    *,
    rate_hz: float,
    servo: CascadedServo = URDF_SERVO,
) -> UrdfTwin:
    """Run ``controller`` on the ideal plant and on the twin of ``urdf`` with its inertias.

    Args:
        controller: A controller of a chain from ``urdf``.
        trajectory: Its task.
        q0: Start [rad], (n,).
        urdf: The URDF file (:class:`MujocoPlant`'s ``urdf``).
        rate_hz: Control rate [Hz].
        servo: The twin's servos, default :data:`URDF_SERVO`.
    """
    ideal = simulate(controller, trajectory, q0, rate_hz=rate_hz, label="ideal")
    plant = MujocoPlant(controller.chain, urdf=urdf, servo=servo)
    physics = simulate_physics(controller, trajectory, plant, q0, rate_hz=rate_hz, label="twin")
    return UrdfTwin(str(urdf), ideal, physics, servo.velocity_bandwidth)


@dataclass(frozen=True, eq=False)
class TwinReport:
    """Everything ``pyclik twin`` computes.

    Attributes:
        rows: The methods, ideal beside twin.
        sweep: The bandwidth sweep.
        sensitivity: Distance [m], θ1 range [rad] and peak torque [N·m] of each physics
            run with every mass scaled, by scale then method key.
        real_time_factor: Simulated time over CPU time of the hard run on the twin, 1 kHz
            physics and the 100 Hz compiled step, measured once everything is compiled.
        wall_time: Time to compute everything [s].
        urdf: A URDF robot with its real inertias, if one was given.
    """

    rows: list[TwinRow]
    sweep: list[SweepPoint]
    sensitivity: dict[float, dict[str, dict[str, float]]]
    real_time_factor: float
    wall_time: float
    urdf: UrdfTwin | None = None


def _specs(settings: ExperimentSettings) -> list[RunSpec]:
    """The soft and the hard run of Set 2 with K_p2."""
    by_key = {s.key: s for s in paper_runs(settings, paper_betas(settings))}
    hard = next(s for s in hard_runs(settings) if s.key == HARD_POSITION_FIRST)
    return [
        replace(by_key[SOFT], label="soft: DLS + joint-limit avoidance"),
        replace(hard, label="hard: SNS, position before orientation"),
    ]


def _margin_spec(hard: RunSpec, margin: float, measured: bool) -> RunSpec:
    """The hard run planning ``margin`` [rad] inside the arm's limits."""
    arm = hard.chain
    origin = "measured by the twin" if measured else "given"
    return replace(
        hard,
        key=f"{HARD_POSITION_FIRST}_margin",
        label=f"hard: SNS, limit_margin {margin * 1e3:.4f} mrad ({origin})",
        chain=arm.with_limits(lower=arm.lower + margin, upper=arm.upper - margin),
    )


def _scaled(links: Sequence[LinkInertia], factor: float) -> list[LinkInertia]:
    return [LinkInertia(link.mass * factor, link.center, link.inertia * factor) for link in links]


def _physics(
    spec: RunSpec,
    trajectory: PoseTrajectory,
    arm: SerialChain,
    servo: CascadedServo,
    links: Sequence[LinkInertia] | None = None,
) -> PhysicsRun:
    """``spec`` on the twin of ``arm``, judged by the arm's limits (the spec's may be shrunk).

    From the configuration inside the spec's limits nearest to zeros.
    """
    chain = spec.chain
    run = simulate_physics(
        spec.controller(),
        trajectory,
        MujocoPlant(arm, inertias=links, servo=servo),
        np.clip(np.zeros(chain.dof), chain.lower, chain.upper),
        label=spec.label,
    )
    # Judge the run against the arm's limits, not the margin the controller planned with.
    result = replace(run.result, lower=arm.lower, upper=arm.upper)
    return replace(run, result=result)


def twin_report(
    settings: ExperimentSettings | None = None,
    progress: Progress | None = None,
    *,
    bandwidths: Sequence[float] = BANDWIDTHS,
    servo: CascadedServo | None = None,
    limit_margin: float | None = None,
) -> TwinReport:
    """Run the methods on both plants, the bandwidth sweep and the mass sensitivity.

    Args:
        settings: Duration, rate and link lengths (default :class:`ExperimentSettings`).
        progress: Called with a line per stage.
        bandwidths: Position-loop bandwidths of the sweep [rad/s].
        servo: The twin's servos, default :class:`CascadedServo`.
        limit_margin: The margin [rad] of the last row's hard run, planned that far inside
            the limits; ``None``: the twin's calibration
            (:attr:`~pyclik.sim.twin.PhysicsRun.suggested_limit_margin` of the hard run).

    Raises:
        InvalidInputError: A negative ``limit_margin``, or one that leaves θ1 no range.
    """
    settings = settings or ExperimentSettings()
    servo = servo or CascadedServo()
    say = progress or (lambda line: None)
    started = time.perf_counter()
    trajectory = ellipse_trajectory(settings.duration, settings.timing)
    specs = _specs(settings)
    arm = specs[1].chain  # the hard arm: θ1 ∈ [0, 0.05] rad, every |θ̇| ≤ 1 rad/s
    if limit_margin is not None:
        margin = as_non_negative("limit_margin [rad]", limit_margin)
        if np.any(arm.lower + margin > arm.upper - margin):
            raise InvalidInputError(
                f"limit_margin: expected a margin that leaves θ1 a range inside "
                f"[{arm.lower[0]:g}, {arm.upper[0]:g}] rad, got {margin:g} rad"
            )
    # The ideal plant and the first-order lags through the compiled batch (its SNS box is
    # at the measured joints, which are the references on the ideal plant).
    ideal_batch = simulate_batch(
        [spec.controller() for spec in specs], trajectory, rate_hz=settings.rate_hz, record=True
    )
    lag_specs = [spec for _ in bandwidths for spec in specs[:2]]
    lags = simulate_batch(
        [spec.controller() for spec in lag_specs],
        trajectory,
        plants=[FirstOrderServoPlant(b) for b in bandwidths for _ in specs[:2]],
        rate_hz=settings.rate_hz,
    )
    lag_distance = np.sqrt(3.0) * lags.metrics.position_error_max
    rows = []
    for index, spec in enumerate(specs):
        say(f"twin: {spec.label}")
        ideal = replace(ideal_batch.run(index), lower=arm.lower, upper=arm.upper)
        rows.append(TwinRow(spec.key, spec.label, ideal, _physics(spec, trajectory, arm, servo)))
    hard = specs[1]
    for feedforward in FEEDFORWARD_ROWS:
        say(f"twin: {hard.label}, feed-forward {feedforward}")
        fed = _physics(hard, trajectory, arm, replace(servo, feedforward=feedforward))
        label = f"{hard.label}; servo feed-forward: {feedforward}"
        rows.append(TwinRow(f"{hard.key}_{feedforward}", label, rows[1].ideal, fed))
    # The twin calibrates the margin: what the default servos passed the references by
    # near θ1's limits, with headroom; the rerun inside it shows the state stays inside.
    measured = limit_margin is None
    margin = rows[1].physics.suggested_limit_margin if limit_margin is None else limit_margin
    planned = _margin_spec(hard, margin, measured)
    say(f"twin: {planned.label}")
    start = np.clip(np.zeros(arm.dof), planned.chain.lower, planned.chain.upper)
    margin_ideal = simulate_batch(
        [planned.controller()], trajectory, start, rate_hz=settings.rate_hz, record=True
    ).run(0)
    rows.append(
        TwinRow(
            planned.key,
            planned.label,
            replace(margin_ideal, lower=arm.lower, upper=arm.upper),
            _physics(planned, trajectory, arm, servo),
        )
    )
    sweep = []
    for index, bandwidth in enumerate(bandwidths):
        say(f"twin: servo bandwidth {bandwidth:g} rad/s")
        tuned = replace(servo, bandwidth=bandwidth)
        twin: dict[str, float] = {}
        first_order: dict[str, float] = {}
        excess: dict[str, float] = {}
        for offset, spec in enumerate(specs[:2]):
            run = _physics(spec, trajectory, arm, tuned)
            twin[spec.key] = run.result.metrics().position_distance_max
            excess[spec.key] = max(0.0, -run.limit_margin)
            first_order[spec.key] = float(lag_distance[2 * index + offset])
        sweep.append(SweepPoint(bandwidth, twin, first_order, excess))
    sensitivity: dict[float, dict[str, dict[str, float]]] = {}
    links = default_link_inertias(arm)
    for factor in MASS_SCALES:
        say(f"twin: masses × {factor:g}")
        sensitivity[factor] = {}
        for spec in specs:
            run = _physics(spec, trajectory, arm, servo, _scaled(links, factor))
            sensitivity[factor][spec.key] = {
                "distance_max_m": run.result.metrics().position_distance_max,
                "theta1_lowest_rad": float(run.lowest[0]),
                "theta1_highest_rad": float(run.highest[0]),
                "peak_effort_nm": float(np.max(run.peak_efforts)),
            }
    # Timed last, everything compiled: the loop itself, not numba's first call. By this
    # process's CPU time, which other work on a shared machine does not inflate.
    timed = time.process_time()
    _physics(specs[1], trajectory, arm, servo)
    real_time_factor = settings.duration / (time.process_time() - timed)
    return TwinReport(rows, sweep, sensitivity, real_time_factor, time.perf_counter() - started)


def breakdown_bandwidth(report: TwinReport, key: str) -> float | None:
    """Smallest bandwidth of the sweep from which up every bandwidth tracks within GOAL."""
    good = None
    for point in sorted(report.sweep, key=lambda p: p.bandwidth, reverse=True):
        if point.physics[key] > GOAL:
            break
        good = point.bandwidth
    return good


def _row_record(row: TwinRow) -> dict[str, Any]:
    ideal, physics = row.ideal.metrics(), row.physics.result.metrics()
    return {
        "label": row.label,
        "ideal_distance_max_m": ideal.position_distance_max,
        "physics_distance_max_m": physics.position_distance_max,
        "ideal_theta1_range_rad": [
            float(np.min(row.ideal.joint_positions[:, 0])),
            float(np.max(row.ideal.joint_positions[:, 0])),
        ],
        "physics_theta1_range_rad": [float(row.physics.lowest[0]), float(row.physics.highest[0])],
        "physics_limit_margin_rad": row.physics.limit_margin,
        "physics_theta1_past_references_rad": float(row.physics.overshoot[0]),
        "physics_overshoot_near_limits_rad": row.physics.limited_overshoot,
        "suggested_limit_margin_rad": row.physics.suggested_limit_margin,
        "peak_efforts_nm": row.physics.peak_efforts.tolist(),
        "torque_limits_nm": row.physics.torque_limits.tolist(),
    }


def write_twin(report: TwinReport, out: Path) -> None:
    """Write ``twin.json``, ``twin.md`` and ``twin.png`` into ``out`` (which exists)."""
    record = {
        "rows": {row.key: _row_record(row) for row in report.rows},
        "sweep": [
            {
                "bandwidth_rad_s": p.bandwidth,
                "physics_distance_max_m": p.physics,
                "first_order_distance_max_m": p.first_order,
                "physics_theta1_excess_rad": p.theta1_excess,
            }
            for p in report.sweep
        ],
        "mass_sensitivity": {f"{k:g}": v for k, v in report.sensitivity.items()},
        "real_time_factor": report.real_time_factor,
        **({} if report.urdf is None else {"urdf_robot": _urdf_record(report.urdf)}),
        "machine": _machine(),
        "wall_time_s": report.wall_time,
    }
    (out / "twin.json").write_text(json.dumps(record, indent=2) + "\n")
    (out / "twin.md").write_text(_markdown(report, record))
    _figure(report, out / "twin.png")


def _urdf_record(robot: UrdfTwin) -> dict[str, Any]:
    physics = robot.physics
    return {
        "urdf": robot.source,
        "joints": list(physics.result.joint_names),
        "ideal_distance_max_m": robot.ideal.metrics().position_distance_max,
        "physics_distance_max_m": physics.result.metrics().position_distance_max,
        "physics_limit_margin_rad": physics.limit_margin,
        "physics_past_references_rad": physics.overshoot.tolist(),
        "suggested_limit_margin_rad": physics.suggested_limit_margin,
        "peak_efforts_nm": physics.peak_efforts.tolist(),
        "torque_limits_nm": physics.torque_limits.tolist(),
        "velocity_bandwidth_rad_s": robot.velocity_bandwidth,
    }


def _urdf_lines(record: dict[str, Any]) -> list[str]:
    """The report's section on a URDF robot with its real inertias."""
    peaks = ", ".join(
        f"{peak:.2f}/{limit:g}"
        for peak, limit in zip(record["peak_efforts_nm"], record["torque_limits_nm"], strict=True)
    )
    past = max(record["physics_past_references_rad"])
    margin = record["physics_limit_margin_rad"]
    return [
        "",
        f"## A URDF robot with its real inertias: {Path(record['urdf']).name}",
        "",
        f"{record['urdf']}, compiled by MuJoCo with its <inertial> tags, joint damping and "
        "effort limits (the drives' torque limits); its meshes dropped and the joints "
        "outside the chain welded. Assumed, as a URDF carries none: the rotor inertia "
        "(0.1 kg·m² per joint, MuJoCo Menagerie's Panda) and the servo gains (position loop "
        f"30 rad/s, velocity loop {record['velocity_bandwidth_rad_s']:g} rad/s). The hard "
        "method (SNS, position before orientation, K_p2, |θ̇| ≤ 1 rad/s) on the ellipse "
        "started at the tool's pose mid-limits (the simulation file's URDF default), with "
        f"Set 2's range [{URDF_FIRST_JOINT_LIMITS[0]:g}, {URDF_FIRST_JOINT_LIMITS[1]:g}] rad "
        f"on its first joint ({record['joints'][0]}), which the ellipse leaves:",
        "",
        "| | ideal | twin |",
        "| --- | --- | --- |",
        f"| max ‖p_d − p‖ | {record['ideal_distance_max_m'] * 1e3:.3f} mm | "
        f"{record['physics_distance_max_m'] * 1e3:.3f} mm |",
        f"| nearest approach to a limit (every physics step) | | "
        f"{abs(margin) * 1e3:.4f} mrad {'inside' if margin >= 0 else 'past it'} |",
        f"| largest passing of a joint's references | | {past * 1e3:.4f} mrad |",
        f"| limit_margin the twin suggests (near a limit × {MARGIN_HEADROOM:g}) | | "
        f"{record['suggested_limit_margin_rad'] * 1e3:.4f} mrad |",
        f"| peak / effort limit per joint [N·m] | | {peaks} |",
        "",
        "The peak torques and the passing of the references depend on the real inertias "
        "and on the assumed rotor inertia and gains; the ideal plant's numbers on neither.",
    ]


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def _markdown(report: TwinReport, record: dict[str, Any]) -> str:
    rows = record["rows"]
    lines = [
        "# Set 2 on the physics twin",
        "",
        "The paper's ellipse, Set 2 with K_p2 and θ1 ∈ [0, 0.05] rad, on the MuJoCo twin: each "
        "joint behind a cascaded servo (position loop of 30 rad/s around a PI velocity loop "
        "of 200 rad/s, 40 N·m torque limit, bias-force feed-forward; each reference held "
        "for its period unless a row says the servos feed it forward), physics at 1 kHz, "
        "the 100 Hz outer loop of Section VI (the compiled step; SNS's box at the "
        "reference). θ1 and the torques are measured at every physics step; 'past the "
        "references' is how far θ1's state went beyond the range of its references.",
        "",
        "| method | ideal: max ‖p_d − p‖ | twin: max ‖p_d − p‖ | ideal θ1 range | "
        "twin θ1 range (every physics step) | θ1 past its references | twin peak |τ| |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows.values():
        low, high = row["physics_theta1_range_rad"]
        ideal_low, ideal_high = row["ideal_theta1_range_rad"]
        lines.append(
            f"| {row['label']} | {row['ideal_distance_max_m'] * 1e3:.3f} mm | "
            f"{row['physics_distance_max_m'] * 1e3:.3f} mm | "
            f"[{ideal_low * 1e3:.3f}, {ideal_high * 1e3:.3f}] mrad | "
            f"[{low * 1e3:.4f}, {high * 1e3:.4f}] mrad | "
            f"{row['physics_theta1_past_references_rad'] * 1e3:.4f} mrad | "
            f"{max(row['peak_efforts_nm']):.2f} N·m |"
        )
    soft, hard = (report.rows[0].key, report.rows[1].key)
    held, margin_row = rows[hard], report.rows[-1].physics
    inertia = rows[f"{hard}_inertia"]
    lines += [
        "",
        "The soft method leaves θ1's range on both plants: gradient projection does not "
        "bound it. The hard method keeps its references inside by construction; the arm "
        "behind the servos does not quite follow: as the other joints accelerate, the "
        "coupling through the joint-space inertia pushes θ1 past its references by "
        f"{held['physics_theta1_past_references_rad'] * 1e3:.4f} mrad. Fed forward from the "
        "references (each ramped to over its period, its velocity and M(q) q̈ added), the "
        f"servos pass them by {inertia['physics_theta1_past_references_rad'] * 1e3:.4f} mrad "
        f"and track to {inertia['physics_distance_max_m'] * 1e3:.3f} mm "
        f"(held: {held['physics_distance_max_m'] * 1e3:.3f} mm), at a peak torque of "
        f"{max(inertia['peak_efforts_nm']):.2f} N·m; velocity alone tracks better but "
        "passes the references by more (the ramp stops at a limit faster than the velocity "
        "loop). The twin calibrates the margin the rest needs: the held servos' overshoot "
        f"near a limit times {MARGIN_HEADROOM:g}, "
        f"{held['suggested_limit_margin_rad'] * 1e3:.4f} mrad, as the model's limit_margin; "
        "planned that far inside, from a start as far inside (the last row), the physics "
        f"state keeps a margin of {margin_row.limit_margin * 1e3:.4f} mrad inside θ1's "
        "limits" + (" (inside)." if margin_row.limit_margin >= 0.0 else " (OUTSIDE)."),
        "",
        f"## Servo bandwidth sweep (goal: max ‖p_d − p‖ ≤ {GOAL * 1e3:g} mm)",
        "",
        "The twin's position-loop bandwidth, beside pyclik's first-order servo plant of the "
        "same bandwidth (q̇ = ω_b (q_ref − q), run by the compiled batch, whose SNS box is at "
        "the measured joints):",
        "",
        "| bandwidth [rad/s] | soft, twin | soft, first-order lag | hard, twin | "
        "hard, first-order lag | hard: θ1 past its limits (twin) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for p in report.sweep:
        lines.append(
            f"| {p.bandwidth:g} | {p.physics[soft] * 1e3:.3f} mm | "
            f"{p.first_order[soft] * 1e3:.3f} mm | {p.physics[hard] * 1e3:.3f} mm | "
            f"{p.first_order[hard] * 1e3:.3f} mm | {p.theta1_excess[hard] * 1e3:.3f} mrad |"
        )
    lowest = min(p.bandwidth for p in report.sweep)
    for key, name in ((soft, "soft"), (hard, "hard")):
        edge = breakdown_bandwidth(report, key)
        if edge is None:
            verdict = f"does not track within {GOAL * 1e3:g} mm at any bandwidth swept"
        elif edge == lowest:
            verdict = f"tracks within {GOAL * 1e3:g} mm at every bandwidth swept"
        else:
            verdict = (
                f"tracks within {GOAL * 1e3:g} mm from {edge:g} rad/s up; below that, "
                "tracking breaks down"
            )
        lines += ["", f"The {name} method {verdict}."]
    lines += [
        "",
        "## What depends on the assumed inertias",
        "",
        "The paper prints no masses; the twin's are assumed (pyclik.sim.mujoco_plant."
        "default_link_inertias: 0.25 kg per actuator, 4 kg/m of link, 4.3 kg for the arm). "
        "The physics runs again with every mass and inertia scaled:",
        "",
        "| masses | method | max ‖p_d − p‖ | θ1 range | peak |τ| |",
        "| --- | --- | --- | --- | --- |",
    ]
    nominal = {
        row.key: {
            "distance_max_m": row.physics.result.metrics().position_distance_max,
            "theta1_lowest_rad": float(row.physics.lowest[0]),
            "theta1_highest_rad": float(row.physics.highest[0]),
            "peak_effort_nm": float(np.max(row.physics.peak_efforts)),
        }
        for row in report.rows
    }
    for factor, runs in sorted({1.0: nominal, **report.sensitivity}.items()):
        for key, values in runs.items():
            distance = values["distance_max_m"] * 1e3
            lines.append(
                f"| × {factor:g} | {rows[key]['label']} | {distance:.3f} mm | "
                f"[{values['theta1_lowest_rad'] * 1e3:.3f}, "
                f"{values['theta1_highest_rad'] * 1e3:.3f}] mrad | "
                f"{values['peak_effort_nm']:.2f} N·m |"
            )
    lines += [
        "",
        "The peak torques scale with the masses (gravity dominates them); the tracking "
        "errors and θ1's excursions move little, because the servos' velocity gains are set "
        "from the joint-space inertia (K_v = ω_v M_jj) and the bias forces are fed forward. "
        "The ideal plant's numbers depend on no mass.",
        "",
        f"Real-time factor of one arm on the twin (1 kHz physics, the 100 Hz compiled step "
        f"in the loop): {report.real_time_factor:.0f}× on {record['machine']} (simulated time "
        "over the CPU time of the run, so that other work on the machine does not count).",
        "",
        f"Computed in {report.wall_time:.1f} s. Figure: twin.png.",
    ]
    if "urdf_robot" in record:
        lines += _urdf_lines(record["urdf_robot"])
    return "\n".join([*lines, ""])


def _figure(report: TwinReport, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")  # files only, as pyclik.plotting
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 2, figsize=(12, 8), layout="constrained")
    tracking, theta1, torques, sweep = axes.ravel()
    for row, style in zip(report.rows[:2], ("-", "--"), strict=True):
        ideal, physics = row.ideal, row.physics.result
        tracking.plot(
            ideal.time, np.sqrt(3) * ideal.position_error * 1e3, style, label=f"{row.label}, ideal"
        )
        tracking.plot(
            physics.time,
            np.sqrt(3) * physics.position_error * 1e3,
            style,
            label=f"{row.label}, twin",
        )
    for row in report.rows:
        theta1.plot(
            row.physics.result.time, row.physics.result.joint_positions[:, 0] * 1e3, label=row.label
        )
    for bound in parameters.THETA1_LIMITS:
        theta1.axhline(bound * 1e3, color="k", lw=0.8, ls=":")
    hard = report.rows[1].physics
    for j in range(hard.efforts.shape[1]):
        torques.plot(hard.result.time, hard.efforts[:, j], lw=0.8, label=f"joint {j + 1}")
    soft_key, hard_key = report.rows[0].key, report.rows[1].key
    bandwidths = [p.bandwidth for p in report.sweep]
    for key, name in ((soft_key, "soft"), (hard_key, "hard")):
        sweep.loglog(
            bandwidths, [p.physics[key] * 1e3 for p in report.sweep], "o-", label=f"{name}, twin"
        )
        sweep.loglog(
            bandwidths,
            [p.first_order[key] * 1e3 for p in report.sweep],
            "x--",
            label=f"{name}, first-order lag",
        )
    sweep.axhline(GOAL * 1e3, color="k", lw=0.8, ls=":")
    for axis, title, ylabel in (
        (tracking, "(a) tracking, K_p2", "‖p_d − p‖ [mm]"),
        (theta1, "(b) θ1 on the twin, limits dotted", "θ1 [mrad]"),
        (torques, "(c) servo torques, hard method on the twin", "τ [N·m]"),
        (sweep, "(d) servo bandwidth sweep", "max ‖p_d − p‖ [mm]"),
    ):
        axis.set_title(title)
        axis.set_ylabel(ylabel)
        axis.set_xlabel("bandwidth [rad/s]" if axis is sweep else "t [s]")
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=7)
    figure.suptitle("Set 2 on the physics twin (assumed masses: pyclik.sim.mujoco_plant)")
    figure.savefig(path, dpi=110)
    plt.close(figure)


TREE_TWIN_ROWS = ("ideal plant", "twin", "twin inside the margin")
"""The runs of :func:`tree_twin_rows`, in order."""


@dataclass(frozen=True, eq=False)
class TreeTwinRow:
    """One run of a tree's simulation file in :func:`tree_twin_rows`.

    Attributes:
        label: One of :data:`TREE_TWIN_ROWS`.
        limit_margin: How far inside the robot's limits the stack planned [rad].
        calibrated: Whether the margin is the twin row's suggestion (not a given one).
        run: The run.
        physics: What the twin measured, None on the ideal plant.
        stance: Whether a standing robot stood on its twin; None on the ideal plant or
            a fixed base.
    """

    label: str
    limit_margin: float
    calibrated: bool
    run: StackRun
    physics: TreePhysics | None
    stance: StanceReport | None = None

    @property
    def verdict(self) -> RunVerdict:
        """The run's verdict; on the twin the joints and a standing robot's stance judged too."""
        verdict = self.run.verdict
        if self.physics is None:
            return verdict
        return judged_on_twin(verdict, self.physics, self.stance)

    def record(self) -> dict[str, Any]:
        """The row for twin.json."""
        metrics = self.run.metrics()
        record: dict[str, Any] = {
            "label": self.label,
            "limit_margin_rad": self.limit_margin,
            "calibrated": self.calibrated,
            "verdict": self.verdict.to_dict(),
            "tasks": metrics["tasks"],
            "levels": metrics["levels"],
            "limit_violation_samples": metrics["limit_violation_samples"],
            "worst_limit_excess": metrics["worst_limit_excess"],
        }
        if self.physics is not None:
            record["physics"] = self.physics.record()
            record["physics"]["limit_margin_rad"] = self.physics.limit_margin
        if self.stance is not None:
            record["stance"] = self.stance.record()
        return record


def tree_twin_rows(
    data: dict[str, Any], source: str, limit_margin: float | None = None
) -> tuple[TreeTwinRow, ...]:
    """A tree's simulation file on the ideal plant, on its twin, and on its twin in a margin.

    The first two plan inside the robot's own limits; the twin's run measures how far the
    servos pass their references near a limit, and the last plans inside ``limit_margin``
    or, by default, the margin that run suggests
    (:attr:`~pyclik.sim.twin.TreePhysics.suggested_limit_margin`). The file's
    ``simulation.physics`` is kept; its plant and ``robot.limit_margin`` are replaced.

    Args:
        data: The parsed file (:func:`pyclik.config.build_tree_simulation`'s format).
        source: Its name, for messages.
        limit_margin: The last row's margin [rad], default the twin's suggestion.

    Raises:
        ConfigError: A bad file, naming the key, or a delay (``simulation.delay_steps``).
        NumericalError: A non-finite velocity, or the physics went unstable.
    """
    simulation = Section(data.get("simulation"), source, "simulation")
    robot = Section(data.get("robot"), source, "robot").data
    if simulation.raw("delay_steps", 0):
        raise simulation.error(
            "the twin's runs have no delay (its servos are the lag); drop it", "delay_steps"
        )
    given = {key: value for key, value in simulation.data.items() if key != "delay_steps"}
    ideal = {key: value for key, value in given.items() if key not in ("physics", "bandwidth")}

    def run(label: str, plant: dict[str, Any], margin: float, calibrated: bool) -> TreeTwinRow:
        setup = build_tree_simulation(
            {**data, "robot": {**robot, "limit_margin": margin}, "simulation": plant}, source
        )
        twin = setup.plant if isinstance(setup.plant, MujocoPlant) else None
        if twin is None:
            ran = simulate_stack(
                setup.stack,
                setup.q0,
                solver=setup.solver,
                plant=setup.plant,
                rate_hz=setup.rate_hz,
                duration=setup.time,
                label=label,
                judge_by=setup.judged_tree,
            )
            return TreeTwinRow(label, margin, calibrated, ran, None)
        physics = simulate_stack_physics(
            setup.stack,
            twin,
            setup.q0,
            solver=setup.solver,
            rate_hz=setup.rate_hz,
            duration=setup.time,
            label=label,
            judge_by=setup.judged_tree,
        )
        return TreeTwinRow(label, margin, calibrated, physics.run, physics.physics, physics.stance)

    on_twin = {**given, "plant": "mujoco"}
    rows = [
        run(TREE_TWIN_ROWS[0], {**ideal, "plant": "ideal"}, 0.0, False),
        run(TREE_TWIN_ROWS[1], on_twin, 0.0, False),
    ]
    twin_physics = rows[1].physics
    assert twin_physics is not None  # the twin row runs on a MujocoPlant
    margin = twin_physics.suggested_limit_margin if limit_margin is None else limit_margin
    rows.append(run(TREE_TWIN_ROWS[2], on_twin, margin, limit_margin is None))
    return tuple(rows)


def tree_twin_markdown(rows: Sequence[TreeTwinRow], title: str) -> str:
    """twin.md of :func:`tree_twin_rows`: each run's errors, limits, overshoot and torques.

    A standing robot's rows also say whether it stood (:meth:`StanceReport.summary`).
    """
    first = rows[0].run
    channels = first.layout.channels
    judged = first.layout.judged
    limited = [
        j
        for j in range(judged.joint_count)
        if np.isfinite(judged.lower[j]) or np.isfinite(judged.upper[j])
    ]
    lines = [f"# {title} on the physics twin", ""]
    header = ["run", "margin [mrad]", *(f"max {c.label}" for c in channels)]
    header += [f"{judged.joint_names[j]} range" for j in limited]
    header += ["past the references near a limit", "peak |τ| [N·m]", "verdict"]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        summary = row.run.summary
        physics = row.physics
        positions = row.run.series.positions[:, judged.n_q - judged.joint_count :]
        low = positions.min(axis=0) if physics is None else physics.lowest
        high = positions.max(axis=0) if physics is None else physics.highest
        margin = f"{row.limit_margin * 1e3:.4g}" + (" (calibrated)" if row.calibrated else "")
        cells = [row.label, margin, *(f"{value:.3g}" for value in summary.error_max)]
        cells += [f"[{low[j]:.6g}, {high[j]:.6g}]" for j in limited]
        cells += [
            "—" if physics is None else f"{physics.limited_overshoot * 1e3:.4g} mrad",
            "—" if physics is None else f"{np.max(physics.peak_efforts):.3g}",
            str(row.verdict.verdict),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    twin = rows[1].physics
    if twin is not None:
        lines += [
            "",
            f"On the twin the servos passed their references near a limit by "
            f"{twin.limited_overshoot * 1e3:.4g} mrad; planned "
            f"{twin.suggested_limit_margin * 1e3:.4g} mrad inside the limits "
            f"(× {MARGIN_HEADROOM:g}) the joints stay inside them (robot.limit_margin).",
        ]
    for row in rows:
        if row.stance is not None:
            lines += ["", f"{row.label}: the robot {row.stance.summary()}."]
    for row in rows:
        if row.verdict.reasons:
            lines += ["", f"{row.label}: {row.verdict.verdict}"]
            lines += [f"- {reason}" for reason in row.verdict.reasons]
    return "\n".join(lines) + "\n"
