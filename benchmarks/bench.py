"""pyclik's speed against references measured in the same run: medians and ratios.

Cases (the goals of issue 3):

- ``step``: one full CLIK step for the paper's 7-DOF arm (FK, Jacobian, DLS solve,
  null-space projection of the joint-limit and the analytic manipulability gradients,
  log-map orientation error, integration), called from Python, in a closed loop along the
  paper's ellipse. pyclik compiled vs the same step written the obvious way on Pinocchio
  (``computeFrameJacobian`` + numpy) and on the Robotics Toolbox (``jacob0`` + numpy), and
  vs pyclik's own numpy reference.
- ``batch``: N = 10,000 runs of 1,001 steps with different gains and β, in arm-steps per
  second, vs the compiled step looped from Python and vs the reference simulation.
- ``startup``: a fresh process importing pyclik and taking its first compiled step (the
  compiled code comes from numba's on-disk cache) vs a fresh process importing numpy.

Run ``make bench`` (installs the ``[bench]`` extra) or ``python benchmarks/bench.py``
(``--rounds 1 --runs 4 --repeats 1 --no-write`` for a smoke test); the table is written
into ``docs/benchmarks.md``, section ``bench``. The machine is shared and noisy: quote
medians and ratios, not single timings.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np

from pyclik import ClikController, JointLimitAvoidance, Manipulability, simulate
from pyclik._benchmark_page import add_page_arguments, open_section
from pyclik.control.compiled import CompiledController
from pyclik.geometry.rotations import so3_log
from pyclik.paper import DAMPING_SQ, GAINS_KP2, ellipse_trajectory
from pyclik.paper.humanoid import HumanoidDimensions
from pyclik.paper.runs import right_arm
from pyclik.robot.chain import SerialChain
from pyclik.robot.kinematics import hessian_kernel
from pyclik.sim.batch import simulate_batch
from pyclik.trajectory.pose import TrajectorySample
from pyclik.trajectory.sampling import sample_times
from pyclik.typing import FloatArray

DT = 0.01
BETA_MANIPULABILITY = 10.0
BETA_LIMITS = 0.5

PEER_PACKAGES = ("pin", "roboticstoolbox-python")
"""The references' distributions, whose versions the table's heading names."""

Step = Callable[[FloatArray, TrajectorySample, FloatArray], FloatArray]
"""``step(q, desired, reference) -> θ̇``, integrating ``reference`` in place."""


def numpy_tail(
    jacobian: FloatArray,
    pose: FloatArray,
    desired: TrajectorySample,
    q: FloatArray,
    reference: FloatArray,
    limits: JointLimitAvoidance,
    log3: Callable[[FloatArray], FloatArray],
) -> FloatArray:
    """The step after the kinematics, the obvious numpy way (solve, pinv, einsum)."""
    error = np.concatenate(
        [desired.position - pose[:3, 3], log3(desired.rotation @ pose[:3, :3].T)]
    )
    task = desired.twist + GAINS_KP2 * error
    gram = jacobian @ jacobian.T
    velocity = jacobian.T @ np.linalg.solve(gram + DAMPING_SQ * np.eye(6), task)
    w = np.sqrt(np.linalg.det(gram))
    weighted = np.linalg.solve(gram, jacobian)
    manipulability_gradient = w * np.einsum("kaj,aj->k", hessian_kernel(jacobian), weighted)
    mean, inverse_span = limits.normalisation
    limit_gradient = 2.0 * (q - mean) * inverse_span**2
    projector = np.eye(q.shape[0]) - np.linalg.pinv(jacobian) @ jacobian
    velocity += projector @ (
        BETA_MANIPULABILITY * manipulability_gradient - BETA_LIMITS * limit_gradient
    )
    reference += velocity * DT
    return velocity


def pinocchio_step(chain: SerialChain, limits: JointLimitAvoidance) -> Step | None:
    """The step on Pinocchio's FK and ``computeFrameJacobian``; None if not installed."""
    try:
        import pinocchio as pin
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
        parent = model.addJoint(parent, joint, se3, chain.joint_names[j])
    tool = pin.SE3(chain.tool[:3, :3].copy(), chain.tool[:3, 3].copy())
    frame = model.addFrame(pin.Frame("tool", parent, tool, pin.FrameType.OP_FRAME))
    data = model.createData()
    world_aligned = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def step(q: FloatArray, desired: TrajectorySample, reference: FloatArray) -> FloatArray:
        jacobian = pin.computeFrameJacobian(model, data, q, frame, world_aligned)
        pose = pin.updateFramePlacement(model, data, frame).homogeneous
        return numpy_tail(jacobian, pose, desired, q, reference, limits, pin.log3)

    return step


