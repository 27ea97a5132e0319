"""The hard solvers in the step: the box holds in closed loop, compiled equals reference."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from helpers import damped_outside_start
from pyclik.control.compiled import CompiledController
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability, Objective
from pyclik.errors import InvalidInputError
from pyclik.geometry.rotations import euler_zyx, so3_exp
from pyclik.paper import parameters
from pyclik.paper.humanoid import HumanoidDimensions, humanoid_arm
from pyclik.paper.runs import right_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import forward_kinematics, jacobian
from pyclik.sim.batch import simulate_batch
from pyclik.sim.simulation import SimulationResult, simulate
from pyclik.trajectory.paths import LinePath
from pyclik.trajectory.pose import GeodesicRotation, PoseTrajectory, TrajectorySample, start_at
from pyclik.trajectory.timing import LinearTimeScaling

DT = 0.01
LIMIT_TOLERANCE = 1e-9
SET2_ARM = right_arm(HumanoidDimensions(), theta1_limited=True).with_limits(
    velocity_limits=np.ones(7)
)
ARM = humanoid_arm("right").with_limits(
    lower=np.full(7, -2.0), upper=np.full(7, 2.0), velocity_limits=np.full(7, 1.0)
)
PRIORITIES = [("position", "orientation"), ("pose",), ("orientation", "position"), ("position",)]


def random_sample(rng: np.random.Generator) -> TrajectorySample:
    rotation = so3_exp(rng.normal(size=3))
    return TrajectorySample(
        time=float(rng.uniform(0.0, 10.0)),
        position=rng.uniform(-0.5, 0.5, 3),
        rotation=rotation,
        euler=euler_zyx(rotation),
        twist=rng.normal(scale=0.2, size=6),
    )


def assert_inside_limits(run: SimulationResult, chain: SerialChain) -> None:
    q = run.joint_positions
    assert np.all(q >= chain.lower - LIMIT_TOLERANCE)
    assert np.all(q <= chain.upper + LIMIT_TOLERANCE)
    assert np.all(np.abs(run.joint_velocities) <= chain.velocity_limits + LIMIT_TOLERANCE)


@pytest.mark.parametrize("priorities", PRIORITIES)
@pytest.mark.parametrize("objectives", ["none", "both"])
@pytest.mark.parametrize("acceleration", [None, 30.0])
def test_compiled_sns_step_matches_the_reference(
    priorities: tuple[str, ...], objectives: str, acceleration: float | None
) -> None:
    rng = np.random.default_rng(11)
    chosen: tuple[Objective, ...] = (
        (Manipulability(2.0), JointLimitAvoidance.from_chain(ARM, 0.3))
        if objectives == "both"
        else ()
    )
    controller = ClikController(
        ARM,
        solver="sns",
        gains=rng.uniform(0.5, 5.0, 6),
        priorities=priorities,
        objectives=chosen,
        acceleration_limit=acceleration,
    )
    compiled = CompiledController(controller)
    for _ in range(60):
        # Some starts outside the position limits: the box leads back in.
        q = rng.uniform(-2.1, 2.1, 7)
        desired = random_sample(rng)
        previous = rng.uniform(-1.0, 1.0, 7)
        reference = controller.step(q, desired, DT, previous)
        integrated = q.copy()
        velocity = compiled.step(q, desired, integrated, DT, previous)
        np.testing.assert_allclose(velocity, reference.joint_velocity, rtol=0.0, atol=1e-10)
        np.testing.assert_allclose(integrated, q + DT * velocity, rtol=0.0, atol=1e-15)
        last = compiled.last
        assert last.saturated == reference.saturated
        np.testing.assert_allclose(last.task_scales, reference.task_scales, atol=1e-10)
        assert last.dropped_levels == reference.dropped_levels
        assert last.task_damping_sq == pytest.approx(reference.task_damping_sq, abs=1e-9)
        np.testing.assert_allclose(last.position_error, reference.position_error, atol=1e-12)


@pytest.mark.parametrize("compensation", [True, False])
def test_compiled_sns_step_matches_the_reference_damped_and_outside_the_limits(
    compensation: bool,
) -> None:
    """A closed-loop run through the damped region from a start outside the limits, the
    orientation level dropped on half of them: the compiled step saturated joints (0, 3, 5)
    at step 17 where the reference saturated (0, 3), 0.45 rad/s apart, because its closed
    form for σ_min² of the position rows, with two tiny singular values, kept a rank the
    reference's SVD had cut."""
    controller, start, trajectory = damped_outside_start(compensation)
    compiled = CompiledController(controller)
    q = start.copy()
    previous = np.zeros(7)
    damped = dropped = 0
    for k in range(30):
        desired = trajectory.sample(k * DT)
        reference = controller.step(q, desired, DT, previous)
        velocity = compiled.step(q, desired, dt=DT, previous_velocity=previous)
        np.testing.assert_allclose(velocity, reference.joint_velocity, rtol=0.0, atol=1e-10)
        assert compiled.last.saturated == reference.saturated
        assert compiled.last.task_damping_sq == pytest.approx(reference.task_damping_sq, abs=1e-12)
        damped += reference.task_damping_sq > 0.0
        dropped += reference.dropped_levels == (1,)
        previous = reference.joint_velocity
        q = q + DT * previous
    # The run is in the class it is meant to cover.
    assert damped >= 10
    assert dropped >= 10


