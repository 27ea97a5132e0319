"""The 14-joint dual-arm stack step, SNS and QP, beside the single-arm compiled SNS step.

The stack: the paper's humanoid with both arms limited (±2 rad, the hard runs' 1 rad/s),
level 1 both tools' poses (12 rows), level 2 a posture (14 rows), the joint box hard over
both; at seeded random configurations with targets a few centimetres off. Printed side by
side in one run, medians over rounds:

- ``SNS, CompiledStack.step from Python``: one call, the arrays checked as a loop pays;
- ``SNS, compiled loop``: the dispatch module's ``sns_step`` in a numba loop, per step;
- ``QP, ...``: the same two for ``CompiledStack(stack, solver="qp")`` (the numba
  active-set kernel, warm-started from the last step), and ``QP, compiled terms + daqp``:
  the same ``(H, f)`` and box assembled compiled and solved by daqp from Python, as the
  compiled QP did before its kernel;
- ``numpy reference``: :meth:`pyclik.stack.Stack.solve`;
- ``SNS, ... alone``: the two solvers the step takes on the stack's rows, so that what the
  stack adds to them shows: the general :func:`~pyclik.control.compiled_sns.sns_kernel`
  and :func:`~pyclik.stack.null_space.null_space_sns`, the route the step takes first;
- ``single arm, CompiledController.step``: today's compiled SNS step, one arm, one 6-row
  level, for scale.

Then the ratios the goals are stated in (QP over SNS, the stack over the single arm).

``--dispatch`` also measures how the step reaches the tasks' kernels, each way in fresh
processes with an empty numba cache (``cold``: everything compiled) and then again with
that cache (``warm``: what a later process compiles): the generated if/elif of
:mod:`pyclik.stack.dispatch` and ``numba.literal_unroll`` over a tuple of (kernel, task)
pairs, one specialisation per stack composition.

Run ``python benchmarks/bench_stack.py [--dispatch]`` (``--rounds 50 --no-write`` for a
smoke test); the tables are written into ``docs/architecture.md``, sections
``bench_stack`` and (``--dispatch``) ``bench_stack_dispatch``. The machine is shared and
noisy: quote medians.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import literal_unroll

from pyclik._benchmark_page import (
    ARCHITECTURE_PAGE,
    add_page_arguments,
    median_us,
    open_section,
)
from pyclik._jit import jit
from pyclik.control.compiled import CompiledController
from pyclik.control.compiled_sns import sns_kernel
from pyclik.control.controller import ClikController
from pyclik.control.qp import INFINITY
from pyclik.geometry.rotations import so3_exp
from pyclik.limits import JointBox
from pyclik.paper import GAINS_KP2, ellipse_trajectory
from pyclik.paper.humanoid import humanoid_arm
from pyclik.robot.configuration import Configuration
from pyclik.robot.tree import KinematicTree
from pyclik.stack import Stack
from pyclik.stack import _dispatch as builtin_dispatch
from pyclik.stack import kernels as stack_kernels
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.kernels import QpInt, qp_buffer_sizes
from pyclik.stack.null_space import null_space_sns, workspace_size
from pyclik.stack.packing import PackedStack
from pyclik.tasks import FrameTask, PostureTask
from pyclik.tasks.base import registered_kinds
from pyclik.typing import FloatArray, IntArray

DT = 0.01

LOOP_CHUNK = 10
"""Steps per compiled loop of :func:`loop_us`."""


def dual_arm_tree() -> KinematicTree:
    """The humanoid's two arms on the torso, each joint within ±2 rad and 1 rad/s."""
    arms = [
        humanoid_arm(side).with_limits(
            lower=np.full(7, -2.0), upper=np.full(7, 2.0), velocity_limits=np.full(7, 1.0)
        )
        for side in ("right", "left")
    ]
    return KinematicTree.from_chains(
        arms, name="humanoid", base="torso", tool_frames=["right_tool", "left_tool"]
    )


def dual_arm_stack(tree: KinematicTree, q: FloatArray, rng: np.random.Generator) -> Stack:
    """Both tools' poses a few centimetres and degrees off, then a posture; the joint box."""
    at = Configuration(tree, q)
    hands = []
    for frame in ("right_tool", "left_tool"):
        target = at.frame_pose(frame).copy()
        target[:3, 3] += 0.03 * rng.normal(size=3)
        target[:3, :3] = so3_exp(0.05 * rng.normal(size=3)) @ target[:3, :3]
        hands.append(FrameTask(frame, target, gain=GAINS_KP2))
    posture = PostureTask(tree, gain=0.5)
    return Stack(tree, [hands, [posture]], limits=[JointBox()])