def toolbox_step(chain: SerialChain, limits: JointLimitAvoidance) -> Step | None:
    """The step on the Robotics Toolbox's ``jacob0`` and ETS FK; None if not installed."""
    try:
        import roboticstoolbox as rtb
    except ImportError:
        return None
    rows = chain.dh_rows or ()
    links = [rtb.RevoluteMDH(a=r.a, alpha=r.alpha, d=r.d, offset=r.theta_offset) for r in rows]
    # Robot(ets) runs jacob0 and eval in the toolbox's C extension, its fastest path.
    ets = rtb.DHRobot(links).ets()
    robot = rtb.Robot(ets)

    def step(q: FloatArray, desired: TrajectorySample, reference: FloatArray) -> FloatArray:
        return numpy_tail(robot.jacob0(q), ets.eval(q), desired, q, reference, limits, so3_log)

    return step


def closed_loop_times(step: Step, samples: list[TrajectorySample], q0: FloatArray) -> list[int]:
    """Per-step times [ns] of one run along ``samples`` on the ideal plant."""
    q = q0.copy()
    reference = q0.copy()
    times = []
    for desired in samples:
        started = time.perf_counter_ns()
        step(q, desired, reference)
        times.append(time.perf_counter_ns() - started)
        q = reference.copy()
    return times


def bench_step(rounds: int) -> tuple[dict[str, float], float]:
    """Median step time [µs] of each implementation; also the largest θ̇ disagreement."""
    chain = right_arm(HumanoidDimensions(), theta1_limited=True)
    limits = JointLimitAvoidance.from_chain(chain, BETA_LIMITS)
    controller = ClikController(
        chain,
        solver="dls",
        gains=GAINS_KP2,
        damping_sq=DAMPING_SQ,
        objectives=[Manipulability(BETA_MANIPULABILITY), limits],
    )
    compiled = CompiledController(controller)

    def reference_step(q: FloatArray, desired: TrajectorySample, ref: FloatArray) -> FloatArray:
        velocity = controller.step(q, desired).joint_velocity
        ref += velocity * DT
        return velocity

    def compiled_step(q: FloatArray, desired: TrajectorySample, ref: FloatArray) -> FloatArray:
        return compiled.step(q, desired, ref, DT)

    steps: dict[str, Step | None] = {
        "pyclik compiled": compiled_step,
        "pyclik reference (numpy)": reference_step,
        "Pinocchio + numpy": pinocchio_step(chain, limits),
        "Robotics Toolbox + numpy": toolbox_step(chain, limits),
    }
    trajectory = ellipse_trajectory()
    samples = [trajectory.sample(float(t)) for t in sample_times(trajectory.duration, 1 / DT, 0)]
    q0 = np.zeros(chain.dof)
    probe = np.full(chain.dof, 0.02)
    disagreement = 0.0
    expected = compiled_step(probe, samples[50], probe.copy())
    available = {name: step for name, step in steps.items() if step is not None}
    times: dict[str, list[int]] = {name: [] for name in available}
    for _ in range(rounds):
        # Interleaved rounds: a burst of load on the shared machine hits every case alike.
        for name, step in available.items():
            times[name] += closed_loop_times(step, samples, q0)
    for step in available.values():
        got = step(probe, samples[50], probe.copy())
        disagreement = max(disagreement, float(np.max(np.abs(got - expected))))
    medians = {name: statistics.median(values) / 1e3 for name, values in times.items()}
    missing = {name: float("nan") for name in steps if name not in available}
    return {**medians, **missing}, disagreement


