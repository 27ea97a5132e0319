"""The hard-limit solve against references measured in the same run: medians, p90, ratios.

One problem, the goals of issue 10: the paper's 7-DOF right arm near ``θ1 = 0.05`` (its
limit in Section VII, ``θ1 ∈ [0, 0.05]``, ``|θ̇| <= 1 rad/s``, 100 Hz), two priority levels
(3-D position, then 3-D orientation) asking more than the box allows, so bounds are active.

- ``SNS kernel``: :func:`pyclik.control.compiled_sns.sns_kernel` called from Python with
  preallocated outputs;
- ``compiled step``: FK, Jacobian, the box and the SNS kernel, each a compiled call from
  Python (four calls; one fused kernel would save three dispatches);
- ``daqp``: ``daqp.solve`` on the weighted QP of the same problem (position weighted 1e4);
- ``SNS numpy reference``: :func:`pyclik.control.sns.solve_numpy`;
- ``pink solve_ik``: a FrameTask on a Pinocchio model of the same chain, with pink's
  configuration and velocity limits, through daqp.

Run ``python benchmarks/bench_hard_limits.py`` (``--rounds 20`` for a smoke test). The
machine is shared and noisy: quote medians and ratios, not single timings.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from pyclik.control.bounds import checked_box_inputs, velocity_box_kernel
from pyclik.control.compiled import forward_kinematics, geometric_jacobian
from pyclik.control.compiled_sns import sns_kernel
from pyclik.control.qp import weighted_qp_matrices
from pyclik.control.sns import SnsProblem, solve_numpy
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.chain import SerialChain
from pyclik.typing import FloatArray

DT = 0.01
V_MAX = 1.0
POSITION_WEIGHT = 1e4


def timings(call: Callable[[], object], rounds: int) -> tuple[float, float]:
    """Median and 90th percentile [µs] of ``rounds`` calls, after a warm-up."""
    for _ in range(min(rounds, 50)):
        call()
    samples = []
    for _ in range(rounds):
        started = time.perf_counter_ns()
        call()
        samples.append(time.perf_counter_ns() - started)
    values = np.array(samples) / 1e3
    return float(np.median(values)), float(np.percentile(values, 90))


def problem_arrays(chain: SerialChain) -> dict[str, FloatArray]:
    """Configuration, limits and the two task velocities of the benchmark's problem."""
    q = np.array([0.045, 0.3, -0.2, 0.6, 0.1, -0.4, 0.2])
    q_min = np.full(7, -np.pi)
    q_max = np.full(7, np.pi)
    q_min[0], q_max[0] = 0.0, 0.05
    # More than |θ̇| <= 1 rad/s and θ̇1 <= 0.5 rad/s allow: the box binds.
    return {
        "q": q,
        "q_min": q_min,
        "q_max": q_max,
        "linear": np.array([0.3, -0.4, 0.25]),
        "angular": np.array([0.6, -0.4, 0.8]),
    }


def pink_solver(chain: SerialChain, arrays: dict[str, FloatArray]) -> Callable[[], object] | None:
    """The ``solve_ik`` of pink on the same chain and limits; None if pink is not installed."""
    try:
        import pink
        import pinocchio as pin
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask
    except ImportError:
        return None
    model = pin.Model()
    parent = 0
    for j, placement in enumerate(chain.placements):
        axis = chain.axes[j]
        joint = (
            pin.JointModelRZ()
            if np.allclose(axis, [0.0, 0.0, 1.0])
            else pin.JointModelRevoluteUnaligned(*axis)
        )
        se3 = pin.SE3(placement[:3, :3].copy(), placement[:3, 3].copy())
        parent = model.addJoint(
            parent,
            joint,
            se3,
            chain.joint_names[j],
            np.array([1e3]),
            np.array([V_MAX]),
            arrays["q_min"][j : j + 1],
            arrays["q_max"][j : j + 1],
        )
    tool = pin.SE3(chain.tool[:3, :3].copy(), chain.tool[:3, 3].copy())
    model.addFrame(pin.Frame("tool", parent, tool, pin.FrameType.OP_FRAME))
    data = model.createData()
    configuration = pink.Configuration(model, data, arrays["q"].copy())
    task = FrameTask("tool", position_cost=1.0, orientation_cost=1e-2)
    target = configuration.get_transform_frame_to_world("tool").copy()
    target.translation = target.translation + arrays["linear"] * DT
    task.set_target(target)
    limits = [ConfigurationLimit(model), VelocityLimit(model)]

    def solve() -> object:
        return pink.solve_ik(configuration, [task], DT, solver="daqp", limits=limits)

    return solve


