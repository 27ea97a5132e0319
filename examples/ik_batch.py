"""IK in batch: 1,000 reachable tool poses of the URDF arm solved at once (needs pyclik[urdf]).

The targets are the tool poses at 1,000 random configurations inside the limits, so each
has a solution; solve_ik_batch seeds each solve at random inside the limits and restarts
on a local minimum. Every answer lies inside the joint limits.

    python ik_batch.py [OUT]        # writes OUT/ik_batch.png
"""

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from pyclik import SerialChain, forward_kinematics, solve_ik_batch

TARGETS = 1000


def main() -> None:
    """Make the targets, solve them, print the success rate and residuals, save a histogram."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default=".", help="folder for the figure")
    out = Path(parser.parse_args().out)

    arm = SerialChain.from_urdf(
        Path(__file__).with_name("pyclik_arm.urdf"), base="base_link", tip="tool", name="pyclik_arm"
    )
    rng = np.random.default_rng(0)
    configurations = rng.uniform(arm.lower, arm.upper, size=(TARGETS, arm.dof))
    targets = np.array([forward_kinematics(arm, q).matrix for q in configurations])

    started = time.perf_counter()
    result = solve_ik_batch(arm, targets)
    elapsed = time.perf_counter() - started

    inside = np.all((result.q >= arm.lower) & (result.q <= arm.upper), axis=1)
    print(f"{arm.name}: {result.success.sum()} of {TARGETS} solved in {elapsed:.2f} s")
    print(f"  worst position error {result.position_error.max():.2e} m")
    print(f"  worst angle error    {result.angle_error.max():.2e} rad")
    print(f"  inside the limits    {inside.sum()} of {TARGETS}")
    print(f"  restarts             {result.restarts.sum()} in all")

    figure, axis = plt.subplots(figsize=(7, 4), layout="constrained")
    axis.hist(np.log10(np.maximum(result.position_error, 1e-17)), bins=40)
    axis.set_xlabel("log10 position error [m]")
    axis.set_ylabel("targets")
    axis.set_title(f"{arm.name}: {TARGETS} IK targets in batch")
    out.mkdir(parents=True, exist_ok=True)
    figure.savefig(out / "ik_batch.png", dpi=100)
    print(f"Wrote {out / 'ik_batch.png'}")


if __name__ == "__main__":
    main()