def bench_batch(runs: int, repeats: int) -> tuple[float, float]:
    """Median batch throughput [arm-steps/s] and the reference simulation's [steps/s]."""
    chain = right_arm(HumanoidDimensions(), theta1_limited=True)
    rng = np.random.default_rng(0)
    controllers = [
        ClikController(
            chain,
            gains=GAINS_KP2 * rng.uniform(0.5, 20.0),
            damping_sq=float(rng.uniform(1e-4, 1e-2)),
            objectives=[
                Manipulability(float(rng.uniform(0.0, 20.0))),
                JointLimitAvoidance.from_chain(chain, float(rng.uniform(0.0, 5.0))),
            ],
        )
        for _ in range(runs)
    ]
    trajectory = ellipse_trajectory()
    steps = sample_times(trajectory.duration, 1 / DT, 0).shape[0]
    simulate_batch(controllers[:2], trajectory)  # load the compiled code first
    rates = []
    for _ in range(repeats):
        started = time.perf_counter()
        simulate_batch(controllers, trajectory)
        rates.append(runs * steps / (time.perf_counter() - started))
    reference_rates = []
    for controller in controllers[:repeats]:
        started = time.perf_counter()
        simulate(controller, trajectory)
        reference_rates.append(steps / (time.perf_counter() - started))
    return statistics.median(rates), statistics.median(reference_rates)


def fresh_process_seconds(code: str, repeats: int) -> float:
    """Median wall time [s] of ``python -c code`` in a new process."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


FIRST_STEP = (
    "import numpy as np\n"
    "from pyclik import ClikController, humanoid_arm\n"
    "from pyclik.control.compiled import CompiledController\n"
    "from pyclik.paper import ellipse_trajectory\n"
    "step = CompiledController(ClikController(humanoid_arm('right')))\n"
    "step.step(np.zeros(7), ellipse_trajectory().sample(0.0))\n"
)


def table(
    rounds: int,
    medians: dict[str, float],
    disagreement: float,
    batch: tuple[int, int, float, float],
    startup: tuple[float, float],
) -> str:
    """The Markdown table of the three cases, each beside its references of the same run.

    Args:
        rounds: Closed-loop runs per step case.
        medians: Median step time [µs] per implementation (NaN: not installed).
        disagreement: Largest θ̇ difference between the implementations [rad/s].
        batch: N, repeats, the batch's median rate and the reference simulation's
            [arm-steps/s].
        startup: Median wall time [s] of a fresh process's first compiled step, and of
            ``python -c "import numpy"``.
    """
    ours = medians["pyclik compiled"]
    references = [(name, value) for name, value in medians.items() if name != "pyclik compiled"]
    lines = [
        "| case | pyclik | reference, same run | ratio |",
        "|---|---|---|---|",
    ]
    for k, (name, value) in enumerate(references):
        case, mine = (f"full step, median of {rounds} × 1,001", f"{ours:.2f} µs (compiled)")
        if k:
            case = mine = ""
        if np.isnan(value):
            lines.append(f"| {case} | {mine} | {name}: not installed | |")
        else:
            lines.append(
                f"| {case} | {mine} | {name} {value:.1f} µs | {value / ours:.1f}× faster |"
            )
    runs, repeats, rate, reference_rate = batch
    loop_rate = 1e6 / ours
    lines += [
        f"| batch, N = {runs:,} × 1,001 steps, median of {repeats} | {rate:,.0f} arm-steps/s | "
        f"compiled step looped from Python {loop_rate:,.0f}/s | {rate / loop_rate:.1f}× |",
        f"| | | reference `simulate` {reference_rate:,.0f} steps/s | "
        f"{rate / reference_rate:.0f}× |",
    ]
    first_step, numpy_only = startup
    lines += [
        f"| fresh process: import + first compiled step | {first_step:.2f} s | "
        f'`python -c "import numpy"` {numpy_only:.2f} s | +{first_step - numpy_only:.2f} s |',
        "",
        f"The implementations agree to {disagreement:.1e} rad/s. The startup row loads the "
        "compiled code from numba's cache (medians of 5 processes).",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the cases, print the table and write it into the docs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="closed-loop runs per step case")
    parser.add_argument("--runs", type=int, default=10_000, help="N of the batch case")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of the batch case")
    add_page_arguments(parser)
    args = parser.parse_args(argv)
    section = open_section(
        args, "bench", "python benchmarks/bench.py", argv, packages=PEER_PACKAGES
    )

    medians, disagreement = bench_step(args.rounds)
    rate, reference_rate = bench_batch(args.runs, args.repeats)
    fresh_process_seconds(FIRST_STEP, 1)  # fills numba's cache if it was empty
    startup = fresh_process_seconds(FIRST_STEP, 5), fresh_process_seconds("import numpy", 5)
    section.publish(
        table(
            args.rounds,
            medians,
            disagreement,
            (args.runs, args.repeats, rate, reference_rate),
            startup,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
