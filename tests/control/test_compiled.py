"""Tests of pyclik.control.compiled: the compiled step against the reference ClikController.step."""

from __future__ import annotations

from collections.abc import Callable
from types import SimpleNamespace

import numpy as np
import pytest

from helpers import random_rigid
from pyclik.control.compiled import (
    CompiledController,
    _jacobi_svd,
    forward_kinematics,
    geometric_jacobian,
    so3_log_of_product,
)
from pyclik.control.controller import ClikController
from pyclik.control.objectives import JointLimitAvoidance, Manipulability, Objective, Sense
from pyclik.errors import InvalidInputError, NumericalError
from pyclik.geometry.rotations import euler_zyx, rotation_error, so3_exp
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import Svd, forward_kinematics_kernel, jacobian_kernel
from pyclik.trajectory.pose import TrajectorySample
from pyclik.typing import FloatArray

ARM = humanoid_arm("right").with_limits(lower=np.full(7, -2.0), upper=np.full(7, 2.0))
OBJECTIVE_SETS: dict[str, tuple[Objective, ...]] = {
    "none": (),
    "manipulability": (Manipulability(3.0),),
    "joint_limits": (JointLimitAvoidance.from_chain(ARM, 0.5),),
    "both": (Manipulability(2.0), JointLimitAvoidance.from_chain(ARM, 0.3)),
}


def random_sample(rng: np.random.Generator) -> TrajectorySample:
    rotation = random_rigid(rng)[:3, :3]
    return TrajectorySample(
        time=float(rng.uniform(0.0, 10.0)),
        position=rng.uniform(-0.5, 0.5, 3),
        rotation=rotation,
        euler=euler_zyx(rotation),
        twist=rng.normal(scale=0.2, size=6),
    )


def relative_difference(reference: FloatArray, other: FloatArray) -> float:
    return float(np.max(np.abs(reference - other)) / max(1.0, float(np.max(np.abs(reference)))))


@pytest.mark.parametrize("solver", ["pinv", "dls"])
@pytest.mark.parametrize("objectives", list(OBJECTIVE_SETS))
@pytest.mark.parametrize("feedback", ["log", "euler"])
def test_compiled_step_matches_the_reference_at_random_configurations(
    solver: str, objectives: str, feedback: str
) -> None:
    rng = np.random.default_rng(7)
    controller = ClikController(
        ARM,
        solver=solver,
        gains=rng.uniform(0.5, 5.0, 6),
        damping_sq=1e-3,
        objectives=OBJECTIVE_SETS[objectives],
        orientation_feedback=feedback,
    )
    compiled = CompiledController(controller)
    for _ in range(50):
        q = rng.uniform(-2.0, 2.0, 7)
        sample = random_sample(rng)
        reference = controller.step(q, sample)
        assert relative_difference(reference.joint_velocity, compiled.step(q, sample)) < 1e-10
        last = compiled.last
        np.testing.assert_allclose(last.position, reference.position, atol=1e-14)
        np.testing.assert_allclose(last.rotation, reference.rotation, atol=1e-14)
        np.testing.assert_allclose(last.position_error, reference.position_error, atol=1e-14)
        np.testing.assert_allclose(last.orientation_error, reference.orientation_error, atol=1e-12)
        assert last.manipulability == pytest.approx(reference.manipulability, rel=1e-10)
        limits = [
            value
            for value, objective in zip(
                reference.objective_values, controller.objectives, strict=True
            )
            if objective.sense is Sense.MINIMISE
        ]
        assert last.joint_limit_cost == pytest.approx(limits[0] if limits else 0.0, rel=1e-12)


@pytest.mark.parametrize("solver", ["pinv", "dls"])
def test_singular_configuration_takes_the_svd_path_and_matches_the_reference(
    solver: str,
) -> None:
    # q4 = π/2 stretches the elbow: J loses rank, the Cholesky path would be meaningless.
    q = np.array([0.3, -0.2, 0.1, np.pi / 2, 0.0, 0.4, 0.2])
    controller = ClikController(ARM, solver=solver, gains=2.0, objectives=OBJECTIVE_SETS["both"])
    compiled = CompiledController(controller)
    sample = random_sample(np.random.default_rng(3))
    velocity = compiled.step(q, sample)
    assert compiled.last.used_svd
    reference = controller.step(q, sample)
    assert relative_difference(reference.joint_velocity, velocity) < 1e-9
    assert compiled.last.manipulability == pytest.approx(reference.manipulability, abs=1e-12)


