"""Compiled step median of two pyclik source trees, measured alternately in one run.

Usage: ``python benchmarks/ab_step.py BEFORE_SRC AFTER_SRC [--rounds N]``, e.g. a worktree
of an older commit (``git worktree add /tmp/before HEAD~5``) against ``src``. Each round
runs one fresh process per tree, alternating, so load on a shared machine hits both alike;
each process times the compiled step of docs/benchmarks.md's CLIK-step case (DLS, K_p2,
manipulability and joint-limit avoidance, the paper's ellipse at 100 Hz) through the
public API, which both trees share.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

PROBE = """
import time, numpy as np
from pyclik import ClikController, CompiledController, JointLimitAvoidance, Manipulability
from pyclik import humanoid_arm
from pyclik.paper import DAMPING_SQ, GAINS_KP2, ellipse_trajectory
arm = humanoid_arm("right")
lower, upper = arm.lower.copy(), arm.upper.copy()
lower[0], upper[0] = 0.0, 0.05
arm = arm.with_limits(lower=lower, upper=upper)
controller = ClikController(arm, solver="dls", gains=GAINS_KP2, damping_sq=DAMPING_SQ,
    objectives=[Manipulability(10.4), JointLimitAvoidance.from_chain(arm, 0.005)])
compiled = CompiledController(controller)
trajectory = ellipse_trajectory()
samples = [trajectory.sample(k / 100.0) for k in range(1001)]
times = []
for _ in range(5):
    q = np.zeros(7)
    for sample in samples:
        start = time.perf_counter_ns()
        compiled.step(q, sample, q, 0.01)
        times.append(time.perf_counter_ns() - start)
print(sorted(times)[len(times) // 2] / 1e3)
"""


def median_step_us(source: str) -> float:
    """One fresh process on ``source``: the median compiled step [µs]."""
    environment = {**os.environ, "PYTHONPATH": os.path.abspath(source)}
    run = subprocess.run(
        [sys.executable, "-c", PROBE], env=environment, capture_output=True, text=True, check=True
    )
    return float(run.stdout.split()[-1])


def main() -> int:
    """Alternate the two trees and print each one's medians and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", help="src folder of the older tree")
    parser.add_argument("after", help="src folder of the newer tree")
    parser.add_argument("--rounds", type=int, default=7, help="processes per tree")
    args = parser.parse_args()
    # A first process per tree fills numba's cache, so no round pays a compilation.
    median_step_us(args.before)
    median_step_us(args.after)
    results: dict[str, list[float]] = {"before": [], "after": []}
    for _ in range(args.rounds):
        results["before"].append(median_step_us(args.before))
        results["after"].append(median_step_us(args.after))
    before, after = (statistics.median(values) for values in results.values())
    for name, values in results.items():
        print(
            f"{name:>6}: median {statistics.median(values):.2f} µs over {len(values)} "
            f"processes (each the median of 5,005 steps): {', '.join(f'{v:.2f}' for v in values)}"
        )
    print(f"after / before = {after / before:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
