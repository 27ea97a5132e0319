"""Hard limits behind a lagging plant: what is commanded keeps the limits, whatever the lag.

The scenario is the one a reliability review found: Set 2's ellipse with θ1 ∈ [0, 0.05] rad,
|θ̇| ≤ 1 rad/s and |θ̈| ≤ 5 rad/s² on a servo of 5 rad/s. With the box taken at the
measured joints, the reference went 13 mrad past θ1's limit and its rate changed by
6.5 rad/s² a period.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pyclik.control.controller import ClikController
from pyclik.paper import GAINS_KP2, ellipse_trajectory
from pyclik.paper.humanoid import humanoid_arm
from pyclik.sim.batch import simulate_batch
from pyclik.sim.plants import DelayedPlant, FirstOrderServoPlant, IdealPlant, Plant
from pyclik.sim.runlog import read_run_csv
from pyclik.sim.simulation import SimulationResult, simulate
from pyclik.sim.stream import simulate_to_csv
from pyclik.typing import FloatArray

RATE = 100.0
DT = 1.0 / RATE
ACCELERATION_LIMIT = 5.0
VELOCITY_LIMIT = 1.0
TOLERANCE = 1e-9


def hard_controller(solver: str) -> ClikController:
    lower = np.full(7, -np.inf)
    upper = np.full(7, np.inf)
    lower[0], upper[0] = 0.0, 0.05
    arm = humanoid_arm("right").with_limits(
        lower=lower, upper=upper, velocity_limits=np.full(7, VELOCITY_LIMIT)
    )
    return ClikController(
        arm,
        solver=solver,
        gains=GAINS_KP2,
        priorities=("position", "orientation"),
        acceleration_limit=ACCELERATION_LIMIT,
    )


def assert_commanded_inside(
    references: FloatArray, velocities: FloatArray, lower: FloatArray, upper: FloatArray
) -> None:
    """References inside the position limits, θ̇ inside speed and acceleration limits."""
    assert np.all(references >= lower - TOLERANCE)
    assert np.all(references <= upper + TOLERANCE)
    assert np.max(np.abs(velocities)) <= VELOCITY_LIMIT + TOLERANCE
    steps = np.diff(np.vstack([np.zeros(velocities.shape[1]), velocities]), axis=0)
    assert np.max(np.abs(steps)) / DT <= ACCELERATION_LIMIT * (1.0 + 1e-9)


def assert_run_inside(run: SimulationResult) -> None:
    assert_commanded_inside(run.joint_references, run.joint_velocities, run.lower, run.upper)
    # The last command, integrated once more, is the reference the plant is left with.
    assert (
        run.lower[0] - TOLERANCE <= run.joint_references[-1, 0] + run.joint_velocities[-1, 0] * DT
    )
    assert run.metrics().limit_violation_samples == 0


@pytest.mark.parametrize("solver", ["sns", "qp"])
@pytest.mark.parametrize(
    "plant",
    [
        FirstOrderServoPlant(5.0),
        FirstOrderServoPlant(2.0),
        DelayedPlant(FirstOrderServoPlant(20.0), 3),
        DelayedPlant(IdealPlant(), 5),
    ],
    ids=["servo 5 rad/s", "servo 2 rad/s", "servo 20 rad/s after 3 periods", "5 periods"],
)
def test_references_keep_the_limits_behind_a_lagging_plant(solver: str, plant: Plant) -> None:
    controller = hard_controller(solver)
    run = simulate(controller, ellipse_trajectory(duration=10.0), plant=plant, rate_hz=RATE)
    assert_run_inside(run)
    # The plant does lag: the scenario reaches θ1's upper limit with the servo behind.
    assert np.max(run.joint_references[:, 0]) >= 0.05 - 1e-6
    assert np.max(np.abs(run.joint_references - run.joint_positions)) > 1e-3


def test_the_streamed_and_batch_loops_keep_the_limits_behind_a_servo(tmp_path: Path) -> None:
    controller = hard_controller("sns")
    trajectory = ellipse_trajectory(duration=10.0)
    streamed = simulate_to_csv(
        controller, trajectory, tmp_path / "run.csv", plant=FirstOrderServoPlant(5.0)
    )
    run = read_run_csv(tmp_path / "run.csv")
    assert_run_inside(run)
    assert streamed.metrics.limit_violation_samples == 0
    bandwidths = (2.0, 5.0, 50.0)
    batch = simulate_batch(
        [controller] * len(bandwidths),
        trajectory,
        plants=[FirstOrderServoPlant(b) for b in bandwidths],
        record=True,
    )
    assert np.all(batch.metrics.limit_violation_samples == 0)
    assert np.all(batch.metrics.worst_limit_excess <= TOLERANCE)
    for index in range(len(bandwidths)):
        assert_run_inside(batch.run(index))


def test_the_metrics_count_a_reference_past_a_limit_that_the_lag_hides() -> None:
    # A soft solver has no box: behind a slow servo its reference leaves θ1's range while the
    # measured θ1, still on its way, may not have; the run's metrics say so.
    controller = ClikController(hard_controller("sns").chain, solver="dls", gains=GAINS_KP2)
    run = simulate(controller, ellipse_trajectory(duration=10.0), plant=FirstOrderServoPlant(2.0))
    measured_past = np.count_nonzero(
        (run.joint_positions[:, 0] < run.lower[0] - TOLERANCE)
        | (run.joint_positions[:, 0] > run.upper[0] + TOLERANCE)
    )
    metrics = run.metrics()
    assert metrics.limit_violation_samples > measured_past
    batch = simulate_batch(
        [controller], ellipse_trajectory(duration=10.0), plants=FirstOrderServoPlant(2.0)
    )
    assert batch.metrics.limit_violation_samples[0] == metrics.limit_violation_samples
    assert batch.metrics.worst_limit_excess[0] == pytest.approx(
        metrics.worst_limit_excess, rel=1e-9
    )


def test_a_delayed_plant_passes_each_reference_on_after_its_delay() -> None:
    plant = DelayedPlant(IdealPlant(), 2)
    assert np.array_equal(plant.reset(np.zeros(2)), np.zeros(2))
    seen = [plant.step(np.full(2, float(k)), DT)[0] for k in range(1, 6)]
    assert seen == [0.0, 0.0, 1.0, 2.0, 3.0]


@pytest.mark.parametrize("delay", [-1, 1.5, True])
def test_a_delay_that_is_not_a_whole_number_of_periods_is_refused(delay: object) -> None:
    with pytest.raises(ValueError, match="delay_steps"):
        DelayedPlant(IdealPlant(), delay)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "plant",
    [DelayedPlant(FirstOrderServoPlant(8.0), 3), DelayedPlant(DelayedPlant(IdealPlant(), 1), 2)],
    ids=["servo after 3", "ideal after 1 + 2"],
)
def test_the_compiled_loops_delay_as_the_python_plant_does(plant: Plant, tmp_path: Path) -> None:
    # simulate() steps the Python plant; the batch and the streamed loop its kernel form.
    controller = ClikController(humanoid_arm("right"), solver="dls", gains=GAINS_KP2)
    trajectory = ellipse_trajectory(duration=2.0)
    expected = simulate(controller, trajectory, plant=plant, rate_hz=RATE)
    batch = simulate_batch([controller], trajectory, plants=plant, record=True).run(0)
    simulate_to_csv(controller, trajectory, tmp_path / "run.csv", plant=plant, chunk_steps=7)
    streamed = read_run_csv(tmp_path / "run.csv")
    for run in (batch, streamed):
        np.testing.assert_allclose(run.joint_positions, expected.joint_positions, atol=1e-12)
        np.testing.assert_allclose(run.joint_references, expected.joint_references, atol=1e-12)
