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

Then the floor under the step, in the same run: numba's dispatch of a function with the
step's arguments (and with the 21 it took before they were packed), the shape checks, the
soft compiled step (DLS) from Python, and, timed inside compiled loops (no dispatch), FK
with the Jacobian, the SNS solve alone and the whole SNS step. Last, the batch throughput
of SNS on claim 3's hard task (:func:`pyclik.stress.sns_throughput`, ``--runs`` arms).

Run ``python benchmarks/bench_hard_limits.py`` (``--rounds 20 --runs 100 --no-write`` for
a smoke test); the tables are written into ``docs/benchmarks.md``, section
``bench_hard_limits``. The machine is shared and noisy: quote medians and ratios, not
single timings.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik._jit import jit
from pyclik._validation import is_kernel_array
from pyclik.control.bounds import velocity_box
from pyclik.control.compiled import (
    DIAGNOSTICS_SIZE,
    MAX_LEVELS,
    CompiledController,
    forward_kinematics,
    geometric_jacobian,
    packed_hard_step,
)
from pyclik.control.compiled_sns import sns_kernel
from pyclik.control.controller import ClikController
from pyclik.control.qp import weighted_qp_matrices
from pyclik.control.sns import SnsProblem
from pyclik.paper import parameters
from pyclik.paper.humanoid import HumanoidDimensions
from pyclik.paper.runs import right_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import jacobian
from pyclik.sim.simulation import simulate
from pyclik.stress import sns_throughput
from pyclik.trajectory.pose import TrajectorySample
from pyclik.typing import FloatArray

DT = 1.0 / parameters.RATE_HZ
V_MAX = 1.0
POSITION_WEIGHT = 1e4
WINDOW = (5.0, 7.0)

PEER_PACKAGES = ("daqp", "pin", "pin-pink")
"""The references' distributions, whose versions the tables' heading names."""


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


