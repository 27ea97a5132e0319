"""Where the shipped whole-body scenario's compiled step spends its time, part by part.

The scenario is ``pyclik/data/talos_wholebody.yaml`` (``pyclik wholebody``, the Talos
problem of ``benchmarks/bench_tasks.py``): its stack, loaded by
:func:`~pyclik.config.load_tree_simulation`, run closed loop from its q0 on the ideal plant
for ``--steps`` periods, SNS and the QP. Each part is then timed once at each of the run's
own states, the targets moved to that state's time first (outside the timing), and the
median printed:

- the step's forward pass alone (the joints and the frames its kernels read,
  :func:`~pyclik.stack.packing.pass_frames`), then the dispatch module's ``fill_tasks``
  (the pass, the tasks' rows, the polygon's rows);
- SNS: ``sns_step`` (everything but the Python wrapper's checks), the same with the
  curvature compensation off, and ``CompiledStack.step``; then the null-space route
  (:func:`~pyclik.stack.null_space.null_space_sns`) on the step's weighted rows, on its
  first 1, 2, … levels, and the general kernel (``sns_kernel``) on all of them, at the
  states where SNS held no polygon row (the route's rounds are then one);
- the QP: ``qp_terms`` (the rows, the curvature's second pass, the weights, the box, ``H``
  and ``f``), ``qp_step`` (with the active-set solve) and ``CompiledStack.step``.

Run ``python benchmarks/bench_wholebody_parts.py [--steps 1000]``; the machine is shared and
noisy: quote medians. A first run compiles the kernels it calls from Python (a minute).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pyclik.config import TreeSimulationSetup, load_tree_simulation
from pyclik.control.compiled_sns import sns_kernel
from pyclik.paper.wholebody import SCENARIO
from pyclik.robot import tree_kernels
from pyclik.stack import kernels
from pyclik.stack.compiled import CompiledStack
from pyclik.stack.null_space import null_space_sns
from pyclik.stack.packing import pass_frames
from pyclik.typing import FloatArray

WARM_UP = 20
"""Steps of the run left out of every median (compilation, caches)."""

State = tuple[float, FloatArray, FloatArray]
"""A step of the run: its time [s], q and the last period's v."""

Part = Callable[[FloatArray, FloatArray], object]
"""A timed call at q, given the last period's v."""


def run(setup: TreeSimulationSetup, solver: str, steps: int) -> tuple[CompiledStack, list[State]]:
    """The scenario's closed loop with ``solver``: its compiled stack and every step's state."""
    stack = setup.stack
    tree = stack.tree
    dt = 1.0 / setup.rate_hz
    compiled = CompiledStack(stack, solver)
    q, previous = setup.q0.copy(), np.zeros(tree.n_v)
    states = []
    for k in range(steps):
        compiled.packed.update(k * dt)
        velocity = compiled.step(q, dt, previous)
        states.append((k * dt, q.copy(), previous.copy()))
        q, previous = tree.integrate(q, velocity * dt), velocity
    return compiled, states[WARM_UP:]


def median_us(compiled: CompiledStack, states: list[State], call: Part) -> float:
    """Median [µs] of one ``call`` per state, the targets moved to its time first."""
    samples = []
    for t, q, previous in states:
        compiled.packed.update(t)
        started = time.perf_counter_ns()
        call(q, previous)
        samples.append(time.perf_counter_ns() - started)
    return float(np.median(samples)) / 1e3


def row_parts(compiled: CompiledStack, dt: float) -> dict[str, Part]:
    """The step's forward pass alone (the frames it reads), and with the tasks' and limits' rows."""
    tree = compiled.stack.tree
    packed = compiled.packed
    joint_poses = np.zeros((tree.joint_count + 1, 4, 4))
    frame_poses = np.zeros((len(tree.frame_names), 4, 4))
    placements = tree.joint_placements.reshape(-1, 4, 4)
    axes = tree.kernel_axes.reshape(-1, 4)
    frame_placements = tree.frame_placements.reshape(-1, 4, 4)
    frames = pass_frames(compiled.stack)
    dispatch: Any = compiled._kernels
    return {
        f"forward pass ({frames.shape[0]} of {len(tree.frame_names)} frames)": lambda q, _: (
            tree_kernels.forward_pass_of(
                q,
                True,
                tree.joint_parents,
                placements,
                axes,
                tree.frame_joints,
                frame_placements,
                frames,
                joint_poses,
                frame_poses,
            )
        ),
        "+ task and polygon rows (fill_tasks)": lambda q, _: dispatch.fill_tasks(
            packed.ints, packed.floats, packed.work, q, dt
        ),
    }


def step_part(compiled: CompiledStack, dt: float) -> Part:
    """The whole compiled step without the Python wrapper: ``sns_step`` or ``qp_step``."""
    packed = compiled.packed
    n_v = compiled.stack.tree.n_v
    offset = compiled.stack.tree.n_q - compiled.stack.tree.joint_count
    outputs = np.zeros(packed.outputs.size)
    velocity = np.empty(n_v)
    saturated = np.zeros(n_v, dtype=np.int64)
    dispatch: Any = compiled._kernels
    if compiled.solver == "qp":
        return lambda q, previous: dispatch.qp_step(
            packed.ints,
            packed.floats,
            packed.work,
            q,
            previous,
            q[offset:],
            dt,
            velocity,
            outputs,
            saturated,
            compiled._qp_floats,
            compiled._qp_ints,
        )
    return lambda q, previous: dispatch.sns_step(
        packed.ints,
        packed.floats,
        packed.work,
        q,
        previous,
        q[offset:],
        dt,
        velocity,
        outputs,
        saturated,
    )