def test_regular_configuration_takes_the_cholesky_path() -> None:
    compiled = CompiledController(ClikController(ARM, objectives=OBJECTIVE_SETS["both"]))
    compiled.step(
        np.array([0.3, -0.2, 0.1, 0.5, 0.0, 0.4, 0.2]), random_sample(np.random.default_rng(1))
    )
    assert not compiled.last.used_svd


def test_short_chain_always_takes_the_svd_path_and_matches_the_reference() -> None:
    rng = np.random.default_rng(11)
    chain = SerialChain.from_placements(
        "three", [random_rigid(rng, 0.3) for _ in range(3)], rng.normal(size=(3, 3))
    )
    controller = ClikController(chain, solver="pinv", gains=1.0, objectives=[Manipulability(1.0)])
    compiled = CompiledController(controller)
    for _ in range(10):
        q = rng.uniform(-2.0, 2.0, 3)
        sample = random_sample(rng)
        velocity = compiled.step(q, sample)
        assert compiled.last.used_svd
        assert compiled.last.manipulability == 0.0
        assert relative_difference(controller.step(q, sample).joint_velocity, velocity) < 1e-10


def test_reference_is_integrated_in_place() -> None:
    compiled = CompiledController(ClikController(ARM, gains=1.0))
    q = np.full(7, 0.2)
    reference = q.copy()
    velocity = compiled.step(q, random_sample(np.random.default_rng(2)), reference, 0.01)
    np.testing.assert_array_equal(reference, q + velocity * 0.01)


def test_non_finite_velocity_raises_numerical_error() -> None:
    compiled = CompiledController(ClikController(ARM, gains=1.0))
    sample = random_sample(np.random.default_rng(4))
    broken = TrajectorySample(
        sample.time, np.full(3, np.nan), sample.rotation, sample.euler, sample.twist
    )
    with pytest.raises(NumericalError, match="non-finite joint velocity"):
        compiled.step(np.zeros(7), broken)


class Constant:
    name = "constant"
    sense = Sense.MAXIMISE
    gain = 1.0
    dof = None

    def evaluate(self, q: FloatArray, jacobian: FloatArray, svd: Svd) -> tuple[float, FloatArray]:
        return 0.0, np.zeros_like(q)


def test_unknown_objective_is_refused_by_name() -> None:
    with pytest.raises(InvalidInputError, match="constant"):
        CompiledController(ClikController(ARM, objectives=[Constant()]))
    twice = [JointLimitAvoidance.from_chain(ARM, 1.0), JointLimitAvoidance.from_chain(ARM, 2.0)]
    with pytest.raises(InvalidInputError, match="at most one JointLimitAvoidance"):
        CompiledController(ClikController(ARM, objectives=twice))


def random_chain(prismatic: tuple[int, ...] = ()) -> SerialChain:
    rng = np.random.default_rng(5)
    return SerialChain.from_placements(
        "random",
        [random_rigid(rng, 0.3) for _ in range(7)],
        rng.normal(size=(7, 3)),
        tool=random_rigid(rng, 0.1),
        joint_kinds=["prismatic" if j in prismatic else "revolute" for j in range(7)],
    )


@pytest.mark.parametrize(
    ("prismatic", "axes"),
    [((), "axes"), ((), "kernel_axes"), ((0, 3, 6), "kernel_axes"), ((1, 2), "kernel_axes")],
)
def test_kinematics_kernels_match_the_reference(prismatic: tuple[int, ...], axes: str) -> None:
    # Kernels take (n, 4) kernel axes, or (n, 3) axes of a chain of revolute joints only.
    chain = random_chain(prismatic)
    joint_axes = getattr(chain, axes)
    rng = np.random.default_rng(6)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 7)
        frames, tool_pose = forward_kinematics_kernel(chain.placements, joint_axes, chain.tool, q)
        compiled_frames = np.empty((8, 3, 4))
        forward_kinematics(chain.placements, joint_axes, chain.tool, q, compiled_frames)
        np.testing.assert_allclose(compiled_frames[:7], frames[:, :3, :], atol=1e-13)
        np.testing.assert_allclose(compiled_frames[7], tool_pose[:3, :], atol=1e-13)
        compiled_jacobian = np.empty((6, 7))
        geometric_jacobian(compiled_frames, joint_axes, compiled_jacobian)
        np.testing.assert_allclose(
            compiled_jacobian, jacobian_kernel(frames, joint_axes, tool_pose), atol=1e-13
        )
        if prismatic:
            np.testing.assert_array_equal(compiled_jacobian[3:, list(prismatic)], 0.0)