@pytest.mark.parametrize(
    "settings",
    [
        {"solver": "sns", "priorities": ("position", "orientation")},
        {"solver": "sns", "priorities": ("pose",), "acceleration_limit": 20.0},
        {"solver": "qp", "priorities": ("position", "orientation"), "task_weights": (1e4, 1.0)},
    ],
)
def test_set2_stays_inside_the_limits(settings: dict[str, Any]) -> None:
    controller = ClikController(SET2_ARM, gains=parameters.GAINS_KP2, **settings)
    run = simulate(controller, parameters.ellipse_trajectory())
    assert_inside_limits(run, SET2_ARM)
    # θ1 does reach its limit: the bound is active, not idle.
    assert np.max(run.joint_positions[:, 0]) > parameters.THETA1_LIMITS[1] - 1e-6


def test_set2_position_first_tracks_position() -> None:
    def position_first(compensation: bool) -> ClikController:
        return ClikController(
            SET2_ARM,
            solver="sns",
            gains=parameters.GAINS_KP2,
            priorities=("position", "orientation"),
            curvature_compensation=compensation,
        )

    run = simulate(position_first(True), parameters.ellipse_trajectory())
    uncompensated = simulate(position_first(False), parameters.ellipse_trajectory())
    soft = simulate(
        ClikController(SET2_ARM, solver="dls", gains=parameters.GAINS_KP2),
        parameters.ellipse_trajectory(),
    )
    # Issue 10's goal for position first; the curvature of the forward kinematics over
    # one period is what the uncompensated step leaves above it.
    assert run.metrics().position_error_max <= 5e-5
    assert uncompensated.metrics().position_error_max > 1.5 * run.metrics().position_error_max
    # The soft solver tracks better only by leaving the limits.
    assert np.max(soft.joint_positions[:, 0]) > parameters.THETA1_LIMITS[1] + 1e-3


@pytest.mark.parametrize("seed", range(12))
def test_random_limits_and_targets_stay_inside(seed: int) -> None:
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-1.0, 1.0, 7)
    span = rng.uniform(0.02, 1.5, 7)
    chain = ARM.with_limits(
        lower=centre - span, upper=centre + span, velocity_limits=rng.uniform(0.2, 2.0, 7)
    )
    start = forward_kinematics(chain, np.zeros(7))
    goal = forward_kinematics(chain, rng.uniform(-2.0, 2.0, 7))
    trajectory = PoseTrajectory(
        LinePath(start.position, goal.position),
        GeodesicRotation(start.rotation, goal.rotation),
        LinearTimeScaling(1.0),
    )
    controller = ClikController(
        chain,
        solver="sns",
        gains=rng.uniform(1.0, 50.0),
        priorities=PRIORITIES[seed % len(PRIORITIES)],
        objectives=(JointLimitAvoidance.from_chain(chain, 0.5),) if seed % 2 else (),
    )
    # q0 = 0 may lie outside these limits: the box ramps it back in at the velocity limit.
    run = simulate(controller, trajectory, duration=1.5)
    outside = np.maximum(chain.lower - run.joint_positions, run.joint_positions - chain.upper)
    # Once inside, never outside again.
    inside = np.all(outside <= LIMIT_TOLERANCE, axis=1)
    first = int(np.argmax(inside)) if inside.any() else run.time.shape[0]
    assert np.all(inside[first:])
    assert np.all(np.abs(run.joint_velocities) <= chain.velocity_limits + LIMIT_TOLERANCE)


