"""Tests of pyclik.sim.batch: a batch equals its runs alone and the reference simulation."""

from __future__ import annotations

import threading
from dataclasses import fields
from typing import Any

import numpy as np
import pytest

from helpers import damped_outside_start
from pyclik.control.compiled import CompiledController
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability
from pyclik.errors import InvalidInputError, NumericalError, UnreachableError
from pyclik.paper import GAINS_KP1, GAINS_KP2, ellipse_trajectory
from pyclik.paper.humanoid import HumanoidDimensions, humanoid_arm
from pyclik.paper.runs import right_arm
from pyclik.sim import batch as batch_module
from pyclik.sim.batch import BatchMetrics, simulate_batch
from pyclik.sim.plants import FirstOrderServoPlant, IdealPlant, Plant
from pyclik.sim.simulation import SERIES, simulate
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory
from pyclik.trajectory.timing import LinearTimeScaling

LIMITED = right_arm(HumanoidDimensions(), theta1_limited=True)
FREE = humanoid_arm("right")
ELLIPSE = ellipse_trajectory(duration=2.0)
QUINTIC = ellipse_trajectory(duration=2.0, timing="quintic")


def varied_batch(runs: int) -> tuple[list[ClikController], list[PoseTrajectory], list[Plant]]:
    rng = np.random.default_rng(21)
    controllers = []
    trajectories = []
    plants: list[Plant] = []
    for i in range(runs):
        chain = LIMITED if i % 2 else FREE
        objectives = (
            [JointLimitAvoidance.from_chain(LIMITED, float(rng.uniform(0.0, 2.0)))]
            if i % 3 == 0
            else [Manipulability(float(rng.uniform(0.0, 10.0)))]
        )
        controllers.append(
            ClikController(
                chain,
                solver="pinv" if i % 4 == 1 else "dls",
                gains=GAINS_KP2 * rng.uniform(0.2, 5.0),
                damping_sq=float(rng.uniform(1e-4, 1e-2)),
                objectives=objectives,
            )
        )
        trajectories.append(QUINTIC if i % 5 == 0 else ELLIPSE)
        plants.append(
            FirstOrderServoPlant(float(rng.uniform(20.0, 60.0))) if i % 2 else IdealPlant()
        )
    return controllers, trajectories, plants


def test_each_run_of_a_batch_equals_the_run_alone() -> None:
    controllers, trajectories, plants = varied_batch(12)
    q0 = np.random.default_rng(1).uniform(-0.05, 0.05, (12, 7))
    q0[:, 0] = np.abs(q0[:, 0])
    batch = simulate_batch(controllers, trajectories, q0, plants=plants, record=True)
    for i in range(12):
        alone = simulate_batch(
            [controllers[i]], trajectories[i], q0[i], plants=plants[i], record=True
        )
        for field in fields(BatchMetrics):
            np.testing.assert_allclose(
                getattr(batch.metrics, field.name)[i],
                getattr(alone.metrics, field.name)[0],
                rtol=1e-12,
                atol=1e-12,
            )
        np.testing.assert_allclose(
            batch.run(i).joint_positions, alone.run(0).joint_positions, rtol=0, atol=1e-12
        )


def mixed_batch() -> tuple[list[ClikController], list[PoseTrajectory], list[Plant]]:
    controllers, trajectories, plants = varied_batch(8)
    sns = ClikController(LIMITED.with_limits(velocity_limits=[1.0] * 7), solver="sns")
    return [*controllers, sns, sns], [*trajectories, ELLIPSE, QUINTIC], [*plants, *plants[:2]]


def test_threads_give_the_batch_of_one_thread_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    controllers, trajectories, plants = mixed_batch()
    ran_on: list[str] = []
    compiled_run = batch_module.run_steps

    def recording_run(*arguments: Any) -> None:
        ran_on.append(threading.current_thread().name)
        compiled_run(*arguments)

    monkeypatch.setattr(batch_module, "run_steps", recording_run)
    monkeypatch.setattr(batch_module, "BATCH_THREADS", 2)
    threaded = simulate_batch(controllers, trajectories, plants=plants, record=True)
    assert len(ran_on) == len(controllers)
    assert all(name.startswith("pyclik-batch") for name in ran_on)
    ran_on.clear()
    monkeypatch.setattr(batch_module, "BATCH_THREADS", 1)
    serial = simulate_batch(controllers, trajectories, plants=plants, record=True)
    assert ran_on == [threading.current_thread().name] * len(controllers)
    for field in fields(BatchMetrics):
        np.testing.assert_array_equal(
            getattr(threaded.metrics, field.name), getattr(serial.metrics, field.name)
        )
    for i in range(len(controllers)):
        for name in ("joint_positions", "joint_velocities", "position_error"):
            np.testing.assert_array_equal(
                getattr(threaded.run(i), name), getattr(serial.run(i), name)
            )


