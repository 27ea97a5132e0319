"""Tests of pyclik.sim.twin: the compiled CLIK loop on the physics twin."""

from __future__ import annotations

import numpy as np
import pytest

from pyclik.control.controller import ClikController
from pyclik.paper import DAMPING_SQ, GAINS_KP2, ellipse_trajectory
from pyclik.paper.humanoid import HumanoidDimensions, humanoid_arm
from pyclik.paper.runs import hard_arm
from pyclik.robot.chain import SerialChain
from pyclik.sim.mujoco_plant import CascadedServo, MujocoPlant
from pyclik.sim.simulation import simulate
from pyclik.sim.twin import MARGIN_HEADROOM, PhysicsRun, simulate_physics

ARM = humanoid_arm("right")
TRAJECTORY = ellipse_trajectory(10.0)


def test_tracked_run_follows_the_ellipse_as_the_ideal_plant_nearly_does() -> None:
    controller = ClikController(ARM, solver="dls", gains=GAINS_KP2, damping_sq=DAMPING_SQ)
    run = simulate_physics(controller, TRAJECTORY, MujocoPlant(ARM), duration=2.0)
    ideal = simulate(controller, TRAJECTORY, duration=2.0)
    physics_error = run.result.metrics().position_distance_max
    ideal_error = ideal.metrics().position_distance_max
    # The servo's lag adds to the ideal plant's error, by less than 2 mm here.
    assert ideal_error < physics_error < ideal_error + 2e-3
    assert run.result.time.shape == ideal.time.shape
    # The recorded positions are the physics state, not the references.
    assert np.max(np.abs(run.result.joint_positions - run.result.joint_references)) > 1e-5
    assert np.all(run.peak_efforts <= run.torque_limits)
    assert np.all(np.abs(run.efforts) <= run.torque_limits)


def test_slower_servo_tracks_worse() -> None:
    controller = ClikController(ARM, solver="dls", gains=GAINS_KP2, damping_sq=DAMPING_SQ)
    errors = [
        simulate_physics(
            controller,
            TRAJECTORY,
            MujocoPlant(ARM, servo=CascadedServo(bandwidth=bandwidth)),
            duration=2.0,
        )
        .result.metrics()
        .position_distance_max
        for bandwidth in (30.0, 5.0)
    ]
    assert errors[0] < errors[1]


def test_hard_solver_keeps_references_inside_and_the_physics_within_its_overshoot() -> None:
    arm = hard_arm(HumanoidDimensions())
    controller = ClikController(arm, solver="sns", gains=GAINS_KP2, damping_sq=DAMPING_SQ)
    run = simulate_physics(controller, TRAJECTORY, MujocoPlant(arm), duration=4.0)
    references = run.result.joint_references
    assert np.all(references[:, 0] >= arm.lower[0])
    assert np.all(references[:, 0] <= arm.upper[0])
    # θ1 reaches its upper limit, so the margin is small; the servo overshoots by < 0.1 mrad.
    assert -1e-4 < run.limit_margin < 1e-3


def test_the_qp_drives_the_twin_with_its_references_inside_the_limits() -> None:
    controller = ClikController(ARM, solver="qp", gains=GAINS_KP2, damping_sq=DAMPING_SQ)
    run = simulate_physics(controller, TRAJECTORY, MujocoPlant(ARM), duration=1.0)
    references = run.result.joint_references
    assert np.all(np.isfinite(run.result.joint_velocities))
    assert np.all(references >= ARM.lower - 1e-9)
    assert np.all(references <= ARM.upper + 1e-9)


def _hard_start(arm: SerialChain, feedforward: str) -> PhysicsRun:
    """The first half second of the hard method on the ellipse, where θ1 leaves its lower
    limit, from the configuration inside the limits nearest to zeros."""
    controller = ClikController(
        arm,
        solver="sns",
        gains=GAINS_KP2,
        damping_sq=DAMPING_SQ,
        priorities=("position", "orientation"),
    )
    plant = MujocoPlant(arm, servo=CascadedServo(feedforward=feedforward))
    q0 = np.clip(np.zeros(arm.dof), arm.lower, arm.upper)
    return simulate_physics(controller, TRAJECTORY, plant, q0, duration=0.5)


def test_inverse_dynamics_feedforward_keeps_theta1_closer_to_its_references() -> None:
    arm = hard_arm(HumanoidDimensions())
    held, fed = (_hard_start(arm, feedforward) for feedforward in ("none", "inertia"))
    # The other joints' accelerations push θ1 below 0 through M's off-diagonal terms; fed
    # forward, M(q) q̈ cancels most of that push, and the ramp's velocity most of the lag.
    assert 0.0 < fed.overshoot[0] < 0.5 * held.overshoot[0]
    fed_error = fed.result.metrics().position_distance_max
    assert fed_error < 0.5 * held.result.metrics().position_distance_max
    assert held.limited_overshoot == pytest.approx(held.overshoot[0])


def test_the_margin_the_twin_measures_keeps_the_physics_state_inside() -> None:
    arm = hard_arm(HumanoidDimensions())
    measured = _hard_start(arm, "none")
    margin = measured.suggested_limit_margin
    assert margin == pytest.approx(MARGIN_HEADROOM * measured.overshoot[0])
    assert margin > 0.0
    # Planned that far inside, from a start that far inside: the state stays in the limits.
    shrunk = arm.with_limits(lower=arm.lower + margin, upper=arm.upper - margin)
    run = _hard_start(shrunk, "none")
    assert arm.lower[0] <= run.lowest[0] < shrunk.lower[0]