def main() -> None:
    """Measure every case and print medians, p90 and ratios to the compiled kernel."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20000, help="calls timed per case")
    rounds = parser.parse_args().rounds

    chain = humanoid_arm()
    arrays = problem_arrays(chain)
    placements = np.ascontiguousarray(chain.placements)
    axes = np.ascontiguousarray(chain.axes)
    tool = np.ascontiguousarray(chain.tool)
    frames = np.empty((8, 3, 4))
    jacobian = np.empty((6, 7))
    box_args = checked_box_inputs(
        arrays["q"], arrays["q_min"], arrays["q_max"], V_MAX, DT, np.zeros(7), 20.0
    )
    lower, upper = np.empty(7), np.empty(7)
    forward_kinematics(placements, axes, tool, arrays["q"], frames)
    geometric_jacobian(frames, axes, jacobian)
    velocity_box_kernel(*box_args, lower, upper)
    tasks = [(jacobian[:3], arrays["linear"]), (jacobian[3:], arrays["angular"])]
    problem = SnsProblem.check(tasks, lower, upper, None, 1e-2, 1e-3)
    velocity = np.empty(7)
    scales = np.empty(3)
    saturated_by = np.empty(7, dtype=np.int64)
    damping = np.empty(3)
    sns_args = (
        problem.jacobians,
        problem.velocities,
        problem.level_ends,
        problem.lower,
        problem.upper,
        problem.secondary,
        False,
        problem.threshold,
        problem.max_damping_sq,
        velocity,
        scales,
        saturated_by,
        damping,
    )

    def kernel() -> object:
        return sns_kernel(*sns_args)

    def step() -> object:
        forward_kinematics(placements, axes, tool, arrays["q"], frames)
        geometric_jacobian(frames, axes, jacobian)
        velocity_box_kernel(*box_args, lower, upper)
        return sns_kernel(*sns_args)

    hessian, gradient = weighted_qp_matrices(problem, np.array([POSITION_WEIGHT, 1.0]), 1e-9)
    no_rows = np.zeros((0, 7))

    def qp() -> object:
        import daqp

        return daqp.solve(hessian, gradient, no_rows, upper, lower)

    kernel()
    reference = solve_numpy(problem)
    saturated = int(np.count_nonzero(reference.saturated))
    print(
        f"problem: 7 joints, 2 levels (position, orientation), {saturated} joints saturated, "
        f"task scales {np.round(reference.task_scales, 3).tolist()}; "
        f"kernel vs numpy: {np.max(np.abs(velocity - reference.joint_velocity)):.1e} rad/s"
    )
    cases: list[tuple[str, Callable[[], object] | None]] = [
        ("pyclik SNS kernel", kernel),
        ("pyclik compiled step (FK+J+box+SNS)", step),
        ("daqp on the same QP", qp),
        ("pyclik SNS numpy reference", lambda: solve_numpy(problem)),
        ("pink solve_ik (daqp)", pink_solver(chain, arrays)),
    ]
    try:
        import daqp  # noqa: F401
    except ImportError:
        cases[2] = ("daqp on the same QP", None)
    print(f"{'case':40s} {'median µs':>10s} {'p90 µs':>9s} {'÷ kernel':>9s}")
    base: float | None = None
    for name, call in cases:
        if call is None:
            print(f"{name:40s} not installed")
            continue
        median, p90 = timings(call, rounds if "pink" not in name else max(1, rounds // 10))
        base = base if base is not None else median
        print(f"{name:40s} {median:10.2f} {p90:9.2f} {median / base:8.1f}×")


if __name__ == "__main__":
    main()