def python_part(compiled: CompiledStack, dt: float) -> Part:
    """``CompiledStack.step``, the call every library's entry makes."""
    return lambda q, previous: compiled.step(q, dt, previous)


def qp_terms_part(compiled: CompiledStack, dt: float) -> Part:
    """``qp_terms``: the rows, the curvature, the weights, the box, ``H`` and ``f``."""
    packed = compiled.packed
    tree = compiled.stack.tree
    n_v, offset = tree.n_v, tree.n_q - tree.joint_count
    hessian, vectors = np.zeros((n_v, n_v)), np.zeros((3, n_v))
    outputs = np.zeros(packed.outputs.size)
    saturated = np.zeros(n_v, dtype=np.int64)
    dispatch: Any = compiled._kernels
    return lambda q, previous: dispatch.qp_terms(
        packed.ints,
        packed.floats,
        packed.work,
        q,
        previous,
        q[offset:],
        dt,
        hessian,
        vectors[0],
        vectors[1],
        vectors[2],
        outputs,
        saturated,
    )


def sns_routes(compiled: CompiledStack, states: list[State], dt: float) -> list[str]:
    """The null-space route on the first levels and ``sns_kernel`` on all, per step's rows.

    Each at the states where the step held no polygon row, on the rows the step weighed
    (:meth:`~pyclik.stack.packing.PackedStack.weighted_rows`) and its box.
    """
    stack = compiled.stack
    packed = compiled.packed
    n_v = stack.tree.n_v
    ends = np.array(packed.level_ends, dtype=np.int64)
    levels = ends.shape[0]
    prefixes: list[list[int]] = [[] for _ in range(levels)]
    general: list[int] = []
    decided = 0
    velocity, saturated = np.empty(n_v), np.full(n_v, -1, dtype=np.int64)
    scales, damping = np.zeros(levels + 1), np.zeros(levels + 1)
    for t, q, previous in states:
        packed.update(t)
        compiled.step(q, dt, previous)
        if compiled.last.active_inequalities:
            continue
        jacobian, task_velocity = (np.ascontiguousarray(a) for a in packed.weighted_rows())
        carved = kernels.carve_work(packed.ints, packed.work)
        lower, upper, secondary = (np.ascontiguousarray(b[:n_v]) for b in carved[7][:3])
        scratch = carved[11]
        hard_levels = 1 if stack.constrained else 0
        settings = (lower, upper, secondary, False, stack.threshold, stack.damping_sq, hard_levels)
        for m in range(1, levels + 1):
            end = int(ends[m - 1])
            started = time.perf_counter_ns()
            ok = null_space_sns(
                jacobian[:end],
                task_velocity[:end],
                ends[:m],
                *settings,
                velocity,
                scales,
                saturated,
                damping,
                scratch,
            )
            prefixes[m - 1].append(time.perf_counter_ns() - started)
        decided += bool(ok)
        started = time.perf_counter_ns()
        sns_kernel(jacobian, task_velocity, ends, *settings, velocity, scales, saturated, damping)
        general.append(time.perf_counter_ns() - started)
    lines = [
        f"  null-space route, steps without held polygon rows: {len(general)}, decided there "
        f"(the whole stack): {decided}"
    ]
    for m, samples in enumerate(prefixes, start=1):
        lines.append(
            f"  null-space route on the first {m} level(s), {int(ends[m - 1])} rows: "
            f"{np.median(samples) / 1e3:.2f} µs"
        )
    lines.append(f"  sns_kernel on every level: {np.median(general) / 1e3:.2f} µs")
    return lines


def main(argv: list[str] | None = None) -> None:
    """Run the scenario with each solver and print the medians of its parts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="steps of each run")
    steps = parser.parse_args(argv).steps
    setup = load_tree_simulation(SCENARIO)
    dt = 1.0 / setup.rate_hz
    for solver in ("sns", "qp"):
        compiled, states = run(setup, solver, steps)
        parts = row_parts(compiled, dt)
        if solver == "qp":
            parts["+ curvature, weights, box, H, f (qp_terms)"] = qp_terms_part(compiled, dt)
        parts[f"+ solve ({solver}_step)"] = step_part(compiled, dt)
        parts["CompiledStack.step from Python"] = python_part(compiled, dt)
        print(f"{solver}, {SCENARIO.name}, {len(states)} states:")
        for name, call in parts.items():
            print(f"  {name}: {median_us(compiled, states, call):.2f} µs")
        if solver == "sns":
            compensation = setup.stack.curvature_compensation
            setup.stack.curvature_compensation = False
            flat = CompiledStack(setup.stack, solver)
            setup.stack.curvature_compensation = compensation
            print(
                f"  sns_step without the curvature compensation: "
                f"{median_us(flat, states, step_part(flat, dt)):.2f} µs"
            )
            print("\n".join(sns_routes(compiled, states, dt)))


if __name__ == "__main__":
    main()