@pytest.mark.parametrize("solver", ["pinv", "dls", "sns"])
def test_compiled_step_matches_the_reference_with_prismatic_joints(solver: str) -> None:
    # The manipulability gradient of the compiled step uses the Hessian of the Jacobian's
    # columns, which must hold for the prismatic columns [z; 0] too.
    chain = random_chain((0, 3, 6)).with_limits(
        lower=np.full(7, -3.0), upper=np.full(7, 3.0), velocity_limits=np.full(7, 50.0)
    )
    controller = ClikController(
        chain,
        solver=solver,
        gains=2.0,
        damping_sq=1e-3,
        objectives=(Manipulability(2.0), JointLimitAvoidance.from_chain(chain, 0.3)),
    )
    compiled = CompiledController(controller)
    rng = np.random.default_rng(8)
    for _ in range(30):
        q = rng.uniform(-1.0, 1.0, 7)
        sample = random_sample(rng)
        expected = controller.step(q, sample, dt=0.01)
        got = compiled.step(q, sample, dt=0.01)
        assert relative_difference(expected.joint_velocity, got) < 1e-9


@pytest.mark.parametrize("rank", [6, 4, 0])
def test_jacobi_svd_reconstructs_the_matrix(rank: int) -> None:
    rng = np.random.default_rng(rank)
    matrix = rng.normal(size=(6, rank)) @ rng.normal(size=(rank, 7)) if rank else np.zeros((6, 7))
    u, sigma, vt = np.empty((6, 6)), np.empty(6), np.empty((6, 7))
    _jacobi_svd(matrix, u, sigma, vt)
    np.testing.assert_allclose((u * sigma) @ vt, matrix, atol=1e-13)
    np.testing.assert_allclose(u.T @ u, np.eye(6), atol=1e-13)
    np.testing.assert_allclose(
        np.sort(sigma)[::-1], np.linalg.svd(matrix, compute_uv=False), atol=1e-12
    )


@pytest.mark.parametrize("angle", [0.0, 1e-6, 0.5, 2.0, np.pi - 1e-4, np.pi - 1e-9, np.pi])
def test_log_map_matches_the_reference_over_the_whole_range(angle: float) -> None:
    rng = np.random.default_rng(9)
    for _ in range(10):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        actual = random_rigid(rng)[:3, :3]
        desired = so3_exp(angle * axis) @ actual
        out = np.empty(3)
        so3_log_of_product(desired, actual, out)
        np.testing.assert_allclose(out, rotation_error(desired, actual), atol=1e-12)


@pytest.mark.parametrize("solver", ["dls", "sns"])
@pytest.mark.parametrize(
    ("argument", "value"),
    [
        ("q", np.zeros(6)),
        ("q", np.zeros(8)),
        ("q", np.zeros((7, 1))),
        ("q", np.zeros(7, dtype=np.complex128)),
        ("q", ["a"] * 7),
        ("previous_velocity", np.zeros(6)),
        ("box_position", np.zeros(8)),
    ],
)
def test_vectors_of_the_wrong_shape_are_refused_before_the_kernel(
    solver: str, argument: str, value: object
) -> None:
    compiled = CompiledController(ClikController(ARM, solver=solver))
    given: dict[str, object] = {"q": np.zeros(7), "reference": np.zeros(7)}
    given["previous_velocity"] = np.zeros(7)
    given["box_position"] = None
    given[argument] = value
    sample = random_sample(np.random.default_rng(5))
    with pytest.raises(InvalidInputError, match=rf"{argument} \[rad(/s)?\]: expected"):
        compiled.step(
            given["q"],  # type: ignore[arg-type]
            sample,
            given["reference"],  # type: ignore[arg-type]
            0.01,
            given["previous_velocity"],  # type: ignore[arg-type]
            box_position=given["box_position"],  # type: ignore[arg-type]
        )