STALL = (
    "known: SNS drops a level left rank-deficient by a saturation at scale 0 for good; "
    "continuing at the lower rank fixes this but is not reported (silent stress runs)"
)


@pytest.mark.parametrize(
    "priorities",
    [
        pytest.param(("pose",), marks=pytest.mark.xfail(strict=True, reason=STALL)),
        ("position", "orientation"),
    ],
)
@pytest.mark.parametrize("compiled", [False, True])
def test_a_start_just_outside_a_limit_recovers_and_tracks(
    priorities: tuple[str, ...], compiled: bool
) -> None:
    # Set 2's arm 0.2 mrad below θ1's lower limit, on the paper's ellipse started at the
    # tool there. Back at θ1 = 0 the task asks θ1 down by what the start was below, which no
    # other joint gives at q = 0 (J without its first column has rank 5): SNS drops
    # the level there for good, and the arm never moves (160 mm behind, scale 0 throughout).
    controller = ClikController(
        SET2_ARM,
        solver="sns",
        gains=parameters.GAINS_KP2,
        damping_sq=parameters.DAMPING_SQ,
        priorities=priorities,
    )
    stepper = CompiledController(controller) if compiled else None
    excess = 2e-4
    q = np.zeros(7)
    q[0] = SET2_ARM.lower[0] - excess
    tool = forward_kinematics(SET2_ARM, q)
    trajectory = start_at(parameters.ellipse_trajectory(), tool.position, tool.rotation)
    back = math.ceil(excess / (SET2_ARM.velocity_limits[0] * DT))
    previous = np.zeros(7)
    for k in range(300):
        desired = trajectory.sample(k * DT)
        if stepper is None:
            result = controller.step(q, desired, DT, previous)
            velocity, scales, error = (
                result.joint_velocity,
                result.task_scales,
                result.position_error,
            )
        else:
            velocity = stepper.step(q, desired, None, DT, previous)
            scales, error = stepper.last.task_scales, stepper.last.position_error
        if k >= back:
            assert (
                SET2_ARM.lower[0] - LIMIT_TOLERANCE <= q[0] <= SET2_ARM.upper[0] + LIMIT_TOLERANCE
            )
            assert scales == (1.0,) * len(priorities)
            assert np.linalg.norm(error) < 1e-3
        previous = velocity
        q = q + DT * velocity


def test_the_box_uses_the_period_and_the_acceleration_limit() -> None:
    controller = ClikController(ARM, solver="sns", gains=5.0, acceleration_limit=10.0)
    rng = np.random.default_rng(3)
    desired = random_sample(rng)
    previous = np.zeros(7)
    result = controller.step(np.zeros(7), desired, DT, previous)
    assert np.all(np.abs(result.joint_velocity - previous) <= 10.0 * DT + LIMIT_TOLERANCE)


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"priorities": ("position", "elbow")}, "priorities\\[1\\]: expected one of"),
        ({"priorities": ("pose", "position")}, "share no row"),
        ({"priorities": "position"}, "priorities: expected a non-empty sequence"),
        ({"priorities": ()}, "priorities: expected a non-empty sequence"),
        ({"solver": "qp", "objectives": (Manipulability(1.0),)}, "takes no secondary"),
        ({"task_weights": (1.0, 2.0)}, "task_weights: expected shape \\(1,\\)"),
        ({"task_weights": (0.0,)}, "task_weights: expected positive"),
        ({"acceleration_limit": -1.0}, "acceleration_limit \\[rad/s²\\]: expected positive"),
        ({"acceleration_limit": [np.nan] * 7}, "acceleration_limit \\[rad/s²\\]: .*NaN"),
        ({"damping_threshold": 0.0}, "damping_threshold \\(ε\\)"),
        ({"solver": "dls", "curvature_compensation": True}, "only the hard solvers"),
        ({"curvature_compensation": 1}, "curvature_compensation: expected True"),
    ],
)
def test_bad_settings_name_what_is_wrong(settings: dict[str, Any], message: str) -> None:
    arguments: dict[str, Any] = {"solver": "sns"}
    arguments.update(settings)
    with pytest.raises(InvalidInputError, match=message):
        ClikController(ARM, **arguments)


