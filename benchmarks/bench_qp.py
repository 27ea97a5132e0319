"""The numba active-set QP (pyclik.control.active_set_qp) against daqp, in one run: medians.

Two problems, each solved by
- ``kernel from Python``: :func:`~pyclik.control.active_set_qp.qp_kernel` with H, c and
  the workspace built beforehand, cold (no active set) and warm (from the active set of the
  solve before, as a control loop calls it every period);
- ``kernel in a numba loop``: the same calls timed inside a compiled loop, without
  Python's dispatch;
- ``daqp from Python``: ``daqp.solve`` on the same H, c and constraints;

1. the 7-joint CLIK problem: the paper's Set 2 (right arm on the ellipse, K_p2,
   θ1 ∈ [0, 0.05] rad, |θ̇| <= 1 rad/s, 100 Hz), position weighted 1e4 over orientation,
   δ = 1e-3, at the sample of t ∈ [5, 7] s of the QP run with the most joints at the box.
   Its baseline in the same run: the compiled SNS step from Python
   (:meth:`~pyclik.control.compiled.CompiledController.step`, the fused FK, Jacobian, box,
   SNS and integration), and the least-squares front
   (:func:`~pyclik.control.active_set_qp.least_squares_qp_kernel`: H and c built, then
   solved) from Python;
2. a 14-joint, two-level problem of dual-arm size: both arms of the humanoid at a seeded
   random configuration, both hands' positions weighted 1e4 over both orientations (12
   rows), a velocity box, and 20 general rows ``G θ̇ <= h`` of which about a quarter bind.

Run ``python benchmarks/bench_qp.py`` (``--rounds 2000 --no-write`` for a smoke test); the
tables are written into ``docs/benchmarks.md``, section ``bench_qp``. The machine is shared
and noisy: quote medians and ratios, not single timings.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import daqp
import numpy as np

from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik._benchmark_page import median_us as page_median_us
from pyclik._jit import jit
from pyclik.control.active_set_qp import (
    DEFAULT_MAX_ITERATIONS,
    QpStatus,
    least_squares_qp_kernel,
    least_squares_workspace_sizes,
    qp_kernel,
    workspace_sizes,
)
from pyclik.control.bounds import velocity_box
from pyclik.control.compiled import CompiledController
from pyclik.control.controller import ClikController
from pyclik.control.qp import INFINITY, weighted_qp_matrices
from pyclik.control.sns import SnsProblem
from pyclik.paper import parameters
from pyclik.paper.humanoid import HumanoidDimensions, humanoid_arm
from pyclik.paper.runs import right_arm
from pyclik.robot.kinematics import jacobian
from pyclik.sim.simulation import simulate
from pyclik.typing import FloatArray

DT = 1.0 / parameters.RATE_HZ
POSITION_WEIGHT = 1e4
DAMPING = 1e-3
WINDOW = (5.0, 7.0)


def median_us(call: Callable[[], object], rounds: int) -> float:
    """Median [µs] of ``rounds`` calls, after as many untimed ones (100 at most)."""
    return page_median_us(call, rounds, warm_up=min(rounds, 100))


def looped_us(call: Callable[[int], object], rounds: int) -> float:
    """Median [µs] per iteration of a compiled loop ``call(iterations)``, in batches of 50.

    Short batches, so that the median skips the ones another process interrupted.
    """
    call(1)
    samples = []
    for _ in range(max(5, rounds // 50)):
        started = time.perf_counter_ns()
        call(50)
        samples.append((time.perf_counter_ns() - started) / 50)
    return float(np.median(samples)) / 1e3


@jit
def _loop_kernel(arguments: tuple[Any, ...], iterations: int) -> None:
    for _ in range(iterations):
        qp_kernel(*arguments)


@dataclass(frozen=True)
class Qp:
    """``min ½ xᵀHx + cᵀx`` s.t. ``lower <= x <= upper``, ``G x <= h``."""

    name: str
    hessian: FloatArray
    gradient: FloatArray
    lower: FloatArray
    upper: FloatArray
    rows: FloatArray
    limits: FloatArray

    def kernel_arguments(self, warm: bool) -> tuple[Any, ...]:
        """The arguments of :func:`qp_kernel`, outputs and workspace included."""
        n, m = self.gradient.size, self.limits.size
        float_size, int_size = workspace_sizes(n, m)
        active = np.zeros(n + m, dtype=np.int64)
        arguments = (
            self.hessian,
            self.gradient,
            self.lower,
            self.upper,
            self.rows,
            self.limits,
            0,
            warm,
            DEFAULT_MAX_ITERATIONS,
            np.empty(n),
            np.empty(n + m),
            active,
            np.empty(float_size),
            np.empty(int_size, dtype=np.int64),
        )
        # A warm start from the optimal active set, which the cold solve leaves in `active`.
        qp_kernel(*arguments[:7], False, *arguments[8:])
        return arguments

    def daqp(self) -> tuple[FloatArray, float, int, dict[str, Any]]:
        """The x, objective, exit flag and information that daqp gives on the same problem."""
        return daqp.solve(  # type: ignore[no-any-return]
            self.hessian,
            self.gradient,
            self.rows,
            np.concatenate([np.minimum(self.upper, INFINITY), self.limits]),
            np.concatenate(
                [np.maximum(self.lower, -INFINITY), np.full(self.limits.size, -INFINITY)]
            ),
        )


def clik_problem() -> tuple[Qp, SnsProblem, Callable[[], object]]:
    """Problem 1, its stacked tasks, and the compiled SNS step of the same state."""
    chain = right_arm(HumanoidDimensions(), theta1_limited=True).with_limits(
        velocity_limits=np.ones(7)
    )

    def controller(solver: str, **settings: Any) -> ClikController:
        return ClikController(
            chain,
            solver=solver,
            gains=parameters.GAINS_KP2,
            priorities=("position", "orientation"),
            damping_sq=DAMPING,
            **settings,
        )

    qp = controller("qp", task_weights=(POSITION_WEIGHT, 1.0))
    trajectory = parameters.ellipse_trajectory()
    run = simulate(qp, trajectory)
    best, most = int(np.searchsorted(run.time, 6.0)), -1
    for k, t in enumerate(run.time):
        if WINDOW[0] <= t <= WINDOW[1]:
            step = qp.step(
                run.joint_positions[k], trajectory.sample(float(t)), DT, run.joint_velocities[k - 1]
            )
            if len(step.saturated) > most:
                best, most = k, len(step.saturated)
    q, previous = run.joint_positions[best], run.joint_velocities[best - 1]
    desired = trajectory.sample(float(run.time[best]))
    result = qp.step(q, desired, DT, previous)
    matrix = jacobian(chain, q)
    task = desired.twist + qp.gains * np.concatenate(
        [result.position_error, result.orientation_error]
    )
    lower, upper = velocity_box(q, chain.lower, chain.upper, chain.velocity_limits, DT)
    tasks = SnsProblem.check(
        [(matrix[:3], task[:3]), (matrix[3:], task[3:])], lower, upper, None, 1.0, 0.0
    )
    hessian, gradient = weighted_qp_matrices(tasks, np.array([POSITION_WEIGHT, 1.0]), DAMPING)
    problem = Qp(
        f"7-joint CLIK, t = {desired.time:.2f} s",
        hessian,
        gradient,
        lower,
        upper,
        np.zeros((0, 7)),
        np.zeros(0),
    )
    compiled = CompiledController(controller("sns"))
    integrated = q.copy()

    def sns_step() -> object:
        integrated[:] = q
        return compiled.step(q, desired, integrated, DT, previous)

    return problem, tasks, sns_step


def dual_arm_problem(seed: int = 14) -> Qp:
    """Problem 2 (module docstring), seeded."""
    rng = np.random.default_rng(seed)
    arms = [humanoid_arm("right"), humanoid_arm("left")]
    jacobians = [jacobian(arm, rng.uniform(-1.0, 1.0, 7)) for arm in arms]
    stacked = np.zeros((12, 14))
    for side, matrix in enumerate(jacobians):
        stacked[3 * side : 3 * side + 3, 7 * side : 7 * side + 7] = matrix[:3]
        stacked[6 + 3 * side : 9 + 3 * side, 7 * side : 7 * side + 7] = matrix[3:]
    wanted = rng.normal(scale=0.6, size=12)
    tasks = SnsProblem.check(
        [(stacked[:6], wanted[:6]), (stacked[6:], wanted[6:])], -0.5, 0.5, None, 1.0, 0.0
    )
    hessian, gradient = weighted_qp_matrices(tasks, np.array([POSITION_WEIGHT, 1.0]), DAMPING)
    # A point inside the box that the rows cut off from the minimum: a quarter of them
    # pass 0.05 beyond it, the rest 0.3 beyond, so that some bind and the rest do not.
    inside = 0.8 * np.clip(np.linalg.solve(hessian, -gradient), -0.5, 0.5)
    rows = rng.normal(size=(20, 14))
    rows /= np.linalg.norm(rows, axis=1, keepdims=True)
    margins = np.where(np.arange(20) % 4 == 0, 0.05, 0.3)
    return Qp(
        "14-joint dual arm, 12 rows + box + 20 rows",
        hessian,
        gradient,
        np.full(14, -0.5),
        np.full(14, 0.5),
        rows,
        rows @ inside + margins,
    )


def report(problem: Qp, rounds: int, baseline: list[tuple[str, float, str]] | None = None) -> str:
    """Time every way to solve ``problem``: a sentence and a Markdown table of medians.

    Args:
        problem: The QP.
        rounds: Calls timed per case.
        baseline: Cases measured elsewhere on the same state, with their median [µs] and
            a note, appended to the table.
    """
    cold = problem.kernel_arguments(warm=False)
    warm = problem.kernel_arguments(warm=True)
    x, _, flag, info = problem.daqp()
    status, iterations = qp_kernel(*cold)
    agreement = float(np.max(np.abs(cold[9] - x)))
    bounds = int(np.count_nonzero(cold[11][: problem.gradient.size]))
    rows = int(np.count_nonzero(cold[11][problem.gradient.size :]))
    cases = [
        ("kernel from Python, cold", median_us(lambda: qp_kernel(*cold), rounds), ""),
        ("kernel from Python, warm", median_us(lambda: qp_kernel(*warm), rounds), ""),
        ("kernel in a numba loop, cold", looped_us(lambda k: _loop_kernel(cold, k), rounds), ""),
        ("kernel in a numba loop, warm", looped_us(lambda k: _loop_kernel(warm, k), rounds), ""),
        ("daqp from Python", median_us(problem.daqp, rounds), ""),
        *(baseline or []),
    ]
    reference = cases[0][1]
    lines = [
        f"{problem.name}: {QpStatus(status).name}, {bounds} bounds and {rows} rows active, "
        f"{iterations} steps cold, {qp_kernel(*warm)[1]} warm; daqp: exit flag {flag}, "
        f"{info['iterations']} iterations; max |x − x_daqp| = {agreement:.1e}.",
        "",
        "| case | median | ÷ kernel cold |",
        "| --- | ---: | ---: |",
    ]
    for name, median, note in cases:
        lines.append(f"| {name} | {median:.2f} µs | {median / reference:.2f}×{note} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Measure both problems, print the tables and write them into the docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20000, help="calls timed per case")
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(
        args, "bench_qp", "python benchmarks/bench_qp.py", argv, packages=("daqp",)
    )
    rounds = args.rounds
    clik, tasks, sns_step = clik_problem()
    n = clik.gradient.size
    float_size, int_size = least_squares_workspace_sizes(n)
    front = (
        tasks.jacobians,
        tasks.velocities,
        tasks.level_ends,
        np.array([POSITION_WEIGHT, 1.0]),
        DAMPING,
        tasks.lower,
        tasks.upper,
        True,
        DEFAULT_MAX_ITERATIONS,
        np.empty(n),
        np.zeros(n, dtype=np.int64),
        np.empty(float_size),
        np.empty(int_size, dtype=np.int64),
    )
    sns = median_us(sns_step, rounds)
    front_median = median_us(lambda: least_squares_qp_kernel(*front), rounds)
    baseline = [
        ("compiled SNS step from Python (fused)", sns, ""),
        (
            "least-squares front from Python, warm",
            front_median,
            f" ({front_median / sns:.2f}× the SNS step)",
        ),
    ]
    section.publish(
        f"{report(clik, rounds, baseline)}\n\n{report(dual_arm_problem(), rounds)}",
        f"Medians over {rounds:,} calls.",
    )


if __name__ == "__main__":
    main()