def looped(call: Callable[[int], object], rounds: int) -> float:
    """Median [µs] per iteration of a compiled loop ``call(iterations)``, in batches of 50.

    Short batches, so that the median skips the ones another process interrupted.
    """
    call(1)
    batches = max(5, rounds // 50)
    samples = []
    for _ in range(batches):
        started = time.perf_counter_ns()
        call(50)
        samples.append((time.perf_counter_ns() - started) / 50)
    return float(np.median(samples)) / 1e3


@jit
def _empty_14(
    a0: object,
    a1: object,
    a2: object,
    a3: object,
    a4: object,
    a5: object,
    a6: object,
    a7: object,
    a8: object,
    a9: object,
    a10: object,
    a11: object,
    a12: object,
    a13: object,
) -> bool:
    """Nothing, with as many arguments as :func:`packed_hard_step`: the dispatch alone.

    Named arguments, not ``*arguments``: numba would pack those into a tuple, which costs
    0.2 µs more than the step's dispatch.
    """
    return True


@jit
def _empty_21(
    a0: object,
    a1: object,
    a2: object,
    a3: object,
    a4: object,
    a5: object,
    a6: object,
    a7: object,
    a8: object,
    a9: object,
    a10: object,
    a11: object,
    a12: object,
    a13: object,
    a14: object,
    a15: object,
    a16: object,
    a17: object,
    a18: object,
    a19: object,
    a20: object,
) -> bool:
    """Nothing, with as many arguments as :func:`hard_clik_step` (the entry before packing)."""
    return True


@jit
def _loop_kinematics(
    placements: FloatArray, axes: FloatArray, tool: FloatArray, q: FloatArray, iterations: int
) -> None:
    frames = np.empty((q.shape[0] + 1, 3, 4))
    jacobian = np.empty((6, q.shape[0]))
    for _ in range(iterations):
        forward_kinematics(placements, axes, tool, q, frames)
        geometric_jacobian(frames, axes, jacobian)


@jit
def _loop_sns(arguments: tuple[Any, ...], iterations: int) -> None:
    for _ in range(iterations):
        sns_kernel(*arguments)


@jit
def _loop_step(arguments: tuple[Any, ...], iterations: int) -> None:
    for _ in range(iterations):
        packed_hard_step(*arguments)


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


def floor(
    compiled: CompiledController,
    soft: CompiledController,
    problem: SnsProblem,
    state: tuple[FloatArray, TrajectorySample, FloatArray],
    rounds: int,
) -> list[tuple[str, float]]:
    """Median [µs] of each piece under the step (module docstring), same state."""
    q, desired, previous = state
    chain = compiled.controller.chain
    integrated = q.copy()
    velocity = np.empty(7)
    outputs = np.zeros(DIAGNOSTICS_SIZE + MAX_LEVELS + 1)
    saturated_by = np.zeros(7, dtype=np.int64)
    packed = (
        compiled.constants,
        q,
        desired.position,
        desired.rotation,
        desired.twist,
        desired.euler,
        previous,
        integrated,
        q,
        DT,
        True,
        velocity,
        outputs,
        saturated_by,
    )
    unpacked = (*packed, *packed[:7])
    solve = (
        problem.jacobians,
        problem.velocities,
        problem.level_ends,
        problem.lower,
        problem.upper,
        problem.secondary,
        problem.has_secondary,
        problem.threshold,
        problem.max_damping_sq,
        problem.hard_levels,
        velocity,
        np.empty(3),
        saturated_by,
        np.empty(3),
    )
    shape = (7,)

    def checks() -> object:
        return [is_kernel_array(x, shape) for x in (q, integrated, previous)]

    def soft_step() -> object:
        integrated[:] = q
        return soft.step(q, desired, integrated, DT)

    kinematics = (chain.placements.copy(), chain.kernel_axes.copy(), chain.tool.copy(), q)
    return [
        (
            f"numba dispatch, {len(packed)} arguments (the step's)",
            timings(lambda: _empty_14(*packed), rounds)[0],
        ),
        (
            "numba dispatch, 21 arguments (before packing)",
            timings(lambda: _empty_21(*unpacked), rounds)[0],
        ),
        ("shape checks of q, reference, θ̇_prev", timings(checks, rounds)[0]),
        ("soft compiled step (DLS) from Python", timings(soft_step, rounds)[0]),
        ("in-kernel: FK + Jacobian", looped(lambda k: _loop_kinematics(*kinematics, k), rounds)),
        ("in-kernel: SNS solve alone", looped(lambda k: _loop_sns(solve, k), rounds)),
        ("in-kernel: whole SNS step", looped(lambda k: _loop_step(packed, k), rounds)),
    ]


def markdown(
    state: str,
    cases: list[tuple[str, tuple[float, float] | None]],
    pieces: list[tuple[str, float]],
    batch: str,
) -> str:
    """The state, the cases' table (with the batch's row) and the floor's table.

    Args:
        state: The sentence describing the measured state.
        cases: Per case its median and p90 [µs], or None if not installed; the first is
            the compiled step, the others' ratios are to it.
        pieces: The floor's pieces and their medians [µs].
        batch: The batch's throughput, as its row's value.
    """
    base = next(timing[0] for _, timing in cases if timing is not None)
    lines = [state, "", "| case | median | p90 | ÷ compiled |", "|---|---|---|---|"]
    for name, timing in cases:
        if timing is None:
            lines.append(f"| {name} | not installed | | |")
        else:
            median, p90 = timing
            lines.append(f"| {name} | {median:.2f} µs | {p90:.2f} µs | {median / base:.1f}× |")
    lines += [batch, "", "| the floor under the step, same state | median |", "|---|---|"]
    lines += [f"| {name} | {median:.2f} µs |" for name, median in pieces]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Measure every case, print medians, p90 and ratios to the compiled step, write them."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20000, help="calls timed per case")
    parser.add_argument("--runs", type=int, default=10_000, help="arms in the batch (10000)")
    add_page_arguments(parser)
    arguments = parser.parse_args(argv)
    section = open_section(
        arguments,
        "bench_hard_limits",
        "python benchmarks/bench_hard_limits.py",
        argv,
        packages=PEER_PACKAGES,
    )
    rounds = arguments.rounds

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
    state = (
        f"State: Set 2 SNS run, t = {desired.time:.2f} s (sample {k}), "
        f"{len(result.saturated)} joints saturated {list(result.saturated)}, task scales "
        f"{np.round(result.task_scales, 3).tolist()}; compiled vs numpy: "
        f"{np.max(np.abs(fast - result.joint_velocity)):.1e} rad/s."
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

    calls: list[tuple[str, Callable[[], object] | None]] = [
        ("pyclik compiled step (fused)", step),
        ("daqp on the same QP", qp),
        ("pyclik numpy reference step", lambda: controller.step(q, desired, DT, previous)),
        ("pink solve_ik (daqp)", pink_solver(chain, q, desired)),
    ]
    try:
        import daqp  # noqa: F401
    except ImportError:
        calls[1] = ("daqp on the same QP", None)
    cases = []
    for name, call in calls:
        slow = "pink" in name or "numpy" in name
        count = max(1, rounds // 10) if slow else rounds
        cases.append((name, None if call is None else timings(call, count)))

    soft = CompiledController(
        ClikController(chain, solver="dls", gains=parameters.GAINS_KP2, damping_sq=1e-3)
    )
    pieces = floor(compiled, soft, problem, (q, desired, previous), rounds)
    started = time.process_time()
    throughput = sns_throughput(arguments.runs)
    # CPU time of every thread of this process, warm-up and setup included: what the batch
    # would give on cores of its own, where other jobs share them.
    per_cpu_second = arguments.runs * 1001 / (time.process_time() - started)
    batch = (
        f"| batch SNS, claim 3's hard task, N = {arguments.runs:,} × 1,001 steps | "
        f"{throughput:,.0f} arm-steps/s ({per_cpu_second:,.0f} per CPU-second, "
        f"{2 * per_cpu_second:,.0f}/s on 2 free cores) | | |"
    )
    section.publish(markdown(state, cases, pieces, batch))


if __name__ == "__main__":
    main()