def _read_only(value: FloatArray) -> FloatArray:
    value = value.copy()
    value.flags.writeable = False
    return value


@pytest.mark.parametrize("solver", ["dls", "sns"])
@pytest.mark.parametrize(
    "convert",
    [
        list,
        lambda v: v.astype(np.float32),
        _read_only,
        lambda v: np.repeat(v, 2)[::2],
    ],
    ids=["list", "float32", "read-only", "strided"],
)
def test_inputs_in_another_layout_are_converted_not_read_past(
    solver: str, convert: Callable[[FloatArray], object]
) -> None:
    rng = np.random.default_rng(11)
    # Values a float32 holds exactly, so that the converted step is the float64 one.
    q = rng.uniform(-1.0, 1.0, 7).astype(np.float32).astype(np.float64)
    previous = rng.uniform(-0.1, 0.1, 7).astype(np.float32).astype(np.float64)
    sample = random_sample(rng)
    compiled = CompiledController(ClikController(ARM, solver=solver))
    expected = compiled.step(q, sample, None, 0.01, previous)
    got = compiled.step(convert(q), sample, None, 0.01, convert(previous))  # type: ignore[arg-type]
    np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize(
    "reference",
    [np.zeros(6), _read_only(np.zeros(7)), np.zeros(7, dtype=np.float32), [0.0] * 7],
    ids=["short", "read-only", "float32", "list"],
)
def test_a_reference_it_cannot_update_in_place_is_refused(reference: object) -> None:
    compiled = CompiledController(ClikController(ARM, solver="sns"))
    sample = random_sample(np.random.default_rng(5))
    with pytest.raises(InvalidInputError, match=r"reference \[rad\]: expected a writable"):
        compiled.step(np.zeros(7), sample, reference, 0.01, np.zeros(7))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("position", np.zeros(2)),
        ("twist", np.zeros(1)),
        ("rotation", np.eye(2)),
        ("euler", np.zeros(4)),
        ("position", np.zeros(3, dtype=np.complex128)),
    ],
)
def test_a_sample_with_short_arrays_never_reaches_a_kernel(field: str, value: FloatArray) -> None:
    fields = {"position": np.zeros(3), "rotation": np.eye(3), "euler": np.zeros(3)}
    fields["twist"] = np.zeros(6)
    fields[field] = value
    with pytest.raises(InvalidInputError, match=rf"TrajectorySample\.{field}: expected"):
        TrajectorySample(0.0, **fields)
    impostor = SimpleNamespace(time=0.0, **fields)
    for solver in ("dls", "sns"):
        controller = ClikController(ARM, solver=solver)
        for step in (CompiledController(controller).step, controller.step):
            with pytest.raises(InvalidInputError, match="desired: expected a TrajectorySample"):
                step(np.zeros(7), impostor, 0.01, np.zeros(7))  # type: ignore[arg-type]


def test_a_sample_from_read_only_or_float32_arrays_gives_the_float64_answer() -> None:
    sample = random_sample(np.random.default_rng(8))
    position = sample.position.astype(np.float32)
    converted = TrajectorySample(
        sample.time, position.astype(np.float64), sample.rotation, sample.euler, sample.twist
    )
    low = TrajectorySample(
        np.float32(sample.time),  # type: ignore[arg-type]
        position,  # type: ignore[arg-type]
        _read_only(sample.rotation),
        _read_only(sample.euler),
        _read_only(sample.twist),
    )
    assert low.position.dtype == np.float64
    assert low.twist.flags.writeable
    assert isinstance(low.time, float)
    for solver in ("dls", "sns"):
        controller = ClikController(ARM, solver=solver)
        compiled = CompiledController(controller)
        expected = compiled.step(np.zeros(7), converted, None, 0.01, np.zeros(7))
        np.testing.assert_array_equal(
            compiled.step(np.zeros(7), low, None, 0.01, np.zeros(7)), expected
        )
        reference = controller.step(np.zeros(7), converted, 0.01, np.zeros(7)).joint_velocity
        np.testing.assert_array_equal(
            controller.step(np.zeros(7), low, 0.01, np.zeros(7)).joint_velocity, reference
        )