def test_hard_step_needs_the_period_and_the_previous_velocity() -> None:
    desired = random_sample(np.random.default_rng(0))
    plain = ClikController(ARM, solver="sns")
    with pytest.raises(InvalidInputError, match="needs the control period dt"):
        plain.step(np.zeros(7), desired)
    with pytest.raises(InvalidInputError, match="needs the control period dt"):
        CompiledController(plain).step(np.zeros(7), desired)
    accelerating = ClikController(ARM, solver="sns", acceleration_limit=5.0)
    with pytest.raises(InvalidInputError, match="previous_velocity"):
        accelerating.step(np.zeros(7), desired, DT)
    with pytest.raises(InvalidInputError, match="previous_velocity"):
        CompiledController(accelerating).step(np.zeros(7), desired, dt=DT)
    weighted = CompiledController(ClikController(ARM, solver="qp"))
    with pytest.raises(InvalidInputError, match="solver 'qp' needs the control period dt"):
        weighted.step(np.zeros(7), desired)


@pytest.mark.parametrize("acceleration_limit", [None, 3.0])
def test_the_compiled_qp_step_is_the_reference_qp_step(acceleration_limit: float | None) -> None:
    # The kernel's Goldfarb-Idnani solve against daqp, through the whole step.
    rng = np.random.default_rng(4)
    arm = ARM.with_limits(velocity_limits=np.full(7, 0.3))
    controller = ClikController(
        arm,
        solver="qp",
        priorities=("position", "orientation"),
        task_weights=(1.0, 0.05),
        acceleration_limit=acceleration_limit,
    )
    compiled = CompiledController(controller)
    for _ in range(50):
        q = rng.uniform(-1.0, 1.0, 7)
        previous = rng.uniform(-0.3, 0.3, 7)
        desired = random_sample(rng)
        expected = controller.step(q, desired, DT, previous)
        velocity = compiled.step(q, desired, None, DT, previous)
        np.testing.assert_allclose(velocity, expected.joint_velocity, rtol=0.0, atol=1e-9)
        assert compiled.last.saturated == expected.saturated
        assert compiled.last.task_scales == expected.task_scales == ()


def test_joints_without_limits_get_an_infinite_box() -> None:
    free = humanoid_arm("right")
    controller = ClikController(free, solver="sns", gains=2.0)
    desired = random_sample(np.random.default_rng(1))
    result = controller.step(np.zeros(7), desired, DT)
    assert result.saturated == ()
    assert result.task_scales == (1.0,)


def test_batch_runs_sns_as_simulate_does() -> None:
    trajectory = parameters.ellipse_trajectory()
    controllers = [
        ClikController(
            SET2_ARM,
            solver=solver,
            gains=parameters.GAINS_KP2,
            priorities=priorities,
            objectives=(JointLimitAvoidance.from_chain(SET2_ARM, 0.01),) if objectives else (),
            acceleration_limit=acceleration,
        )
        for solver, priorities, objectives, acceleration in [
            ("sns", ("position", "orientation"), False, None),
            ("sns", ("pose",), True, 20.0),
            ("dls", ("pose",), False, None),
        ]
    ]
    batch = simulate_batch(controllers, trajectory, record=True)
    for index, controller in enumerate(controllers):
        alone = simulate(controller, trajectory)
        together = batch.run(index)
        np.testing.assert_allclose(
            together.joint_positions, alone.joint_positions, rtol=0.0, atol=1e-9
        )
        if controller.hard:
            assert_inside_limits(together, SET2_ARM)
    assert batch.metrics.limit_violation_samples[:2].tolist() == [0, 0]
    assert batch.metrics.velocity_violation_samples[:2].tolist() == [0, 0]
    # The batch's QP is the compiled kernel; simulate's ClikController calls daqp.
    qp = ClikController(SET2_ARM, solver="qp", priorities=("position", "orientation"))
    np.testing.assert_allclose(
        simulate_batch([qp], trajectory, record=True).run(0).joint_velocities,
        simulate(qp, trajectory).joint_velocities,
        rtol=0.0,
        atol=1e-9,
    )


def test_compensation_is_the_default_of_the_hard_solvers_only() -> None:
    assert ClikController(ARM, solver="sns").curvature_compensation
    assert ClikController(ARM, solver="qp").curvature_compensation
    assert not ClikController(ARM, solver="dls").curvature_compensation
    assert not ClikController(
        ARM, solver="sns", curvature_compensation=False
    ).curvature_compensation