@jit
def _stack_loop(
    ints: IntArray,
    floats: FloatArray,
    work: FloatArray,
    q: FloatArray,
    zeros: FloatArray,
    velocity: FloatArray,
    outputs: FloatArray,
    saturated_by: IntArray,
    rounds: int,
) -> float:
    """``rounds`` stack steps in a compiled loop; returns a checksum so nothing is elided."""
    total = 0.0
    for _ in range(rounds):
        builtin_dispatch.sns_step(
            ints, floats, work, q, zeros, q, DT, velocity, outputs, saturated_by
        )
        total += velocity[0]
    return total


@jit
def _qp_loop(
    ints: IntArray,
    floats: FloatArray,
    work: FloatArray,
    q: FloatArray,
    zeros: FloatArray,
    velocity: FloatArray,
    outputs: FloatArray,
    saturated_by: IntArray,
    qp_floats: FloatArray,
    qp_ints: IntArray,
    rounds: int,
) -> float:
    """``rounds`` QP steps of the stack in a compiled loop; a checksum, as :func:`_stack_loop`."""
    total = 0.0
    for _ in range(rounds):
        builtin_dispatch.qp_step(
            ints, floats, work, q, zeros, q, DT, velocity, outputs, saturated_by, qp_floats, qp_ints
        )
        total += velocity[0]
    return total


def loop_us(compiled: CompiledStack, q: FloatArray, rounds: int) -> float:
    """Per-step time [µs] of the stack's ``sns_step`` or ``qp_step`` in a compiled loop.

    The median over loops of :data:`LOOP_CHUNK` steps: on a shared machine one long loop
    is preempted by other processes, which a median over short ones leaves out.
    """
    packed = compiled.packed
    arguments = (
        packed.ints,
        packed.floats,
        packed.work,
        q,
        np.zeros(q.shape[0]),
        np.empty(q.shape[0]),
        np.zeros(packed.outputs.size),
        np.full(q.shape[0], -1, dtype=np.int64),
    )
    if compiled.solver == "qp":
        # The stack's buffers, warm-started as CompiledStack's: no rows G v <= h here.
        float_size, int_size = qp_buffer_sizes(q.shape[0], 0)
        buffers = (np.zeros(float_size), np.zeros(int_size, dtype=np.int64))
        buffers[1][QpInt.WARM_START] = 1
        return median_us(lambda: _qp_loop(*arguments, *buffers, LOOP_CHUNK), rounds) / LOOP_CHUNK
    return median_us(lambda: _stack_loop(*arguments, LOOP_CHUNK), rounds) / LOOP_CHUNK


def daqp_call(compiled: CompiledStack, q: FloatArray) -> Callable[[], FloatArray]:
    """A QP step as the compiled stack took it before its kernel, daqp from Python.

    The compiled ``(H, f)`` and box (``qp_terms``), then ``daqp.solve``.
    """
    import daqp

    packed = compiled.packed
    n_v = q.shape[0]
    hessian = np.zeros((n_v, n_v))
    gradient = np.zeros(n_v)
    bounds = np.zeros((2, n_v))
    outputs = np.zeros(packed.outputs.size)
    zeros = np.zeros(n_v)
    no_rows = np.zeros((0, n_v))
    columns = np.zeros(n_v, dtype=np.int64)

    def step() -> FloatArray:
        builtin_dispatch.qp_terms(
            packed.ints,
            packed.floats,
            packed.work,
            q,
            zeros,
            q,
            DT,
            hessian,
            gradient,
            bounds[0],
            bounds[1],
            outputs,
            columns,
        )
        solution, _, exit_flag, _ = daqp.solve(
            hessian,
            gradient,
            no_rows,
            np.clip(bounds[1], -INFINITY, INFINITY),
            np.clip(bounds[0], -INFINITY, INFINITY),
        )
        if exit_flag != 1:
            raise RuntimeError(f"daqp: exit flag {exit_flag}, expected 1")
        result: FloatArray = np.clip(solution, bounds[0], bounds[1])
        return result

    return step


# -- dispatch by literal_unroll: the alternative measured against the generated if/elif ----


@jit
def _unrolled_step(
    ints: IntArray,
    floats: FloatArray,
    work: FloatArray,
    q: FloatArray,
    previous_velocity: FloatArray,
    box_position: FloatArray,
    dt: float,
    joint_velocity: FloatArray,
    outputs: FloatArray,
    saturated_by: IntArray,
    fills: Any,
) -> bool:
    """The stack step with one inlined ``fill`` per task, chosen at compile time."""
    views = stack_kernels.carve_step(ints, floats, work, q.shape[0])
    kinematics, table, task_ints, task_floats, jacobian, error = stack_kernels.begin(ints, views, q)
    for entry in literal_unroll(fills):
        fill, t = entry
        _, numbers, values, rows, errors = stack_kernels.task_rows(
            t, table, task_ints, task_floats, jacobian, error
        )
        fill(kinematics, numbers, values, rows, errors)
    return stack_kernels.finish_sns(
        ints,
        views,
        q,
        previous_velocity,
        box_position,
        dt,
        joint_velocity,
        outputs,
        saturated_by,
    )