def test_the_prange_kernel_gives_the_batch_of_the_threads_bit_for_bit() -> None:
    controllers, trajectories, plants = mixed_batch()
    assert len(controllers) < batch_module.KERNEL_MIN_RUNS
    q0 = np.random.default_rng(4).uniform(-0.05, 0.05, (len(controllers), 7))
    q0[:, 0] = np.abs(q0[:, 0])
    threaded = simulate_batch(controllers, trajectories, q0, plants=plants, record=True)
    kernel = simulate_batch(
        controllers, trajectories, q0, plants=plants, record=True, kernel_min_runs=1
    )
    assert {c.solver for c in controllers} == {"pinv", "dls", "sns"}
    assert np.count_nonzero(threaded.metrics.scaled_steps) > 0  # the SNS box binds
    for field in fields(BatchMetrics):
        np.testing.assert_array_equal(
            getattr(kernel.metrics, field.name), getattr(threaded.metrics, field.name)
        )
    assert kernel.verdicts == threaded.verdicts
    for i in range(len(controllers)):
        for name in ("joint_positions", "joint_references", "joint_velocities", "manipulability"):
            np.testing.assert_array_equal(
                getattr(kernel.run(i), name), getattr(threaded.run(i), name)
            )


def test_an_error_in_a_batch_thread_reaches_the_caller(monkeypatch: pytest.MonkeyPatch) -> None:
    controllers, trajectories, plants = mixed_batch()

    def failing_run(*arguments: Any) -> None:
        raise MemoryError("no room for the run")

    monkeypatch.setattr(batch_module, "run_steps", failing_run)
    monkeypatch.setattr(batch_module, "BATCH_THREADS", 2)
    with pytest.raises(MemoryError, match="no room"):
        simulate_batch(controllers, trajectories, plants=plants)


def test_batch_matches_the_reference_simulation() -> None:
    controllers, trajectories, plants = varied_batch(6)
    batch = simulate_batch(controllers, trajectories, plants=plants, record=True)
    for i, controller in enumerate(controllers):
        # A fresh plant: a servo plant carries its state from one run to the next.
        given = plants[i]
        plant = (
            FirstOrderServoPlant(given.bandwidth)
            if isinstance(given, FirstOrderServoPlant)
            else IdealPlant()
        )
        reference = simulate(controller, trajectories[i], plant=plant)
        run = batch.run(i)
        for name in SERIES:
            np.testing.assert_allclose(
                getattr(run, name), getattr(reference, name), rtol=1e-9, atol=1e-11, err_msg=name
            )
        expected = reference.metrics()
        assert batch.metrics.task_scale_min[i] == reference.task_scale_min
        for field in fields(BatchMetrics):
            if hasattr(expected, field.name) and field.name not in (
                "diverged_at",
                "task_scale_min",
            ):
                assert getattr(batch.metrics, field.name)[i] == pytest.approx(
                    getattr(expected, field.name), rel=1e-9, abs=1e-12
                ), field.name
        # The batch-only accumulators, from the reference's series.
        assert batch.metrics.final_position_error[i] == pytest.approx(
            reference.position_error[-1], rel=1e-9, abs=1e-12
        )
        assert batch.metrics.final_angle_error[i] == pytest.approx(
            reference.angle_error[-1], rel=1e-9, abs=1e-12
        )
        speed_excess = np.abs(reference.joint_velocities) - reference.velocity_limits
        assert batch.metrics.worst_speed_excess[i] == pytest.approx(
            speed_excess.max(), rel=1e-9, abs=1e-12
        )
        recorded = run.metrics().to_dict()
        for name, value in expected.to_dict().items():
            if name.startswith("euler"):
                # ZYX angles are gimbal-locked on this path (docs/paper.md): rounding-level
                # differences in R move them by ~1e-8 rad, so they are no test of equality.
                continue
            assert recorded[name] == pytest.approx(value, rel=1e-9, abs=1e-12), name


def test_diverged_run_is_marked_and_leaves_the_others_alone() -> None:
    stable = ClikController(FREE, gains=GAINS_KP1)
    # K_p·dt ≫ 2 makes the loop unstable; this K_p overflows to inf at once.
    unstable = ClikController(FREE, solver="pinv", gains=1e308)
    with pytest.raises(NumericalError, match=r"t = 0\.01 s"):
        simulate(unstable, ELLIPSE)
    batch = simulate_batch([stable, unstable], ELLIPSE, record=True)
    assert batch.metrics.diverged_at[0] == -1
    # Its first command is finite but far above the divergence speed; then it overflows.
    assert batch.metrics.diverged_at[1] == 0
    assert np.isnan(batch.metrics.position_error_max[1])
    assert batch.metrics.limit_violation_samples[1] == -1
    assert batch.metrics.position_error_max[0] < 1e-2
    batch.run(0)
    with pytest.raises(NumericalError, match="diverged"):
        batch.run(1)


