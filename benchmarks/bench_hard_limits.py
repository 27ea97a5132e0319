"""The compiled hard-limit step against references measured in the same run: medians, p90, ratios.

The problem of issue 10's goals: the paper's Set 2 (the right arm on the ellipse, K_p2,
θ1 ∈ [0, 0.05] rad, |θ̇| <= 1 rad/s, 100 Hz), two priority levels (3-D position, then 3-D
orientation). The state is taken from the SNS run itself, at the sample of t ∈ [5, 7] s with
the most joints saturated and level 2 scaled (0 < s₂ < 1), so that bounds are active.

- ``compiled step``: :meth:`pyclik.control.compiled.CompiledController.step`, one fused
  kernel (FK, Jacobian, task velocity, box, SNS, integration) called from Python;
- ``daqp``: ``daqp.solve`` on the weighted QP of the same state and box (position weighted
  1e4), matrices built beforehand: the solver alone;
- ``numpy reference step``: :meth:`pyclik.control.controller.ClikController.step`;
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

from pyclik.control.bounds import velocity_box
from pyclik.control.compiled import CompiledController
from pyclik.control.controller import ClikController
from pyclik.control.qp import weighted_qp_matrices
from pyclik.control.sns import SnsProblem
from pyclik.paper import parameters
from pyclik.paper.humanoid import HumanoidDimensions
from pyclik.paper.runs import right_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import jacobian
from pyclik.sim.simulation import simulate
from pyclik.trajectory.pose import TrajectorySample
from pyclik.typing import FloatArray

DT = 1.0 / parameters.RATE_HZ
V_MAX = 1.0
POSITION_WEIGHT = 1e4
WINDOW = (5.0, 7.0)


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


def bound_state(
    controller: ClikController,
) -> tuple[FloatArray, TrajectorySample, FloatArray, int]:
    """q, the desired sample and θ̇_prev of the Set 2 SNS run where bounds act most.

    Returns:
        The state and its sample index.
    """
    trajectory = parameters.ellipse_trajectory()
    run = simulate(controller, trajectory)
    best, most = -1, -1
    for k, t in enumerate(run.time):
        if not WINDOW[0] <= t <= WINDOW[1]:
            continue
        desired = trajectory.sample(float(t))
        result = controller.step(run.joint_positions[k], desired, DT, run.joint_velocities[k - 1])
        scaled = 0.0 < result.task_scales[1] < 1.0
        if scaled and len(result.saturated) > most:
            best, most = k, len(result.saturated)
    k = best if best >= 0 else int(np.searchsorted(run.time, 6.0))
    return (
        run.joint_positions[k].copy(),
        trajectory.sample(float(run.time[k])),
        run.joint_velocities[k - 1].copy(),
        k,
    )


def pink_solver(
    chain: SerialChain, q: FloatArray, desired: TrajectorySample
) -> Callable[[], object] | None:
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
            chain.lower[j : j + 1],
            chain.upper[j : j + 1],
        )
    tool = pin.SE3(chain.tool[:3, :3].copy(), chain.tool[:3, 3].copy())
    model.addFrame(pin.Frame("tool", parent, tool, pin.FrameType.OP_FRAME))
    data = model.createData()
    configuration = pink.Configuration(model, data, q.copy())
    task = FrameTask("tool", position_cost=1.0, orientation_cost=1e-2)
    task.set_target(pin.SE3(desired.rotation.copy(), desired.position.copy()))
    limits = [ConfigurationLimit(model), VelocityLimit(model)]

    def solve() -> object:
        return pink.solve_ik(configuration, [task], DT, solver="daqp", limits=limits)

    return solve


def main() -> None:
    """Measure every case and print medians, p90 and ratios to the compiled step."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20000, help="calls timed per case")
    rounds = parser.parse_args().rounds

    chain = right_arm(HumanoidDimensions(), theta1_limited=True).with_limits(
        velocity_limits=np.full(7, V_MAX)
    )
    controller = ClikController(
        chain, solver="sns", gains=parameters.GAINS_KP2, priorities=("position", "orientation")
    )
    q, desired, previous, k = bound_state(controller)
    compiled = CompiledController(controller)
    reference_joints = q.copy()

    def step() -> object:
        reference_joints[:] = q
        return compiled.step(q, desired, reference_joints, DT, previous)

    result = controller.step(q, desired, DT, previous)
    fast = compiled.step(q, desired, reference_joints, DT, previous)
    print(
        f"state: Set 2 SNS run, t = {desired.time:.2f} s (sample {k}), "
        f"{len(result.saturated)} joints saturated {list(result.saturated)}, task scales "
        f"{np.round(result.task_scales, 3).tolist()}; compiled vs numpy: "
        f"{np.max(np.abs(fast - result.joint_velocity)):.1e} rad/s"
    )
    matrix = jacobian(chain, q)
    task = desired.twist + controller.gains * np.concatenate(
        [result.position_error, result.orientation_error]
    )
    lower, upper = velocity_box(q, chain.lower, chain.upper, chain.velocity_limits, DT)
    problem = SnsProblem.check(
        [(matrix[:3], task[:3]), (matrix[3:], task[3:])], lower, upper, None, 1e-2, 1e-3
    )
    hessian, gradient = weighted_qp_matrices(problem, np.array([POSITION_WEIGHT, 1.0]), 1e-9)
    no_rows = np.zeros((0, 7))

    def qp() -> object:
        import daqp

        return daqp.solve(hessian, gradient, no_rows, upper, lower)

    cases: list[tuple[str, Callable[[], object] | None]] = [
        ("pyclik compiled step (fused)", step),
        ("daqp on the same QP", qp),
        ("pyclik numpy reference step", lambda: controller.step(q, desired, DT, previous)),
        ("pink solve_ik (daqp)", pink_solver(chain, q, desired)),
    ]
    try:
        import daqp  # noqa: F401
    except ImportError:
        cases[1] = ("daqp on the same QP", None)
    print(f"{'case':34s} {'median µs':>10s} {'p90 µs':>9s} {'÷ compiled':>11s}")
    base: float | None = None
    for name, call in cases:
        if call is None:
            print(f"{name:34s} not installed")
            continue
        slow = "pink" in name or "numpy" in name
        median, p90 = timings(call, max(1, rounds // 10) if slow else rounds)
        base = base if base is not None else median
        print(f"{name:34s} {median:10.2f} {p90:9.2f} {median / base:10.1f}×")


if __name__ == "__main__":
    main()