@pytest.mark.parametrize("seed", range(5))
def test_curvature_remainder_is_the_second_order_term_of_the_kinematics(seed: int) -> None:
    rng = np.random.default_rng(seed)
    controller = ClikController(ARM, solver="sns")
    q = rng.uniform(-1.5, 1.5, 7)
    velocity = rng.uniform(-1.0, 1.0, 7)
    pose = forward_kinematics(ARM, q)
    tool_pose = np.eye(4)
    tool_pose[:3, :3], tool_pose[:3, 3] = pose.rotation, pose.position
    matrix = jacobian(ARM, q)
    h = 1e-4
    # Central second difference of the position along θ̇: ρ_p = ½ dt² d²p/ds² + O(dt³).
    ahead = forward_kinematics(ARM, q + h * velocity).position
    behind = forward_kinematics(ARM, q - h * velocity).position
    curvature = (ahead - 2.0 * pose.position + behind) / h**2
    coarse, fine = (
        controller.curvature_remainder(q, tool_pose, matrix, velocity, dt) for dt in (1e-2, 5e-3)
    )
    np.testing.assert_allclose(coarse[:3], 0.5e-2 * curvature, rtol=0.0, atol=1e-4)
    np.testing.assert_allclose(fine[:3], 0.25e-2 * curvature, rtol=0.0, atol=2.5e-5)
    # The orientation rows are second order too: ρ/dt halves with dt.
    np.testing.assert_allclose(
        fine[3:], 0.5 * coarse[3:], rtol=0.0, atol=2e-2 * np.abs(coarse[3:]).max()
    )


def test_compiled_step_matches_the_reference_without_compensation() -> None:
    rng = np.random.default_rng(5)
    controller = ClikController(
        ARM,
        solver="sns",
        gains=2.0,
        priorities=("position", "orientation"),
        curvature_compensation=False,
    )
    compiled = CompiledController(controller)
    compensated = ClikController(
        ARM, solver="sns", gains=2.0, priorities=("position", "orientation")
    )
    for _ in range(20):
        q = rng.uniform(-1.9, 1.9, 7)
        desired = random_sample(rng)
        previous = rng.uniform(-1.0, 1.0, 7)
        reference = controller.step(q, desired, DT, previous).joint_velocity
        np.testing.assert_allclose(
            compiled.step(q, desired, dt=DT, previous_velocity=previous),
            reference,
            rtol=0.0,
            atol=1e-10,
        )
        # Without a previous velocity there is nothing to predict with: no compensation.
        np.testing.assert_allclose(
            compensated.step(q, desired, DT).joint_velocity,
            controller.step(q, desired, DT).joint_velocity,
            rtol=0.0,
            atol=0.0,
        )


def test_box_position_gives_the_box_of_limits_shifted_by_q_minus_it() -> None:
    """The packed step shifts the limits inside the kernel: as a chain with shifted limits."""
    rng = np.random.default_rng(23)
    controller = ClikController(ARM, solver="sns", priorities=("position", "orientation"))
    compiled = CompiledController(controller)
    for _ in range(20):
        q = rng.uniform(-1.9, 1.9, 7)
        box_position = q + rng.uniform(-0.05, 0.05, 7)
        shift = q - box_position
        shifted = ClikController(
            ARM.with_limits(lower=ARM.lower + shift, upper=ARM.upper + shift),
            solver="sns",
            priorities=("position", "orientation"),
        )
        desired = random_sample(rng)
        previous = rng.uniform(-1.0, 1.0, 7)
        expected = shifted.step(q, desired, DT, previous).joint_velocity
        velocity = compiled.step(q, desired, None, DT, previous, box_position=box_position)
        np.testing.assert_allclose(velocity, expected, rtol=0.0, atol=1e-10)


@pytest.mark.parametrize("value", [np.zeros(6), np.zeros((7, 1)), np.zeros(7, dtype=complex)])
def test_box_position_of_the_wrong_shape_is_refused(value: object) -> None:
    compiled = CompiledController(ClikController(ARM, solver="sns"))
    sample = random_sample(np.random.default_rng(3))
    with pytest.raises(InvalidInputError, match=r"box_position \[rad\]: expected"):
        compiled.step(np.zeros(7), sample, None, DT, box_position=value)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [np.zeros(7, dtype=np.int64), [0.0] * 7])
def test_box_position_as_integers_or_a_list_is_converted(value: object) -> None:
    compiled = CompiledController(ClikController(ARM, solver="sns"))
    sample = random_sample(np.random.default_rng(3))
    expected = compiled.step(np.zeros(7), sample, None, DT, box_position=np.zeros(7))
    got = compiled.step(np.zeros(7), sample, None, DT, box_position=value)  # type: ignore[arg-type]
    np.testing.assert_array_equal(got, expected)