def test_unrecorded_batch_has_metrics_but_no_series() -> None:
    batch = simulate_batch([ClikController(FREE)], ELLIPSE)
    assert batch.metrics.position_error_max.shape == (1,)
    with pytest.raises(InvalidInputError, match="record=True"):
        batch.run(0)


def test_bad_batches_are_refused_by_name() -> None:
    controller = ClikController(FREE)
    with pytest.raises(InvalidInputError, match="at least one controller"):
        simulate_batch([], ELLIPSE)
    short = ClikController(FREE.with_limits(lower=np.zeros(7), upper=np.ones(7)))
    with pytest.raises(InvalidInputError, match="trajectories: expected one for all runs or 2"):
        simulate_batch([controller, short], [ELLIPSE, ELLIPSE, ELLIPSE])
    with pytest.raises(InvalidInputError, match="different durations"):
        simulate_batch([controller, controller], [ELLIPSE, ellipse_trajectory(3.0)])
    with pytest.raises(InvalidInputError, match="q0"):
        simulate_batch([controller, controller], ELLIPSE, np.zeros((3, 7)))
    with pytest.raises(InvalidInputError, match="q0\\[1\\]"):
        simulate_batch([controller, controller], ELLIPSE, [[0.0] * 7, [np.nan] * 7])
    with pytest.raises(InvalidInputError, match="kernel_min_runs of at least 1, got 0"):
        simulate_batch([controller], ELLIPSE, kernel_min_runs=0)

    class Other:
        def reset(self, q0: np.ndarray) -> np.ndarray:
            return q0

        def step(self, reference: np.ndarray, dt: float) -> np.ndarray:
            return reference

    with pytest.raises(InvalidInputError, match="plants\\[0\\]: expected IdealPlant"):
        simulate_batch([controller], ELLIPSE, plants=Other())


def test_unreachable_trajectory_is_refused_before_running() -> None:
    far = PoseTrajectory(
        LinePath(np.zeros(3), np.array([5.0, 0.0, 0.0])),
        GeodesicRotation(np.eye(3), np.eye(3)),
        LinearTimeScaling(1.0),
    )
    with pytest.raises(UnreachableError, match="beyond its reach"):
        simulate_batch([ClikController(FREE)], far)


def test_sns_accumulators_match_the_compiled_step_by_step() -> None:
    # Starts outside the limits near the straight elbow (a wide ε: SNS damps), with an
    # acceleration limit: the damping, late-window and inside-acceleration accumulators,
    # against the same kernel stepped from Python.
    controller, start, trajectory = damped_outside_start()
    arm = controller.chain
    dt = 0.01
    batch = simulate_batch([controller], trajectory, start[None, :], duration=1.0)
    steps = batch.time.size
    compiled = CompiledController(controller)
    q = start.copy()
    previous = np.zeros(7)
    damped, distance, angle, inside_excess = [], [], [], [-np.inf]
    was_inside = True
    for t in batch.time:
        velocity = compiled.step(q, trajectory.sample(float(t)), dt=dt, previous_velocity=previous)
        last = compiled.last
        damped.append(last.task_damping_sq > 0.0)
        distance.append(float(np.linalg.norm(last.position_error)))
        angle.append(float(np.linalg.norm(last.orientation_error)))
        inside = bool(np.all((q >= arm.lower) & (q <= arm.upper)))
        if inside and was_inside:
            inside_excess.append(float(np.max(np.abs(velocity - previous) / dt - 40.0)))
        was_inside = inside
        previous = velocity
        q = q + dt * velocity
    metrics = batch.metrics
    assert metrics.damped_steps[0] == sum(damped) > 0
    assert metrics.last_damped_step[0] == max(k for k, d in enumerate(damped) if d)
    late = steps - steps // 10
    assert metrics.late_distance_max[0] == pytest.approx(max(distance[late:]), rel=1e-12)
    assert metrics.late_angle_max[0] == pytest.approx(max(angle[late:]), rel=1e-12, abs=1e-15)
    assert metrics.worst_inside_acceleration_excess[0] == pytest.approx(
        max(inside_excess), rel=1e-12, abs=1e-12
    )
    # The way back inside yields to position; from inside, a_max holds.
    assert metrics.worst_acceleration_excess[0] > 0.0 >= max(inside_excess[1:]) - 1e-9