def unrolled_call(packed: PackedStack) -> Callable[[FloatArray], FloatArray]:
    """A step by :func:`_unrolled_step` for ``packed``'s tasks."""
    fills = tuple(
        (importlib.import_module(dict(_kinds())[task.kind]).fill, np.int64(t))
        for t, task in enumerate(packed.stack.tasks)
    )
    n_v = packed.stack.tree.n_v
    outputs = np.zeros(packed.outputs.size)
    saturated_by = np.full(n_v, -1, dtype=np.int64)
    zeros = np.zeros(n_v)

    def step(q: FloatArray) -> FloatArray:
        velocity = np.empty(n_v)
        _unrolled_step(
            packed.ints,
            packed.floats,
            packed.work,
            q,
            zeros,
            q,
            DT,
            velocity,
            outputs,
            saturated_by,
            fills,
        )
        return velocity

    return step


def _kinds() -> tuple[tuple[str, str], ...]:
    return registered_kinds()


def dispatch_child(variant: str, rounds: int) -> None:
    """One variant in this process: the first step's time (its compile) and the median."""
    rng = np.random.default_rng(0)
    tree = dual_arm_tree()
    q = rng.uniform(-1.0, 1.0, tree.n_q)
    stack = dual_arm_stack(tree, q, rng)
    start = time.perf_counter()
    compiled = CompiledStack(stack)
    if variant == "if/elif":
        first = compiled.step(q, DT)
        step: Callable[[FloatArray], FloatArray] = lambda x: compiled.step(x, DT)  # noqa: E731
    else:
        step = unrolled_call(compiled.packed)
        first = step(q)
    compile_s = time.perf_counter() - start
    reference = stack.solve(Configuration(tree, q), DT).joint_velocity
    print(
        json.dumps(
            {
                "compile_s": compile_s,
                "median_us": median_us(lambda: step(q), rounds),
                "error": float(np.max(np.abs(first - reference))),
            }
        )
    )


def measure_dispatch(rounds: int) -> str:
    """Each variant cold (empty cache) then warm (its cache), in fresh processes: a table."""
    lines = [
        "| dispatch | cold compile (empty numba cache) | warm start (a later process) "
        "| step from Python | vs numpy |",
        "| --- | --- | --- | --- | --- |",
    ]
    for variant in ("if/elif", "literal_unroll"):
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYCLIK_CACHE_DIR": cache}
            runs = []
            for _ in range(2):
                done = subprocess.run(
                    [sys.executable, __file__, "--child", variant, "--rounds", str(rounds)],
                    capture_output=True,
                    text=True,
                    check=True,
                    env=env,
                    timeout=1800,
                )
                runs.append(json.loads(done.stdout.splitlines()[-1]))
        cold, warm = runs
        lines.append(
            f"| {variant} | {cold['compile_s']:.1f} s | {warm['compile_s']:.2f} s "
            f"| {warm['median_us']:.1f} µs | {max(cold['error'], warm['error']):.1e} rad/s |"
        )
    return "\n".join(lines)


