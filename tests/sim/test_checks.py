"""Tests of pyclik.sim.checks: the warnings before a run, with their numbers, from Python."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from pyclik import simulate, simulate_batch
from pyclik.control.controller import ClikController
from pyclik.errors import (
    FarStartWarning,
    GainWarning,
    NoVelocityLimitWarning,
    PreflightError,
    PreflightWarning,
    PyclikError,
    PyclikWarning,
    StartOutsideLimitsWarning,
)
from pyclik.paper import ellipse_trajectory
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.kinematics import forward_kinematics
from pyclik.sim.checks import (
    gain_warnings,
    limit_warnings,
    preflight,
    start_warnings,
    velocity_limit_warnings,
)
from pyclik.sim.mujoco_plant import MujocoPlant
from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant, IdealPlant
from pyclik.sim.stream import simulate_to_csv
from pyclik.sim.twin import simulate_physics
from pyclik.trajectory.pose import start_at

ARM = humanoid_arm("right")
ELLIPSE = ellipse_trajectory(duration=2.0)
SHORT = ellipse_trajectory(duration=0.2)
Q0 = np.zeros(7)
FAR = np.full(7, 0.5)
THETA1_OUTSIDE = ARM.with_limits(lower=[0.1] + [-np.inf] * 6, upper=[0.2] + [np.inf] * 6)
SNS_THETA1 = ClikController(
    ARM.with_limits(lower=[0.0] + [-np.inf] * 6, upper=[0.05] + [np.inf] * 6),
    solver="sns",
    priorities=["position", "orientation"],
)


def messages(found: list[PreflightWarning]) -> list[str]:
    return [str(warning) for warning in found]


def test_the_paper_run_has_no_warning() -> None:
    assert preflight(ClikController(ARM), ELLIPSE, Q0, 100.0) == []
    with warnings.catch_warnings():
        warnings.simplefilter("error", PyclikWarning)
        simulate(ClikController(ARM), SHORT)
        simulate_batch([ClikController(ARM)] * 2, SHORT)


@pytest.mark.parametrize(
    ("gain", "rate", "effect"),
    [(150.0, 100.0, "overshoots and oscillates"), (300.0, 100.0, "diverges")],
)
def test_a_gain_too_high_for_the_rate_is_named_with_kp_dt(
    gain: float, rate: float, effect: str
) -> None:
    (warning,) = gain_warnings(ClikController(ARM, gains=gain), rate)
    assert isinstance(warning, GainWarning)
    assert f"K_p·dt = {gain:g} 1/s × 0.01 s = {gain / rate:.3g}" in str(warning)
    assert effect in str(warning)
    assert "below 100 1/s" in str(warning)
    # The same gain at 1 kHz is fine.
    assert gain_warnings(ClikController(ARM, gains=gain), 1000.0) == []


def test_a_joint_of_q0_outside_its_limit_is_named() -> None:
    found = limit_warnings(ClikController(THETA1_OUTSIDE), Q0)
    assert messages(found) == ["q0: joint1 = 0 rad is outside its limit [0.1, 0.2] rad"]
    assert isinstance(found[0], StartOutsideLimitsWarning)
    assert limit_warnings(ClikController(THETA1_OUTSIDE), np.array([0.15, 0, 0, 0, 0, 0, 0])) == []


def test_a_trajectory_away_from_the_tool_is_named_until_moved_to_it() -> None:
    q0 = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    tool = forward_kinematics(ARM, q0)
    distance = float(np.linalg.norm(ELLIPSE.sample(0.0).position - tool.position))
    (warning,) = start_warnings(ClikController(ARM), ELLIPSE, q0)
    assert isinstance(warning, FarStartWarning)
    assert str(warning).startswith(f"the trajectory starts {distance:.3g} m and ")
    assert "start: current" in str(warning)
    moved = start_at(ELLIPSE, tool.position, tool.rotation)
    assert start_warnings(ClikController(ARM), moved, q0) == []


@pytest.mark.parametrize(
    "plant",
    [FirstOrderServoPlant(30.0), DelayedPlant(FirstOrderServoPlant(30.0), 1)],
    ids=["servo", "delayed servo"],
)
def test_a_hard_solver_without_velocity_limits_behind_servos_is_named(plant: object) -> None:
    (warning,) = velocity_limit_warnings(SNS_THETA1, plant)  # type: ignore[arg-type]
    assert isinstance(warning, NoVelocityLimitWarning)
    assert "sns has no velocity limit on any joint" in str(warning)
    assert "velocity_limits" in str(warning)


def test_no_velocity_warning_with_limits_on_the_ideal_plant_or_for_a_soft_solver() -> None:
    servo = FirstOrderServoPlant(30.0)
    limited = ClikController(SNS_THETA1.chain.with_limits(velocity_limits=np.ones(7)), solver="sns")
    assert velocity_limit_warnings(limited, servo) == []
    assert velocity_limit_warnings(SNS_THETA1, IdealPlant()) == []
    assert velocity_limit_warnings(SNS_THETA1, DelayedPlant(IdealPlant(), 2)) == []
    assert velocity_limit_warnings(SNS_THETA1, None) == []
    assert velocity_limit_warnings(ClikController(ARM), servo) == []
    one_free = limited.chain.with_limits(velocity_limits=[1.0] * 6 + [np.inf])
    (warning,) = velocity_limit_warnings(ClikController(one_free, solver="qp"), servo)
    assert "qp has no velocity limit on joint7 " in str(warning)


# Each check through the API a user calls: the runs, one per check.
RUNS = [
    (ClikController(ARM, gains=500.0), ELLIPSE, Q0, None, GainWarning, "K_p·dt = 500"),
    (ClikController(THETA1_OUTSIDE), ELLIPSE, Q0, None, StartOutsideLimitsWarning, "q0: joint1"),
    (ClikController(ARM), ELLIPSE, FAR, None, FarStartWarning, "the trajectory starts 0."),
    (
        SNS_THETA1,
        ELLIPSE,
        Q0,
        FirstOrderServoPlant(30.0),
        NoVelocityLimitWarning,
        "no velocity limit",
    ),
]
IDS = ["gain", "q0 outside", "far start", "no velocity limit"]


@pytest.mark.parametrize(
    ("controller", "trajectory", "q0", "plant", "category", "text"), RUNS, ids=IDS
)
def test_simulate_warns_of_each_check_and_refuses_it_when_strict(
    controller: ClikController,
    trajectory: object,
    q0: np.ndarray,
    plant: object,
    category: type[PreflightWarning],
    text: str,
) -> None:
    with pytest.warns(category, match=text) as record:
        simulate(controller, trajectory, q0, plant=plant, duration=0.1)  # type: ignore[arg-type]
    # The warning names the caller's line, not pyclik's.
    assert all(Path(w.filename) == Path(__file__) for w in record)
    with pytest.raises(PreflightError, match=f"run: refused by strict=True: .*{text}"):
        simulate(controller, trajectory, q0, plant=plant, strict=True)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("controller", "trajectory", "q0", "plant", "category", "text"), RUNS, ids=IDS
)
def test_simulate_batch_warns_once_for_the_runs_it_concerns(
    controller: ClikController,
    trajectory: object,
    q0: np.ndarray,
    plant: object,
    category: type[PreflightWarning],
    text: str,
) -> None:
    good = ClikController(ARM.with_limits(velocity_limits=np.ones(7)))
    controllers = [controller, good, controller]
    starts = np.array([q0, Q0, q0])
    with pytest.warns(category) as record:
        simulate_batch(
            controllers,
            trajectory,  # type: ignore[arg-type]
            starts,
            plants=plant,  # type: ignore[arg-type]
            duration=0.1,
            labels=["a", "b", "c"],
        )
    found = [w for w in record if issubclass(w.category, category)]
    (warning,) = found
    assert str(warning.message).startswith("2 runs, a, c: ")
    assert text in str(warning.message)
    with pytest.raises(PreflightError, match="simulate_batch: refused by strict=True"):
        simulate_batch(controllers, trajectory, starts, plants=plant, strict=True)  # type: ignore[arg-type]
    with warnings.catch_warnings():
        warnings.simplefilter("error", PyclikWarning)
        simulate_batch(
            controllers,
            trajectory,  # type: ignore[arg-type]
            starts,
            plants=plant,  # type: ignore[arg-type]
            duration=0.1,
            checks=False,
        )


def test_the_streamed_run_and_the_physics_twin_check_as_simulate_does(tmp_path: Path) -> None:
    with pytest.warns(GainWarning, match="K_p·dt = 500"):
        simulate_to_csv(ClikController(ARM, gains=500.0), SHORT, tmp_path / "run.csv")
    # The twin run: SNS, θ1 in [0, 0.05] rad, no velocity limit, servos with masses.
    plant = MujocoPlant(SNS_THETA1.chain)
    with pytest.warns(NoVelocityLimitWarning, match="MujocoPlant"):
        simulate_physics(SNS_THETA1, SHORT, plant, duration=0.05)
    with pytest.raises(PreflightError, match="twin: refused"):
        simulate_physics(SNS_THETA1, SHORT, plant, label="twin", strict=True)


def test_the_warnings_are_pyclik_s_own_and_filter_into_errors() -> None:
    assert issubclass(PreflightWarning, PyclikWarning)
    assert issubclass(PreflightError, PyclikError)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FarStartWarning)
        with pytest.raises(FarStartWarning):
            simulate(ClikController(ARM), ELLIPSE, FAR, duration=0.1)