def step_table(
    scales: object, rounds: int, cases: dict[str, float], agreements: tuple[float, float]
) -> str:
    """The step's cases, the ratios the goals are stated in and the agreements, in Markdown.

    Args:
        scales: The SNS step's level scales at the measured state.
        rounds: Rounds per median.
        cases: Median [µs] per case.
        agreements: Largest difference [rad/s] of the compiled SNS and QP steps from the
            numpy reference.
    """
    lines = [
        f"14-joint dual-arm stack: 2 levels (12 + 14 rows), joint box; scales {scales}; "
        f"medians over {rounds:,} rounds.",
        "",
        "| case | median |",
        "| --- | ---: |",
    ]
    lines += [f"| {name} | {value:.2f} µs |" for name, value in cases.items()]
    lines += ["", "| ratio | value |", "| --- | ---: |"]
    for label, numerator, denominator in (
        (
            "QP / SNS, from Python",
            "QP, CompiledStack.step from Python",
            "SNS, CompiledStack.step from Python",
        ),
        ("QP / SNS, compiled loop", "QP, compiled loop", "SNS, compiled loop"),
        (
            "QP, daqp route / kernel, from Python",
            "QP, compiled terms + daqp from Python",
            "QP, CompiledStack.step from Python",
        ),
        (
            "SNS stack / single arm, from Python",
            "SNS, CompiledStack.step from Python",
            "single arm, CompiledController.step",
        ),
    ):
        lines.append(f"| {label} | {cases[numerator] / cases[denominator]:.2f}× |")
    sns, qp = agreements
    lines += [
        "",
        f"SNS compiled step vs numpy reference: {sns:.1e} rad/s; QP compiled step vs numpy "
        f"reference (daqp): {qp:.1e} rad/s.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Print and write the step's cases side by side, then (``--dispatch``) the dispatch's."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2000)
    parser.add_argument("--dispatch", action="store_true", help="measure the dispatch too")
    parser.add_argument("--child", choices=("if/elif", "literal_unroll"), help=argparse.SUPPRESS)
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    if args.child:
        dispatch_child(args.child, args.rounds)
        return
    command = "python benchmarks/bench_stack.py"
    section = open_section(
        args, "bench_stack", command, argv, page=ARCHITECTURE_PAGE, packages=("daqp",)
    )
    dispatch_section = (
        open_section(
            args, "bench_stack_dispatch", command, argv, page=ARCHITECTURE_PAGE, packages=("daqp",)
        )
        if args.dispatch
        else None
    )
    rng = np.random.default_rng(0)
    tree = dual_arm_tree()
    q = rng.uniform(-1.0, 1.0, tree.n_q)
    stack = dual_arm_stack(tree, q, rng)
    compiled = CompiledStack(stack)
    compiled_qp = CompiledStack(stack, solver="qp")
    at = Configuration(tree, q)
    reference = stack.solve(at, DT)
    reference_qp = stack.solve(at, DT, solver="qp")
    rows = stack.stacked_rows(at)
    jacobian = np.ascontiguousarray(rows.jacobian)
    velocity = rows.velocity.copy()
    ends = np.array(rows.level_ends, dtype=np.int64)
    lower, upper = stack.limits_at(at, DT, np.zeros(tree.n_v), q)[0]
    outputs = (np.empty(14), np.empty(3), np.empty(14, dtype=np.int64), np.empty(3))
    secondary = np.zeros(14)
    null_space_scratch = np.zeros(workspace_size(14, 14, 2))

    arm = humanoid_arm("right").with_limits(velocity_limits=np.full(7, 1.0))
    single = CompiledController(ClikController(arm, solver="sns", gains=GAINS_KP2))
    q_arm = q[:7].copy()
    sample = ellipse_trajectory().sample(1.0)

    cases = {
        "SNS, CompiledStack.step from Python": median_us(lambda: compiled.step(q, DT), args.rounds),
        "SNS, compiled loop": loop_us(compiled, q, args.rounds),
        "QP, CompiledStack.step from Python": median_us(
            lambda: compiled_qp.step(q, DT), args.rounds
        ),
        "QP, compiled loop": loop_us(compiled_qp, q, args.rounds),
        "QP, compiled terms + daqp from Python": median_us(daqp_call(compiled_qp, q), args.rounds),
        "SNS, numpy reference": median_us(lambda: stack.solve(at, DT), args.rounds // 10),
        "QP, numpy reference (daqp)": median_us(
            lambda: stack.solve(at, DT, solver="qp"), args.rounds // 10
        ),
        "SNS, the general kernel alone on the stack's rows": median_us(
            lambda: sns_kernel(
                jacobian, velocity, ends, lower, upper, secondary, False, 1e-2, 1e-3, 0, *outputs
            ),
            args.rounds,
        ),
        "SNS, the null-space route alone on the stack's rows": median_us(
            lambda: null_space_sns(
                jacobian,
                velocity,
                ends,
                lower,
                upper,
                secondary,
                False,
                1e-2,
                1e-3,
                0,
                *outputs,
                null_space_scratch,
            ),
            args.rounds,
        ),
        "single arm, CompiledController.step": median_us(
            lambda: single.step(q_arm, sample, None, DT), args.rounds
        ),
    }
    agreement = float(np.max(np.abs(compiled.step(q, DT) - reference.joint_velocity)))
    agreement_qp = float(np.max(np.abs(compiled_qp.step(q, DT) - reference_qp.joint_velocity)))
    scales = compiled.last.level_scales
    section.publish(step_table(scales, args.rounds, cases, (agreement, agreement_qp)))
    if dispatch_section is not None:
        dispatch_section.publish(
            measure_dispatch(args.rounds),
            "Fresh processes: cold with an empty numba cache, warm a later process.",
        )


if __name__ == "__main__":
    main()
